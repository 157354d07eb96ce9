"""Fuzz the Python entry points (issue 20): random models, arrays, parameters and paths through
`Model`, `Corrector.estimate`, `Corrector.correct`, `read_image` and `Model.load` for a given time.
Every call must return or raise a `straighten.Error` (no other exception, no abort, no hang); run
under `ulimit -v` to bound memory. Not part of the pytest suite (it runs for minutes):

    python python/tests/fuzz.py --seconds 600 --seed 1
"""

import argparse
import math
import os
import random
import sys
import tempfile
import time

import numpy as np

import straighten

SPECIAL = [0.0, -0.0, 1.0, -1.0, 1e-300, -1e-300, 1e300, -1e300, math.inf, -math.inf, math.nan, 2.420484072367633e-06, -2.420484072367633e-06]


def number(r):
    k = r.random()
    if k < 0.3:
        return r.choice(SPECIAL)
    if k < 0.6:
        return r.uniform(-1e-5, 1e-5)
    if k < 0.8:
        return r.uniform(-2000, 2000)
    return r.choice([1, -1]) * 10 ** r.uniform(-20, 20)


def model(r):
    kind = r.choice(["division", "polynomial", "Division", "fisheye", ""])
    return straighten.Model(kind, number(r), number(r), number(r), number(r))


def array(r):
    h, w = r.choice([0, 1, 2, 7, 8, 9, 33, 64, 120]), r.choice([0, 1, 3, 8, 17, 64, 160])
    dtype = r.choice([np.uint8, np.uint16, np.float32, np.float64, np.int32, np.bool_])
    shape = r.choice([(h, w), (h, w, 1), (h, w, 2), (h, w, 3), (h, w, 4), (h, w, 5), (h,), (h, w, 3, 1)])
    a = np.random.default_rng(r.randrange(1 << 30)).integers(0, 255, size=shape).astype(dtype)
    if dtype == np.float32 and r.random() < 0.3:
        a.flat[: max(1, a.size // 7)] = r.choice([np.nan, np.inf, -1.0, 1e30])
    if r.random() < 0.2 and a.ndim >= 2:
        a = a[:, ::2]  # not contiguous
    if r.random() < 0.05:
        return np.zeros((r.choice([40000, 70000]), r.choice([40000, 3])), np.uint8)
    return a


def params(r):
    keys = ["canny_high", "canny_low", "p_min", "p_max", "max_distance", "max_angle", "max_uncertainty", "vote_weight", "no_centre_opt", "rim_margin", "bogus"]
    out = {}
    for k in r.sample(keys, r.randrange(0, 4)):
        out[k] = r.choice([number(r), "distance", "x", True, None, [1, 2]])
    return out


def path(r, tmp):
    choice = r.randrange(8)
    if choice == 0:
        return "/dev/zero"
    if choice == 1:
        return tmp
    if choice == 2:
        return os.path.join(tmp, "missing.png")
    if choice == 3:
        return os.path.join(tmp, "fifo.png")
    p = os.path.join(tmp, f"f{r.randrange(4)}.{r.choice(['png', 'json', 'jpg', 'tga'])}")
    data = bytes(r.randrange(256) for _ in range(r.randrange(0, 300)))
    if r.random() < 0.5:
        data = b"\x89PNG\r\n\x1a\n" + data
    with open(p, "wb") as f:
        f.write(data)
    return p


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--seconds", type=float, default=60)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--verbose", action="store_true", help="print the errors that have no class of their own")
    a = ap.parse_args()
    r = random.Random(a.seed)
    c = straighten.Corrector()
    tmp = tempfile.mkdtemp()
    os.mkfifo(os.path.join(tmp, "fifo.png"))
    end = time.time() + a.seconds
    calls, errors = 0, {}
    while time.time() < end:
        what = r.randrange(6)
        try:
            if what == 0:
                model(r)
            elif what == 1:
                c.estimate(array(r), **params(r))
            elif what == 2:
                kwargs = {}
                if r.random() < 0.5:
                    kwargs["output_size"] = (r.randrange(0, 70000), r.randrange(0, 70000))
                if r.random() < 0.3:
                    kwargs["framing"] = r.choice(["authors", "same", "fit", "fill", "x"])
                c.correct(array(r), model(r), **kwargs)
            elif what == 3:
                straighten.read_image(path(r, tmp))
            elif what == 4:
                straighten.Model.load(path(r, tmp))
            else:
                c.estimate(path(r, tmp))
        except straighten.Error as e:
            errors[type(e).__name__] = errors.get(type(e).__name__, 0) + 1
            if "internal error" in str(e):
                print(f"call {calls} ({what}): a panic inside straighten: {e}", file=sys.stderr)
                return 1
            if a.verbose and type(e) is straighten.Error:
                print(f"call {calls} ({what}): {e}", file=sys.stderr)
        except Exception as e:  # noqa: BLE001 - anything else is a finding
            print(f"call {calls} ({what}): {type(e).__name__}: {e}", file=sys.stderr)
            return 1
        calls += 1
    print(f"{calls} calls in {a.seconds:.0f} s, no failure; errors raised: {dict(sorted(errors.items()))}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
