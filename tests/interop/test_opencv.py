"""OpenCV loads the exported YAML with cv2.FileStorage; both directions against straighten's
model: forward with projectPoints and initUndistortRectifyMap, inverse with undistortPoints and
the criteria the file states (pinhole), and the fisheye module likewise."""

import re

import cv2
import numpy as np
import pytest

from conftest import Export, within
from model import err, grid


def load(path):
    fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_READ)
    assert fs.isOpened(), path
    K = fs.getNode("camera_matrix").mat()
    D = fs.getNode("distortion_coefficients").mat().ravel()
    n = int(fs.getNode("undistort_points_iterations").real())
    size = (int(fs.getNode("image_width").real()), int(fs.getNode("image_height").real()))
    fs.release()
    return K, D, n, size


def project(K, D, pts_u):
    """Undistorted pixels (in the same camera) to distorted ones with cv2.projectPoints."""
    f, cx, cy = K[0, 0], K[0, 2], K[1, 2]
    obj = np.stack([(pts_u[:, 0] - cx) / f, (pts_u[:, 1] - cy) / f, np.ones(len(pts_u))], axis=1)
    img, _ = cv2.projectPoints(obj, np.zeros(3), np.zeros(3), K, D)
    return img.reshape(-1, 2)


def frame_sources(m, size):
    """Pixels of an output frame of the input's size and camera, with their source by our model
    where it lies in the input."""
    w, h = size
    q = grid(w, h)
    src = m.distort(q)
    ok = np.isfinite(src).all(axis=1) & (src[:, 0] >= 0) & (src[:, 1] >= 0) & (src[:, 0] <= w - 1) & (src[:, 1] <= h - 1)
    ok &= m.inside(np.nan_to_num(src, nan=-1e9))
    return q[ok].astype(np.float64), src[ok]


def test_opencv_pinhole_both_ways(model_file, tmp_path):
    e = Export(model_file, "opencv", tmp_path)
    path = e.file("_opencv.yaml")
    st = e.stated("_opencv.yaml")
    K, D, n, size = load(path)
    m = e.model
    assert size == (m.width, m.height) and len(D) == 8
    text = path.read_text()
    assert f"criteria=(cv2.TERM_CRITERIA_COUNT, {n}, 0)" in text

    # Forward: the undistorted positions of the grid, projected, come back to the grid; and
    # initUndistortRectifyMap's map (newCameraMatrix = K) matches our source of each pixel.
    pd = m.grid()
    fmax1, _, bad = err(project(K, D, m.undistort(pd)), pd)
    assert bad == 0
    q, src = frame_sources(m, size)
    mapx, mapy = cv2.initUndistortRectifyMap(K, D, None, K, size, cv2.CV_32FC1)
    qi = np.rint(q).astype(int)
    got = np.stack([mapx[qi[:, 1], qi[:, 0]], mapy[qi[:, 1], qi[:, 0]]], axis=1).astype(np.float64)
    fmax2, _, _ = err(got, m.distort(qi.astype(np.float64)))
    # The map is single precision: a few thousandths of a pixel on top.
    within(max(fmax1, fmax2), st["forward_max"] + 2e-3, f"{model_file.name} forward")

    # Inverse: undistortPoints with the stated criteria, and what the default gives.
    crit = (cv2.TERM_CRITERIA_COUNT, n, 0)
    und = cv2.undistortPoints(pd.reshape(-1, 1, 2), K, D, P=K, criteria=crit).reshape(-1, 2)
    imax, _, bad = err(und, m.undistort(pd))
    assert bad == 0
    within(imax, st["inverse_max"], f"{model_file.name} inverse with {n} iterations")
    default = cv2.undistortPoints(pd.reshape(-1, 1, 2), K, D, P=K).reshape(-1, 2)
    dmax, _, _ = err(default, m.undistort(pd))
    stated_default = float(re.search(r"default criteria \(5 iterations\): max (\S+) px", text).group(1))
    within(dmax, stated_default, f"{model_file.name} inverse with the default criteria")
    print(f"{model_file.name}: opencv forward {max(fmax1, fmax2):.4g} px, inverse ({n} it.) {imax:.4g} px, default {dmax:.4g} px")


def test_opencv_fisheye_both_ways_or_refused(model_file, tmp_path):
    e = Export(model_file, "opencv-fisheye", tmp_path, check=False)
    m = e.model
    if e.proc.returncode != 0:
        # Refused: a clear reason, and no file.
        assert "cannot hold" in e.proc.stderr, e.proc.stderr
        assert not list(tmp_path.glob("*_opencv_fisheye.yaml"))
        print(f"{model_file.name}: fisheye refused: {e.proc.stderr.strip()}")
        return
    path = e.file("_opencv_fisheye.yaml")
    st = e.stated("_opencv_fisheye.yaml")
    K, D, n, size = load(path)
    f, cx, cy = K[0, 0], K[0, 2], K[1, 2]
    pd = m.grid()
    pu = m.undistort(pd)
    norm = ((pu - [cx, cy]) / f).reshape(-1, 1, 2)
    back = cv2.fisheye.distortPoints(norm, K, D).reshape(-1, 2)
    fmax, _, bad = err(back, pd)
    assert bad == 0
    within(fmax, st["forward_max"], f"{model_file.name} fisheye forward")
    crit = (cv2.TERM_CRITERIA_COUNT + cv2.TERM_CRITERIA_EPS, n, 1e-8)
    und = cv2.fisheye.undistortPoints(pd.reshape(-1, 1, 2), K, D, P=K, criteria=crit).reshape(-1, 2)
    imax, _, bad = err(und, pu)
    assert bad == 0
    within(imax, st["inverse_max"], f"{model_file.name} fisheye inverse")
    print(f"{model_file.name}: fisheye forward {fmax:.4g} px, inverse {imax:.4g} px")


def test_fisheye_beyond_half_pi_is_refused(tmp_path):
    """--focal 700 on a 2000x1500 photo puts the corners beyond θ_d = π/2 (OpenCV clamps)."""
    from conftest import run
    from model import Model

    p = tmp_path / "wide.json"
    import json

    p.write_text(json.dumps(Model.from_normalized("division", 0.3, 0.05, 1000.0, 750.0, 2000, 1500).json()))
    r = run("export", "--to", "opencv-fisheye", "--focal", "700", p, "-o", tmp_path, check=False)
    assert r.returncode != 0 and "π/2" in r.stderr, r.stderr
    assert not list(tmp_path.glob("*.yaml"))
