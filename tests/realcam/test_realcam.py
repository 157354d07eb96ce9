"""CI check of the real-camera benchmark: straighten on three views of five cameras, scored against
truth.json, and the scorer's own self-test.

    STRAIGHTEN_BIN=target/release/straighten /tmp/realcam-venv/bin/python -m pytest tests/realcam -q

The views are ones straighten gets right today; each must stay under its camera's bound on the
board-area field RMS (px), about twice today's worst of the three. The gate is disabled
(`--max-uncertainty inf`): this checks accuracy; the gate's own tests are below.
"""

import json
import os
import subprocess
from pathlib import Path

import numpy as np
import pytest

import score
import truth
from field import ROOT, ModelMap

BIN = Path(os.environ.get("STRAIGHTEN_BIN", ROOT / "target" / "release" / "straighten"))
# camera: (views, bound on board_rms px). Today: opencv_left 0.21, 0.28, 0.16 px (0.71, 0.55,
# 0.49 px with the points at pixel centres, `--no-subpixel-refinement`: the bound of 0.55 px
# needs the sub-pixel refinement); wide1280 1.63, 1.65, 1.61 px; fisheye640 1.68, 1.59, 1.40 px;
# bumblebee2_right (a strong barrel, added after the estimator and the gate were made) 0.86, 0.19,
# 0.22 px (0.24, 0.19, 0.13 px before its three-sided frame was found, stop 35: the camera's mean
# 0.72 -> 0.39 px, right02 among the few worse); trinocular_middle (a narrow lens, 1224x1024,
# added then too) 0.30, 0.31, 0.32 px, its bound no correction's 0.62 px: the correction must do
# better than none; gopro_hero4_udacity (an action camera, 1280x960, added in stop 33, the
# estimator not changed for it) 0.79, 0.70, 0.58 px.
SUBSET = {
    "opencv_left": (["left02.jpg", "left03.jpg", "left14.jpg"], 0.55),
    "wide1280": (["012.jpg", "017.jpg", "018.jpg"], 4.0),
    "fisheye640": (
        ["04E6768321D0_07-27-2015_10-59-57.jpg", "04E6768321D0_07-27-2015_11-10-18.jpg", "04E6768321D0_07-27-2015_11-11-47.jpg"],
        4.0,
    ),
    "bumblebee2_right": (["right02.jpg", "right10.jpg", "right11.jpg"], 1.2),
    "trinocular_middle": (["middle6.jpg", "middle9.jpg", "middle10.jpg"], 0.6),
    "gopro_hero4_udacity": (["GOPR0054.jpg", "GOPR0058.jpg", "GOPR0063.jpg"], 1.6),
}
# The best division model scores at most this (today 0.006-0.036 px), but on the narrow lens
# (0.17 px RMS, 2.1 px max: a field of 0.4 % that the two division parameters follow less
# closely than the other lenses') and the action camera (0.11 px: an equidistant-like lens).
FLOOR_PX = {"trinocular_middle": 0.25, "gopro_hero4_udacity": 0.15}
FLOOR_PX_DEFAULT = 0.05
# No correction scores at least this (today 2.8, 11.8, 18.0 px; the strong barrel 3.1 px), but
# on the narrow lens, whose correction is 0.4 % at the board's rim (0.62 px).
IDENTITY_PX = {"trinocular_middle": 0.5}
IDENTITY_PX_DEFAULT = 2.0


@pytest.fixture(scope="module")
def cams():
    return score.load_truth()


@pytest.fixture(scope="module")
def estimates(tmp_path_factory):
    """{(camera, view): the JSON line straighten prints for the view}."""
    assert BIN.exists(), f"{BIN} missing: cargo build --release first (or set STRAIGHTEN_BIN)"
    entries = json.loads(score.TRUTH_JSON.read_text())["cameras"]
    out = {}
    for name, (views, _) in SUBSET.items():
        paths = [ROOT / entries[name]["folder"] / v for v in views]
        p = subprocess.run(
            [str(BIN), "estimate", "--json", "-q", "--max-uncertainty", "inf", *map(str, paths)],
            capture_output=True,
            text=True,
            check=False,
        )
        assert p.returncode in (0, 1), p.stderr
        by_input = {Path(o["input"]).resolve(): o for o in map(json.loads, p.stdout.splitlines())}
        out.update({(name, v.name): by_input.get(v.resolve()) for v in paths})
    return out


