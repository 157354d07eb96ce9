"""pycolmap reads the exported cameras.txt line into a Camera; img_from_cam (forward) and
cam_from_img (inverse) against straighten's model. COLMAP puts the top-left pixel's centre at
(0.5, 0.5): straighten's pixel (i, j) is COLMAP's (i + 0.5, j + 0.5)."""

import numpy as np
import pycolmap

from conftest import Export, within
from model import err, grid


def load(path):
    (line,) = [l for l in path.read_text().splitlines() if l and not l.startswith("#")]
    _, model, w, h, *params = line.split()
    return pycolmap.Camera(model=model, width=int(w), height=int(h), params=[float(p) for p in params]), model


def test_colmap_both_ways(model_file, tmp_path):
    e = Export(model_file, "colmap", tmp_path)
    path = e.file("_cameras.txt")
    st = e.stated("_cameras.txt")
    cam, name = load(path)
    m = e.model
    assert name in ("SIMPLE_DIVISION", "FULL_OPENCV"), name
    if m.kind == "division" and m.k2 == 0:
        assert name == "SIMPLE_DIVISION" and "exact" in e.files[path]
    f, cx, cy = cam.focal_length_x, cam.principal_point_x - 0.5, cam.principal_point_y - 0.5
    pd = m.grid()
    pu = m.undistort(pd)
    # Forward: our undistorted points, as camera rays, projected by COLMAP.
    rays = np.stack([(pu[:, 0] - cx) / f, (pu[:, 1] - cy) / f, np.ones(len(pu))], axis=1)
    back = cam.img_from_cam(rays) - 0.5
    fmax, _, bad = err(back, pd)
    assert bad == 0
    within(fmax, st["forward_max"], f"{model_file.name} COLMAP {name} forward")
    # Inverse: COLMAP's undistortion of the grid.
    norm = cam.cam_from_img(pd + 0.5)
    und = norm * f + [cx, cy]
    imax, _, bad = err(und, pu)
    assert bad == 0
    # COLMAP iterates FULL_OPENCV's inverse to its own tolerance: a hundredth of a pixel on top.
    within(imax, st["inverse_max"] + 1e-2, f"{model_file.name} COLMAP {name} inverse")
    if m.kind == "division" and m.k2 == 0:
        assert fmax < 1e-6 and imax < 1e-6
    print(f"{model_file.name}: COLMAP {name} forward {fmax:.4g} px, inverse {imax:.4g} px")
