"""Corrector.estimate against `straighten estimate --json` on the example, and the Estimate API."""

import json
import os
import subprocess
import sys

import numpy as np
import pytest

import straighten
from helpers import EXAMPLE, ROOT, device_corrector, run_cli, variants, write_png


def test_estimate_of_a_path_is_the_cli_json_to_the_last_digit(corrector, example_json):
    e = corrector.estimate(str(EXAMPLE))
    # The same library code makes both lines: equal as text, so every number to its last digit.
    assert e.to_json() == example_json
    assert e.input == str(EXAMPLE)


def test_estimate_of_an_array_and_of_a_pathlike(corrector, example_json):
    image = straighten.read_image(EXAMPLE)
    assert image.shape == (712, 1072, 3) and image.dtype == np.uint8
    assert corrector.estimate(image).to_json(input=str(EXAMPLE)) == example_json
    assert corrector.estimate(EXAMPLE).to_json() == example_json
    assert json.loads(corrector.estimate(image).to_json())["input"] == "<array>"


def test_the_native_and_kernel_gradients_give_the_same_estimate(corrector):
    """gradient="cpu" (the default on a CPU adapter) and gradient="gpu" (the kernels) agree to
    about 1e-3 grey level, so the same edges and the same model on the example, to a small
    fraction of a pixel."""
    native, kernel = straighten.Corrector(gradient="cpu"), device_corrector(gradient="gpu")
    assert native.native_gradient and not kernel.native_gradient
    assert corrector.native_gradient == corrector.is_cpu
    a, b = native.estimate(str(EXAMPLE)), kernel.estimate(str(EXAMPLE))
    ja, jb = json.loads(a.to_json()), json.loads(b.to_json())
    assert abs(ja["points"] - jb["points"]) <= 0.01 * jb["points"]
    ma, mb = ja["model"], jb["model"]
    assert abs(ma["cx"] - mb["cx"]) < 0.5 and abs(ma["cy"] - mb["cy"]) < 0.5


def test_the_cli_options_map_onto_the_same_parameters(corrector):
    options = dict(canny_high=0.85, canny_low=0.6, p_min=0.1, p_max=2.0, max_distance=2.5, max_angle=8.0, no_center_opt=True, vote_weight="distance", rim_margin=4.0)
    flags = ["--model", "polynomial"]
    for k, v in options.items():
        flag = "--" + k.replace("_", "-")
        if v is True:
            flags.append(flag)
        else:
            flags += [flag, str(v)]
    cli = run_cli("estimate", "--json", *flags, EXAMPLE).stdout.strip()
    e = corrector.estimate(EXAMPLE, model="polynomial", **options)
    assert e.to_json() == cli
    assert e.model.type == "polynomial"
    # The centre was not optimised: it is the image centre.
    assert (e.model.cx, e.model.cy) == ((1072 - 1) / 2, (712 - 1) / 2)


def test_the_estimate_holds_what_the_json_says(corrector, example_json):
    e = corrector.estimate(EXAMPLE)
    d = json.loads(example_json)
    assert e.to_dict() == d
    assert (e.width, e.height) == (d["width"], d["height"])
    assert len(e.lines) == d["lines"]
    assert sum(len(l) for l in e.lines) == e.points == d["points"]
    assert all(l.shape[1] == 2 and l.dtype == np.float64 for l in e.lines)
    # The points of the lines are inside the image.
    pts = np.concatenate(e.lines)
    assert pts.min() >= 0 and pts[:, 0].max() <= 1071 and pts[:, 1].max() <= 711
    assert e.error == d["error"] and e.hough_p == d["hough_p"] and e.rounds == d["rounds"]
    m = e.model
    for k in ("k1", "k2", "cx", "cy", "p1", "p2"):
        assert getattr(m, k) == d["model"][k], k
    assert m.type == d["model"]["type"] == "division"
    assert (m.width, m.height) == (1072, 712)
    # The uncertainty, where the library reports one, is the JSON's.
    assert e.uncertainty == d.get("uncertainty")
    assert "lines" in repr(e) and "division" in repr(e)