@pytest.mark.parametrize("camera,view", [(c, v) for c, (views, _) in SUBSET.items() for v in views])
def test_view(cams, estimates, camera, view):
    obj = estimates[(camera, view)]
    assert obj is not None, "no output for the view"
    assert not obj.get("failed"), obj.get("reason")
    rec = score.score_model(cams[camera], obj, [view])
    bound = SUBSET[camera][1]
    assert rec["board_rms"] < bound, f"board-area field RMS {rec['board_rms']:.3f} px (bound {bound} px)"


def test_the_uncertainty_covers_the_error_on_the_subset(cams, estimates):
    """The calibration of `edge_px` (issue 17, item 5) on the subset: the true error at the board
    corner farthest from the estimate's centre lies within 3 σe on every one of the eighteen views
    (on the 167 views the default gate accepts of eleven cameras, 163 within 3 σe), and σe is no
    blanket: under half the image diagonal on every view (today 10–63 px on the two weak lenses,
    132–300 px, 15–33 % of the diagonal, on the fisheye webcam, 6–15 px on the stereo lens, 1–4 px
    on the narrow one, 24–50 px on the action camera), so that a σ inflated to cover
    anything fails here too. σe is conservative (today 15–60 times the error on most of these
    views): the rank correlation with the error is what issue 17 still asks of it."""
    for (camera, view), obj in estimates.items():
        rec = score.score_model(cams[camera], obj, [view])
        w, h = obj["width"], obj["height"]
        assert rec["within_3sigma"], f"{camera}/{view}: edge error {rec['edge_err']:.2f} px, 3 σe {3 * rec['edge_px']:.2f} px"
        assert rec["edge_px"] < (w * w + h * h) ** 0.5 / 2, f"{camera}/{view}: σe {rec['edge_px']:.1f} px"


@pytest.mark.parametrize("camera", list(SUBSET))
def test_scorer_floor(cams, camera):
    """The division model fitted to the truth (its own least squares, scale and shift free)
    scores near zero, and the scorer's closed-form alignment finds the fit's own residual."""
    cam = cams[camera]
    model, fit_rms, fit_max = truth.fit_division(cam)
    rec = score.score_model(cam, model, list(cam.views))
    assert rec["board_rms"] <= FLOOR_PX.get(camera, FLOOR_PX_DEFAULT)
    assert rec["board_rms"] == pytest.approx(fit_rms, rel=1e-6, abs=1e-9)
    assert rec["board_max"] == pytest.approx(fit_max, rel=1e-6, abs=1e-9)


@pytest.mark.parametrize("camera", list(SUBSET))
def test_scorer_identity(cams, camera):
    """No correction scores large, and a refused file is counted as refused."""
    cam = cams[camera]
    rec = score.score_model(cam, ModelMap.identity(cam.truth.centre), list(cam.views))
    assert rec["board_rms"] >= IDENTITY_PX.get(camera, IDENTITY_PX_DEFAULT)
    assert rec["strength_est"] == 0.0


def test_the_board_sigma_is_the_spread_of_models_drawn_from_the_covariance(cams, estimates):
    """sigma_board, the covariance of straighten's JSON propagated to the farthest board corner
    after the board-area alignment, against brute force: models drawn from N(model, covariance)
    (seeded), each aligned over the board area as the scorer aligns an estimate, the spread of
    their corrected position at that corner (the linearisation holds to within 20 %)."""
    cam_name, view = "opencv_left", SUBSET["opencv_left"][0][0]
    obj, cam = estimates[(cam_name, view)], cams[cam_name]
    rec = score.score_model(cam, obj, [view])
    cov = np.asarray(obj["uncertainty"]["covariance"])
    assert cov.shape == (4, 4) and rec["sigma_board"] > 0
    est = ModelMap.from_json(obj)
    theta = np.array([est.k1, est.k2, *est.c])
    far = cam.corners[int(np.argmax(np.linalg.norm(cam.corners - est.centre, axis=1)))]
    ref = cam.field_error(est)
    rng = np.random.default_rng(5)
    pos = []
    # Drawn in units of each variable's own sigma (k1 and k2 differ by 10^11 in scale).
    sd = np.sqrt(np.diag(cov))
    for z in rng.multivariate_normal(np.zeros(4), cov / np.outer(sd, sd), size=400):
        d = theta + sd * z
        m = ModelMap(est.kind, *d)
        f = cam.field_error(m)
        pos.append(f["s"] * m.undistort(far[None])[0] + f["t"])
    spread = float(np.sqrt(np.mean(np.sum((np.array(pos) - (ref["s"] * est.undistort(far[None])[0] + ref["t"])) ** 2, axis=1))))
    assert 0.8 < spread / rec["sigma_board"] < 1.25, (spread, rec["sigma_board"])


