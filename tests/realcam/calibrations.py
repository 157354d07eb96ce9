#!/usr/bin/env python3
"""How much the truth itself depends on how the boards are calibrated: the same corners of every
view (truth.json's, no detection) calibrated under other OpenCV models and flags, and a model
directory scored against each.

truth.json's truth is cv2.calibrateCamera's five coefficients (k1, k2, p1, p2, k3), or
cv2.fisheye.calibrate's four, over a board taken as perfectly planar and printed exactly. Each
other calibration is a truth that fits the same corners; where they part over the boards, a
view's score is read to within that difference. Per calibration:

- rms: its RMS reprojection error over all views (px);
- halves: its even- and odd-numbered views calibrated apart, their difference over the board area
  (RMS, after the best scale and shift, as truth.py's check of the truth);
- vs truth: its field against truth.json's over the board area (RMS) and the disc out to the
  farthest board corner (RMS);
- ours: the median board RMS of the model directory's estimated views under it.

The calibrations:

- `standard`: truth.json's own (reproduces its K and dist: tested);
- `fix-k3`: k3 = 0; `no-tangential`: p1 = p2 = 0; `rational`: CALIB_RATIONAL_MODEL (k1..k6);
- `board-refined`: cv2.calibrateCameraRO, which also refines the board's points (a board that is
  not flat, or not printed to scale), the point at the first row's end held with the first and
  the last (the method's gauge);
- `fisheye`: cv2.fisheye.calibrate (equidistant with k1..k4), from the guess truth.py uses.

    /tmp/realcam-venv/bin/python tests/realcam/calibrations.py MODELS [--truth T] [--cameras a,b]
        [--calibrations standard,board-refined,...] [--json F]

A camera takes seconds to a minute (board-refined on 26 views of 1224x1024: about a minute).
"""

import argparse
import copy
import json
import math
import sys
from pathlib import Path

import cv2
import numpy as np

import score
import truth
from field import TRUTH_JSON, Camera, TruthMap

CALIBRATIONS = ("standard", "fix-k3", "no-tangential", "rational", "board-refined", "fisheye")
FLAGS = {"standard": 0, "fix-k3": cv2.CALIB_FIX_K3, "no-tangential": cv2.CALIB_ZERO_TANGENT_DIST, "rational": cv2.CALIB_RATIONAL_MODEL}


def calibrate(name, views, size, pattern, circle=None):
    """(RMS reprojection px, K, dist, truth model kind) of one calibration of `views` (corners):
    truth.py's own calibration for all but the board-refined one."""
    if name == "fisheye":
        rms, K, dist, _ = truth.calibrate("fisheye", views, size, pattern, truth.fisheye_guess(size, circle))
        return rms, K, dist, "fisheye"
    if name == "board-refined":
        objs = [truth.board_points(pattern).astype(np.float32)] * len(views)
        out = cv2.calibrateCameraRO(objs, [v.astype(np.float32) for v in views], size, pattern[0] - 1, None, None, criteria=truth.CALIB_CRITERIA)
        return float(out[0]), out[1], out[2].ravel(), "standard"
    rms, K, dist, _ = truth.calibrate("standard", views, size, pattern, flags=FLAGS[name])
    return rms, K, dist, "standard"


def with_calibration(entry, K, dist, kind):
    """A copy of a truth.json entry with another K and dist."""
    out = copy.deepcopy(entry)
    out["model"], out["K"], out["dist"] = kind, np.asarray(K).tolist(), [float(v) for v in dist]
    return out


def camera_rows(name, entry, models, calibrations):
    """The figures of one camera under each calibration (see the module's doc)."""
    found = [np.asarray(v["corners"], np.float64) for v in entry["views"].values() if v is not None]
    size, pattern = tuple(entry["image_size"]), tuple(entry["pattern"])
    circle = entry.get("image_circle")
    circle = (circle["cx"], circle["cy"], circle["radius"]) if circle else None
    reference = Camera.from_truth(name, entry)
    rows = []
    for c in calibrations:
        rms, K, dist, kind = calibrate(c, found, size, pattern, circle)
        even, odd = (calibrate(c, part, size, pattern, circle) for part in (found[0::2], found[1::2]))
        cam = Camera.from_truth(name, with_calibration(entry, K, dist, kind))
        halves = cam.field_error(TruthMap(even[3], even[1], even[2]), reference=TruthMap(odd[3], odd[1], odd[2]))
        against = reference.field_error(cam.truth)
        records, _ = score.score_dir({name: cam}, models) if models else ([], None)
        ours = [r["board_rms"] for r in records if r["status"] == "estimated" and r.get("board_rms") is not None]
        rows.append(
            {
                "camera": name,
                "calibration": c,
                "rms": rms,
                "halves_board_rms": halves["board_rms"],
                "vs_truth_board_rms": against["board_rms"],
                "vs_truth_disc_rms": against["disc_rms"],
                "ours_median": score.median(ours) if ours else None,
                "views": len(ours),
                "K": np.asarray(K).tolist(),
                "dist": [float(v) for v in dist],
            }
        )
    return rows


def fmt(v, spec=".3f"):
    return "-" if v is None or (isinstance(v, float) and not math.isfinite(v)) else (format(v, spec) if isinstance(v, float) else str(v))


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("models", nargs="?", help="directory of model JSON files (DIR/<camera>/<stem>.json); none: the truths only")
    parser.add_argument("--truth", default=str(TRUTH_JSON), help="truth file (default: %(default)s)")
    parser.add_argument("--cameras", help="comma-separated cameras (default: all of the truth)")
    parser.add_argument("--calibrations", default="standard,board-refined", help=f"comma-separated, of {', '.join(CALIBRATIONS)} (default: %(default)s)")
    parser.add_argument("--json", help="write the figures as JSON here")
    args = parser.parse_args(argv)
    entries = json.loads(Path(args.truth).read_text())["cameras"]
    only = args.cameras.split(",") if args.cameras else list(entries)
    unknown = [c for c in only if c not in entries]
    if unknown:
        parser.error(f"not in {args.truth}: {', '.join(unknown)}")
    calibrations = args.calibrations.split(",")
    bad = [c for c in calibrations if c not in CALIBRATIONS]
    if bad:
        parser.error(f"unknown calibration {', '.join(bad)} (known: {', '.join(CALIBRATIONS)})")
    rows = [r for n in only for r in camera_rows(n, entries[n], args.models, calibrations)]
    print("| camera | calibration | RMS reprojection (px) | halves differ, board RMS (px) | against the truth, board / disc RMS (px) | ours, median board RMS (px) |")
    print("|---|---|---|---|---|---|")
    for r in rows:
        print(
            f"| {r['camera']} | {r['calibration']} | {fmt(r['rms'])} | {fmt(r['halves_board_rms'])} | "
            f"{fmt(r['vs_truth_board_rms'])} / {fmt(r['vs_truth_disc_rms'])} | {fmt(r['ours_median'])} |"
        )
    if args.json:
        Path(args.json).write_text(json.dumps(rows, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
