"""The encoding and writing half of dask_batch.py (the Dask recipe): the PNG encoder, the JSON
of a model file as the CLI writes it, and the commit of a task's files (each to a locked
temporary name in its folder, then renamed into place, the model file last). It runs on the
workers, where it arrives by value with the recipe's task (cloudpickle), so that a worker needs
`straighten` and dask, not these files.
"""

import fcntl
import json
import os
import secrets
import time
import zlib

import numpy as np

import straighten

#: Prefix of the temporary files; their extension (.tmp) is not an image's, so no scan takes one.
TEMP_PREFIX = ".straighten-dask-"

# --- Encoding (on the workers) ---------------------------------------------------------------


def _png_chunk(kind, data):
    return len(data).to_bytes(4, "big") + kind + data + (zlib.crc32(kind + data) & 0xFFFFFFFF).to_bytes(4, "big")


def _float_to_u16(a):
    """float32 in [0, 1] to 16 bits as the CLI stores a float image in a PNG: clamp, scale by
    65535 in single precision, round half away from zero."""
    y = np.clip(a, 0, 1).astype(np.float32) * np.float32(65535)
    f = np.floor(y)
    return np.where(y - f >= 0.5, f + 1, f).astype(np.uint16)


def encode_png(a):
    """A PNG of the array as `straighten correct` stores it: uint8 or uint16 as they are,
    float32 as 16 bits; H x W grey, x 2 grey and alpha, x 3 RGB, x 4 RGBA. Every row has the
    "up" filter; zlib level 6. Lossless: read back, it has exactly these pixels."""
    a = np.asarray(a)
    if a.dtype == np.float32:
        a = _float_to_u16(a)
    if a.ndim == 2:
        a = a[:, :, None]
    if a.ndim != 3 or a.shape[2] not in (1, 2, 3, 4) or a.dtype not in (np.uint8, np.uint16):
        raise ValueError(f"cannot store a {a.dtype} array of shape {a.shape} in a PNG")
    h, w, c = a.shape
    depth = 8 if a.dtype == np.uint8 else 16
    raw = np.ascontiguousarray(a, dtype=">u2" if depth == 16 else np.uint8).view(np.uint8).reshape(h, -1)
    rows = np.empty((h, raw.shape[1] + 1), np.uint8)
    rows[:, 0] = 2  # filter "up": each byte minus the byte above (bytes, so 16 bits alike)
    rows[0, 1:] = raw[0]
    np.subtract(raw[1:], raw[:-1], out=rows[1:, 1:])
    data = zlib.compress(rows.tobytes(), 6)
    colour = {1: 0, 2: 4, 3: 2, 4: 6}[c]
    header = w.to_bytes(4, "big") + h.to_bytes(4, "big") + bytes([depth, colour, 0, 0, 0])
    step = 1 << 20
    chunks = [_png_chunk(b"IDAT", data[i : i + step]) for i in range(0, max(len(data), 1), step)]
    return b"\x89PNG\r\n\x1a\n" + _png_chunk(b"IHDR", header) + b"".join(chunks) + _png_chunk(b"IEND", b"")


class _Number(str):
    """A JSON number kept as the text the library wrote (Rust's shortest form: `-1.5e-6`,
    which Python's float repr would write `-1.5e-06`)."""


def _json_text(v, indent=None, level=0):
    """JSON as serde_json writes it: compact, or pretty with `indent` spaces (`"k": v`)."""
    if isinstance(v, _Number):
        return str(v)
    if v is True or v is False or v is None:
        return {True: "true", False: "false", None: "null"}[v]
    if isinstance(v, str):
        return json.dumps(v, ensure_ascii=False)
    if isinstance(v, (int, float)):
        return json.dumps(v)
    if isinstance(v, dict):
        items = [(json.dumps(str(k), ensure_ascii=False), _json_text(x, indent, level + 1)) for k, x in v.items()]
        if not items:
            return "{}"
        if indent is None:
            return "{" + ",".join(f"{k}:{x}" for k, x in items) + "}"
        pad = " " * (indent * (level + 1))
        return "{\n" + ",\n".join(f"{pad}{k}: {x}" for k, x in items) + "\n" + " " * (indent * level) + "}"
    items = [_json_text(x, indent, level + 1) for x in v]
    if not items:
        return "[]"
    if indent is None:
        return "[" + ",".join(items) + "]"
    pad = " " * (indent * (level + 1))
    return "[\n" + ",\n".join(pad + x for x in items) + "\n" + " " * (indent * level) + "]"