def test_refused_file(tmp_path, cams):
    view = next(iter(cams["opencv_left"].views))
    (tmp_path / f"{Path(view).stem}.json").write_text(json.dumps({"failed": True, "reason": "no lines found"}))
    records, joint = score.score_dir({"opencv_left": cams["opencv_left"]}, tmp_path)
    statuses = [r["status"] for r in records]
    assert statuses[0] == "refused" and records[0]["reason"] == "no lines found"
    assert set(statuses[1:]) == {"missing"} and joint == []
    assert score.summarise(records)["refused"] == 1


def estimate(camera, view, *extra):
    """The JSON line straighten prints for one view of `camera` (default gate unless `extra`)."""
    entries = json.loads(score.TRUTH_JSON.read_text())["cameras"]
    path = ROOT / entries[camera]["folder"] / view
    assert path.exists(), f"{path} missing (the calibration sets are in ../shared/data/calib)"
    p = subprocess.run([str(BIN), "estimate", "--json", "-q", *extra, str(path)], capture_output=True, text=True, check=False)
    assert p.returncode in (0, 1), p.stderr
    return json.loads(p.stdout.splitlines()[0])


def refused_by_correct(src, out, reason, *extra):
    """`correct` on `src` into `out` (default gate, and `extra`) is a refusal: exit 1, a JSON line
    whose reason starts with `reason`, and nothing written."""
    p = subprocess.run([str(BIN), "correct", "--json", "-q", *extra, "-o", str(out), str(src)], capture_output=True, text=True, check=False)
    assert p.returncode == 1, p.stdout + p.stderr
    obj = json.loads(p.stdout.splitlines()[0])
    assert obj.get("failed") and obj["reason"].startswith(reason), obj
    assert not any(out.iterdir()), list(out.iterdir())


def test_a_one_pixel_black_frame_keeps_the_edges(cams):
    """left06.jpg (every opencv_left view has a one-pixel black frame): was "no edges found"
    (a circle of radius 8231 px fitted to the frame's dark band); now estimated, near the truth
    (0.22 px today, the frame's own edges dropped)."""
    obj = estimate("opencv_left", "left06.jpg")
    assert not obj.get("failed"), obj.get("reason")
    assert score.score_model(cams["opencv_left"], obj, ["left06.jpg"])["board_rms"] < 2.0


def test_a_one_pixel_black_frame_is_not_a_line_of_the_scene(cams):
    """left01.jpg: the inner edges of the one-pixel frame (straight lines the lens did not bend,
    at the border, where the distortion is largest) were taken as lines, and pulled the model
    towards none: strength 0.012 against the truth's 0.092, 2.41 px over the boards (the authors'
    program 0.83 px). The frame is now found (`frame::thin_frame`) and its edges dropped: 0.88 px,
    strength 0.108."""
    obj = estimate("opencv_left", "left01.jpg", "--max-uncertainty", "inf")
    s = score.score_model(cams["opencv_left"], obj, ["left01.jpg"])
    assert s["board_rms"] < 1.5, s
    assert 0.7 < s["strength_est"] / s["strength_truth"] < 1.4, s


@pytest.mark.parametrize("camera,view", [("bumblebee2_left", "left02.jpg"), ("bumblebee2_right", "right03.jpg")])
def test_a_frame_on_three_sides_is_not_a_line_of_the_scene(cams, camera, view):
    """The rectified stereo camera's views have a two-pixel black frame on three sides (the left
    lens's at the top, left and right; the right lens's at the bottom, left and right). It was
    found only on all four sides, so its inner edges were taken as lines: left02.jpg's model
    corrected almost nothing (strength 0.011 against the truth's 0.122, 3.85 px over the boards),
    right03.jpg's too much with its centre 59 px off (0.154 against 0.099, 3.09 px). The frame is
    now found on the sides that have it (`frame::thin_frame`): 0.31 and 0.13 px, within 5 % of the
    truth's strength, by the default gate."""
    obj = estimate(camera, view)
    assert not obj.get("failed"), obj.get("reason")
    sides = {"bumblebee2_left": ["left", "top", "right"], "bumblebee2_right": ["left", "right", "bottom"]}[camera]
    assert obj["frame"]["sides"] == sides and obj["frame"]["dropped_points"] > 0, obj.get("frame")
    s = score.score_model(cams[camera], obj, [view])
    assert s["board_rms"] < 1.0, s
    assert 0.9 < s["strength_est"] / s["strength_truth"] < 1.1, s


