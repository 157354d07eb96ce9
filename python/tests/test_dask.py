"""The Dask recipe, python/examples/dask_batch.py (issue 21, item 3), on a LocalCluster of two
worker processes: every image once, the CLI's pixels and its model files byte for byte,
failures reported per image, one Corrector per worker, no temporary file left, the CLI's exit
statuses. Skipped without dask.distributed, except where CI is set: there it fails."""

import importlib.util
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import straighten
from helpers import EXAMPLE, ROOT, cli_path, variants, write_png

try:
    from dask.distributed import Client, LocalCluster
except ImportError as e:
    if os.environ.get("CI"):
        pytest.fail(f"CI is set but dask.distributed cannot be imported ({e}): pip install \"dask[distributed]==2026.11.0\"", pytrace=False)
    pytest.skip(f"dask.distributed is not installed ({e}): pip install \"dask[distributed]\"", allow_module_level=True)

RECIPE = ROOT / "python" / "examples" / "dask_batch.py"
#: The inputs of the batch, in the CLI's order (sorted, subfolders in place): three images that
#: correct (8-bit RGB, 16-bit grey, 8-bit RGBA in a subfolder), one without lines, one that is
#: not an image at all.
INPUTS = ["in/bad.png", "in/blank.png", "in/building.png", "in/grey16.png", "in/sub/rgba8.png"]
GOOD = ["in/building.png", "in/grey16.png", "in/sub/rgba8.png"]


@pytest.fixture(scope="module")
def batch():
    """The recipe, imported from its path (it is an example, not part of the package)."""
    spec = importlib.util.spec_from_file_location("dask_batch", RECIPE)
    module = importlib.util.module_from_spec(spec)
    sys.modules["dask_batch"] = module
    spec.loader.exec_module(module)
    yield module
    import cloudpickle

    if module.__name__ in cloudpickle.list_registry_pickle_by_value():
        cloudpickle.unregister_pickle_by_value(module)
    sys.modules.pop("dask_batch", None)


@pytest.fixture(scope="module")
def work(tmp_path_factory, corrector):
    """A folder `in` of the five inputs and the CLI's `correct -r --json -o out in` of it, run
    there and renamed to `cli`, so that the recipe, run there into `out`, must write the same
    names and the same JSON (whose "outputs" name `out/...`). Returns (folder, JSON lines)."""
    d = tmp_path_factory.mktemp("dask")
    (d / "in" / "sub").mkdir(parents=True)
    shutil.copy(EXAMPLE, d / "in" / "building.png")
    arrays = variants()
    write_png(d / "in" / "grey16.png", arrays["grey16"])
    write_png(d / "in" / "sub" / "rgba8.png", arrays["rgba8"])
    write_png(d / "in" / "blank.png", np.full((48, 64), 128, np.uint8))
    (d / "in" / "bad.png").write_text("not a PNG\n")
    r = subprocess.run([str(cli_path()), "-q", "correct", "-r", "--json", "-o", "out", "in"], cwd=d, capture_output=True, text=True)
    assert r.returncode == 1, r.stderr
    lines = r.stdout.splitlines()
    assert [json.loads(l)["input"] for l in lines] == INPUTS
    assert [l for l in lines if '"failed":true' in l] == [lines[0], lines[1]], lines
    (d / "out").rename(d / "cli")
    (d / "good").mkdir()
    shutil.copy(EXAMPLE, d / "good" / "building.png")
    return d, lines


@pytest.fixture(scope="module")
def client():
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=":0") as cluster, Client(cluster) as c:
        yield c


def files_under(d):
    return sorted(str(p.relative_to(d)) for p in Path(d).rglob("*") if p.is_file())


def no_temporaries(d):
    return [p for p in Path(d).rglob("*") if p.name.startswith(".straighten")]


def test_the_png_encoder_is_lossless_for_every_layout(batch, tmp_path):
    for name, a in variants().items():
        p = tmp_path / f"{name}.png"
        p.write_bytes(batch.encode_png(a))
        back = straighten.read_image(p)
        assert back.dtype == a.dtype and back.shape == a.shape and np.array_equal(back, a), name
    f = np.linspace(0, 1, 4 * 5 * 3, dtype=np.float32).reshape(4, 5, 3)
    p.write_bytes(batch.encode_png(f))
    assert np.array_equal(straighten.read_image(p), np.floor(f.astype(np.float64) * 65535 + 0.5).astype(np.uint16))


