"""straighten's model, from the formula the README documents (the "Model file" of `### JSON`):

division:   undistorted = c + (x - c) / (1 + k1 r^2 + k2 r^4)
polynomial: undistorted = c + (x - c) (1 + k1 r^2 + k2 r^4)

r in pixels of the input, pixel (column i, row j) at (i, j). A model with a "circle" (a circular
fisheye's image circle, x, y, r) is defined inside it only: r1 is the distance to the furthest
point of the circle (or corner, if nearer), and points outside the circle are not part of the
picture. Nothing here comes from straighten's code: the suite compares the other tools against
this.
"""

import json
import math

import numpy as np


class Model:
    def __init__(self, width, height, kind, k1, k2, cx, cy, circle=None):
        self.width, self.height = int(width), int(height)
        self.kind, self.k1, self.k2, self.cx, self.cy = kind, float(k1), float(k2), float(cx), float(cy)
        self.circle = tuple(float(v) for v in circle) if circle is not None else None

    @classmethod
    def load(cls, path):
        d = json.loads(open(path).read())
        m = d["model"]
        c = m.get("circle")
        circle = (c["x"], c["y"], c["r"]) if c else None
        return cls(d["width"], d["height"], m["type"], m["k1"], m["k2"], m["cx"], m["cy"], circle)

    @classmethod
    def from_normalized(cls, kind, p1, p2, cx, cy, width, height, circle=None):
        """The normalised parameters of the paper's eq. (13) / (15), as the README describes p1, p2
        (at the furthest point of the image circle, for a model that has one)."""
        r2 = domain_radius(cx, cy, width, height, circle) / 2.0
        s = r2 * r2
        if kind == "polynomial":
            k1, k2 = (p1 - 16 * p2) / (-12 * s), (4 * p2 - p1) / (-12 * s * s)
        else:
            a1, a2 = p1 / (1 + p1), p2 / (1 + p2)
            k1, k2 = (-a1 + 16 * a2) / (-12 * s), (-4 * a2 + a1) / (-12 * s * s)
        return cls(width, height, kind, k1, k2, cx, cy, circle)

    def json(self):
        m = {"type": self.kind, "k1": self.k1, "k2": self.k2, "cx": self.cx, "cy": self.cy}
        if self.circle is not None:
            m["circle"] = dict(zip("xyr", self.circle))
        return {"width": self.width, "height": self.height, "model": m}

    def inside(self, pts):
        """Which distorted points (N, 2) lie in the picture: in the image circle, if any."""
        pts = np.asarray(pts, dtype=np.float64)
        if self.circle is None:
            return np.ones(len(pts), dtype=bool)
        x, y, r = self.circle
        return np.hypot(pts[:, 0] - x, pts[:, 1] - y) <= r

    def grid(self):
        """The grid the exports' stated residuals use, inside the picture."""
        g = grid(self.width, self.height)
        return g[self.inside(g)]

    @property
    def c(self):
        return np.array([self.cx, self.cy])

    def factor(self, r2):
        p = 1 + r2 * (self.k1 + r2 * self.k2)
        return 1 / p if self.kind == "division" else p

    def radial(self, r):
        return r * self.factor(r * r)

    def undistort(self, pts):
        """Distorted pixels (N, 2) to undistorted pixels."""
        pts = np.asarray(pts, dtype=np.float64)
        v = pts - self.c
        return self.c + v * self.factor((v * v).sum(axis=1))[:, None]

    def r_max(self):
        return domain_radius(self.cx, self.cy, self.width, self.height, self.circle)

    def distort(self, pts):
        """Undistorted pixels (N, 2) to distorted ones (the inverse, by bisection on [0, r1]);
        NaN where the undistorted radius is beyond what the image reaches."""
        pts = np.asarray(pts, dtype=np.float64)
        v = pts - self.c
        ru = np.hypot(v[:, 0], v[:, 1])
        lo, hi = np.zeros_like(ru), np.full_like(ru, self.r_max())
        for _ in range(80):
            mid = 0.5 * (lo + hi)
            below = self.radial(mid) < ru
            lo, hi = np.where(below, mid, lo), np.where(below, hi, mid)
        rd = 0.5 * (lo + hi)
        rd = np.where(ru <= self.radial(self.r_max()) * (1 + 1e-12), rd, np.nan)
        scale = np.where(ru > 0, rd / np.where(ru > 0, ru, 1), 1.0)
        return self.c + v * scale[:, None]

    def authors_scale(self):
        """The README's `authors` framing, the authors' program's rule: for division the middle
        of the top edge (a row above the first, y = -1) and of the bottom row, for polynomial of
        the left column and of the right edge (a column beyond the last, x = W), the smaller of
        their corrected radii over one distance, the centre's from the bottom row (division) or
        from the left column (polynomial). Over an image circle, or where that distance is zero:
        each edge's middle (of the first and last rows or columns) pulled onto the circle,
        towards its centre, over its own radius."""
        w, h = self.width - 1, self.height - 1
        base = h - self.cy if self.kind == "division" else self.cx
        if self.circle is None and base > 0:
            ends = [(self.cx, -1.0), (self.cx, h)] if self.kind == "division" else [(w + 1.0, self.cy), (0.0, self.cy)]
            return min(np.linalg.norm(self.undistort(np.array([e]))[0] - self.c) / base for e in ends)
        ends = [(self.cx, 0.0), (self.cx, h)] if self.kind == "division" else [(0.0, self.cy), (w, self.cy)]
        s = []
        for e in ends:
            e = np.array([e])
            if self.circle is not None and not self.inside(e)[0]:
                # Outside the image circle: pulled onto it, towards its centre (README).
                x, y, r = self.circle
                d = e[0] - [x, y]
                e = np.array([[x, y] + d * (r / np.linalg.norm(d))])
            r = np.linalg.norm(e[0] - self.c)
            if r > 0:
                s.append(np.linalg.norm(self.undistort(e)[0] - self.c) / r)
        return min(s)


def corner_distance(cx, cy, width, height):
    w, h = width - 1, height - 1
    return math.hypot(max(abs(cx), abs(w - cx)), max(abs(cy), abs(h - cy)))


def domain_radius(cx, cy, width, height, circle):
    corner = corner_distance(cx, cy, width, height)
    if circle is None:
        return corner
    x, y, r = circle
    return min(corner, math.hypot(cx - x, cy - y) + r)


def grid(width, height, nx=61, ny=41):
    """The 61 x 41 grid over the pixel centres that the exports' stated residuals use."""
    xs = np.linspace(0, width - 1, nx)
    ys = np.linspace(0, height - 1, ny)
    X, Y = np.meshgrid(xs, ys)
    return np.stack([X.ravel(), Y.ravel()], axis=1)


def random_points(width, height, n=2000, seed=1):
    rng = np.random.default_rng(seed)
    return np.stack([rng.uniform(0, width - 1, n), rng.uniform(0, height - 1, n)], axis=1)


def err(a, b):
    """Largest and RMS distance between point sets, over the rows where both are finite."""
    d = np.linalg.norm(np.asarray(a) - np.asarray(b), axis=1)
    ok = np.isfinite(d)
    d = d[ok]
    return float(d.max()), float(np.sqrt((d * d).mean())), int((~ok).sum())
