"""Shared pieces of the real-camera benchmark: the camera list, the two maps that are compared
(the multi-view calibration's and straighten's, both taking a distorted pixel to its undistorted
pixel), the grids they are compared on and the figures computed from them.

Pixel (column i, row j) is at (i, j), as in straighten's JSON and in OpenCV's corner positions.
Every distance here is in pixels.
"""

import json
from pathlib import Path

import cv2
import numpy as np
from scipy.spatial import ConvexHull

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]
TRUTH_JSON = HERE / "truth.json"
# The default camera lists: the cameras of this folder and those of data/ (same fields).
CAMERA_LISTS = (HERE / "cameras.json", HERE / "data" / "cameras.json")
IMAGE_SUFFIXES = {".jpg", ".jpeg", ".png", ".bmp", ".tif", ".tiff", ".webp"}
GRID_STEP = 4  # px between the points of the comparison grids
# cv2.undistortPoints runs a fixed 5 iterations by default, visibly wrong for strong distortion.
UNDISTORT_CRITERIA = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 100, 1e-12)


def load_cameras(lists=None):
    """Every camera of the camera lists `lists` (default: cameras.json and data/cameras.json,
    those present): name, folder (relative to the repository root, or absolute), pattern
    [cols, rows] of inner corners, model ("standard" or "fisheye") and, optionally, exclude:
    {view file name: why the view is left out of the calibration}."""
    paths = [p for p in CAMERA_LISTS if p.exists()] if lists is None else [Path(p) for p in lists]
    cameras = []
    for path in paths:
        cameras += json.loads(path.read_text())
    names = [c["name"] for c in cameras]
    dupes = {n for n in names if names.count(n) > 1}
    if dupes:
        raise ValueError(f"camera names listed twice: {sorted(dupes)}")
    return cameras


def view_files(folder):
    """The images of a camera folder (relative to the repository root), sorted by name."""
    return sorted(p for p in (ROOT / folder).iterdir() if p.suffix.lower() in IMAGE_SUFFIXES)


class TruthMap:
    """The calibration's map: a distorted pixel to its ideal pixel with the same camera matrix K
    (cv2.undistortPoints with P = K, or cv2.fisheye.undistortPoints), so the scale at the
    principal point is 1, as straighten's."""

    def __init__(self, model, K, dist):
        self.model = model
        self.K = np.asarray(K, dtype=np.float64)
        self.dist = np.asarray(dist, dtype=np.float64).ravel()

    @property
    def centre(self):
        return self.K[:2, 2].copy()

    def undistort(self, pts):
        src = np.asarray(pts, dtype=np.float64).reshape(-1, 1, 2)
        if self.model == "fisheye":
            out = cv2.fisheye.undistortPoints(src, self.K, self.dist, P=self.K, criteria=UNDISTORT_CRITERIA)
        else:
            out = cv2.undistortPoints(src, self.K, self.dist, P=self.K, criteria=UNDISTORT_CRITERIA)
        return out.reshape(-1, 2)

    def distort(self, pts):
        """Ideal pixels back to distorted pixels (OpenCV's forward model)."""
        ideal = np.asarray(pts, dtype=np.float64).reshape(-1, 2)
        normal = (ideal - self.K[:2, 2]) / np.diag(self.K)[:2]
        if self.model == "fisheye":
            out = cv2.fisheye.distortPoints(normal.reshape(-1, 1, 2), self.K, self.dist)
        else:
            xyz = np.hstack([normal, np.ones((len(normal), 1))])
            out, _ = cv2.projectPoints(xyz, np.zeros(3), np.zeros(3), self.K, self.dist)
        return out.reshape(-1, 2)

    def roundtrip(self, pts):
        """Largest distance (px) between points and their undistortion re-distorted."""
        pts = np.asarray(pts, dtype=np.float64)
        return float(np.max(np.linalg.norm(self.distort(self.undistort(pts)) - pts, axis=1)))


class ModelMap:
    """straighten's model: division, undistorted = c + (x - c) / (1 + k1 r^2 + k2 r^4);
    polynomial, undistorted = c + (x - c)(1 + k1 r^2 + k2 r^4); r = |x - c| in pixels. A model's
    image circle, if any, is not used: the boards lie inside the picture."""

    def __init__(self, kind, k1, k2, cx, cy):
        if kind not in ("division", "polynomial"):
            raise ValueError(f"unknown model type {kind!r}")
        self.kind, self.k1, self.k2 = kind, float(k1), float(k2)
        self.c = np.array([cx, cy], dtype=np.float64)

    @classmethod
    def from_json(cls, obj):
        """An `estimate --json` object (also a joint one), or a bare {"type","k1","k2","cx","cy"}."""
        m = obj.get("model", obj)
        return cls(m["type"], m["k1"], m["k2"], m["cx"], m["cy"])

    @classmethod
    def identity(cls, centre):
        return cls("division", 0.0, 0.0, *centre)

    def json(self):
        return {"type": self.kind, "k1": self.k1, "k2": self.k2, "cx": float(self.c[0]), "cy": float(self.c[1])}

    @property
    def centre(self):
        return self.c.copy()

    def undistort(self, pts):
        v = np.asarray(pts, dtype=np.float64) - self.c
        r2 = (v * v).sum(axis=1)
        p = 1.0 + r2 * (self.k1 + r2 * self.k2)
        with np.errstate(divide="ignore", invalid="ignore"):
            f = 1.0 / p if self.kind == "division" else p
        return self.c + v * f[:, None]


