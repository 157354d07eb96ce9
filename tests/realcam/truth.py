#!/usr/bin/env python3
"""The truth of the real-camera benchmark: a multi-view calibration of every camera.

For each camera of cameras.json (and data/cameras.json, when present; or of the lists given
with --camera-list):

- the board's inner corners in every view: cv2.findChessboardCornersSB, or where it finds none,
  cv2.findChessboardCorners refined by cv2.cornerSubPix; row-major in the pattern (cols, rows).
  The views of the camera's `exclude` (a view's file name: why) are not searched and not used;
- a calibration over all views that have a board: cv2.calibrateCameraExtended (k1, k2, p1, p2,
  k3: cv2.calibrateCamera's fit, with the standard deviation of each coefficient) or
  cv2.fisheye.calibrate (k1..k4), with its RMS reprojection error (px). A radial coefficient
  within two standard deviations of zero is noted as not determined by the views (the field
  over the board area may still be: the halves check says). The fisheye calibration starts from
  fisheye_guess: at the image circle, if the views have one;
- the halves check: the even-numbered and the odd-numbered views calibrated apart (from the same
  start), and the difference of their two fields measured as the scorer measures an estimate
  (scale and shift fitted over the board area; RMS and max over the board area and the disc,
  px): how well the truth itself is known;
- the round trip: the largest distance (px) between a disc point and its undistortion
  re-distorted by OpenCV's forward model (a warning above 1e-3 px);
- the division floor: the best two-parameter division model fitted to the truth field over the
  board area (least squares, scale and shift free): the least error a straighten model can have.

Writes truth.json (next to this file, or -o). A camera's entry also has `excluded` (its
`exclude`) when it excludes views, and `image_circle` (cx, cy, radius px) when the fisheye
calibration started from one.

    /tmp/realcam-venv/bin/python tests/realcam/truth.py
    /tmp/realcam-venv/bin/python tests/realcam/truth.py --camera-list /tmp/more/cameras.json -o /tmp/more/truth.json
"""

import argparse
import json
import sys

import cv2
import numpy as np
from scipy.optimize import least_squares

from field import TRUTH_JSON, Camera, ModelMap, TruthMap, load_cameras, rms_max, view_files

ROUNDTRIP_WARN = 1e-3  # px
CALIB_CRITERIA = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 200, 1e-12)
DARK = 32  # grey level (0-255) at or below which a pixel is unlit
MIN_DISC_FILL = 0.9  # share of its enclosing circle that an image circle's lit area covers at least
STANDARD_DIST = ("k1", "k2", "p1", "p2", "k3")  # cv2.calibrateCamera's coefficients
RADIAL = ("k1", "k2", "k3")  # those noted when not determined (p1, p2 are often zero)


def detect(grey, pattern):
    """(corners (cols*rows, 2), detector name), or (None, None) where no board is found."""
    found, corners = cv2.findChessboardCornersSB(grey, pattern, flags=cv2.CALIB_CB_EXHAUSTIVE | cv2.CALIB_CB_ACCURACY)
    if found:
        return corners.reshape(-1, 2).astype(np.float64), "sb"
    flags = cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE
    found, corners = cv2.findChessboardCorners(grey, pattern, flags=flags)
    if not found:
        return None, None
    # Refinement window: under half the smallest spacing of neighbouring corners, at most 11.
    pts = corners.reshape(pattern[1], pattern[0], 2)
    spacing = min(np.linalg.norm(np.diff(pts, axis=0), axis=2).min(), np.linalg.norm(np.diff(pts, axis=1), axis=2).min())
    half = int(max(2, min(11, 0.4 * spacing)))
    criteria = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 100, 1e-4)
    corners = cv2.cornerSubPix(grey, corners, (half, half), (-1, -1), criteria)
    return corners.reshape(-1, 2).astype(np.float64), "classic"


def image_circle(peak):
    """The image circle of a circular fisheye, (cx, cy, radius) px, or None: the smallest circle
    enclosing the pixels lit (above DARK) in `peak`, the brightest of every view at each pixel,
    kept if some pixels are unlit in every view and the lit ones cover at least MIN_DISC_FILL
    of the circle (their convex hull does; a frame's rectangle covers about 0.6)."""
    lit = cv2.findNonZero((peak > DARK).astype(np.uint8))
    if lit is None or len(lit) == peak.size:
        return None
    hull = cv2.convexHull(lit)
    (cx, cy), radius = cv2.minEnclosingCircle(hull)
    return (cx, cy, radius) if cv2.contourArea(hull) >= MIN_DISC_FILL * np.pi * radius**2 else None


