#!/usr/bin/env python3
"""Scores straighten's single-image models of real photographs against the multi-view truth.

A model directory holds one file per view, named after the view's file stem (`left01.json` for
`left01.jpg`), in a folder per camera (`DIR/<camera>/<stem>.json`) or directly in DIR; a joint
model of a camera (one for all its views) is `DIR/joint/<camera>.json`. A file is straighten's
`estimate --json` line (or a bare {"type","k1","k2","cx","cy"} model), or
{"failed":true,"reason":...}: the view was refused. A view without a file is "missing".

Figures of a view (E the estimate's map, T the truth's, both from a distorted pixel to its
undistorted pixel; everything in px):

- board_rms, board_max: |s E + t - T| over the board area (grid points every 4 px inside the
  convex hull of all the camera's board corners), s and t (scale, shift) fitted there by least
  squares: what remains after the reframing that any correction is free to choose;
- disc_rms, disc_max: the same (same s, t) over the disc of grid points no farther from the true
  principal point than the farthest board corner;
- edge_err: |s E + t - T| at the board corner (of all views) farthest from E's centre, beside
  edge_px, the estimate's own one-sigma figure (taken at the image corner, so larger); the view is
  within 3 sigma when edge_err <= 3 edge_px;
- sigma_board: the estimate's one-sigma error of that same corrected position, after the same
  alignment over the board area, propagated from the covariance of (k1, k2, cx, cy) in
  straighten's JSON (`uncertainty.covariance`); within_3sigma_board when edge_err <= 3 of it;
- centre_err: |c_E - c_T|, c_T the principal point, beside the estimate's centre_px (within 3
  sigma when centre_err <= 3 centre_px);
- straight_est, straight_truth, straight_identity: RMS distance of this view's corners,
  corrected, to the total-least-squares lines of their pattern rows and columns, for E, for the
  truth (the floor: corner noise, a board not flat) and for no correction; each map first scaled
  and shifted onto the truth (its s, t) so all three are in the truth's pixels;
- strength_est, strength_truth: the relative radial correction |M(x) - c|/|x - c| - 1 of each
  map at x the board corner farthest from the true principal point, c the map's own centre.

A camera's summary: views estimated, refused (and missing); median and max of board_rms and of
board_max; median disc figures; median centre_err; the estimated views within 3 sigma (edge
and centre, and at the board by sigma_board); Spearman's rank correlation of edge_px with
edge_err, of sigma_board with edge_err and of centre_px with centre_err;
views wildly wrong (board_rms > 5 px). With --against DIR2, the views where the first directory's
board_rms is lower (better) and where the second's is.

    /tmp/realcam-venv/bin/python tests/realcam/score.py /tmp/realcam-base [--against DIR2] [--json F] [--csv F]
"""

import argparse
import csv
import json
import math
import sys
from pathlib import Path

import numpy as np
from scipy.stats import spearmanr

from field import TRUTH_JSON, Camera, ModelMap, align, straightness

WILD_PX = 5.0  # a view whose board_rms exceeds this is wildly wrong


def load_truth(path=TRUTH_JSON, only=None):
    """{name: Camera} from truth.json, optionally only the cameras named in `only`."""
    entries = json.loads(Path(path).read_text())["cameras"]
    return {n: Camera.from_truth(n, e) for n, e in entries.items() if only is None or n in only}


def read_model(path):
    """(status, object) of a model file: "estimated" with its JSON, "refused" with its reason,
    or "missing" (no file, or straighten's {"skipped":true} line)."""
    if not path.exists():
        return "missing", None
    obj = json.loads(path.read_text())
    if obj.get("skipped"):
        return "missing", None
    if obj.get("failed"):
        return "refused", obj.get("reason", "")
    return "estimated", obj


def model_file(directory, camera, view):
    """DIR/<camera>/<stem>.json, else DIR/<stem>.json."""
    stem = Path(view).stem + ".json"
    nested = Path(directory) / camera / stem
    return nested if nested.exists() else Path(directory) / stem


def strength(field, centre, x):
    """The relative radial correction |M(x) - c|/|x - c| - 1 of a map M with centre c at x."""
    return float(np.linalg.norm(field.undistort(x[None])[0] - centre) / np.linalg.norm(x - centre) - 1.0)