def test_model_from_the_cli_files(corrector, example_json, example_model_file, tmp_path):
    e = corrector.estimate(EXAMPLE)
    assert straighten.Model.from_json(example_json) == e.model
    assert straighten.Model.load(example_model_file) == e.model
    # The <stem>.json that `straighten correct` writes (pretty-printed, with "outputs").
    run_cli("correct", EXAMPLE, "-o", tmp_path)
    written = straighten.Model.load(tmp_path / "building.json")
    assert written == e.model
    assert json.loads((tmp_path / "building.json").read_text())["model"] == json.loads(e.model.to_json())["model"]
    # The model's own JSON is a file the CLI reads.
    (tmp_path / "mine.json").write_text(e.model.to_json())
    run_cli("apply", "--model", tmp_path / "mine.json", "-o", tmp_path / "applied", EXAMPLE)
    assert (tmp_path / "applied" / "building_corrected.png").is_file()
    # A bare model round-trips through its JSON.
    bare = straighten.Model("polynomial", 1e-7, -2e-13, 500.5, 300.25)
    assert straighten.Model.from_json(bare.to_json()) == bare
    assert bare.width is None and bare.p1 is None
    sized = straighten.Model("division", -1e-7, 0.0, 500.0, 300.0, width=1000, height=600)
    assert straighten.Model.from_json(sized.to_json()) == sized
    assert sized.p1 == json.loads(sized.to_json())["model"]["p1"]


def test_every_array_type_gives_the_cli_estimate_of_its_png(corrector, tmp_path):
    """Grey, grey and alpha, RGB and RGBA, at 8 and 16 bits: an array gives the JSON the CLI
    prints for a PNG of it (the grey levels of a 16-bit image differ from the 8-bit ones in
    their last bits, so each is compared with its own file)."""
    arrays = variants()
    paths = []
    for name, a in arrays.items():
        write_png(tmp_path / f"{name}.png", a)
        paths.append(tmp_path / f"{name}.png")
    cli = run_cli("estimate", "--json", *paths).stdout.strip().splitlines()
    assert len(cli) == len(paths)
    for line, (name, a), path in zip(cli, arrays.items(), paths):
        assert corrector.estimate(a).to_json(input=str(path)) == line, name
    # An H x W x 1 array is H x W grey.
    grey = arrays["grey8"]
    assert corrector.estimate(grey[:, :, None]).to_json() == corrector.estimate(grey).to_json()


def test_float32_images_are_estimated(corrector):
    a = variants()["rgb16"]
    ref = corrector.estimate(a).to_dict()
    for f in ((a / 65535).astype(np.float32), (a[..., 1] / 65535).astype(np.float32)):
        d = corrector.estimate(f).to_dict()
        # Grey levels within rounding of the 16-bit image's: a close, not identical, estimate.
        assert d["lines"] > 30 and abs(d["lines"] - ref["lines"]) <= 0.25 * ref["lines"]
        assert abs(d["model"]["cx"] - ref["model"]["cx"]) < 15 and abs(d["model"]["cy"] - ref["model"]["cy"]) < 15


def test_mesa_gets_a_runtime_directory(corrector):
    """Without XDG_RUNTIME_DIR, Mesa's software drivers print an error line; the package gives
    them a private directory, as the CLI does, and removes it at exit."""
    env = {k: v for k, v in os.environ.items() if k != "XDG_RUNTIME_DIR"}
    code = "import os, straighten; d = os.environ['XDG_RUNTIME_DIR']; straighten.Corrector(); print(d)"
    r = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True)
    assert "XDG_RUNTIME_DIR" not in r.stderr, r.stderr
    assert not os.path.exists(r.stdout.strip())


def test_a_fisheye_model_keeps_its_image_circle(tmp_path):
    """A model defined over an image circle (a circular fisheye's): the circle round-trips
    through the JSON, p1 is taken at the circle's rim, and the model is one-to-one over the
    circle though it folds the frame; the CLI applies such a file."""
    circle = (322.0, 297.0, 260.0)
    # p1 = 2 at the rim: k1 = -p / (r1^2 (1 + p)), r1 = |c - c_circle| + r.
    r1 = ((325.0 - 322.0) ** 2 + (300.0 - 297.0) ** 2) ** 0.5 + 260.0
    k1 = -2.0 / (r1 * r1 * 3.0)
    m = straighten.Model("division", k1, 0.0, 325.0, 300.0, width=640, height=600, circle=circle)
    assert m.circle == circle
    assert abs(m.p1 - 2.0) < 1e-9
    assert m.is_invertible()
    frame = straighten.Model("division", k1, 0.0, 325.0, 300.0, width=640, height=600)
    assert frame.circle is None and not frame.is_invertible()
    d = json.loads(m.to_json())
    assert d["model"]["circle"] == {"x": 322.0, "y": 297.0, "r": 260.0}
    assert straighten.Model.from_json(m.to_json()) == m
    assert "circle" not in json.loads(frame.to_json())["model"]
    with pytest.raises(straighten.InvalidModel):
        straighten.Model("division", k1, 0.0, 325.0, 300.0, circle=(1.0, 2.0, 0.0))
    # The CLI corrects an image with it (over the whole frame it would refuse the model).
    img = np.zeros((600, 640), dtype=np.uint8)
    img[::20, :] = 255
    write_png(tmp_path / "fish.png", img)
    (tmp_path / "m.json").write_text(m.to_json())
    run_cli("apply", "--model", tmp_path / "m.json", "-o", tmp_path / "out", tmp_path / "fish.png")
    assert (tmp_path / "out" / "fish_corrected.png").is_file()
    (tmp_path / "f.json").write_text(frame.to_json())
    assert run_cli("apply", "--model", tmp_path / "f.json", "-o", tmp_path / "out2", tmp_path / "fish.png", check=False).returncode != 0