def test_the_centre_does_not_diverge(cams):
    """left11.jpg: its centre ran off to (334.5, 9942.8), outside the image (refused even with the
    gate off); now inside, and the field 1.8 px from the truth."""
    obj = estimate("opencv_left", "left11.jpg")
    assert not obj.get("failed"), obj.get("reason")
    m = obj["model"]
    assert 0 <= m["cx"] <= 639 and 0 <= m["cy"] <= 479, m
    assert score.score_model(cams["opencv_left"], obj, ["left11.jpg"])["board_rms"] < 3.0


def test_the_optimisation_does_not_stay_at_the_first_slice():
    """wide1280/002.jpg and 013.jpg: no round of Alg. 5 found more points than the first Hough
    call, and both returned its one-parameter slice model (k2 = 0, the image centre), bit for
    bit; now the minimisation of E over that call's lines."""
    a, b = (estimate("wide1280", v, "--max-uncertainty", "inf")["model"] for v in ("002.jpg", "013.jpg"))
    assert a != b
    for m in (a, b):
        assert m["k2"] != 0 and (m["cx"], m["cy"]) != (639.5, 479.5), m


@pytest.mark.parametrize("view", ["left07.jpg", "left13.jpg"])
def test_the_default_gate_accepts_a_weak_distortion_with_an_uncertain_centre(cams, view):
    """opencv_left: centres uncertain by tens of pixels (the 2 %-of-diagonal bound is 16 px) that
    move the correction by a few; the earlier gate refused all 13 views, whose ungated median was
    1.05 px. The gate judges the correction, not the centre (issue 17, item 4). Since the thin
    frame's edges are dropped most of this camera's centres are certain to 5-8 px; these two
    still have σc 13.7 and 16.8 px, and board RMS 1.43 and 0.90 px."""
    obj = estimate("opencv_left", view)
    assert not obj.get("failed"), obj.get("reason")
    assert obj["uncertainty"]["centre_px"] > 0.015 * (640**2 + 480**2) ** 0.5
    assert score.score_model(cams["opencv_left"], obj, [view])["board_rms"] < 2.0


FISHEYE_VIEW = "04E6768321D0_07-27-2015_11-11-19.jpg"


def test_the_default_gate_keeps_a_right_fisheye_view(cams):
    """fisheye640/11-11-19: 0.85 px from the truth over the boards, refused by the earlier gate
    for "edge uncertainty 289.5 px (limit 271.5 px)", the corner of a strong correction being
    uncertain without being wrong. The gate now judges the whole correction: its uncertainty
    over the picture (102 px with the threefold inflation) is half the correction (about 200 px),
    under the gate's three quarters."""
    obj = estimate("fisheye640", FISHEYE_VIEW)
    assert not obj.get("failed"), obj.get("reason")
    u = obj["uncertainty"]
    assert u["edge_px"] > 0.3 * (640**2 + 640**2) ** 0.5 and u["field_px"] < 0.75 * u["correction_px"], u
    assert score.score_model(cams["fisheye640"], obj, [FISHEYE_VIEW])["board_rms"] < 2.0


@pytest.mark.parametrize("view", ["04E6768321D0_07-27-2015_10-46-33.jpg", "04E6768321D0_07-27-2015_11-02-33.jpg"])
def test_a_hough_flat_to_the_top_of_the_range_starts_the_optimisation_there_too(cams, view):
    """fisheye640/10-46-33 and 11-02-33: the first Hough call's v_i is flat from p = 1 to the top
    of the range (within 5 % at p = 3), so its best slice (1.5, 1.9) is the line selection's noise,
    and Alg. 5 refined from there to a lens 29 % and 26 % too weak at the board (5.9 and 5.3 px).
    Alg. 5 now also starts from the top and keeps the model that straightens both runs' lines
    best: the top's, strength within 20 % of the truth (-0.00, +0.06), 1.9 and 4.1 px."""
    obj = estimate("fisheye640", view, "--max-uncertainty", "inf")
    assert obj.get("start_p") == 3.0 and obj["hough_p"] < 2.5, obj
    s = score.score_model(cams["fisheye640"], obj, [view])
    assert 0.8 < s["strength_est"] / s["strength_truth"] < 1.2, s
    assert s["board_rms"] < 5.0, s