def board_sigma(cam, est, cov, far, s):
    """The standard error of the estimate's corrected position at the board corner `far`, after
    the best scale and shift over the board area (as `edge_err` is measured there), from the
    covariance of the model's (k1, k2, cx, cy) that straighten's JSON gives: each variable's
    perturbation of the field over the board area, less the scale and shift that explain it,
    propagated at `far` (times the alignment's scale s). None without a covariance."""
    cov = np.asarray(cov, dtype=np.float64) if cov is not None else None
    if cov is None or cov.shape != (4, 4) or not np.all(np.isfinite(cov)):
        return None
    theta = np.array([est.k1, est.k2, est.c[0], est.c[1]])
    pts = np.vstack([cam.board, far[None]])
    base = est.undistort(pts)
    aligned = []
    for a in range(4):
        h = 1e-3 * math.sqrt(cov[a, a]) if cov[a, a] > 0 else 0.0
        if h == 0.0:
            aligned.append(np.zeros(2))
            continue
        plus, minus = theta.copy(), theta.copy()
        plus[a] += h
        minus[a] -= h
        d = (ModelMap(est.kind, *plus).undistort(pts) - ModelMap(est.kind, *minus).undistort(pts)) / (2 * h)
        # The scale and shift explaining d over the board area: d ~ s' base + t'.
        s_a, t_a, _ = align(base[:-1], d[:-1])
        aligned.append(d[-1] - (s_a * base[-1] + t_a))
    A = np.array(aligned)
    var = float(np.einsum("ab,ai,bi->", cov, A, A))
    return abs(s) * math.sqrt(max(var, 0.0)) if math.isfinite(var) else None


def score_model(cam, obj, views):
    """The figures of one model (an estimate's JSON object, or a ModelMap) against the camera's
    truth; the straightness figures are the median over `views` (those with a board)."""
    est = obj if isinstance(obj, ModelMap) else ModelMap.from_json(obj)
    unc = {} if isinstance(obj, ModelMap) else (obj.get("uncertainty") or {})
    f = cam.field_error(est)
    s, t = f["s"], f["t"]
    far = cam.corners[int(np.argmax(np.linalg.norm(cam.corners - est.centre, axis=1)))]
    with np.errstate(invalid="ignore"):
        edge_err = float(np.linalg.norm(s * est.undistort(far[None])[0] + t - cam.truth.undistort(far[None])[0]))
    if not math.isfinite(edge_err):
        edge_err = math.inf
    edge_px, centre_px = unc.get("edge_px"), unc.get("centre_px")
    sigma_board = board_sigma(cam, est, unc.get("covariance"), far, s) if math.isfinite(edge_err) else None
    centre_err = float(np.linalg.norm(est.centre - cam.truth.centre))
    identity = ModelMap.identity(cam.truth.centre)
    s_id, t_id, _ = align(identity.undistort(cam.board), cam.T_board)
    straight = {"est": [], "truth": [], "identity": []}
    for v in views:
        c = cam.views[v]
        if c is None:
            continue
        with np.errstate(invalid="ignore"):
            straight["est"].append(straightness(s * est.undistort(c) + t, cam.pattern))
        straight["truth"].append(straightness(cam.truth.undistort(c), cam.pattern))
        straight["identity"].append(straightness(s_id * c + t_id, cam.pattern))
    med = {k: (float(np.median(v)) if v else None) for k, v in straight.items()}
    return {
        **est.json(),
        "s": s,
        **{k: f[k] for k in ("board_rms", "board_max", "disc_rms", "disc_max")},
        "edge_err": edge_err,
        "edge_px": edge_px,
        "within_3sigma": None if edge_px is None else bool(edge_err <= 3 * edge_px),
        "sigma_board": sigma_board,
        "within_3sigma_board": None if sigma_board is None else bool(edge_err <= 3 * sigma_board),
        "centre_err": centre_err,
        "centre_px": centre_px,
        "centre_within_3sigma": None if centre_px is None else bool(centre_err <= 3 * centre_px),
        "straight_est": med["est"],
        "straight_truth": med["truth"],
        "straight_identity": med["identity"],
        "strength_est": strength(est, est.centre, cam.far_corner),
        "strength_truth": strength(cam.truth, cam.truth.centre, cam.far_corner),
    }


def score_dir(cams, directory):
    """(per-view records, joint records) of a model directory."""
    records, joint = [], []
    for name, cam in cams.items():
        for view in cam.views:
            status, obj = read_model(model_file(directory, name, view))
            rec = {"camera": name, "view": view, "status": status}
            if status == "refused":
                rec["reason"] = obj
            elif status == "estimated":
                rec.update(score_model(cam, obj, [view]))
            records.append(rec)
        status, obj = read_model(Path(directory) / "joint" / f"{name}.json")
        if status != "missing":
            rec = {"camera": name, "view": "(joint)", "status": status}
            if status == "refused":
                rec["reason"] = obj
            else:
                rec.update(score_model(cam, obj, list(cam.views)))
            joint.append(rec)
    return records, joint


def median(values):
    v = [x for x in values if x is not None]
    return float(np.median(v)) if v else None


def spearman(a, b):
    pairs = [(x, y) for x, y in zip(a, b) if x is not None and y is not None and math.isfinite(x) and math.isfinite(y)]
    if len(pairs) < 3 or len({p[0] for p in pairs}) < 2 or len({p[1] for p in pairs}) < 2:
        return None
    return float(spearmanr(*zip(*pairs)).statistic)


