"""Bad inputs raise the documented exceptions (subclasses of straighten.Error), never a crash."""

import math
import os

import numpy as np
import pytest

import straighten
from helpers import EXAMPLE

EXCEPTIONS = [
    "NoAdapter",
    "DeviceError",
    "GpuError",
    "DeviceLost",
    "TooLarge",
    "TooSmall",
    "InvalidParameter",
    "EstimationFailed",
    "NoLinesFound",
    "Unreliable",
    "NotInvertible",
    "InvalidModel",
    "DecodeError",
    "FileError",
    "InvalidImage",
]


def test_every_exception_is_a_straighten_error():
    assert issubclass(straighten.Error, Exception)
    for name in EXCEPTIONS:
        cls = getattr(straighten, name)
        assert issubclass(cls, straighten.Error) and cls is not straighten.Error, name
        assert cls.__module__ == "straighten" and cls.__doc__, name
    assert issubclass(straighten.NoLinesFound, straighten.EstimationFailed)
    assert set(EXCEPTIONS) | {"Error", "Corrector", "Estimate", "Model", "read_image", "__version__"} == set(straighten.__all__)


@pytest.fixture(scope="module")
def grey():
    return straighten.read_image(EXAMPLE)[..., 1].copy()


@pytest.mark.parametrize(
    "make, match",
    [
        (lambda g: g.astype(np.int32), "unsupported dtype int32"),
        (lambda g: g.astype(np.float64), "unsupported dtype float64"),
        (lambda g: g > 128, "unsupported dtype bool"),
        (lambda g: g.astype(">u2"), "unsupported dtype >u2"),
        (lambda g: g[:, ::2], "not C-contiguous"),
        (lambda g: np.asfortranarray(g[:100, :120]), "not C-contiguous"),
        (lambda g: np.zeros((20, 20, 5), np.uint8), "shape"),
        (lambda g: np.zeros(100, np.uint8), "shape"),
        (lambda g: np.zeros((0, 10), np.uint8), "empty"),
        (lambda g: np.full((20, 20), np.nan, np.float32), "NaN"),
        (lambda g: g.tolist(), "expected a numpy array or a path, got list"),
        (lambda g: 42, "got int"),
    ],
    ids=["int32", "float64", "bool", "big-endian", "strided", "fortran", "5-channels", "1-d", "empty", "nan-pixels", "list", "int"],
)
def test_arrays_it_cannot_take(corrector, grey, make, match):
    bad = make(grey)
    model = straighten.Model("division", 0.0, 0.0, 5.0, 5.0)
    with pytest.raises(straighten.InvalidImage, match=match):
        corrector.estimate(bad)
    with pytest.raises(straighten.InvalidImage, match=match):
        corrector.correct(bad, model)


def test_a_2x2_image_is_too_small(corrector):
    with pytest.raises(straighten.TooSmall, match="2x2 is too small"):
        corrector.estimate(np.zeros((2, 2), np.uint8))


def test_an_image_without_lines(corrector):
    with pytest.raises(straighten.NoLinesFound):
        corrector.estimate(np.full((64, 64, 3), 128, np.uint8))


@pytest.mark.parametrize("name", ["canny_high", "canny_low", "p_min", "p_max", "max_distance", "max_angle", "rim_margin"])
def test_nan_parameters(corrector, grey, name):
    with pytest.raises(straighten.InvalidParameter, match="NaN"):
        corrector.estimate(grey, **{name: math.nan})


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"canny_high": 1.5}, "canny-high"),
        ({"max_angle": 91}, "max-angle"),
        ({"p_min": 2.0, "p_max": 1.0}, "p-min"),
        ({"canny_high": "0.8"}, "must be a number"),
        ({"canny_high": True}, "must be a number"),
        ({"no_center_opt": "yes"}, "True or False"),
        ({"vote_weight": "angle"}, "vote_weight"),
        ({"gaussian_sigma": 1.0}, 'unknown parameter "gaussian_sigma"'),
        ({"model": "fisheye"}, "model"),
        # Issue 20, item 12: was "EstimationFailed: no distortion slice in p = [0, 0]".
        ({"p_max": 1e20}, "p-max = 100000000000000000000: gives more than 10000 distortion slices"),
    ],
)
def test_bad_parameters(corrector, grey, kwargs, match):
    with pytest.raises(straighten.InvalidParameter, match=match):
        corrector.estimate(grey, **kwargs)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"framing": "crop"}, "framing"),
        ({"interpolation": "area"}, "interpolation"),
        ({"output_size": (0, 10)}, "output_size"),
        ({"output_size": (70000, 10)}, "output_size"),
        ({"output_size": "10x10"}, "output_size"),
        ({"output_size": (1.5, 2)}, "output_size"),
    ],
)
def test_bad_correction_options(corrector, grey, kwargs, match):
    model = straighten.Model("division", 0.0, 0.0, 5.0, 5.0)
    with pytest.raises(straighten.InvalidParameter, match=match):
        corrector.correct(grey, model, **kwargs)


def test_bad_models_for_correct(corrector, grey):
    with pytest.raises(straighten.InvalidModel, match="straighten.Model"):
        corrector.correct(grey, {"type": "division"})
    wild = straighten.Model("polynomial", -1e-4, 0.0, 500.0, 350.0)
    with pytest.raises(straighten.NotInvertible, match="not invertible over a 1072x712 image"):
        corrector.correct(grey, wild)


