"""OpenEXR reads the STMaps; each holds, for every pixel, the exact source by straighten's model
under the default (`authors`) framing: undistort (corrected pixel -> input) and redistort (input
pixel -> corrected image). Nuke's convention: s = (x + 0.5) / W, t = 1 - (y + 0.5) / H."""

import numpy as np
import OpenEXR

from conftest import Export


def read(path):
    with OpenEXR.File(str(path)) as f:
        ch = f.channels()
        if "RGB" in ch:
            rgb = ch["RGB"].pixels
            return rgb[..., 0].astype(np.float64), rgb[..., 1].astype(np.float64)
        return ch["R"].pixels.astype(np.float64), ch["G"].pixels.astype(np.float64)


def test_stmaps_are_exact_both_ways(model_file, tmp_path):
    e = Export(model_file, "stmap", tmp_path)
    m = e.model
    assert "exact" in e.files[e.file("_stmap_undistort.exr")] and "exact" in e.files[e.file("_stmap_redistort.exr")]
    S = m.authors_scale()
    w, h = m.width, m.height
    s, t = read(e.file("_stmap_undistort.exr"))
    assert s.shape == (h, w)
    ys, xs = np.mgrid[0:h:7, 0:w:7]
    q = np.stack([xs.ravel(), ys.ravel()], axis=1).astype(np.float64)
    src = m.distort(m.c + S * (q - m.c))
    got = np.stack([s[ys, xs].ravel() * w - 0.5, (1 - t[ys, xs].ravel()) * h - 0.5], axis=1)
    inside = np.isfinite(src).all(axis=1) & (got[:, 0] > -1)
    d = np.linalg.norm(got[inside] - src[inside], axis=1)
    # A fisheye's corrected circle covers less of the frame: its STMap has a source wherever the
    # model gives one.
    floor = 0.5 if m.circle is None else 0.25
    assert inside.sum() > floor * len(q) and inside.sum() >= 0.95 * np.isfinite(src).all(axis=1).sum(), inside.sum()
    assert d.max() < 5e-3, d.max()
    s2, t2 = read(e.file("_stmap_redistort.exr"))
    p = q
    out = m.c + (m.undistort(p) - m.c) / S
    got2 = np.stack([s2[ys, xs].ravel() * w - 0.5, (1 - t2[ys, xs].ravel()) * h - 0.5], axis=1)
    # A fisheye's model is not defined outside its image circle: no landing there (-1).
    ins = m.inside(p)
    assert (s2[ys, xs].ravel()[~ins] == -1).all() and (t2[ys, xs].ravel()[~ins] == -1).all()
    d2 = np.linalg.norm(got2[ins] - out[ins], axis=1)
    # float32 (s, t): a ten-thousandth of a pixel.
    assert d2.max() < 1e-3, d2.max()
    print(f"{model_file.name}: STMap undistort max {d.max():.2e} px, redistort max {d2.max():.2e} px")