def summarise(records):
    """The summary figures of a set of per-view records (see the module's doc)."""
    est = [r for r in records if r["status"] == "estimated"]
    col = lambda k: [r[k] for r in est]
    sig = [r["within_3sigma"] for r in est if r["within_3sigma"] is not None]
    sig_c = [r["centre_within_3sigma"] for r in est if r["centre_within_3sigma"] is not None]
    sig_b = [r.get("within_3sigma_board") for r in est if r.get("within_3sigma_board") is not None]
    return {
        "views": len(records),
        "estimated": len(est),
        "refused": sum(r["status"] == "refused" for r in records),
        "missing": sum(r["status"] == "missing" for r in records),
        "board_rms_median": median(col("board_rms")),
        "board_rms_max": max(col("board_rms"), default=None),
        "board_max_median": median(col("board_max")),
        "board_max_max": max(col("board_max"), default=None),
        "disc_rms_median": median(col("disc_rms")),
        "disc_max_median": median(col("disc_max")),
        "centre_err_median": median(col("centre_err")),
        "within_3sigma": f"{sum(sig)}/{len(sig)}",
        "within_3sigma_fraction": sum(sig) / len(sig) if sig else None,
        "centre_within_3sigma": f"{sum(sig_c)}/{len(sig_c)}",
        "spearman_edge": spearman(col("edge_px"), col("edge_err")),
        "within_3sigma_board": f"{sum(sig_b)}/{len(sig_b)}",
        "spearman_board": spearman([r.get("sigma_board") for r in est], col("edge_err")),
        "spearman_centre": spearman(col("centre_px"), col("centre_err")),
        "wild": sum(r["board_rms"] > WILD_PX for r in est),
        "straight_est_median": median(col("straight_est")),
        "straight_truth_median": median(col("straight_truth")),
        "straight_identity_median": median(col("straight_identity")),
        "strength_est_median": median(col("strength_est")),
        "strength_truth": median(col("strength_truth")),
    }


def compare(records, others):
    """Views where the first set's board_rms is lower, where the second's is, and where only one
    estimated, per camera and over all."""
    other = {(r["camera"], r["view"]): r for r in others}
    zero = {"first_better": 0, "second_better": 0, "tied": 0, "first_only": 0, "second_only": 0}
    out = {key: dict(zero) for key in [*dict.fromkeys(r["camera"] for r in records), "all"]}
    for r in records:
        o = other.get((r["camera"], r["view"]))
        if o is None:
            continue
        for key in (r["camera"], "all"):
            c = out[key]
            a, b = r["status"] == "estimated", o["status"] == "estimated"
            if a and b:
                d = r["board_rms"] - o["board_rms"]
                c["first_better" if d < 0 else "second_better" if d > 0 else "tied"] += 1
            elif a or b:
                c["first_only" if a else "second_only"] += 1
    return out


def fmt(v, spec=".2f"):
    if v is None:
        return "-"
    if isinstance(v, float) and not math.isfinite(v):
        return "inf"
    return format(v, spec) if isinstance(v, float) else str(v)


def table(rows, columns):
    """A text table: columns are (header, key or function of the row, format spec)."""
    cell = lambda r, k, spec: k(r) if callable(k) else fmt(r.get(k), spec)
    cells = [[h for h, _, _ in columns]] + [[cell(r, k, spec) for _, k, spec in columns] for r in rows]
    widths = [max(len(row[i]) for row in cells) for i in range(len(columns))]
    lines = ["  ".join(c.rjust(w) if i else c.ljust(w) for i, (c, w) in enumerate(zip(row, widths))) for row in cells]
    return "\n".join([lines[0], "-" * len(lines[0]), *lines[1:]])


