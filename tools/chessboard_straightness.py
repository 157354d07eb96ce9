#!/usr/bin/env python3
"""Straightness of a chessboard's rows and columns in an image, with OpenCV.

Finds the inner corners with cv2.findChessboardCornersSB (the largest board it can find, unless
a size is given), fits a total-least-squares line to each row and each column of corners, and prints the
RMS distance of the corners to their lines (rows, columns, both), in pixels of the image.

    pip install opencv-python-headless numpy
    python3 tools/chessboard_straightness.py IMAGE [IMAGE...] [--size COLSxROWS]

Exit status 1 when the board is not found in an image.
"""

import argparse
import sys

import cv2
import numpy as np


def line_residuals(points):
    """Distances of points (n x 2) to their total-least-squares line."""
    centred = points - points.mean(axis=0)
    # The normal is the singular vector of the smallest singular value.
    _, _, vt = np.linalg.svd(centred, full_matrices=False)
    return centred @ vt[-1]


def find_board(grey, size):
    """The inner corners as (pattern, corners): with `size`, exactly that many; otherwise the
    largest board OpenCV finds (CALIB_CB_LARGER from a 3x3 pattern; its meta array gives the
    layout)."""
    flags = cv2.CALIB_CB_EXHAUSTIVE | cv2.CALIB_CB_ACCURACY
    if size:
        found, corners = cv2.findChessboardCornersSB(grey, size, flags=flags)
        return (size, corners.reshape(-1, 2).astype(np.float64)) if found else (None, None)
    found, corners, meta = cv2.findChessboardCornersSBWithMeta(grey, (3, 3), flags=flags | cv2.CALIB_CB_LARGER)
    if not found:
        return None, None
    rows, cols = meta.shape
    return (cols, rows), corners.reshape(-1, 2).astype(np.float64)


def measure(path, size):
    image = cv2.imread(path, cv2.IMREAD_GRAYSCALE)
    if image is None:
        print(f"{path}: cannot read the image", file=sys.stderr)
        return False
    pattern, corners = find_board(image, size)
    if pattern is None:
        print(f"{path}: no chessboard found", file=sys.stderr)
        return False
    cols, rows = pattern
    grid = corners.reshape(rows, cols, 2)
    row_res = np.concatenate([line_residuals(grid[j]) for j in range(rows)])
    col_res = np.concatenate([line_residuals(grid[:, i]) for i in range(cols)])
    rms = lambda r: float(np.sqrt(np.mean(r * r)))
    both = np.concatenate([row_res, col_res])
    print(
        f"{path}: board {cols}x{rows} inner corners, RMS straightness rows {rms(row_res):.3f} px, "
        f"columns {rms(col_res):.3f} px, all {rms(both):.3f} px, max {float(np.max(np.abs(both))):.3f} px"
    )
    # On a strongly distorted board OpenCV can return a lattice that skips squares: then the
    # figures above do not measure straightness. Consecutive corners of a row or column should be
    # about equally spaced.
    steps = [np.linalg.norm(np.diff(grid[j], axis=0), axis=1) for j in range(rows)]
    steps += [np.linalg.norm(np.diff(grid[:, i], axis=0), axis=1) for i in range(cols)]
    ratio = max(float(s.max() / max(s.min(), 1e-9)) for s in steps)
    if ratio > 2.0:
        print(f"{path}: warning: irregular lattice (spacing along a row or column varies {ratio:.1f}-fold): corners were skipped")
    return True


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("images", nargs="+")
    parser.add_argument("--size", help="inner corners as COLSxROWS (default: the largest board found)")
    args = parser.parse_args()
    size = None
    if args.size:
        try:
            c, r = (int(v) for v in args.size.lower().split("x"))
            size = (c, r)
        except ValueError:
            parser.error(f"--size {args.size}: expected COLSxROWS, e.g. 9x6")
    ok = all([measure(p, size) for p in args.images])
    sys.exit(0 if ok else 1)


if __name__ == "__main__":
    main()
