"""ffmpeg's own filters read the `--export ffmpeg` files (Debian's ffmpeg 5.1): the remap maps on
images whose pixels hold their own coordinates, so that what ffmpeg picks for every output pixel
is read back and compared with the model's exact source; the command line of the text file run
as written; lenscorrection's fit where it is given, refused where it cannot hold the model."""

import os
import re
import shlex
import shutil
import subprocess

import cv2
import numpy as np
import pytest

from conftest import ROOT, Export, run

FFMPEG = shutil.which("ffmpeg")
# Skipped where ffmpeg is missing, except under CI (run.sh installs it there): a failure then.
pytestmark = pytest.mark.skipif(FFMPEG is None and not os.environ.get("CI"), reason="ffmpeg is not installed (apt-get install ffmpeg)")


def coordinate_images(tmp_path, w, h):
    """16-bit grey images holding x + 1 and y + 1 (0 is ffmpeg's fill)."""
    ys, xs = np.mgrid[0:h, 0:w]
    paths = []
    for name, v in (("x", xs), ("y", ys)):
        p = tmp_path / f"coord_{name}.png"
        cv2.imwrite(str(p), (v + 1).astype(np.uint16))
        paths.append(p)
    return paths


UNMAPPED = 65535


def read_pgm16(p):
    """A binary 16-bit PGM, read with numpy (the header: P5, width, height, 65535)."""
    raw = p.read_bytes()
    header = re.match(rb"P5\s+(\d+)\s+(\d+)\s+65535\s", raw)
    assert header, raw[:20]
    w, h = int(header.group(1)), int(header.group(2))
    return np.frombuffer(raw[header.end():], dtype=">u2").reshape(h, w)


def ffmpeg(*args):
    subprocess.run([FFMPEG, "-y", "-loglevel", "error", *map(str, args)], check=True)


def read16(p):
    img = cv2.imread(str(p), cv2.IMREAD_UNCHANGED)
    assert img is not None and img.dtype == np.uint16, p
    return img.astype(np.float64) - 1.0


def test_remap_picks_the_models_source(model_file, tmp_path):
    e = Export(model_file, "ffmpeg", tmp_path)
    m = e.model
    w, h = m.width, m.height
    xmap, ymap = e.file("_ffmpeg_xmap.pgm"), e.file("_ffmpeg_ymap.pgm")
    got = []
    for src in coordinate_images(tmp_path, w, h):
        out = tmp_path / f"{src.stem}_remapped.png"
        ffmpeg("-i", src, "-i", xmap, "-i", ymap, "-filter_complex", "[0:v][1:v][2:v]remap=format=gray:fill=black[o]", "-map", "[o]", "-pix_fmt", "gray16be", out)
        got.append(read16(out))
    gx, gy = got
    assert gx.shape == (h, w)
    ys, xs = np.mgrid[0:h, 0:w]
    q = np.stack([xs.ravel(), ys.ravel()], axis=1).astype(np.float64)
    S = m.authors_scale()  # the default framing
    src = m.distort(m.c + S * (q - m.c))
    picked = np.stack([gx.ravel(), gy.ravel()], axis=1)
    mx, my = read_pgm16(xmap), read_pgm16(ymap)
    mapped = (mx != UNMAPPED).ravel()
    assert ((mx == UNMAPPED) == (my == UNMAPPED)).all(), "the x and y maps disagree on what is mapped"
    # ffmpeg paints every unmapped pixel with the fill colour (black: 4096 in 16-bit grey, ffmpeg
    # takes grey as limited-range luma), one value.
    if (~mapped).any():
        assert len(np.unique(picked[~mapped], axis=0)) == 1, np.unique(picked[~mapped], axis=0)[:5]
    # Every mapped pixel is the nearest pixel of the exact source (the maps' only rounding) ...
    # (the Python model's inverse is a Newton solve that may not converge at a strong model's
    # rim: NaN there, as in the STMap test)
    finite = np.isfinite(src).all(axis=1)
    assert finite[mapped].mean() >= 0.95, finite[mapped].mean()
    d = np.abs(picked[mapped & finite] - src[mapped & finite])
    assert d.max() <= 0.5 + 2e-3, d.max()
    # ... and every source well inside the input is mapped.
    inside = finite & (src >= 0.5).all(axis=1) & (src[:, 0] <= w - 1.5) & (src[:, 1] <= h - 1.5)
    assert mapped[inside].all(), (~mapped[inside]).sum()
    assert inside.sum() > 0.25 * len(q)
    stated = re.search(r"nearest, max (\S+) px", e.files[e.file("_ffmpeg.txt")])
    assert stated and float(stated.group(1)) <= 0.5 * np.sqrt(2) + 1e-3