def test_a_pincushion_inside_a_strong_barrel_is_refused(cams, tmp_path):
    """fisheye640/10-39-34: Alg. 5 leaves the first call's barrel (p = 0.9) for a model that is
    pincushion out to 220 px from the centre and a barrel of +229 % at the rim (k1 > 0, k2 < 0;
    p2 1 % where the camera's other 14 views have 22-26 %), its centre 56 px off: strength at the
    board 90 % short of the truth's, 16 px over the boards, accepted before. A lens that barrels
    strongly is barrel from its centre: refused, with the test in the reason, exit 1, no image.
    Alg. 5 from the top of the range gives a model the gate accepts but that straightens its lines
    worse (E per point 0.283 against 0.246 px²) and is 11 px wrong, so the refusal stands, and its
    reason says so. The camera's right views (barrel everywhere) are kept (test_view, the
    subset)."""
    view = "04E6768321D0_07-27-2015_10-39-34.jpg"
    entries = json.loads(score.TRUTH_JSON.read_text())["cameras"]
    src = ROOT / entries["fisheye640"]["folder"] / view
    refused_by_correct(src, tmp_path, "unreliable estimate: the correction is pincushion near the centre")
    reason = estimate("fisheye640", view)["reason"]
    assert "; refined again from p = 3.0, the model straightens its own lines less (E per point" in reason, reason
    ungated = estimate("fisheye640", view, "--max-uncertainty", "inf")
    s = score.score_model(cams["fisheye640"], ungated, [view])
    assert ungated["model"]["k1"] > 0 > ungated["model"]["k2"], ungated
    assert s["strength_est"] < 0.5 * s["strength_truth"] and s["board_rms"] > 5.0, s


def test_the_strong_barrel_rule_holds_on_a_camera_it_was_not_made_on(cams, tmp_path):
    """bumblebee2_left/left07.jpg (a Bumblebee2 stereo camera's left lens, k1 -0.36: a strong
    barrel; its set was added after the rule was made on fisheye640 and the circular fisheye),
    with the edges of its three-sided frame kept as lines (`--rim-margin 0`, as before the frame
    was found on three sides; by default the frame's rim is dropped and the best slice's model
    is accepted at once, 1.2 px): ungated, Alg. 5 from the best slice ends at k1 > 0 > k2,
    pincushion near a centre 143 px off the truth's, the strength at the board 75 % short (0.031
    against 0.122), 3.2 px over the boards. The gate refuses that model by the same test (exit 1,
    the reason in the JSON, no image), as it does with --no-refused-start; by default Alg. 5 then
    runs from the top of the range, and that model is kept (next test)."""
    src = ROOT / "tests/realcam/data/bumblebee2_left/left07.jpg"
    refused_by_correct(src, tmp_path, "unreliable estimate: the correction is pincushion near the centre", "--no-refused-start", "--rim-margin", "0")
    ungated = estimate("bumblebee2_left", "left07.jpg", "--max-uncertainty", "inf", "--no-refused-start", "--rim-margin", "0")
    s = score.score_model(cams["bumblebee2_left"], ungated, ["left07.jpg"])
    assert ungated["model"]["k1"] > 0 > ungated["model"]["k2"], ungated
    assert s["strength_est"] < 0.5 * s["strength_truth"] and s["board_rms"] > 2.0, s


