#!/usr/bin/env python3
"""Which lines pull an estimate away from the truth: straighten's own lines of each view against
the view's board rows and columns.

For every view given, `examples/rounds --dump` writes the lines straighten's estimate was fitted
to (its points as found in the image). This script then fits the same two-parameter division
model (centre free, E = the sum of squared distances of the corrected points to their
total-least-squares lines, the paper's energy) to three sets of lines and scores each fit by the
field error over the boards (field.py, as score.py does):

- board: the view's board rows and columns, through OpenCV's sub-pixel corners (truth.json);
- scene: straighten's lines with at most half of their points inside the boards' hull (the room
  around the board: the same objects in every view of a camera);
- ours: all of straighten's lines (what the estimate minimised).

It also gives the median RMS residual of straighten's lines under the truth map (how straight the
truth makes them). A scene fit far from the board fit, with the board fit near the truth, says
that the scene's lines, not the edge points or the solver, carry the error.

And it gives the **reach** of the model family: the division model nearest the truth's *field*
at the points of straighten's lines (|s E(x) + t - T(x)| least squares there, k1, k2, the centre,
s and t free), scored over the boards like the rest, with how far the lines reach (their farthest
point from the true centre over R, the farthest board corner's). Where this fit is far off over
the boards, no two-parameter division model can be right both where the lines are and on the
boards: the model family is the limit, not the lines. Beyond the boards the truth is an
extrapolation (sane for a fisheye model's angles a little past the boards', not for the
standard model's k3 polynomial far beyond them), so read it with the reach.

And with `--joint-board` (no estimate needed), the **straightness floor** of each camera: the
same division model fitted to the board rows and columns of *all* its views together (every
corner OpenCV found, sub-pixel), scored over the boards, with the rows' RMS residual under that
fit and under the division model nearest the truth (truth.json's `division_floor`). Where the two
straighten the rows alike while their fields differ, straightness alone cannot find the truth's
model, however good the lines: the limit of the paper's principle on that lens, not of the
estimator.

    cargo build --release --example rounds
    /tmp/realcam-venv/bin/python tests/realcam/lines.py --cameras wide1280 -o /tmp/lines
    /tmp/realcam-venv/bin/python tests/realcam/lines.py --cameras wide1280,opencv_left --joint-board
"""

import argparse
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
from scipy.optimize import least_squares

from field import ROOT, TRUTH_JSON, Camera, in_hull
from truth import fit_division

ROUNDS = ROOT / "target" / "release" / "examples" / "rounds"


class Division:
    """A division model, distorted pixel to undistorted pixel (straighten's convention)."""

    def __init__(self, k1, k2, cx, cy):
        self.k1, self.k2, self.c = k1, k2, np.array([cx, cy])

    def undistort(self, pts):
        d = np.asarray(pts, dtype=np.float64) - self.c
        r2 = (d * d).sum(1)
        return self.c + d / (1 + self.k1 * r2 + self.k2 * r2 * r2)[:, None]


def tls_residuals(pts):
    """Signed distances of `pts` to their total-least-squares line."""
    c = pts - pts.mean(0)
    return c @ np.linalg.svd(c, full_matrices=False)[2][1]


def fit(lines, start):
    """The division model minimising E over `lines` (centre free), from `start` (k1, k2, cx, cy)."""
    scale = np.array([1e-7, 1e-13, 1.0, 1.0])

    def residuals(x):
        m = Division(*(x * scale))
        return np.concatenate([tls_residuals(m.undistort(l)) for l in lines])

    return Division(*(least_squares(residuals, np.asarray(start) / scale).x * scale))


def view_board_lines(corners, pattern):
    """A view's board rows and columns, through its corners (row-major, as truth.json's)."""
    cols, rows = pattern
    grid = np.asarray(corners, dtype=np.float64).reshape(rows, cols, 2)
    return [grid[i] for i in range(rows)] + [grid[:, j] for j in range(cols)]


def board_lines(entry):
    """The board rows and columns of every view of a truth.json entry."""
    return [l for data in entry["views"].values() if data for l in view_board_lines(data["corners"], entry["pattern"])]


def rms_residual(model, lines):
    """RMS distance of the corrected points of `lines` to their total-least-squares lines (px)."""
    return float(np.sqrt(np.mean(np.concatenate([tls_residuals(model.undistort(l)) for l in lines]) ** 2)))