def fisheye_guess(size, circle):
    """The camera matrix cv2.fisheye.calibrate starts from. With an image circle (cx, cy,
    radius): an equidistant fisheye whose circle is 180 degrees across, f = radius / (pi/2),
    centred on the circle; every corner inside the circle is then less than 90 degrees off
    axis, so the first pose estimates can undistort them all. Without one: OpenCV's own start,
    f = max(w, h) / 2 at the image centre (the same calibration as no guess), which fails where
    the circle is off the image centre (fisheye_circ_boofcv's is 40 px off)."""
    w, h = size
    if circle is None:
        f, cx, cy = max(w, h) / 2, w / 2 - 0.5, h / 2 - 0.5
    else:
        f, cx, cy = circle[2] / (np.pi / 2), circle[0], circle[1]
    return np.array([[f, 0.0, cx], [0.0, f, cy], [0.0, 0.0, 1.0]])


def board_points(pattern):
    """The board's inner corners in squares, z = 0, row-major as the detected corners."""
    cols, rows = pattern
    obj = np.zeros((rows * cols, 3), np.float64)
    obj[:, :2] = np.mgrid[0:cols, 0:rows].T.reshape(-1, 2)
    return obj


def calibrate(model, views, size, pattern, guess=None, flags=0):
    """(RMS reprojection error px, K, dist, standard deviations of dist or None) from the
    corners of several views; a fisheye calibration starts from the camera matrix `guess`; a
    standard one takes cv2.calibrateCamera's `flags` (none for the truth)."""
    obj = board_points(pattern)
    if model == "fisheye":
        objs = [obj.reshape(-1, 1, 3)] * len(views)
        imgs = [v.reshape(-1, 1, 2) for v in views]
        fisheye_flags = cv2.fisheye.CALIB_RECOMPUTE_EXTRINSIC | cv2.fisheye.CALIB_FIX_SKEW | cv2.fisheye.CALIB_USE_INTRINSIC_GUESS
        rms, K, dist, _, _ = cv2.fisheye.calibrate(objs, imgs, size, guess.copy(), np.zeros(4), flags=fisheye_flags, criteria=CALIB_CRITERIA)
        return float(rms), K, dist.ravel(), None
    objs = [obj.astype(np.float32)] * len(views)
    imgs = [v.astype(np.float32) for v in views]
    rms, K, dist, _, _, sd, _, _ = cv2.calibrateCameraExtended(objs, imgs, size, None, None, flags=flags, criteria=CALIB_CRITERIA)
    return float(rms), K, dist.ravel(), sd.ravel()[4 : 4 + dist.size]  # sd: fx, fy, cx, cy, then dist's


def fit_division(camera, points=None):
    """The two-parameter division model nearest the truth over the board area (or at `points`,
    those where the truth is defined): least squares on |s E(x) + t - T(x)| with k1, k2, the
    centre, s and t all free (k1, k2 scaled by the farthest corner's radius R). Returns
    (ModelMap, RMS px, max px) of that fit."""
    R = camera.radius
    if points is None:
        x, T = camera.board, camera.T_board
    else:
        T = camera.truth.undistort(points)
        ok = np.all(np.isfinite(T), axis=1)
        x, T = points[ok], T[ok]

    def model(p):
        return ModelMap("division", p[0] / R**2, p[1] / R**4, p[2], p[3])

    def residual(p):
        return (p[4] * model(p).undistort(x) + p[5:7] - T).ravel()

    start = np.array([0.0, 0.0, *camera.truth.centre, 1.0, 0.0, 0.0])
    p = least_squares(residual, start, x_scale=np.array([0.1, 0.1, 10.0, 10.0, 0.1, 10.0, 10.0]), xtol=1e-12, ftol=1e-12).x
    rms, mx = rms_max(np.linalg.norm(residual(p).reshape(-1, 2), axis=1))
    return model(p), rms, mx


def rounded(figures, digits=4):
    return {k: round(float(v), digits) for k, v in figures.items()}


