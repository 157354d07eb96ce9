"""Hugin's `nona` renders the exported `.pto` as is. Its geometry is read from a rendered float
ramp (R = x / W, G = y / H of the source, bilinear: exact), and compared with straighten's own
corrected frame, the STMap straighten exports for the same framing, shifted as the project
states (nona keeps the distortion centre at the output's centre). For the example, nona's
rendering of the photo itself is compared with `straighten apply`'s corrected image."""

import re
import shutil
import subprocess

import cv2
import numpy as np
import pytest

from conftest import ROOT, Export, run, within
from test_stmap import read

NONA = shutil.which("nona")
pytestmark = pytest.mark.skipif(NONA is None, reason="nona (hugin-tools) not installed")


def nona(pto, out, *images, extra=()):
    p = subprocess.run([NONA, *extra, "-o", str(out), str(pto), *map(str, images)], capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    (tif,) = sorted(out.parent.glob(out.name + "*.tif"))
    return cv2.imread(str(tif), cv2.IMREAD_UNCHANGED)


def bilinear(img, p):
    """img sampled at the points p (N, 2), clamped at the border."""
    h, w = img.shape
    x = np.clip(p[:, 0], 0, w - 1.000001)
    y = np.clip(p[:, 1], 0, h - 1.000001)
    x0, y0 = np.floor(x).astype(int), np.floor(y).astype(int)
    fx, fy = x - x0, y - y0
    top = img[y0, x0] * (1 - fx) + img[y0, x0 + 1] * fx
    bottom = img[y0 + 1, x0] * (1 - fx) + img[y0 + 1, x0 + 1] * fx
    return top * (1 - fy) + bottom * fy


def test_nona_renders_the_project_to_the_stated_residual(model_file, tmp_path):
    e = Export(model_file, "hugin", tmp_path)
    pto = e.file(".pto")
    text = pto.read_text()
    st = e.stated(".pto")
    m = e.model
    w, h = m.width, m.height
    assert re.search(rf"^p f0 w{w} h{h} ", text, re.M) and re.search(rf"^i w{w} h{h} f0 ", text, re.M)
    shift = np.array([float(v) for v in re.search(r"straighten's shifted by \((\S+), (\S+)\) px", text).groups()])

    ys, xs = np.mgrid[0:h, 0:w].astype(np.float32)
    ramp = tmp_path / "ramp.tif"
    cv2.imwrite(str(ramp), np.dstack([np.zeros_like(xs), ys / h, xs / w]))
    out = nona(pto, tmp_path / "ramp_out", ramp, extra=["-p", "FLOAT", "-m", "TIFF"])
    src_x, src_y, alpha = out[..., 2].astype(np.float64) * w, out[..., 1].astype(np.float64) * h, out[..., 3]

    # straighten's frame for the same framing: its STMap, sampled at q - shift.
    Export(model_file, "stmap", tmp_path)
    s, t = read(next(tmp_path.glob("*_stmap_undistort.exr")))
    sx, sy = s * w - 0.5, (1 - t) * h - 0.5
    q = np.stack(np.mgrid[0:h:3, 0:w:3][::-1], axis=-1).reshape(-1, 2).astype(np.float64)
    u = q - shift
    ours = np.stack([bilinear(sx, u), bilinear(sy, u)], axis=1)
    # Only where the four STMap samples around u all have a source (no blend with the -1 of an
    # empty pixel: a fisheye's corrected circle has a long such edge).
    whole = bilinear((s >= 0).astype(np.float64), u) > 1 - 1e-9
    qi = q.astype(int)
    theirs = np.stack([src_x[qi[:, 1], qi[:, 0]], src_y[qi[:, 1], qi[:, 0]]], axis=1)
    # Where both have a source well inside the input (away from the ramp's clamped border).
    ok = (alpha[qi[:, 1], qi[:, 0]] > 0.99) & (ours[:, 0] > 1) & (ours[:, 1] > 1) & (ours[:, 0] < w - 2) & (ours[:, 1] < h - 2)
    ok &= (u[:, 0] >= 1) & (u[:, 1] >= 1) & (u[:, 0] <= w - 2) & (u[:, 1] <= h - 2)
    # And inside the picture (a fisheye's image circle), where the fit and its residual are.
    ok &= m.inside(ours) & whole
    assert ok.mean() > 0.3, ok.mean()
    d = np.linalg.norm(ours[ok] - theirs[ok], axis=1)
    print(f"{model_file.name}: nona vs straighten: max {d.max():.4g} px, RMS {np.sqrt((d * d).mean()):.4g} px (stated forward max {st['forward_max']}), {ok.sum()} pixels")
    # Single-precision ramp and map: a hundredth of a pixel on top.
    within(d.max(), st["forward_max"] + 1e-2, f"{model_file.name} nona")


def test_nona_renders_the_example_like_straighten(building_json, tmp_path):
    """The photo itself, as the project names it: nona's output against straighten's corrected
    image moved by the stated shift (phase correlation finds what remains)."""
    e = Export(building_json, "hugin", tmp_path)
    pto = e.file(".pto")
    text = pto.read_text()
    assert str(ROOT / "examples" / "building.png") in text
    shift = np.array([float(v) for v in re.search(r"straighten's shifted by \((\S+), (\S+)\) px", text).groups()])
    theirs = nona(pto, tmp_path / "corrected")[..., :3].astype(np.float32)
    run("apply", "--model", building_json, ROOT / "examples" / "building.png", "-o", tmp_path, "--force")
    ours = cv2.imread(str(tmp_path / "building_corrected.png")).astype(np.float32)
    moved = cv2.warpAffine(ours, np.float32([[1, 0, shift[0]], [0, 1, shift[1]]]), (ours.shape[1], ours.shape[0]), flags=cv2.INTER_LINEAR)
    g = lambda im: cv2.cvtColor(im, cv2.COLOR_BGR2GRAY)
    h, w = g(moved).shape
    win = cv2.createHanningWindow((w // 2, h // 2), cv2.CV_32F)
    a, b = g(moved)[h // 4:h // 4 + h // 2, w // 4:w // 4 + w // 2], g(theirs)[h // 4:h // 4 + h // 2, w // 4:w // 4 + w // 2]
    (dx, dy), _ = cv2.phaseCorrelate(a, b, win)
    diff = np.abs(a - b).mean()
    print(f"building: nona vs straighten's corrected image: residual shift ({dx:.3f}, {dy:.3f}) px, mean |diff| {diff:.2f} grey levels in the middle")
    st = e.stated(".pto")
    # The centre of the image, where the fit is best: within the stated forward RMS.
    assert np.hypot(dx, dy) <= st["forward_rms"] + 0.1