def test_the_written_command_runs(building_json, tmp_path):
    """The remap command of the text file, run by the shell as written (the map names are
    relative: run in the export folder), against straighten's `apply` on the same framing: with
    `--interpolation nearest` the same pixels (within one grey level inside the picture, issue
    21), with the default bilinear those of a half-pixel resampling."""
    e = Export(building_json, "ffmpeg", tmp_path, "--framing", "same")
    text = e.file("_ffmpeg.txt").read_text()
    commands = [line for line in text.splitlines() if line.startswith("ffmpeg ")]
    assert len(commands) == 2, text
    subprocess.run(shlex.split(commands[0]) + ["-y", "-loglevel", "error"], cwd=tmp_path, check=True)
    (out,) = tmp_path.glob("*_remapped.png")
    a = cv2.imread(str(out)).astype(int)

    def ours(*interpolation):
        d = tmp_path / ("apply" + "-".join(interpolation))
        run("apply", "--model", building_json, "--framing", "same", *interpolation, ROOT / "examples" / "building.png", "-o", d, "-q")
        b = cv2.imread(str(d / "building_corrected.png")).astype(int)
        assert a.shape == b.shape
        return b

    # The same pixels as straighten's nearest: ffmpeg's fill (black) where straighten has none.
    b = ours("--interpolation", "nearest")
    inside = b.max(axis=2) > 0
    assert inside.mean() > 0.9, inside.mean()
    diff = np.abs(a - b).max(axis=2)
    assert diff[inside].max() <= 1, (diff[inside].max(), (diff[inside] > 1).sum())
    assert (a[~inside] == 0).all()
    # Nearest neighbour (ffmpeg) against bilinear (ours, the default) on a photograph: half of the
    # pixels within one grey level, the differences those of a half-pixel resampling.
    b = ours()
    inside = b.max(axis=2) > 0
    diff = np.abs(a - b).max(axis=2)[inside]
    assert np.median(diff) <= 1 and diff.mean() < 5, (np.median(diff), diff.mean())
    # The building's strong model is beyond lenscorrection's two terms: given, with a warning.
    assert "lenscorrection" in text and e.files[e.file("_ffmpeg.txt")]


@pytest.mark.parametrize("name", ["division1", "division"])
def test_lenscorrection_fit(name, tmp_path, work, building_json):
    from conftest import model_path

    p = model_path(name, work, building_json)
    e = Export(p, "ffmpeg", tmp_path, "--framing", "same")
    m = e.model
    text = e.file("_ffmpeg.txt").read_text()
    fit = re.search(r"fitted, max (\S+) px", text)
    vf = re.search(r"-vf '([^']+)'", text)
    assert fit and vf, text
    got = []
    for src in coordinate_images(tmp_path, m.width, m.height):
        out = tmp_path / f"{src.stem}_lens.png"
        ffmpeg("-i", src, "-vf", vf.group(1), "-pix_fmt", "gray16be", out)
        got.append(read16(out))
    ys, xs = np.mgrid[0:m.height, 0:m.width]
    q = np.stack([xs.ravel(), ys.ravel()], axis=1).astype(np.float64)
    src = m.distort(q)
    picked = np.stack([g.ravel() for g in got], axis=1)
    ok = (picked >= 0).all(axis=1) & (src >= 1).all(axis=1) & (src[:, 0] <= m.width - 2) & (src[:, 1] <= m.height - 2)
    d = np.linalg.norm(picked[ok] - src[ok], axis=1)
    # ffmpeg 5.1's lenscorrection samples about half a pixel off in x and y (measured here: its
    # error has mean (0.48, 0.47) px, uniform over the image), on top of the fit's residual.
    assert d.max() <= float(fit.group(1)) + 1.45, (d.max(), fit.group(1))


def test_lenscorrection_refused_with_a_reason(model_file, tmp_path):
    e = Export(model_file, "ffmpeg", tmp_path)  # the default framing, authors
    text = e.file("_ffmpeg.txt").read_text()
    assert "lenscorrection cannot hold this model" in text and "--framing same" in text
    assert len([line for line in text.splitlines() if line.startswith("ffmpeg ")]) == 1
