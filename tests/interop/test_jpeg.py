"""The JPEGs straighten writes (its own encoder, src/io/jpeg_write.rs), read by libjpeg through
OpenCV and through Pillow: the pixels the same correction gives as a PNG (lossless), the ICC
profile and the EXIF block that Pillow wrote into the input, and smaller files at lower quality.
The input is Pillow's JPEG, so the other direction (a libjpeg file read by straighten) is here
too."""

import io

import cv2
import numpy as np
import pytest
from PIL import Image, ImageCms

from conftest import ROOT, run


def psnr(a, b):
    mse = np.mean((a.astype(np.float64) - b.astype(np.float64)) ** 2)
    return 10 * np.log10(255.0**2 / max(mse, 1e-12))


@pytest.fixture(scope="module")
def corrected(tmp_path_factory):
    """The example as Pillow's JPEG (sRGB profile, EXIF with Make and Model), and the same pixels
    as a PNG, corrected by the example's model at qualities 95 and 60."""
    d = tmp_path_factory.mktemp("jpeg")
    photo = Image.open(ROOT / "examples" / "building.png").convert("RGB")
    icc = ImageCms.ImageCmsProfile(ImageCms.createProfile("sRGB")).tobytes()
    exif = Image.Exif()
    exif[0x010F] = "Straighten Test Camera Co."
    exif[0x0110] = "Model 45"
    photo.save(d / "in.jpg", quality=92, icc_profile=icc, exif=exif.tobytes())
    Image.open(d / "in.jpg").save(d / "same.png")
    model = d / "m.json"
    model.write_text(run("estimate", "--json", d / "same.png").stdout.strip().splitlines()[0])
    for q in (95, 60):
        run("apply", "-q", "--model", model, d / "in.jpg", d / "same.png", "-o", d / f"q{q}", "--quality", q)
    return d, icc


def test_libjpeg_reads_the_correction(corrected):
    d, _ = corrected
    png = cv2.imread(str(d / "q95" / "same_corrected.png"), cv2.IMREAD_COLOR)
    for q, floor in ((95, 40.0), (60, 32.0)):
        jpg = cv2.imread(str(d / f"q{q}" / "in_corrected.jpg"), cv2.IMREAD_COLOR)
        assert jpg is not None and jpg.shape == png.shape
        assert psnr(jpg, png) > floor, (q, psnr(jpg, png))
    high, low = (d / "q95" / "in_corrected.jpg").stat().st_size, (d / "q60" / "in_corrected.jpg").stat().st_size
    assert low * 2 < high, (low, high)


def test_pillow_reads_the_pixels_the_profile_and_the_exif_block(corrected):
    d, icc = corrected
    with Image.open(d / "q95" / "in_corrected.jpg") as im:
        assert im.format == "JPEG" and im.mode == "RGB"
        assert im.info.get("icc_profile") == icc
        # The profile parses as a profile (not only as bytes).
        assert ImageCms.getProfileDescription(ImageCms.ImageCmsProfile(io.BytesIO(im.info["icc_profile"]))).strip()
        tags = im.getexif()
        assert tags.get(0x010F) == "Straighten Test Camera Co."
        assert tags.get(0x0110) == "Model 45"
        pixels = np.asarray(im)
    ref = np.asarray(Image.open(d / "q95" / "same_corrected.png").convert("RGB"))
    assert psnr(pixels, ref) > 40.0
    # libjpeg's two readers agree with each other (within their IDCTs' rounding).
    cv = cv2.cvtColor(cv2.imread(str(d / "q95" / "in_corrected.jpg"), cv2.IMREAD_COLOR), cv2.COLOR_BGR2RGB)
    assert np.abs(cv.astype(int) - pixels.astype(int)).max() <= 3


def test_grey_jpegs_stay_grey(corrected, tmp_path):
    d, _ = corrected
    Image.open(d / "same.png").convert("L").save(tmp_path / "grey.jpg", quality=95)
    run("apply", "-q", "--model", d / "m.json", tmp_path / "grey.jpg", "-o", tmp_path / "out")
    with Image.open(tmp_path / "out" / "grey_corrected.jpg") as im:
        assert im.mode == "L"
        assert im.size == Image.open(d / "same.png").size