def test_a_model_refused_for_its_shape_is_refined_again_from_the_top(cams, tmp_path):
    """bumblebee2_left/left07.jpg, its frame's edges kept (above): the model from the best slice
    (p = 0.3) is refused for its shape, a pincushion inside a strong barrel, which is where Alg. 5
    went from there, not what the lines say. Alg. 5 from the top of the range (p = 3) gives a
    barrel that the gate accepts and that straightens its lines far better (E per point 0.057
    against 0.277 px²): kept, the JSON says so (start_p, refused_start with the first model's
    test), the strength within 10 % of the truth, 1.7 px over the boards, the true error within 3
    sigma_board; `correct` writes the image. The gate off gives the same model: the default
    gate's tests of shape choose the start whatever gate is asked for. By default (the frame's
    rim dropped) the best slice's model is accepted at once, under 1.5 px."""
    obj = estimate("bumblebee2_left", "left07.jpg", "--rim-margin", "0")
    assert estimate("bumblebee2_left", "left07.jpg", "--max-uncertainty", "inf", "--rim-margin", "0")["model"] == obj["model"]
    assert not obj.get("failed"), obj.get("reason")
    assert obj["hough_p"] < 1.0 and obj["start_p"] == 3.0, obj
    assert obj["refused_start"]["test"] == "pincushion inside a barrel", obj
    s = score.score_model(cams["bumblebee2_left"], obj, ["left07.jpg"])
    assert 0.9 < s["strength_est"] / s["strength_truth"] < 1.1, s
    assert s["board_rms"] < 2.0 and s["within_3sigma_board"], s
    src = ROOT / "tests/realcam/data/bumblebee2_left/left07.jpg"
    p = subprocess.run([str(BIN), "correct", "-q", "--rim-margin", "0", "-o", str(tmp_path), str(src)], capture_output=True, text=True, check=False)
    assert p.returncode == 0 and (tmp_path / "left07_corrected.jpg").exists(), (p.stderr, list(tmp_path.iterdir()))
    # By default the frame's rim is dropped, and the model from the best slice is kept at once.
    default = estimate("bumblebee2_left", "left07.jpg")
    assert "refused_start" not in default and "start_p" not in default and default["frame"]["sides"] == ["left", "top", "right"], default
    assert score.score_model(cams["bumblebee2_left"], default, ["left07.jpg"])["board_rms"] < 1.5


@pytest.mark.parametrize(
    "view,test",
    [
        ("13.jpg", "unreliable estimate: field uncertainty"),
        ("22.jpg", "unreliable estimate: pincushion correction ("),
        ("11.jpg", "unreliable estimate: lens beyond the searched range"),
        ("5.jpg", "unreliable estimate: pincushion correction pulls the points at"),
        ("8.jpg", "unreliable estimate: the correction is pincushion near the centre"),
        ("17.jpg", "unreliable estimate: field uncertainty"),
    ],
)
def test_the_default_gate_refuses_a_wrong_circular_fisheye_view(cams, tmp_path, view, test):
    """fisheye_circ_boofcv (a > 180° circular fisheye, which no rectilinear correction can hold to
    its rim): 13.jpg's correction is undetermined (its uncertainty over the picture 35 times the
    correction itself), 22.jpg's is pincushion inside a detected image circle; 11.jpg's lines are
    straighter at p = 30 than anywhere in the Hough range (v_i 1.55 times the range's best), and
    its estimate, accepted before, corrects the lens a fraction (strength 0.87 at the board against
    the truth's 25.7); 5.jpg's correction, over the whole frame, pulls the corner in to a third of
    its radius (p1 −0.67), accepted before too; 8.jpg's is pincushion near the centre (0.97 of the
    radius at 129 px) under a barrel of +765 % at the rim, accepted before. 17.jpg's image circle
    is not found and its black corners fade into the picture: no thin frame (taken for one, its
    rim's edge points were dropped and the grid of the gate's figures lost the corners, where the
    model, p1 = 268, runs to infinity: 268 px wrong, accepted). Ungated they are 280, 330, 227,
    364, 251 and over 100 px from the truth. Refused: exit 1, the reason in the JSON, no
    corrected image."""
    src = ROOT / "tests/realcam/data/fisheye_circ_boofcv" / view
    refused_by_correct(src, tmp_path, test)
    ungated = estimate("fisheye_circ_boofcv", view, "--max-uncertainty", "inf")
    assert score.score_model(cams["fisheye_circ_boofcv"], ungated, [view])["board_rms"] > 100


@pytest.mark.parametrize("camera", ["opencv_left", "bumblebee2_right"])
def test_the_halves_tool_calibrates_the_halves_of_the_truth(camera):
    """halves.py's even and odd truths are truth.py's halves check: their fields differ by the
    figure truth.json records for the camera (the same views in the same halves, the same
    calibration; to 0.1 %, since truth.json keeps the corners to a thousandth of a pixel), and
    each is a different calibration from the full truth's."""
    import halves
    from field import Camera, TruthMap

    entry = json.loads(score.TRUTH_JSON.read_text())["cameras"][camera]
    even, odd = halves.half_entries(entry)
    full = Camera.from_truth(camera, entry)
    maps = [TruthMap(e["model"], e["K"], e["dist"]) for e in (even, odd)]
    diff = full.field_error(maps[0], reference=maps[1])
    assert diff["board_rms"] == pytest.approx(entry["halves"]["board_rms"], rel=1e-3)
    assert diff["board_max"] == pytest.approx(entry["halves"]["board_max"], rel=1e-3)
    for e in (even, odd):
        assert e["views"] == entry["views"] and e["dist"] != entry["dist"]


