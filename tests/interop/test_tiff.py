"""The TIFFs straighten writes (its own writer, src/io/tiff_write.rs), read by libtiff through
OpenCV and by Pillow: lossless, so every sample is the one the same correction writes into a
PNG, at 8 and 16 bits, grey and RGB, and RGBA with its alpha unassociated; and Pillow finds the
ICC profile, Make and Model of the input (a TIFF that Pillow wrote, so the other direction is
here too)."""

import io

import cv2
import numpy as np
import pytest
from PIL import Image, ImageCms, TiffImagePlugin

from conftest import ROOT, run


@pytest.fixture(scope="module")
def model(tmp_path_factory):
    d = tmp_path_factory.mktemp("tiff")
    m = d / "m.json"
    m.write_text(run("estimate", "--json", ROOT / "examples" / "building.png").stdout.strip().splitlines()[0])
    return m


def cv_read(path):
    a = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    assert a is not None, path
    return a


@pytest.mark.parametrize("kind", ["rgb8", "rgba8", "grey8", "rgb16", "grey16"])
def test_libtiff_reads_the_samples_of_the_png(model, tmp_path, kind):
    photo = cv2.imread(str(ROOT / "examples" / "building.png"), cv2.IMREAD_COLOR)
    if kind.startswith("grey"):
        photo = cv2.cvtColor(photo, cv2.COLOR_BGR2GRAY)
    if kind == "rgba8":
        alpha = np.tile(np.linspace(0, 255, photo.shape[1]).astype(np.uint8), (photo.shape[0], 1))
        photo = np.dstack([photo, alpha])
    if kind.endswith("16"):
        photo = photo.astype(np.uint16) * 257 + np.uint16(3)
    cv2.imwrite(str(tmp_path / "a.tif"), photo)
    cv2.imwrite(str(tmp_path / "b.png"), photo)
    run("apply", "-q", "--model", model, tmp_path / "a.tif", tmp_path / "b.png", "-o", tmp_path / "out")
    tif, png = cv_read(tmp_path / "out" / "a_corrected.tif"), cv_read(tmp_path / "out" / "b_corrected.png")
    assert tif.dtype == png.dtype == photo.dtype and tif.shape == png.shape
    with Image.open(tmp_path / "out" / "a_corrected.tif") as im:
        assert im.info.get("compression") == "tiff_adobe_deflate"
        if kind == "rgba8":
            # The alpha is unassociated (ExtraSamples 2): Pillow gives the samples as they are,
            # libtiff's RGBA reader in OpenCV premultiplies the colours by it, as it should.
            assert im.tag_v2.get(338) == (2,)
            assert np.array_equal(np.asarray(im), np.asarray(Image.open(tmp_path / "out" / "b_corrected.png")))
            assert np.array_equal(tif[:, :, 3], png[:, :, 3])
            premultiplied = png[:, :, :3].astype(np.float64) * png[:, :, 3:] / 255.0
            assert np.abs(tif[:, :, :3] - premultiplied).max() <= 1.0
            return
    assert np.array_equal(tif, png), kind


def test_pillow_reads_the_profile_make_and_model(model, tmp_path):
    photo = Image.open(ROOT / "examples" / "building.png").convert("RGB")
    icc = ImageCms.ImageCmsProfile(ImageCms.createProfile("sRGB")).tobytes()
    info = TiffImagePlugin.ImageFileDirectory_v2()
    info[271] = "Straighten Test Camera Co."
    info[272] = "Model 45"
    photo.save(tmp_path / "in.tif", compression="tiff_lzw", icc_profile=icc, tiffinfo=info)
    run("apply", "-q", "--model", model, tmp_path / "in.tif", "-o", tmp_path / "out")
    with Image.open(tmp_path / "out" / "in_corrected.tif") as im:
        assert im.info.get("icc_profile") == icc
        assert ImageCms.getProfileDescription(ImageCms.ImageCmsProfile(io.BytesIO(im.info["icc_profile"]))).strip()
        assert im.tag_v2.get(271) == "Straighten Test Camera Co."
        assert im.tag_v2.get(272) == "Model 45"
        assert im.tag_v2.get(274) == 1
