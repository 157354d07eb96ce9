#!/usr/bin/env python3
"""Apply to many (issue 18, item 2): `straighten apply --model m.json` over N copies of the example,
side by side with the loop a batch user would write around OpenCV (maps built once, then
`cv2.imread`, `cv2.remap`, `cv2.imwrite` per image), interleaved repetitions, wall and CPU time.

    cargo build --release
    python3 benches/apply_vs_opencv.py [N] [REPEATS] [png|jpg]   # needs opencv-python-headless and numpy

The maps of the OpenCV loop are the model's own (`straighten export --to ffmpeg`: the source of
every output pixel to the nearest pixel, loaded as float maps), so both do the same work: decode a
PNG, bilinear remap of 1072x712 RGB, encode a PNG. With `jpg` the copies are the example as
OpenCV's JPEG (quality 92, its default 4:2:0), and both write JPEGs at quality 95 in 4:4:4 (what
straighten writes; OpenCV told so). `STRAIGHTEN_BIN` names another build.
"""

import os
import resource
import shutil
import subprocess
import sys
import tempfile
import time

import cv2
import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
BIN = os.environ.get("STRAIGHTEN_BIN", os.path.join(ROOT, "target", "release", "straighten"))
EXAMPLE = os.path.join(ROOT, "examples", "building.png")


def children_cpu():
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def own_cpu():
    r = resource.getrusage(resource.RUSAGE_SELF)
    return r.ru_utime + r.ru_stime


def main():
    n = int(sys.argv[1]) if len(sys.argv) > 1 else 16
    reps = int(sys.argv[2]) if len(sys.argv) > 2 else 3
    ext = sys.argv[3] if len(sys.argv) > 3 else "png"
    if ext not in ("png", "jpg"):
        sys.exit(f"format {ext!r}: png or jpg")
    write_params = [cv2.IMWRITE_JPEG_QUALITY, 95, cv2.IMWRITE_JPEG_SAMPLING_FACTOR, cv2.IMWRITE_JPEG_SAMPLING_FACTOR_444] if ext == "jpg" else []
    work = tempfile.mkdtemp()
    try:
        src = os.path.join(work, "in")
        os.mkdir(src)
        first = os.path.join(src, f"img000.{ext}")
        if ext == "jpg":
            cv2.imwrite(first, cv2.imread(EXAMPLE, cv2.IMREAD_COLOR), [cv2.IMWRITE_JPEG_QUALITY, 92])
        else:
            shutil.copy(EXAMPLE, first)
        for i in range(1, n):
            shutil.copy(first, os.path.join(src, f"img{i:03d}.{ext}"))
        model = os.path.join(work, "m.json")
        with open(model, "w") as f:
            subprocess.run([BIN, "estimate", "-q", "--json", EXAMPLE], stdout=f, check=True)
        subprocess.run([BIN, "export", "-q", "--to", "ffmpeg", "--framing", "same", "-o", work, model], check=True)
        xmap = cv2.imread(os.path.join(work, "m_ffmpeg_xmap.pgm"), cv2.IMREAD_UNCHANGED).astype(np.float32)
        ymap = cv2.imread(os.path.join(work, "m_ffmpeg_ymap.pgm"), cv2.IMREAD_UNCHANGED).astype(np.float32)
        print(f"{n} copies of the example as {ext.upper()}; {os.cpu_count()} cores; cv2 {cv2.__version__}, {cv2.getNumThreads()} threads")
        for r in range(1, reps + 1):
            out = os.path.join(work, "o1")
            shutil.rmtree(out, ignore_errors=True)
            c0, t0 = children_cpu(), time.perf_counter()
            subprocess.run([BIN, "apply", "-q", "--framing", "same", "--model", model, src, "-o", out], check=True)
            a_wall, a_cpu = time.perf_counter() - t0, children_cpu() - c0
            out = os.path.join(work, "o2")
            shutil.rmtree(out, ignore_errors=True)
            os.mkdir(out)
            c0, t0 = own_cpu(), time.perf_counter()
            for name in sorted(os.listdir(src)):
                img = cv2.imread(os.path.join(src, name), cv2.IMREAD_COLOR)
                fixed = cv2.remap(img, xmap, ymap, cv2.INTER_LINEAR)
                cv2.imwrite(os.path.join(out, name), fixed, write_params)
            b_wall, b_cpu = time.perf_counter() - t0, own_cpu() - c0
            print(
                f"run {r}: straighten apply {a_wall:.2f} s wall, {a_cpu:.2f} s CPU | "
                f"OpenCV loop {b_wall:.2f} s wall, {b_cpu:.2f} s CPU | "
                f"OpenCV / straighten: {b_wall / a_wall:.2f}x wall, {b_cpu / a_cpu:.2f}x CPU"
            )
    finally:
        shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    main()