def joint_board(name, entry):
    """The straightness floor of one camera (see the module's doc): a dict of figures."""
    cam = Camera.from_truth(name, entry)
    floor = entry["division_floor"]["model"]
    w, h = entry["image_size"]
    lines = board_lines(entry)
    m = fit(lines, (floor["k1"], floor["k2"], (w - 1) / 2, (h - 1) / 2))
    nearest = Division(floor["k1"], floor["k2"], floor["cx"], floor["cy"])
    return {
        "camera": name,
        "lines": len(lines),
        "board_rms": cam.field_error(m)["board_rms"],
        "centre": m.c.tolist(),
        "truth_centre": cam.truth.centre.tolist(),
        "residual_fit": rms_residual(m, lines),
        "residual_nearest": rms_residual(nearest, lines),
        "nearest_board_rms": entry["division_floor"]["board_rms"],
    }


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--truth", default=str(TRUTH_JSON))
    parser.add_argument("--cameras", required=True, help="comma-separated cameras of the truth")
    parser.add_argument("--rounds", default=str(ROUNDS), help="the rounds example binary (default: %(default)s)")
    parser.add_argument("-o", "--output", help="directory for the line dumps (needed without --joint-board)")
    parser.add_argument("--joint-board", action="store_true", help="only the straightness floor of each camera (all its views' board rows)")
    args = parser.parse_args()
    truth = json.loads(Path(args.truth).read_text())["cameras"]
    if args.joint_board:
        print("| camera | board lines | fit: board RMS (px) | fit's centre (truth's) | rows' RMS residual: fit / nearest the truth (px) | nearest the truth: board RMS (px) |")
        print("|---|---|---|---|---|---|")
        for name in args.cameras.split(","):
            r = joint_board(name, truth[name])
            print(
                f"| {name} | {r['lines']} | {r['board_rms']:.3f} | ({r['centre'][0]:.1f}, {r['centre'][1]:.1f}) "
                f"(({r['truth_centre'][0]:.1f}, {r['truth_centre'][1]:.1f})) | {r['residual_fit']:.3f} / {r['residual_nearest']:.3f} | {r['nearest_board_rms']:.3f} |"
            )
        return 0
    if not args.output:
        parser.error("-o is needed (or --joint-board)")
    out = Path(args.output)
    out.mkdir(parents=True, exist_ok=True)
    for name in args.cameras.split(","):
        entry = truth[name]
        cam = Camera.from_truth(name, entry)
        floor = entry["division_floor"]["model"]
        w, h = entry["image_size"]
        start = (floor["k1"], floor["k2"], (w - 1) / 2, (h - 1) / 2)
        print(f"{name}: truth centre ({cam.truth.centre[0]:.1f}, {cam.truth.centre[1]:.1f})")
        print(f"{'view':>40}  {'board fit':>26}  {'scene fit':>30}  {'our lines':>30}  truth rms  {'field at our lines (reach)':>27}")
        sums = {"board": [], "scene": [], "ours": [], "reach": []}
        for view, data in entry["views"].items():
            if not data:
                continue
            dump = out / f"{name}-{Path(view).stem}.json"
            image = ROOT / entry["folder"] / view
            p = subprocess.run([args.rounds, str(image), "--dump", str(dump)], capture_output=True, text=True)
            if p.returncode != 0:
                print(f"{view:>40}  rounds failed: {p.stderr.strip()}")
                continue
            ours = [np.c_[l["x"], l["y"]] for l in json.loads(dump.read_text())]
            board = view_board_lines(data["corners"], entry["pattern"])
            scene = [l for l in ours if in_hull(l, cam.corners).mean() <= 0.5]
            cells = []
            for key, lines in (("board", board), ("scene", scene), ("ours", ours)):
                if len(lines) < 3:
                    cells.append(f"{'(' + str(len(lines)) + ' lines)':>30}")
                    continue
                m = fit(lines, start)
                err = cam.field_error(m)["board_rms"]
                sums[key].append(err)
                cells.append(f"{len(lines):3d} c ({m.c[0]:6.1f},{m.c[1]:6.1f}) {err:6.2f} px")
            straight = np.median([np.sqrt(np.mean(tls_residuals(cam.truth.undistort(l)) ** 2)) for l in ours])
            points = np.vstack(ours)
            reach = float(np.max(np.linalg.norm(points - cam.truth.centre, axis=1))) / cam.radius
            reach_err = cam.field_error(fit_division(cam, points)[0])["board_rms"]
            sums["reach"].append(reach_err)
            print(f"{view:>40}  {'  '.join(cells)}  {straight:9.2f}  {reach_err:13.2f} px ({reach:.2f} R)")
        med = {k: (np.median(v) if v else float("nan")) for k, v in sums.items()}
        print(
            f"{'median board RMS':>40}  board {med['board']:.2f} px, scene {med['scene']:.2f} px, ours {med['ours']:.2f} px, "
            f"the field at our lines {med['reach']:.2f} px\n"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