def camera_truth(cam):
    """One camera's entry of truth.json (and the lines printed about it)."""
    pattern = tuple(cam["pattern"])
    files = view_files(cam["folder"])
    if not files:
        raise FileNotFoundError(f"{cam['name']}: no image in {cam['folder']}")
    excluded = cam.get("exclude", {})
    stale = set(excluded) - {f.name for f in files}
    if stale:
        raise FileNotFoundError(f"{cam['name']}: excluded views not in {cam['folder']}: {sorted(stale)}")
    size, peak = None, None
    views, detectors = {}, {}
    for f in files:
        grey = cv2.imread(str(f), cv2.IMREAD_GRAYSCALE)
        if grey is None:
            raise OSError(f"{f}: cannot read the image")
        h, w = grey.shape
        if size is None:
            size = (w, h)
        elif size != (w, h):
            raise ValueError(f"{f}: {w}x{h}, the camera's other views are {size[0]}x{size[1]}")
        peak = grey if peak is None else np.maximum(peak, grey)
        views[f.name], detectors[f.name] = (None, None) if f.name in excluded else detect(grey, pattern)
    found = [v for v in views.values() if v is not None]
    circle = image_circle(peak) if cam["model"] == "fisheye" else None
    guess = fisheye_guess(size, circle) if cam["model"] == "fisheye" else None
    rms, K, dist, dist_sd = calibrate(cam["model"], found, size, pattern, guess)
    full = Camera(cam["name"], cam["model"], K, dist, size, pattern, views)

    halves = {}
    for half, part in (("even", found[0::2]), ("odd", found[1::2])):
        halves[half] = TruthMap(cam["model"], *calibrate(cam["model"], part, size, pattern, guess)[1:3])
    diff = full.field_error(halves["even"], reference=halves["odd"])
    diff = rounded({k: diff[k] for k in ("board_rms", "board_max", "disc_rms", "disc_max")})
    roundtrip = max(full.truth.roundtrip(full.disc), full.truth.roundtrip(full.board))
    floor_model, floor_rms, floor_max = fit_division(full)
    missing = [v for v, c in views.items() if c is None and v not in excluded]
    print(
        f"{cam['name']}: {size[0]}x{size[1]}, board found in {len(found)} of {len(views) - len(excluded)} views"
        f"{' (not in ' + ', '.join(missing) + ')' if missing else ''}"
        f"{'; excluded ' + ', '.join(excluded) if excluded else ''}"
        f"{'; image circle ({:.1f}, {:.1f}), radius {:.1f} px'.format(*circle) if circle else ''}; RMS reprojection {rms:.3f} px; "
        f"halves differ by {diff['board_rms']:.3f} px RMS / {diff['board_max']:.3f} px max over the board area, "
        f"{diff['disc_rms']:.3f} / {diff['disc_max']:.3f} px over the disc; round trip {roundtrip:.1e} px; "
        f"division floor {floor_rms:.4f} px RMS / {floor_max:.4f} px max"
    )
    if dist_sd is not None:
        loose = [f"{n} = {k:.4g} ± {sd:.2g}" for n, k, sd in zip(STANDARD_DIST, dist, dist_sd) if n in RADIAL and abs(k) < 2 * sd]
        if loose:
            print(f"{cam['name']}: note: within two standard deviations of zero, not determined by the views: {', '.join(loose)}")
    if roundtrip > ROUNDTRIP_WARN:
        print(
            f"{cam['name']}: warning: the truth's undistortion re-distorts {roundtrip:.2e} px off (> {ROUNDTRIP_WARN} px)", file=sys.stderr
        )
    floor_json = floor_model.json()
    optional = {"excluded": excluded} if excluded else {}
    if circle:
        optional["image_circle"] = {"cx": round(circle[0], 2), "cy": round(circle[1], 2), "radius": round(circle[2], 2)}
    return {
        "folder": cam["folder"],
        "model": cam["model"],
        "pattern": list(pattern),
        "image_size": list(size),
        "K": [[round(float(v), 4) for v in row] for row in K],
        "dist": [float(f"{v:.9g}") for v in dist],
        "rms": round(rms, 4),
        "views_used": len(found),
        "radius_px": round(full.radius, 2),
        "halves": {"views": [len(found[0::2]), len(found[1::2])], **diff},
        "roundtrip_px": float(f"{roundtrip:.2g}"),
        "division_floor": {
            "model": {k: (float(f"{v:.9g}") if k != "type" else v) for k, v in floor_json.items()},
            "board_rms": round(floor_rms, 4),
            "board_max": round(floor_max, 4),
        },
        **optional,
        "views": {v: None if c is None else {"detector": detectors[v], "corners": np.round(c, 3).tolist()} for v, c in views.items()},
    }


def dumps(obj, inline_below=4, level=0):
    """JSON with the first levels of objects indented (one line per view) and, on one line,
    what is deeper and every object of plain values."""

    def plain(v):
        return not isinstance(v, (dict, list)) or (isinstance(v, list) and all(plain(x) and not isinstance(x, list) for x in v))

    if not isinstance(obj, dict) or level >= inline_below or all(plain(v) for v in obj.values()):
        return json.dumps(obj, separators=(",", ":"))
    pad = " " * (level + 1)
    items = [f"{pad}{json.dumps(k)}: {dumps(v, inline_below, level + 1)}" for k, v in obj.items()]
    return "{\n" + ",\n".join(items) + "\n" + " " * level + "}"


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("-o", "--output", default=str(TRUTH_JSON), help="where to write (default: %(default)s)")
    parser.add_argument(
        "--camera-list",
        action="append",
        help="a camera list (JSON, the fields of cameras.json) to calibrate instead of cameras.json and data/cameras.json; repeatable",
    )
    args = parser.parse_args()
    truth = {
        "about": "multi-view OpenCV calibration of each camera (tests/realcam/truth.py); px, pixel (col i, row j) at (i, j)",
        "opencv": cv2.__version__,
        "cameras": {cam["name"]: camera_truth(cam) for cam in load_cameras(args.camera_list)},
    }
    with open(args.output, "w") as f:
        f.write(dumps(truth) + "\n")
    print(f"wrote {args.output}")


if __name__ == "__main__":
    main()