def model_files(estimate, name, outputs):
    """(the `<stem>.json` file, the `--json` line) of `straighten correct`: the estimate's JSON
    with its "outputs", pretty-printed with a final newline, and compact."""
    summary = json.loads(estimate.to_json(input=name), parse_float=_Number, parse_int=_Number)
    summary["outputs"] = list(outputs)
    return (_json_text(summary, indent=2) + "\n").encode(), _json_text(summary)


# --- Writing (on the workers) ----------------------------------------------------------------


class Exists(Exception):
    """An output exists and --force was not given."""


def _lock(fd):
    """An exclusive lock on an open file, held until it is closed; False where it is held by
    another writer (or the file system has no locks)."""
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        return True
    except OSError:
        return False


def _write_temporary(target, data):
    """Write `data` to a new temporary file in the folder of `target` (0666 less the umask, as
    any new file), locked while it is written (see remove_stale_temporaries) and synced to
    disk; returns its path."""
    folder = os.path.dirname(target)
    os.makedirs(folder, exist_ok=True)
    tmp = os.path.join(folder, f"{TEMP_PREFIX}{os.getpid()}-{secrets.token_hex(6)}.tmp")
    fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)
    try:
        with os.fdopen(fd, "wb") as f:
            _lock(f.fileno())
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
    except BaseException:
        os.unlink(tmp)
        raise
    return tmp


def remove_stale_temporaries(folders, grace_s=60.0):
    """Remove from `folders` the temporary files of writers that are gone: a worker killed
    while writing (SIGKILL, a node lost) leaves its `.straighten-dask-*.tmp`, never a partial
    output. A file is removed when no writer holds its lock and it is older than `grace_s`
    (another run writing into the same folder keeps its own). Returns how many were removed."""
    removed = 0
    for folder in set(folders):
        try:
            names = [n for n in os.listdir(folder) if n.startswith(TEMP_PREFIX) and n.endswith(".tmp")]
        except OSError:
            continue
        for name in names:
            path = os.path.join(folder, name)
            try:
                fd = os.open(path, os.O_RDONLY)
            except OSError:
                continue
            try:
                if _lock(fd) and time.time() - os.fstat(fd).st_mtime > grace_s:
                    os.unlink(path)
                    removed += 1
            except OSError:
                pass
            finally:
                os.close(fd)
    return removed


def commit(files, shown, force=False):
    """Write every (target, bytes) to a temporary file, then rename them into place in order
    (os.replace: a reader sees the old file or the whole new one, never half). Without `force`
    an existing output is an error and nothing is replaced; if a rename fails, the outputs of
    this image already renamed are removed again: an image has all its outputs or none. No
    temporary file is left, whatever happens (but SIGKILL)."""
    staged = []
    try:
        for target, data in files:
            staged.append((_write_temporary(target, data), target))
        if not force:
            for (_, target), name in zip(staged, shown):
                if os.path.lexists(target):
                    raise Exists(f"{name} exists (use --force to overwrite, --skip-existing to skip)")
        done = []
        try:
            for tmp, target in staged:
                os.replace(tmp, target)
                done.append(target)
        except BaseException:
            if not force:
                for target in done:
                    os.unlink(target)
            raise
    finally:
        for tmp, _ in staged:
            if os.path.lexists(tmp):
                os.unlink(tmp)
