#!/usr/bin/env python3
"""Runs straighten on every view of every camera of truth.json, then scores the models.

For each camera: `BIN estimate --json -q -j N [EXTRA...] VIEW...` (one JSON line per view: its
model, or {"failed":true,"reason":...} when refused), each line stored as OUT/<camera>/<stem>.json;
then `BIN estimate --json -q --joint [EXTRA...] VIEW...` (one model for all the camera's views)
as OUT/joint/<camera>.json. OUT/run.json records the commands, their exit status and wall time.
The scores (score.py) go to stdout and to OUT/scores.json and OUT/scores.csv.

    /tmp/realcam-venv/bin/python tests/realcam/run.py --bin /tmp/straighten-base -o /tmp/realcam-base
    /tmp/realcam-venv/bin/python tests/realcam/run.py --bin /tmp/straighten-base -o /tmp/realcam-base-inf -- --max-uncertainty inf

Arguments after `--` are passed to straighten's `estimate`.
"""

import argparse
import json
import shlex
import subprocess
import sys
import time
from pathlib import Path

import score
from field import ROOT, TRUTH_JSON


def straighten(cmd):
    """(JSON objects printed, exit status, wall seconds) of one straighten command; exit status
    0 (all done) and 1 (some images failed) are expected, any other is an error."""
    start = time.monotonic()
    p = subprocess.run(cmd, capture_output=True, text=True, check=False)
    wall = time.monotonic() - start
    if p.returncode not in (0, 1):
        raise RuntimeError(f"{shlex.join(cmd)}: exit {p.returncode}\n{p.stderr}")
    return [json.loads(line) for line in p.stdout.splitlines() if line.strip()], p.returncode, wall


def run_camera(binary, name, entry, out, jobs, extra, joint):
    """Estimates of one camera's views (and its joint estimate): the records for run.json."""
    views = [(ROOT / entry["folder"] / v).resolve() for v in entry["views"]]
    cmd = [str(binary), "estimate", "--json", "-q", "-j", str(jobs), *extra, *map(str, views)]
    lines, rc, wall = straighten(cmd)
    by_input = {Path(obj["input"]).resolve(): obj for obj in lines}
    folder = out / name
    folder.mkdir(parents=True, exist_ok=True)
    missing = []
    for v in views:
        obj, path = by_input.get(v), folder / f"{v.stem}.json"
        if obj is None:
            missing.append(v.name)
            path.unlink(missing_ok=True)  # not an earlier run's model
        else:
            path.write_text(json.dumps(obj) + "\n")
    runs = [{"camera": name, "command": shlex.join(cmd), "exit": rc, "wall_s": round(wall, 2), "views": len(views), "no_output": missing}]
    refused = sum(1 for obj in lines if obj.get("failed"))
    print(
        f"{name}: {len(views)} views in {wall:.1f} s, {refused} refused" + (f", no output for {missing}" if missing else ""),
        file=sys.stderr,
    )
    if joint:
        cmd = [str(binary), "estimate", "--json", "-q", "--joint", *extra, *map(str, views)]
        lines, rc, wall = straighten(cmd)
        (out / "joint").mkdir(exist_ok=True)
        path = out / "joint" / f"{name}.json"
        if lines:
            path.write_text(json.dumps(lines[0]) + "\n")
        else:
            path.unlink(missing_ok=True)
        runs.append({"camera": name, "joint": True, "command": shlex.join(cmd), "exit": rc, "wall_s": round(wall, 2)})
        print(
            f"{name}: joint estimate in {wall:.1f} s" + (f": {lines[0].get('reason')}" if lines and lines[0].get("failed") else ""),
            file=sys.stderr,
        )
    return runs


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], epilog="arguments after -- go to straighten estimate")
    parser.add_argument("--bin", default=str(ROOT / "target" / "release" / "straighten"), help="straighten binary (default: %(default)s)")
    parser.add_argument("-o", "--output", required=True, help="output directory of the models and scores")
    parser.add_argument("--truth", default=str(TRUTH_JSON), help="truth file (default: %(default)s)")
    parser.add_argument("--cameras", help="comma-separated cameras (default: all of the truth)")
    parser.add_argument("-j", "--jobs", type=int, default=1, help="straighten's -j (images in flight; default %(default)s)")
    parser.add_argument("--no-joint", action="store_true", help="skip the joint estimates")
    parser.add_argument("--against", help="a second model directory for the scorer to compare with")
    parser.add_argument("extra", nargs=argparse.REMAINDER, help=argparse.SUPPRESS)
    args = parser.parse_args()
    extra = args.extra[1:] if args.extra[:1] == ["--"] else args.extra
    binary = Path(args.bin).resolve()
    out = Path(args.output)
    out.mkdir(parents=True, exist_ok=True)
    entries = json.loads(Path(args.truth).read_text())["cameras"]
    only = args.cameras.split(",") if args.cameras else list(entries)
    version = subprocess.run([str(binary), "--version"], capture_output=True, text=True, check=False).stdout.strip()
    runs = []
    for name in only:
        runs += run_camera(binary, name, entries[name], out, args.jobs, extra, not args.no_joint)
    (out / "run.json").write_text(json.dumps({"bin": str(binary), "version": version, "extra": extra, "runs": runs}, indent=1) + "\n")
    score_args = [
        str(out),
        "--truth",
        args.truth,
        "--cameras",
        ",".join(only),
        "--json",
        str(out / "scores.json"),
        "--csv",
        str(out / "scores.csv"),
    ]
    score.main(score_args + (["--against", args.against] if args.against else []))


if __name__ == "__main__":
    main()
