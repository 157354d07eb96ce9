"""The point maths (CPU, no device): the JSON's formula, round trips, and the OpenCV model."""

import json

import numpy as np
import pytest

import straighten
from helpers import run_cli


def grid(w, h, n=41):
    x, y = np.meshgrid(np.linspace(0, w - 1, n), np.linspace(0, h - 1, n))
    return np.column_stack([x.ravel(), y.ravel()])


def formula(d, pts):
    """Undistortion as the JSON's fields define it (README, src/model.rs)."""
    c = np.array([d["cx"], d["cy"]])
    v = pts - c
    r2 = (v**2).sum(axis=1, keepdims=True)
    poly = 1 + d["k1"] * r2 + d["k2"] * r2**2
    return c + (v / poly if d["type"] == "division" else v * poly)


MODELS = [
    # The example's estimate (division, barrel), a two-parameter division model with a shifted
    # centre, and polynomial models of both signs.
    None,
    {"type": "division", "k1": -2.5e-7, "k2": 1.5e-13, "cx": 540.25, "cy": 349.75},
    {"type": "polynomial", "k1": 1.8e-7, "k2": 3e-14, "cx": 530.0, "cy": 360.0},
    {"type": "polynomial", "k1": -1.2e-7, "k2": 0.0, "cx": 535.5, "cy": 355.5},
]


@pytest.fixture(params=range(len(MODELS)), ids=["example", "division", "polynomial+", "polynomial-"])
def model_json(request, example_json):
    m = MODELS[request.param]
    if m is None:
        return json.loads(example_json)["model"], json.loads(example_json)
    return m, dict(m, width=1072, height=712)


def make(d, full):
    return straighten.Model.from_json(json.dumps({"model": d, "width": full["width"], "height": full["height"]}))


def test_undistort_is_the_json_formula(model_json):
    d, full = model_json
    m = make(d, full)
    pts = grid(1072, 712)
    got = m.undistort_points(pts)
    assert got.shape == pts.shape and got.dtype == np.float64
    assert np.abs(got - formula(d, pts)).max() < 1e-9
    # Lists and other dtypes are taken too.
    assert np.array_equal(m.undistort_points(pts.astype(np.float32)), m.undistort_points(pts.astype(np.float32).astype(np.float64)))
    assert np.array_equal(m.undistort_points(pts[:3].tolist()), got[:3])


def test_distort_inverts_undistort(model_json):
    d, full = model_json
    m = make(d, full)
    assert m.is_invertible()
    pts = grid(1072, 712)
    u = m.undistort_points(pts)
    back = m.distort_points(u)
    assert np.abs(back - pts).max() < 1e-8
    # And the other way round, on undistorted points.
    q = grid(1072, 712, 23) * 0.9 + 50
    assert np.abs(m.undistort_points(m.distort_points(q)) - q).max() < 1e-8
    # The centre stays, an empty array is fine.
    c = np.array([[d["cx"], d["cy"]]])
    assert np.array_equal(m.distort_points(c), c)
    assert m.distort_points(np.zeros((0, 2))).shape == (0, 2)


def test_distort_beyond_the_one_to_one_range_is_nan():
    # Polynomial with k1 < 0: r(1 + k1 r^2) peaks at r = 1/sqrt(-3 k1) (about 527 px here), at
    # an undistorted radius of 2/3 of that; beyond it no distorted point maps there.
    m = straighten.Model("polynomial", -1.2e-6, 0.0, 0.0, 0.0)
    peak = 1 / np.sqrt(3 * 1.2e-6) * 2 / 3
    out = m.distort_points([[peak * 0.99, 0.0], [peak * 1.01, 0.0], [np.nan, 1.0]])
    assert np.isfinite(out[0]).all()
    assert np.isnan(out[1]).all() and np.isnan(out[2]).all()
    assert np.abs(m.undistort_points(out[:1]) - [[peak * 0.99, 0.0]]).max() < 1e-8


