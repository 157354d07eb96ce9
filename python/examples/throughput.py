"""Throughput of a Python loop over a folder next to the CLI's batch on the same images.

    python python/examples/throughput.py [DIR] [--copies 16] [--threads 3] [--repeat 3] [--cli PATH]

Without DIR, a temporary folder with --copies copies of examples/building.png is used (the
batch of benches/README.md). Measured after a warm-up, --repeat times, interleaved:

* the CLI, one process over the folder: `straighten estimate --json DIR` and
  `straighten correct -o OUT DIR` (which also encodes and writes each PNG and JSON);
* Python, one Corrector made once: a loop of `estimate(path)`, the same with a thread pool, and
  a loop of `estimate` + `correct` (in memory: nothing encoded or written).

Python's JSON is checked to be the CLI's for every image.
"""

import argparse
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import straighten

ROOT = Path(__file__).resolve().parents[2]
EXTENSIONS = {".png", ".jpg", ".jpeg", ".tif", ".tiff", ".webp", ".bmp"}


def timed(f):
    t = time.perf_counter()
    r = f()
    return time.perf_counter() - t, r


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("dir", nargs="?", type=Path)
    ap.add_argument("--copies", type=int, default=16)
    ap.add_argument("--threads", type=int, default=3, help="thread pool size (the CLI's default --jobs is 3)")
    ap.add_argument("--repeat", type=int, default=3, help="interleaved runs; the median is reported")
    ap.add_argument("--cli", type=Path, default=ROOT / "target" / "release" / "straighten")
    a = ap.parse_args()

    tmp = Path(tempfile.mkdtemp(prefix="straighten-throughput-"))
    try:
        folder = a.dir
        if folder is None:
            folder = tmp / "in"
            folder.mkdir()
            for i in range(a.copies):
                shutil.copy(ROOT / "examples" / "building.png", folder / f"building{i:02}.png")
        files = sorted(p for p in folder.iterdir() if p.suffix.lower() in EXTENSIONS)
        n = len(files)
        if n == 0:
            sys.exit(f"no images in {folder}")

        def cli(*args):
            return subprocess.run([str(a.cli), "-q", *map(str, args)], check=True, capture_output=True, text=True).stdout

        cli("estimate", "--json", files[0])  # warm the driver's shader cache
        t_init, c = timed(straighten.Corrector)
        c.estimate(files[0])  # warm-up
        pool = ThreadPoolExecutor(max_workers=a.threads)
        names = [
            "CLI estimate --json DIR (one process)",
            "Python loop: estimate(path)",
            f"Python {a.threads} threads: estimate(path)",
            "CLI correct -o OUT DIR (+ encode, write)",
            "Python loop: estimate + correct (in memory)",
        ]
        runs = {name: [] for name in names}
        for _ in range(a.repeat):
            # Interleaved, so that a change in the machine's load touches every row alike.
            t, out = timed(lambda: cli("estimate", "--json", folder))
            runs[names[0]].append(t)
            t, ests = timed(lambda: [c.estimate(str(f)) for f in files])
            runs[names[1]].append(t)
            t, pooled = timed(lambda: list(pool.map(lambda f: c.estimate(str(f)), files)))
            runs[names[2]].append(t)
            t, _ = timed(lambda: cli("correct", "--force", "-o", tmp / "out", folder))
            runs[names[3]].append(t)
            t, _ = timed(lambda: [c.correct(str(f), c.estimate(str(f))) for f in files])
            runs[names[4]].append(t)
            cli_json = {json.loads(line)["input"]: line for line in out.splitlines()}
            for f, e, p in zip(files, ests, pooled):
                want = cli_json.get(str(f))
                if want is None or e.to_json() != want or p.to_json() != want:
                    sys.exit(f"{f}: Python's JSON differs from the CLI's")
        pool.shutdown()

        print(f"{n} images in {folder}; adapter: {c.adapter}; {os.cpu_count()} CPUs; {a.repeat} runs")
        print(f"{'':44} {'median s':>9} {'images/s':>9}  range s")
        for name in names:
            ts = sorted(runs[name])
            med = statistics.median(ts)
            print(f"{name:44} {med:9.2f} {n / med:9.2f}  {ts[0]:.2f}-{ts[-1]:.2f}")
        print(f"(Corrector() took {t_init:.2f} s, once; the CLI's times include its start-up)")
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    main()
