"""Helpers of the tests: the CLI built from the same tree, a PNG writer.

The CLI is `target/release/straighten` at the repository root (build it with
`cargo build --release`), or the binary named by STRAIGHTEN_BIN. The GPU tests run on whatever
adapter wgpu finds (lavapipe in CI); without one they are skipped, unless
STRAIGHTEN_REQUIRE_GPU=1, in which case a missing adapter fails them (as the Rust suite).
"""

import os
import struct
import subprocess
import zlib
from pathlib import Path

import numpy as np
import pytest

import straighten

ROOT = Path(__file__).resolve().parents[2]
EXAMPLE = ROOT / "examples" / "building.png"


def device_corrector(**choices):
    """A Corrector with a stage on the GPU (`remap="gpu"`, ...), which needs an adapter even
    where `auto` runs without a device: skipped without one, unless STRAIGHTEN_REQUIRE_GPU=1."""
    try:
        return straighten.Corrector(**choices)
    except straighten.NoAdapter as e:
        if os.environ.get("STRAIGHTEN_REQUIRE_GPU") == "1":
            pytest.fail(f"STRAIGHTEN_REQUIRE_GPU=1 but no adapter: {e}")
        pytest.skip(f"no GPU adapter ({e})")


def cli_path() -> Path:
    p = Path(os.environ.get("STRAIGHTEN_BIN", ROOT / "target" / "release" / "straighten"))
    if not p.is_file():
        pytest.fail(f"the CLI {p} is missing: run `cargo build --release` at the repository root (or set STRAIGHTEN_BIN)")
    return p


def run_cli(*args, check=True):
    """Run the CLI; returns the completed process (stdout as text). Its `--backend auto` and the
    package's `backend="auto"` are one choice (the library's `Corrector::with_choices`), so both
    run on the same adapter, or both without one (tested in test_errors.py)."""
    r = subprocess.run([str(cli_path()), "-q", *map(str, args)], capture_output=True, text=True)
    if check and r.returncode != 0:
        raise AssertionError(f"straighten {' '.join(map(str, args))} exited {r.returncode}: {r.stderr}")
    return r


def write_png(path, a):
    """A minimal PNG encoder (no filtering), independent of the library: uint8 or uint16,
    H x W (grey), H x W x 2 (grey and alpha), x 3 (RGB) or x 4 (RGBA)."""
    a = np.asarray(a)
    if a.ndim == 2:
        a = a[:, :, None]
    h, w, c = a.shape
    colour = {1: 0, 2: 4, 3: 2, 4: 6}[c]
    depth = {np.dtype(np.uint8): 8, np.dtype(np.uint16): 16}[a.dtype]
    rows = a.astype(">u2" if depth == 16 else np.uint8).reshape(h, -1).view(np.uint8).reshape(h, -1)
    raw = b"".join(b"\x00" + r.tobytes() for r in rows)

    def chunk(kind, data):
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data) & 0xFFFFFFFF)

    ihdr = struct.pack(">IIBBBBB", w, h, depth, colour, 0, 0, 0)
    Path(path).write_bytes(b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr) + chunk(b"IDAT", zlib.compress(raw, 6)) + chunk(b"IEND", b""))


def variants():
    """Arrays of every layout from the example, with 16-bit images using their low bits."""
    rgb8 = straighten.read_image(EXAMPLE)
    h, w = rgb8.shape[:2]
    y, x = np.mgrid[0:h, 0:w]
    alpha8 = ((x * 255) // (w - 1)).astype(np.uint8)
    low = ((x * 7 + y * 13) % 256).astype(np.uint16)
    rgb16 = rgb8.astype(np.uint16) * 256 + low[:, :, None]
    alpha16 = (x * 65535 // (w - 1)).astype(np.uint16)
    grey8 = rgb8[..., 1].copy()
    grey16 = rgb16[..., 1].copy()
    return {
        "grey8": grey8,
        "greyalpha8": np.dstack([grey8, alpha8]),
        "rgb8": rgb8,
        "rgba8": np.dstack([rgb8, alpha8]),
        "grey16": grey16,
        "greyalpha16": np.dstack([grey16, alpha16]),
        "rgb16": rgb16,
        "rgba16": np.dstack([rgb16, alpha16]),
    }