def pixel_grid(width, height, step=GRID_STEP):
    """Pixel positions every `step` px over the image, (N, 2)."""
    xs = np.arange(0, width, step, dtype=np.float64)
    ys = np.arange(0, height, step, dtype=np.float64)
    X, Y = np.meshgrid(xs, ys)
    return np.stack([X.ravel(), Y.ravel()], axis=1)


def in_hull(pts, hull_of):
    """Which of pts lie in the convex hull of hull_of (on or inside every facet's line)."""
    eq = ConvexHull(hull_of).equations  # rows (nx, ny, offset), outward normals
    return np.all(pts @ eq[:, :2].T + eq[:, 2] <= 1e-9, axis=1)


def align(E, T):
    """Scale s and shift t minimising sum |s E + t - T|^2 (closed form), with the residual
    lengths |s E + t - T| (px); an E with a non-finite point gives s = nan and infinite residuals."""
    if not np.all(np.isfinite(E)):
        return float("nan"), np.full(2, np.nan), np.full(len(E), np.inf)
    Em, Tm = E.mean(axis=0), T.mean(axis=0)
    dE = E - Em
    s = float((dE * (T - Tm)).sum() / (dE * dE).sum())
    t = Tm - s * Em
    return s, t, np.linalg.norm(s * E + t - T, axis=1)


def rms_max(d):
    d = np.asarray(d, dtype=np.float64)
    return float(np.sqrt(np.mean(d * d))), float(np.max(d))


def straightness(pts, pattern):
    """RMS distance (px) of a board's corners to the total-least-squares lines of their pattern
    rows and columns; pts in row-major order of pattern (cols, rows)."""
    cols, rows = pattern
    grid = np.asarray(pts, dtype=np.float64).reshape(rows, cols, 2)
    if not np.all(np.isfinite(grid)):
        return float("inf")
    lines = [grid[j] for j in range(rows)] + [grid[:, i] for i in range(cols)]
    res = []
    for line in lines:
        centred = line - line.mean(axis=0)
        normal = np.linalg.svd(centred, full_matrices=False)[2][-1]
        res.append(centred @ normal)
    res = np.concatenate(res)
    return float(np.sqrt(np.mean(res * res)))


class Camera:
    """One camera's truth and the areas a field is compared over:

    - board: the grid points (every GRID_STEP px) inside the convex hull of all board corners of
      all views;
    - disc: the grid points within `radius` of the true principal point, `radius` being the
      distance of the farthest board corner (over all views) from it.

    `views` maps a view's file name to its corners ((cols*rows, 2), row-major) or None."""

    def __init__(self, name, model, K, dist, size, pattern, views):
        self.name, self.size, self.pattern = name, tuple(size), tuple(pattern)
        self.truth = TruthMap(model, K, dist)
        self.views = {v: None if c is None else np.asarray(c, dtype=np.float64) for v, c in views.items()}
        self.corners = np.vstack([c for c in self.views.values() if c is not None])
        grid = pixel_grid(*self.size)
        self.board = grid[in_hull(grid, self.corners)]
        centre = self.truth.centre
        dist_c = np.linalg.norm(self.corners - centre, axis=1)
        self.radius = float(dist_c.max())
        self.far_corner = self.corners[int(np.argmax(dist_c))]
        self.disc = grid[np.linalg.norm(grid - centre, axis=1) <= self.radius]
        self.T_board = self.truth.undistort(self.board)
        self.T_disc = self.truth.undistort(self.disc)

    @classmethod
    def from_truth(cls, name, entry):
        """A camera of truth.json."""
        views = {v: (d["corners"] if d else None) for v, d in entry["views"].items()}
        return cls(name, entry["model"], entry["K"], entry["dist"], entry["image_size"], entry["pattern"], views)

    def field_error(self, field, reference=None):
        """How far a map E (anything with .undistort) is from the truth T (or from another map
        `reference`), up to scale and shift: s and t fitted over the board area, then RMS and max
        of |s E + t - T| (px) over the board area and over the disc (with the same s, t)."""
        T_board, T_disc = (
            (self.T_board, self.T_disc) if reference is None else (reference.undistort(self.board), reference.undistort(self.disc))
        )
        s, t, board = align(field.undistort(self.board), T_board)
        with np.errstate(invalid="ignore"):
            disc = np.linalg.norm(s * field.undistort(self.disc) + t - T_disc, axis=1)
        disc[~np.isfinite(disc)] = np.inf
        (b_rms, b_max), (d_rms, d_max) = rms_max(board), rms_max(disc)
        return {"s": s, "t": t, "board_rms": b_rms, "board_max": b_max, "disc_rms": d_rms, "disc_max": d_max}
