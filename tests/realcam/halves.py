#!/usr/bin/env python3
"""How well the truth itself orders one camera's views: the ceiling of an uncertainty's rank
correlation within a camera.

The benchmark asks that an estimate's sigma rank the views by their true error. Within one
camera the views' errors are often close together, and the truth is known only to its own
precision (truth.json's `halves`: 0.1-0.3 px over the boards), so the order of a camera's views
by their error can be partly the truth's noise. This measures it: the even- and the odd-numbered
views with a board (in file order: the halves of truth.py's check) are calibrated apart, from
the corners stored in the truth file (no detection), and a model directory is scored against the
full truth and against each half. Per camera, over the views estimated (and scored at the
farthest board point):

- rho_halves: Spearman's rank correlation between the true errors at the farthest board point
  (`edge_err`) measured under the two halves' truths, and the same for the board RMS: how
  reproducibly the truth orders this camera's views. Where it is low, no sigma can be checked
  against the order, whatever it is computed from;
- the median |edge_err under the even half - under the odd half| (px);
- rho(sigma_board, edge_err) under the full truth and under each half.

    /tmp/realcam-venv/bin/python tests/realcam/halves.py MODELS [--truth T] [--cameras a,b] [--json F]

MODELS is a directory of run.py (or score.py) models. Calibrating the halves takes seconds a
camera; scoring against three truths, a minute or two for the whole benchmark.
"""

import argparse
import copy
import json
import math
import sys
from pathlib import Path

import numpy as np

import score
import truth
from field import TRUTH_JSON, Camera


def half_entries(entry):
    """(even, odd): copies of one camera's truth entry whose K and dist come from calibrating
    the even- and the odd-numbered views with a board apart, as truth.py's halves check does."""
    found = [np.asarray(v["corners"], np.float64) for v in entry["views"].values() if v is not None]
    size, pattern = tuple(entry["image_size"]), tuple(entry["pattern"])
    circle = entry.get("image_circle")
    circle = (circle["cx"], circle["cy"], circle["radius"]) if circle else None
    guess = truth.fisheye_guess(size, circle) if entry["model"] == "fisheye" else None
    out = []
    for part in (found[0::2], found[1::2]):
        _, K, dist, _ = truth.calibrate(entry["model"], part, size, pattern, guess)
        half = copy.deepcopy(entry)
        half["K"] = [[float(v) for v in row] for row in K]
        half["dist"] = [float(v) for v in dist]
        out.append(half)
    return tuple(out)


def camera_report(name, entry, models):
    """The figures of one camera (see the module's doc)."""
    even, odd = half_entries(entry)
    scored = {}
    for label, e in (("full", entry), ("even", even), ("odd", odd)):
        cams = {name: Camera.from_truth(name, e)}
        records, _ = score.score_dir(cams, models)
        scored[label] = {r["view"]: r for r in records}
    keep = [v for v, r in scored["full"].items() if r["status"] == "estimated" and r.get("edge_err") is not None]
    col = lambda label, key: [scored[label][v].get(key) for v in keep]
    sigma = col("full", "sigma_board")
    diffs = [abs(a - b) for a, b in zip(col("even", "edge_err"), col("odd", "edge_err")) if a is not None and b is not None]
    return {
        "camera": name,
        "views": len(keep),
        "edge_err_median": score.median(col("full", "edge_err")),
        "rho_halves_edge": score.spearman(col("even", "edge_err"), col("odd", "edge_err")),
        "rho_halves_board": score.spearman(col("even", "board_rms"), col("odd", "board_rms")),
        "halves_edge_diff_median": float(np.median(diffs)) if diffs else None,
        "rho_sigma_full": score.spearman(sigma, col("full", "edge_err")),
        "rho_sigma_even": score.spearman(sigma, col("even", "edge_err")),
        "rho_sigma_odd": score.spearman(sigma, col("odd", "edge_err")),
    }


def fmt(v):
    return "-" if v is None or (isinstance(v, float) and not math.isfinite(v)) else (f"{v:.2f}" if isinstance(v, float) else str(v))


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("models", help="directory of model JSON files (DIR/<camera>/<stem>.json)")
    parser.add_argument("--truth", default=str(TRUTH_JSON), help="truth file (default: %(default)s)")
    parser.add_argument("--cameras", help="comma-separated cameras (default: all of the truth)")
    parser.add_argument("--json", help="write the figures as JSON here")
    args = parser.parse_args(argv)
    entries = json.loads(Path(args.truth).read_text())["cameras"]
    only = set(args.cameras.split(",")) if args.cameras else None
    if only and only - set(entries):
        parser.error(f"not in {args.truth}: {', '.join(sorted(only - set(entries)))}")
    rows = [camera_report(n, e, args.models) for n, e in entries.items() if only is None or n in only]
    columns = [
        ("camera", "camera"),
        ("views", "views"),
        ("edge_err_median", "error (px)"),
        ("rho_halves_edge", "rho halves, edge"),
        ("rho_halves_board", "rho halves, board"),
        ("halves_edge_diff_median", "|even-odd| (px)"),
        ("rho_sigma_full", "rho(sigma), full"),
        ("rho_sigma_even", "even"),
        ("rho_sigma_odd", "odd"),
    ]
    print("| " + " | ".join(h for _, h in columns) + " |")
    print("|" + "---|" * len(columns))
    for r in rows:
        print("| " + " | ".join(fmt(r[k]) for k, _ in columns) + " |")
    if args.json:
        Path(args.json).write_text(json.dumps(rows, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