def test_the_calibrations_tool_reproduces_the_truth_and_parts_from_it():
    """calibrations.py's `standard` calibration is truth.json's (the same corners, the same
    calibration, from the corners as truth.json stores them, to a thousandth of a pixel: its K to
    1e-5 and its dist to 2e-4, its halves figure to 0.1 %, under 0.01 px from the truth), while
    `board-refined` (cv2.calibrateCameraRO) is another truth of the same corners: a lower
    reprojection error (0.183 against 0.231 px on opencv_left, whose board is not quite flat)
    and a field that differs from the truth's over the boards (0.14 px)."""
    import calibrations

    entry = json.loads(score.TRUTH_JSON.read_text())["cameras"]["opencv_left"]
    standard, refined = calibrations.camera_rows("opencv_left", entry, None, ["standard", "board-refined"])
    assert standard["rms"] == pytest.approx(entry["rms"], abs=1e-4)
    assert np.allclose(standard["K"], entry["K"], rtol=1e-5) and np.allclose(standard["dist"], entry["dist"], rtol=0, atol=2e-4)
    assert standard["halves_board_rms"] == pytest.approx(entry["halves"]["board_rms"], rel=1e-3)
    assert standard["vs_truth_board_rms"] < 0.01
    assert refined["rms"] < 0.9 * entry["rms"]
    assert 0.05 < refined["vs_truth_board_rms"] < 0.5


def test_straightness_alone_cannot_find_the_strong_lenses_model():
    """lines.py --joint-board: the division model fitted to every view's board rows together.
    On opencv_left it lies within 0.3 px of the truth over the boards (0.20 today); on the GoPro
    HERO4 it lies 1.8 px from it (more than 1 px), yet it straightens the same 490 rows only
    0.02 px better than the division model nearest the truth (0.278 against 0.298 px today):
    straightness cannot tell the two apart, whatever lines an estimate finds."""
    import lines

    entries = json.loads(score.TRUTH_JSON.read_text())["cameras"]
    weak = lines.joint_board("opencv_left", entries["opencv_left"])
    assert weak["board_rms"] < 0.3 and weak["residual_fit"] <= weak["residual_nearest"] + 1e-9, weak
    strong = lines.joint_board("gopro_hero4_udacity", entries["gopro_hero4_udacity"])
    assert strong["board_rms"] > 1.0 and strong["nearest_board_rms"] < 0.2, strong
    assert 0 <= strong["residual_nearest"] - strong["residual_fit"] < 0.05, strong


def test_the_centre_is_held_where_the_lines_do_not_place_it(cams):
    """compact_sony_hx5v/frame07.jpg, a weak barrel (strength 0.03 at the boards): the optimised
    centre lies 1.2 sigma (10 px) from the image centre, where holding it changes the correction by
    less than its sigma, so the centre is held there (issue 17, item 4) and the JSON says so: board
    RMS 0.29 -> 0.11 px (the truth's principal point is 13 px from the image centre)."""
    held = estimate("compact_sony_hx5v", "frame07.jpg")
    assert not held.get("failed"), held.get("reason")
    fallback = held["centre_fallback"]
    assert fallback["significance"] < fallback["limit"] == 2.0
    assert (held["model"]["cx"], held["model"]["cy"]) == (319.5, 239.5)
    assert held["uncertainty"]["centre_px"] > 0, "the centre's sigma is still reported"
    free = estimate("compact_sony_hx5v", "frame07.jpg", "--no-centre-fallback")
    assert "centre_fallback" not in free
    assert (free["model"]["cx"], free["model"]["cy"]) == pytest.approx((fallback["cx"], fallback["cy"]))
    cam = cams["compact_sony_hx5v"]
    held_rms, free_rms = (score.score_model(cam, o, ["frame07.jpg"])["board_rms"] for o in (held, free))
    assert held_rms < 0.2 < free_rms, (held_rms, free_rms)
