#!/usr/bin/env python3
"""Run a command and append one line to a file: LABEL, then its wall time, user and system CPU
time in seconds (to the microsecond, from wait4: /usr/bin/time's are in hundredths, too coarse
for a program that takes a quarter of a second) and its peak resident set in KiB.

    benches/common/rusage.py TIMES LABEL COMMAND [ARG...]

The command's output goes to /dev/null; its exit status is this script's.
"""

import os
import subprocess
import sys
import time

times, label, cmd = sys.argv[1], sys.argv[2], sys.argv[3:]
start = time.monotonic()
proc = subprocess.Popen(cmd, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
_, status, usage = os.wait4(proc.pid, 0)
wall = time.monotonic() - start
with open(times, "a") as f:
    f.write(f"{label} {wall:.6f} {usage.ru_utime:.6f} {usage.ru_stime:.6f} {usage.ru_maxrss}\n")
sys.exit(os.waitstatus_to_exitcode(status))