def test_a_folder_on_two_workers_gives_the_cli_outputs(batch, work, client, monkeypatch):
    d, cli_lines = work
    monkeypatch.chdir(d)
    tasks = lambda: sum(s["tasks"] for s in batch.stats(client).values())
    tasks_before = tasks()
    records = batch.correct_folder(client, "in", "out", recursive=True)

    # Every image once: one record each, in input order, and as many tasks run as images.
    assert [r["input"] for r in records] == INPUTS
    stats = batch.stats(client)
    assert len(stats) == 2 and tasks() - tasks_before == len(INPUTS), stats
    # One Corrector per worker: each worker that ran a task made exactly one, and every task of
    # a worker process used that one.
    for address, s in stats.items():
        assert s["correctors_built"] == (1 if s["tasks"] else 0), (address, s)
    by_pid = {}
    for r in records:
        by_pid.setdefault(r["pid"], set()).add(r["corrector"])
    assert all(len(ids) == 1 for ids in by_pid.values()), by_pid
    assert {r["pid"] for r in records} <= {s["pid"] for s in stats.values()}

    # The results: the CLI's --json line of each input (estimate, outputs; the failures' reasons).
    assert [batch._json_line(r) for r in records] == cli_lines
    status = {r["input"]: (r["status"], r.get("error")) for r in records}
    assert status == {
        "in/bad.png": ("failed", "DecodeError"),
        "in/blank.png": ("failed", "NoLinesFound"),
        **{name: ("done", None) for name in GOOD},
    }

    # The same files as the CLI (nothing for a failed input, no temporary file); the model files
    # byte for byte; the corrected images pixel for pixel (dtype, shape and every value).
    assert files_under(d / "out") == files_under(d / "cli") and len(files_under(d / "cli")) == 2 * len(GOOD)
    assert no_temporaries(d) == []
    for name in files_under(d / "cli"):
        mine, cli = d / "out" / name, d / "cli" / name
        if name.endswith(".json"):
            assert mine.read_bytes() == cli.read_bytes(), name
        else:
            a, b = straighten.read_image(mine), straighten.read_image(cli)
            assert a.dtype == b.dtype and a.shape == b.shape, name
            assert np.array_equal(a, b), f"{name}: {np.count_nonzero(a != b)} values differ"

    # Run again: without --force every done image fails on its existing output (and nothing is
    # replaced); with skip_existing they are skipped without a task. The same Corrector serves.
    before = {n: (d / "out" / n).stat().st_mtime_ns for n in files_under(d / "out")}
    # What a worker killed while writing leaves: its temporary file, removed by the next run
    # once no writer holds its lock and it is older than a minute.
    stale = d / "out" / "sub" / ".straighten-dask-4242-0123456789ab.tmp"
    stale.write_bytes(b"half a PNG")
    os.utime(stale, (1e9, 1e9))
    again = batch.correct_folder(client, "in", "out", recursive=True)
    assert not stale.exists()
    for r in again:
        if r["input"] in GOOD:
            assert r["status"] == "failed" and r["error"] == "Exists" and r["reason"].endswith(" exists (use --force to overwrite, --skip-existing to skip)"), r
    skipped = batch.correct_folder(client, "in", "out", recursive=True, skip_existing=True)
    assert [r["status"] for r in skipped] == ["failed", "failed", "skipped", "skipped", "skipped"]
    assert skipped[2]["reason"] == "out/building.json exists"
    assert {n: (d / "out" / n).stat().st_mtime_ns for n in files_under(d / "out")} == before
    # Tasks: the five again (the failed two, the three that exist), then only the failed two.
    assert tasks() - tasks_before == 2 * len(INPUTS) + 2
    stats = batch.stats(client)
    assert all(s["correctors_built"] <= 1 for s in stats.values()), stats
    assert no_temporaries(d) == []


def test_the_command_line_exits_1_on_a_failure_and_0_when_all_are_done(batch, work, client):
    d, _ = work
    run = lambda *args: subprocess.run([sys.executable, str(RECIPE), *args], cwd=d, capture_output=True, text=True, timeout=300)
    r = run("-r", "in", "-o", "cmd", "--workers", "2")
    assert r.returncode == 1, r.stderr
    err = r.stderr.splitlines()
    assert "dask_batch.py: in/bad.png: not a PNG file (its content is not an image this program can read)" in err
    assert "dask_batch.py: in/blank.png: no edges found" in err
    assert err[-1] == "dask_batch.py: 3 corrected, 2 failed", err
    assert files_under(d / "cmd") == files_under(d / "cli")

    r = run("good", "-o", "cmd-good", "--workers", "2", "-q")
    # The recipe's own lines: on a busy machine a LocalCluster worker may log (from its own
    # process) a heartbeat that met the scheduler already closing, while the cluster shuts down.
    recipe = [l for l in r.stderr.splitlines() if l.startswith("dask_batch.py:")]
    assert r.returncode == 0 and recipe == ["dask_batch.py: 1 corrected"], r.stderr
    assert files_under(d / "cmd-good") == ["building.json", "building_corrected.png"]

    # The same on a running cluster (here the test's), as on Slurm or Kubernetes.
    r = run("good", "-o", "cmd-sched", "--scheduler", client.scheduler.address, "--json", "-q")
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout)["outputs"] == ["cmd-sched/building_corrected.png", "cmd-sched/building.json"]
    assert np.array_equal(straighten.read_image(d / "cmd-sched" / "building_corrected.png"), straighten.read_image(d / "cmd-good" / "building_corrected.png"))
    assert all(s["correctors_built"] <= 1 for s in batch.stats(client).values())
    assert no_temporaries(d) == []

    # A usage error: exit 2, nothing done.
    r = run("in", "-o", "cmd-bad", "--output-size", "12")
    assert r.returncode == 2 and not (d / "cmd-bad").exists(), r.stderr