def test_missing_and_unreadable_files(corrector, tmp_path):
    missing = tmp_path / "missing.png"
    for call in (lambda p: corrector.estimate(p), lambda p: straighten.read_image(p), lambda p: corrector.correct(p, straighten.Model("division", 0, 0, 1, 1))):
        with pytest.raises(straighten.DecodeError, match=f"{missing}: no such file"):
            call(missing)
        with pytest.raises(straighten.DecodeError, match="is a directory"):
            call(tmp_path)
    fake = tmp_path / "fake.png"
    fake.write_bytes(b"hello")
    with pytest.raises(straighten.DecodeError, match="not a PNG file"):
        corrector.estimate(fake)
    truncated = tmp_path / "truncated.png"
    truncated.write_bytes(EXAMPLE.read_bytes()[:5000])
    with pytest.raises(straighten.DecodeError, match="truncated PNG"):
        corrector.estimate(str(truncated))
    with pytest.raises(straighten.FileError, match="no such file"):
        straighten.Model.load(missing)
    bad_json = tmp_path / "bad.json"
    bad_json.write_text("{")
    with pytest.raises(straighten.InvalidModel, match="bad.json: invalid model"):
        straighten.Model.load(bad_json)


def test_bad_corrector_options():
    with pytest.raises(straighten.InvalidParameter, match="backend"):
        straighten.Corrector(backend="opengl")
    with pytest.raises(straighten.InvalidParameter, match="voter"):
        straighten.Corrector(voter="fpga")
    with pytest.raises(straighten.InvalidParameter, match="remap"):
        straighten.Corrector(remap="fpga")
    with pytest.raises(straighten.InvalidParameter, match="gradient"):
        straighten.Corrector(gradient="fpga")


def test_a_near_singular_model_is_refused_not_allocated(corrector):
    """Issue 20, item 1: these aborted the interpreter (a 51 TB allocation) or grew without bound."""
    image = np.zeros((712, 1072, 3), np.uint8)
    singular = straighten.Model("division", -2.420484072367633e-06, 0.0, 535.5, 355.5)
    with pytest.raises(straighten.TooLarge, match="the correction is too large for a 1072x712 image"):
        corrector.correct(image, singular)
    with pytest.raises(straighten.TooLarge, match="the correction is too large for a 64x48 image"):
        corrector.correct(np.zeros((48, 64), np.uint8), straighten.Model("polynomial", 0.0, 1.0, 0.0, 0.0))
    with pytest.raises(straighten.TooLarge, match="65535x65535 is too large"):
        corrector.correct(np.zeros((48, 64), np.uint8), straighten.Model("division", -1e-5, 0.0, 32, 24), output_size=(65535, 65535))


def test_an_array_over_the_pixel_bound_is_refused_before_it_is_copied(corrector):
    """Issue 20, item 2: 40000 x 40000 allocated 6.4 GB, then aborted. (numpy's zeros are not
    touched until read, so the array itself costs nothing here.)"""
    with pytest.raises(straighten.TooLarge, match="40000x40000 is too large"):
        corrector.estimate(np.zeros((40000, 40000), np.uint8))


def test_devices_and_fifos_are_refused_without_blocking(corrector, tmp_path):
    """Issue 20, items 2 and 4: /dev/zero grew to 23 GB, a FIFO blocked forever (SIGINT ignored)."""
    fifo = tmp_path / "pipe.png"
    os.mkfifo(fifo)
    for path, kind in (("/dev/zero", "a device"), (fifo, "a FIFO")):
        for call in (straighten.read_image, corrector.estimate, straighten.Model.load):
            with pytest.raises(straighten.FileError, match=rf"not a regular file \({kind}\)"):
                call(path)


def test_the_package_and_the_cli_take_the_same_adapter(corrector, tmp_path):
    """Issue 19: the CLI's auto took GL on a machine without a GPU and the package's Vulkan, so
    their pixels differed. One choice now, WGPU_BACKEND included."""
    import subprocess

    from helpers import cli_path

    def cli_adapter(env):
        r = subprocess.run([str(cli_path()), "-v", "estimate", str(EXAMPLE)], capture_output=True, text=True, env=env)
        line = next((l for l in r.stderr.splitlines() if "adapter: " in l), None)
        assert line is not None, r.stderr
        return line

    assert corrector.adapter in cli_adapter(dict(os.environ))
    env = {k: v for k, v in os.environ.items() if k != "WGPU_BACKEND"}
    for name in ("vulkan", "gl"):
        try:
            mine = straighten.Corrector(backend=name).adapter
        except straighten.NoAdapter:
            continue
        assert mine in cli_adapter({**env, "WGPU_BACKEND": name}), name


def test_a_refused_estimate_is_unreliable(corrector):
    """The gate's refusal has its own class (it was the bare straighten.Error), a subclass of
    EstimationFailed, with the CLI's message."""
    image = straighten.read_image(EXAMPLE)
    with pytest.raises(straighten.Unreliable, match="unreliable estimate: centre uncertainty") as e:
        corrector.estimate(image, max_uncertainty=0.5)
    assert isinstance(e.value, straighten.EstimationFailed)