VIEW_COLUMNS = [
    ("camera", "camera", ""),
    ("view", "view", ""),
    ("status", "status", ""),
    ("board rms", "board_rms", ".3f"),
    ("board max", "board_max", ".2f"),
    ("disc rms", "disc_rms", ".3f"),
    ("disc max", "disc_max", ".2f"),
    ("edge err", "edge_err", ".2f"),
    ("edge_px", "edge_px", ".2f"),
    ("σ board", "sigma_board", ".2f"),
    ("centre err", "centre_err", ".1f"),
    ("centre_px", "centre_px", ".1f"),
    (
        "3σ edge/centre",
        lambda r: "/".join({True: "in", False: "out", None: "-"}[r.get(k)] for k in ("within_3sigma", "centre_within_3sigma")),
        "",
    ),
    ("straight E", "straight_est", ".3f"),
    ("truth", "straight_truth", ".3f"),
    ("none", "straight_identity", ".2f"),
    ("strength E", "strength_est", ".3f"),
    ("truth", "strength_truth", ".3f"),
]
SUMMARY_COLUMNS = [
    ("camera", "camera", ""),
    ("views", "views", ""),
    ("est", "estimated", ""),
    ("refused", "refused", ""),
    ("missing", "missing", ""),
    ("board rms med", "board_rms_median", ".3f"),
    ("max", "board_rms_max", ".2f"),
    ("board max med", "board_max_median", ".2f"),
    ("max", "board_max_max", ".2f"),
    ("disc rms med", "disc_rms_median", ".3f"),
    ("centre err med", "centre_err_median", ".1f"),
    ("edge in 3σ", "within_3sigma", ""),
    ("centre in 3σ", "centre_within_3sigma", ""),
    ("ρ edge", "spearman_edge", ".2f"),
    ("board in 3σ", "within_3sigma_board", ""),
    ("ρ board", "spearman_board", ".2f"),
    ("ρ centre", "spearman_centre", ".2f"),
    (">5px", "wild", ""),
    (
        "straight E/truth/none",
        lambda r: "/".join(fmt(r[k]) for k in ("straight_est_median", "straight_truth_median", "straight_identity_median")),
        "",
    ),
]


def summary_rows(records):
    rows = []
    for cam in dict.fromkeys(r["camera"] for r in records):
        rows.append({"camera": cam, **summarise([r for r in records if r["camera"] == cam])})
    rows.append({"camera": "all", **summarise(records)})
    return rows


def report(directory, cams, against=None):
    """Scores of a directory (and the comparison with `against`): a dict, as --json writes it."""
    records, joint = score_dir(cams, directory)
    out = {"models": str(directory), "views": records, "joint": joint, "summary": summary_rows(records)}
    if against is not None:
        other, _ = score_dir(cams, against)
        out["against"] = {"models": str(against), "summary": summary_rows(other), "comparison": compare(records, other)}
    return out


def print_report(out):
    print(f"models: {out['models']}  (px; board/disc: |sE+t-T| after the best scale and shift; see score.py)\n")
    print(table(out["views"], VIEW_COLUMNS))
    failing = [r for r in out["views"] if r["status"] != "estimated" or r["board_rms"] > WILD_PX]
    if failing:
        print("\nfailing views:")
        for r in failing:
            why = r.get("reason") or ("no model file" if r["status"] == "missing" else f"board RMS {fmt(r['board_rms'], '.1f')} px")
            print(f"  {r['camera']}/{r['view']}: {r['status']}: {why}")
    print("\nper camera:")
    print(table(out["summary"], SUMMARY_COLUMNS))
    if out["joint"]:
        print("\njoint models (one per camera, against the whole board area; straightness: median over the views):")
        print(table(out["joint"], [c for c in VIEW_COLUMNS if c[1] != "view"]))
    if "against" in out:
        a = out["against"]
        print(f"\nagainst {a['models']}:")
        print(table(a["summary"], SUMMARY_COLUMNS))
        print("\nlower board RMS (first = this directory, second = the other):")
        print(
            table(
                [{"camera": k, **v} for k, v in a["comparison"].items()],
                [
                    ("camera", "camera", ""),
                    ("first better", "first_better", ""),
                    ("second better", "second_better", ""),
                    ("tied", "tied", ""),
                    ("first only", "first_only", ""),
                    ("second only", "second_only", ""),
                ],
            )
        )


def finite(obj):
    """Infinities and NaNs as null, for strict JSON."""
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    if isinstance(obj, dict):
        return {k: finite(v) for k, v in obj.items()}
    if isinstance(obj, list):
        return [finite(v) for v in obj]
    return obj


def write_csv(path, out):
    rows = out["views"] + out["joint"]
    keys = list(dict.fromkeys(k for r in rows for k in r))
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=keys)
        w.writeheader()
        w.writerows(rows)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("models", help="directory of model JSON files (DIR/<camera>/<stem>.json or DIR/<stem>.json)")
    parser.add_argument("--against", help="a second model directory to compare with (e.g. the authors' program's)")
    parser.add_argument("--truth", default=str(TRUTH_JSON), help="truth file (default: %(default)s)")
    parser.add_argument("--cameras", help="comma-separated cameras to score (default: all of the truth)")
    parser.add_argument("--json", help="write the scores as JSON here")
    parser.add_argument("--csv", help="write the per-view scores as CSV here")
    args = parser.parse_args(argv)
    cams = load_truth(args.truth, args.cameras.split(",") if args.cameras else None)
    if not cams:
        sys.exit("score.py: no camera to score")
    out = report(args.models, cams, args.against)
    print_report(out)
    if args.json:
        Path(args.json).write_text(json.dumps(finite(out), indent=1) + "\n")
    if args.csv:
        write_csv(args.csv, out)
    return out


if __name__ == "__main__":
    main()