def test_the_cpu_backend_has_no_device_and_the_cpu_stages_results():
    """backend="cpu" (what "auto" takes on a Linux machine without a GPU): no device, every stage
    natively on the CPU, the same estimate as the CPU stages on a device; a stage asked of the
    GPU with it raises NoAdapter, naming the cause."""
    none = straighten.Corrector(backend="cpu")
    assert none.adapter.startswith("none (no device") and none.is_cpu and none.native_remap and none.native_gradient
    stages = straighten.Corrector(voter="cpu", remap="cpu", gradient="cpu")
    a, b = none.estimate(EXAMPLE), stages.estimate(EXAMPLE)
    assert a.to_dict() == b.to_dict()
    assert a.start_p is None and "start_p" not in a.to_dict()
    assert a.centre_fallback is None and "centre_fallback" not in a.to_dict()
    assert a.refused_start is None and "refused_start" not in a.to_dict()
    assert a.frame is None and "frame" not in a.to_dict()
    with pytest.raises(straighten.NoAdapter, match="needs a device"):
        straighten.Corrector(backend="cpu", voter="gpu")


def test_a_centre_held_at_the_image_centre_is_reported_as_the_cli_does():
    """A weak barrel whose optimised centre is 1.2 sigma from the image centre (a real view of the
    accuracy benchmark): the model's centre is held there, and `centre_fallback` says where the
    optimised one was, as the CLI's JSON does."""
    view = ROOT / "tests" / "realcam" / "data" / "compact_sony_hx5v" / "frame07.jpg"
    e = straighten.Corrector(backend="cpu").estimate(view)
    fb = e.centre_fallback
    assert fb is not None and fb["significance"] < fb["limit"] == 2.0
    model = e.to_dict()["model"]
    assert (model["cx"], model["cy"]) == (319.5, 239.5)
    cli = json.loads(run_cli("estimate", "--json", "-q", view).stdout.splitlines()[0])
    assert cli["centre_fallback"] == fb and cli["model"] == model



def test_a_frame_on_three_sides_is_reported_as_the_cli_does():
    """A rectified stereo camera's view, a two-pixel black frame at its top, left and right: the
    frame is found on those sides (its rim's edge points dropped), and `frame` says so, as the
    CLI's JSON does."""
    view = ROOT / "tests" / "realcam" / "data" / "bumblebee2_left" / "left02.jpg"
    e = straighten.Corrector(backend="cpu").estimate(view)
    f = e.frame
    assert f is not None and f["sides"] == ["left", "top", "right"], f
    assert (f["x0"], f["y0"], f["x1"], f["y1"]) == (2.0, 2.0, 637.0, 479.0) and f["dropped_points"] > 0
    cli = json.loads(run_cli("estimate", "--json", "-q", view).stdout.splitlines()[0])
    assert cli["frame"] == f and cli["model"] == e.to_dict()["model"]


def test_a_model_refused_for_its_shape_is_refined_from_the_top_as_the_cli_does():
    """bumblebee2_left/left07 (a real view of the accuracy benchmark), the edges of its
    three-sided frame kept (`rim_margin=0`): the model from the best slice (p = 0.3) is a
    pincushion inside a strong barrel, which the gate refuses; Alg. 5 from the top of the range
    gives the model kept, and `refused_start` and `start_p` say so, as the CLI's JSON does."""
    view = ROOT / "tests" / "realcam" / "data" / "bumblebee2_left" / "left07.jpg"
    e = straighten.Corrector(backend="cpu").estimate(view, rim_margin=0)
    rs = e.refused_start
    assert rs is not None and rs["test"] == "pincushion inside a barrel" and rs["p"] == e.start_p == 3.0
    cli = json.loads(run_cli("estimate", "--json", "-q", "--rim-margin", "0", view).stdout.splitlines()[0])
    assert cli["refused_start"] == rs and cli["model"] == e.to_dict()["model"]
