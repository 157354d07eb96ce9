"""Released Lensfun (lensfunpy's 0.3.x) loads the exported database entry; its correction
(forward) and its reverse mode (inverse) against straighten's model. Lensfun's distortion
centre is the image centre and its corrected frame is straighten's scaled by the factor the
file states."""

import re

import lensfunpy
import numpy as np

from conftest import Export, within
from model import err, grid


def modifier(xml, w, h, reverse):
    db = lensfunpy.Database(paths=[str(xml)], load_common=False, load_bundled=False)
    (lens,) = db.lenses
    m = lensfunpy.Modifier(lens, 1.0, w, h)
    m.initialize(8.0, 8.0, 1000.0, 1.0, flags=lensfunpy.ModifyFlags.DISTORTION, reverse=reverse)
    return m


def apply(mod, pts):
    return np.array([mod.apply_geometry_distortion(float(x), float(y), 1, 1)[0, 0] for x, y in pts], dtype=np.float64)


def test_lensfun_loads_and_holds_the_stated_residual(model_file, tmp_path):
    e = Export(model_file, "lensfun", tmp_path, "--focal-mm", "8")
    xml = e.file("_lensfun.xml")
    text = xml.read_text()
    assert '<lensdatabase version="1">' in text
    st = e.stated("_lensfun.xml")
    s = float(re.search(r"scaled by (\S+)\)", text).group(1))
    m = e.model
    ic = np.array([(m.width - 1) / 2, (m.height - 1) / 2])
    pd = m.grid()
    pu = m.undistort(pd)
    # Forward: Lensfun's correction takes each corrected pixel to its source.
    fwd = apply(modifier(xml, m.width, m.height, False), ic + s * (pu - ic))
    fmax, _, bad = err(fwd, pd)
    assert bad == 0
    # Lensfun computes in single precision, and the file gives s to 6 digits.
    slack = 1e-3 + 1e-6 * np.abs(pu - ic).max()
    within(fmax, st["forward_max"] + slack, f"{model_file.name} Lensfun forward")
    # Inverse: the reverse modifier takes each input pixel to the corrected frame.
    rev = apply(modifier(xml, m.width, m.height, True), pd)
    und = ic + (rev - ic) / s
    imax, irms, bad = err(und, pu)
    print(f"{model_file.name}: Lensfun forward {fmax:.4g} px, reverse max {imax:.4g} px RMS {irms:.4g} px (stated {st['inverse_max']:.4g}), {bad} failed")
    assert bad == 0
    if "not increasing" in text or "does not converge" in text:
        # The file says so: Lensfun's reverse Newton cannot invert a folding curve, nor, in its
        # six steps, a strong one (a fisheye's).
        assert "WARNING" in text and "Lensfun's reverse" in text
        assert imax > 1.0, f"{model_file.name}: the file warns, yet Lensfun's reverse holds to {imax:.4g} px"
        return
    within(imax, st["inverse_max"] + slack / s, f"{model_file.name} Lensfun reverse")
