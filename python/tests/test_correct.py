"""Corrector.correct against `straighten apply`: the same pixels for 8- and 16-bit grey, grey and
alpha, RGB and RGBA arrays, and with the other framing and filter options."""

import numpy as np
import pytest

import straighten
from helpers import EXAMPLE, device_corrector, run_cli, variants, write_png


@pytest.fixture(scope="module")
def written(tmp_path_factory):
    d = tmp_path_factory.mktemp("variants")
    arrays = variants()
    for name, a in arrays.items():
        write_png(d / f"{name}.png", a)
    return d, arrays


def test_the_png_writer_and_read_image_agree(written):
    d, arrays = written
    for name, a in arrays.items():
        back = straighten.read_image(d / f"{name}.png")
        assert back.dtype == a.dtype and back.shape == a.shape, name
        assert np.array_equal(back, a), name


@pytest.mark.parametrize(
    "options",
    [
        {},
        {"framing": "fit", "interpolation": "bicubic", "output_size": (800, 600)},
        {"framing": "fill", "interpolation": "lanczos3"},
        {"framing": "same"},
        {"interpolation": "nearest"},
    ],
    ids=["defaults", "fit-bicubic-800x600", "fill-lanczos3", "same", "nearest"],
)
def test_correct_gives_the_pixels_of_straighten_apply(corrector, written, example_model_file, tmp_path, options):
    d, arrays = written
    names = list(arrays) if not options else ["grey8", "rgb16", "rgba8"]
    flags = []
    for k, v in options.items():
        flags += ["--" + k.replace("_", "-"), f"{v[0]}x{v[1]}" if k == "output_size" else v]
    run_cli("apply", "--model", example_model_file, *flags, "-o", tmp_path, *[d / f"{n}.png" for n in names])
    model = straighten.Model.load(example_model_file)
    for name in names:
        a = arrays[name]
        got = corrector.correct(a, model, **options)
        want = straighten.read_image(tmp_path / f"{name}_corrected.png")
        size = options.get("output_size", (a.shape[1], a.shape[0]))
        assert got.dtype == a.dtype and got.shape == (size[1], size[0]) + a.shape[2:], name
        assert want.shape == got.shape and want.dtype == got.dtype, name
        assert np.array_equal(got, want), f"{name}: {np.count_nonzero(got != want)} values differ"
        # A path gives the same pixels as its array.
        assert np.array_equal(corrector.correct(d / f"{name}.png", model, **options), got), name


def test_the_correction_moves_pixels_and_keeps_the_centre(corrector, example_model_file):
    model = straighten.Model.load(example_model_file)
    a = straighten.read_image(EXAMPLE)
    got = corrector.correct(a, model, framing="same")
    assert not np.array_equal(got, a)
    # At the distortion centre the scale is 1 and nothing moves (framing "same").
    cx, cy = int(round(model.cx)), int(round(model.cy))
    assert np.abs(got[cy, cx].astype(int) - a[cy, cx].astype(int)).max() <= 2


def test_an_estimate_is_a_model_and_float32_is_corrected_through_16_bits(corrector, example_model_file):
    e = corrector.estimate(EXAMPLE)
    a = straighten.read_image(EXAMPLE)
    assert np.array_equal(corrector.correct(a, e), corrector.correct(a, e.model))
    # float32 is resampled at 16 bits, as a 16-bit image (values in [0, 1]).
    a16 = variants()["rgba16"]
    f = (a16.astype(np.float32) / 65535).astype(np.float32)
    got = corrector.correct(f, e)
    assert got.dtype == np.float32 and got.shape == f.shape
    want = corrector.correct(a16, e).astype(np.float64) / 65535
    assert np.abs(got - want).max() < 1e-6
    grey = np.ascontiguousarray(f[..., 1])
    g = corrector.correct(grey, e)
    assert g.shape == grey.shape and g.dtype == np.float32
    assert np.abs(g - corrector.correct(a16[..., 1].copy(), e) / 65535).max() < 1e-6


def test_a_model_of_another_size_is_refused(corrector, example_model_file):
    model = straighten.Model.load(example_model_file)
    with pytest.raises(straighten.InvalidModel, match="1072x712 image, this one is 100x80"):
        corrector.correct(np.zeros((80, 100), np.uint8), model)
    # Without a recorded size the model applies to any image.
    bare = straighten.Model(model.type, model.k1, model.k2, 50.0, 40.0)
    out = corrector.correct(np.zeros((80, 100), np.uint8), bare)
    assert out.shape == (80, 100)


def test_the_native_and_kernel_corrections_agree_to_one_level(corrector, example_model_file):
    """remap="cpu" (the default on a CPU adapter) and remap="gpu" (the kernel): the same image to
    one grey level, in the input's dtype and shape."""
    model = straighten.Model.load(example_model_file)
    a = straighten.read_image(EXAMPLE)
    native, kernel = straighten.Corrector(remap="cpu"), device_corrector(remap="gpu")
    assert native.native_remap and not kernel.native_remap
    assert corrector.native_remap == corrector.is_cpu
    x, y = native.correct(a, model), kernel.correct(a, model)
    assert x.dtype == y.dtype == a.dtype and x.shape == y.shape == a.shape
    diff = np.abs(x.astype(np.int32) - y.astype(np.int32))
    assert diff.max() <= 1 and (diff == 0).mean() > 0.99