def test_to_opencv_is_what_the_cli_exports_and_follows_opencvs_formula(example_json, example_model_file, tmp_path):
    m = straighten.Model.from_json(example_json)
    K, dist = m.to_opencv()
    assert K.shape == (3, 3) and dist.shape == (8,)
    f = 1.2 * 1072
    assert np.array_equal(K, [[f, 0, m.cx], [0, f, m.cy], [0, 0, 1]])
    assert dist[2] == dist[3] == 0.0
    run_cli("export", "--to", "opencv", example_model_file, "-o", tmp_path)
    yaml = (tmp_path / "building_opencv.yaml").read_text()
    data = [[float(v) for v in l.split("[")[1].split("]")[0].split(",")] for l in yaml.splitlines() if l.strip().startswith("data:")]
    assert np.abs(K.ravel() - data[0]).max() < 1e-9
    assert np.abs(dist - data[1]).max() <= 1e-11 * np.abs(dist).max()
    residual = float(next(l for l in yaml.splitlines() if l.startswith("residual_max_px:")).split(":")[1])
    # OpenCV's rational model (cv2.projectPoints, cv2.undistort's forward map) takes a
    # normalised undistorted point to its distorted pixel: on the export's grid (61 x 41 over
    # the image) it misses our model by the residual the export reports (the example's strong
    # barrel distortion is beyond the rational model's reach: about 2 px at the corners).
    x, y = np.meshgrid(np.arange(61) * 1071 / 60, np.arange(41) * 711 / 40)
    pts = np.column_stack([x.ravel(), y.ravel()])
    c = np.array([K[0, 2], K[1, 2]])
    n = (m.undistort_points(pts) - c) / f
    r2 = (n**2).sum(axis=1, keepdims=True)
    k1, k2, _, _, k3, k4, k5, k6 = dist
    radial = (1 + k1 * r2 + k2 * r2**2 + k3 * r2**3) / (1 + k4 * r2 + k5 * r2**2 + k6 * r2**3)
    miss = np.hypot(*(n * radial * f + c - pts).T).max()
    assert abs(miss - residual) < 1e-5, (miss, residual)
    K2, _ = m.to_opencv(focal=900.0)
    assert K2[0, 0] == K2[1, 1] == 900.0


def test_to_opencv_fits_a_mild_model_closely():
    m = straighten.Model("division", -2.5e-7, 1.5e-13, 540.25, 349.75, width=1072, height=712)
    K, dist = m.to_opencv()
    pts = grid(1072, 712)
    c = K[:2, 2]
    n = (m.undistort_points(pts) - c) / K[0, 0]
    r2 = (n**2).sum(axis=1, keepdims=True)
    k1, k2, _, _, k3, k4, k5, k6 = dist
    radial = (1 + k1 * r2 + k2 * r2**2 + k3 * r2**3) / (1 + k4 * r2 + k5 * r2**2 + k6 * r2**3)
    assert np.abs(n * radial * K[0, 0] + c - pts).max() < 0.05


def test_point_and_model_errors():
    m = straighten.Model("division", -1e-7, 0.0, 10.0, 10.0)
    for bad in ([1.0, 2.0], np.zeros((3, 3)), "points", [[1, "x"]]):
        with pytest.raises(straighten.InvalidParameter):
            m.undistort_points(bad)
    with pytest.raises(straighten.InvalidModel, match="image size"):
        m.to_opencv()
    sized = straighten.Model("division", -1e-7, 0.0, 10.0, 10.0, width=20, height=20)
    with pytest.raises(straighten.InvalidParameter, match="focal"):
        sized.to_opencv(focal=float("nan"))
    with pytest.raises(straighten.NotInvertible):
        straighten.Model("polynomial", -1e-2, 0.0, 10.0, 10.0, width=20, height=20).to_opencv()
    for args in (("fisheye", 0.0, 0.0, 1.0, 1.0), ("division", float("nan"), 0.0, 1.0, 1.0), ("division", 0.0, 0.0, 1.0, float("inf"))):
        with pytest.raises(straighten.InvalidModel):
            straighten.Model(*args)
    with pytest.raises(straighten.InvalidModel):
        straighten.Model("division", 0.0, 0.0, 1.0, 1.0, width=10)
    for text in ("", "{", "[]", '{"type": "division"}', '{"input": "a.png", "failed": true, "reason": "no lines found"}', '{"type": "division", "k1": 1e999, "k2": 0, "cx": 0, "cy": 0}'):
        with pytest.raises(straighten.InvalidModel):
            straighten.Model.from_json(text)
