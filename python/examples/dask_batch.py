"""Correct a folder of photos on a Dask cluster: one task per image, one Corrector per worker.

    python python/examples/dask_batch.py IN -o OUT [-r] [--workers 2 | --scheduler ADDRESS]

Each image is one task: the worker reads it, estimates its distortion, corrects it and writes
`<stem>_corrected.png` and `<stem>.json` under OUT, as `straighten correct -o OUT IN` names them
(the same relative folders with -r, the same `-2`, `-3`, ... on a clash, the same files skipped).
The corrected pixels are the CLI's; the PNG bytes are not (another encoder), and `<stem>.json` is
the CLI's byte for byte. Every file is written to a temporary name in its folder and renamed into
place, the model file last. An image that fails (unreadable, no lines, an unreliable estimate, an
output that exists) is reported on its own line and the others go on. Exit status, as the CLI's:
0 every input was processed, 1 at least one failed, 2 usage error (nothing done), 130 stopped.

Without --scheduler, a LocalCluster of --workers processes is started on this machine (one
thread each by default). With --scheduler, the tasks go to a running cluster (Slurm, Kubernetes:
see docs/dask.md), whose workers must have the `straighten` package and see IN and OUT at the
same paths as this machine. Needs `pip install "dask[distributed]"`.

From Python, with a Client of your own (a LocalCluster, SLURMCluster, KubeCluster):

    sys.path.insert(0, "python/examples")
    import dask_batch
    records = dask_batch.correct_folder(client, "photos", "fixed", recursive=True)

The task's code travels to the workers by value (cloudpickle), so they need `straighten` and
dask, not this file. Tested with dask[distributed] 2026.11.0 (python/tests/test_dask.py).
"""

import argparse
import itertools
import json
import os
import sys
import threading
import time
import uuid

import straighten

# The encoding and writing half of the recipe, beside this file (and sent to the workers by value
# with it, see ByValue).
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import dask_batch_files  # noqa: E402
from dask_batch_files import Exists, commit, encode_png, model_files, remove_stale_temporaries  # noqa: E402,F401

#: File extensions taken from a folder: the CLI's list (src/cli/inputs.rs).
IMAGE_EXTENSIONS = frozenset(
    "png jpg jpeg tif tiff webp bmp gif tga pnm pbm pgm ppm qoi exr hdr ico dds ff avif".split()
)
#: Suffixes of straighten's own outputs, which a folder scan passes over (`a_corrected.png` next
#: to `a.png`), as the CLI does.
OWN_SUFFIXES = ("_corrected", "_edges", "_lines", "_stmap_undistort", "_stmap_redistort")
#: The attribute of a dask Worker that holds this recipe's state (its Corrector, counters).
WORKER_ATTRIBUTE = "_straighten_dask"


# --- Inputs and output names (on the client) -------------------------------------------------


def _extension(name):
    """The lower-case extension, as Rust's Path::extension (none for `.png` alone)."""
    stem, dot, ext = name.rpartition(".")
    return ext.lower() if dot and stem else ""


def _stem(name):
    """The stem, as Rust's Path::file_stem."""
    stem, dot, _ = name.rpartition(".")
    return stem if dot and stem else name


def _is_image(name):
    return _extension(name) in IMAGE_EXTENSIONS


def _is_own_output(stem, stems):
    """`a_corrected` for `a`, `a-2_edges` for the second `a`, `a_joint_stmap_undistort`."""
    for suffix in OWN_SUFFIXES:
        if not stem.endswith(suffix):
            continue
        base = stem[: -len(suffix)]
        base = base[: -len("_joint")] if base.endswith("_joint") else base
        head, dash, tail = base.rpartition("-")
        if base in stems or (dash and tail.isdigit() and tail.isascii() and head in stems):
            return True
    return False


def _walk(folder, rel, recursive, skip, out, failures):
    """Images of `folder` (name as given, relative folder under OUT), in the CLI's order: sorted
    by name, folders in place, links to folders not followed, OUT itself not entered. A folder
    that cannot be read is a failure; the others go on."""
    try:
        with os.scandir(folder) as it:
            entries = sorted(it, key=lambda e: os.fsencode(e.name))
    except OSError as e:
        failures.append({"input": folder, "status": "failed", "error": type(e).__name__, "reason": f"cannot list the folder: {e.strerror or e}"})
        return
    stems = {_stem(e.name) for e in entries if not e.is_dir(follow_symlinks=False) and _is_image(e.name)}
    for e in entries:
        path = os.path.join(folder, e.name)
        if e.is_dir(follow_symlinks=False):
            if recursive and os.path.realpath(path) != skip:
                _walk(path, os.path.join(rel, e.name), recursive, skip, out, failures)
        elif _is_image(e.name) and not e.is_dir() and not _is_own_output(_stem(e.name), stems):
            out.append((path, rel))


def list_inputs(inputs, output_dir, recursive=False):
    """(images, failures): the images as (name as given, relative folder under OUT), and a
    failure record for each folder that cannot be read and each input folder without images."""
    images, failures = [], []
    skip = os.path.realpath(output_dir)
    for given in [inputs] if isinstance(inputs, (str, os.PathLike)) else inputs:
        given = os.fspath(given)
        if not os.path.isdir(given):
            images.append((given, ""))  # a file; a missing one fails in its task
            continue
        found, unread = [], []
        _walk(given, "", recursive, skip, found, unread)
        failures.extend(unread)
        if not found and not unread:
            hint = "" if recursive else " (use --recursive for subdirectories)"
            failures.append({"input": given, "status": "failed", "error": "NoImages", "reason": f"no images found in this directory{hint}"})
        images.extend(found)
    return images, failures


def plan(images, output_dir):
    """One job per image: its output names, the CLI's. The stem is the input's; when two
    inputs would write the same name, the later gets `-2`, `-3`, ... (over the whole list)."""
    used, jobs = set(), []
    for index, (name, rel) in enumerate(images):
        folder = os.path.join(output_dir, rel)
        base = _stem(os.path.basename(name)) or "image"
        stem, n = base, 1
        while os.path.join(folder, stem) in used:
            n += 1
            stem = f"{base}-{n}"
        used.add(os.path.join(folder, stem))
        image_out, json_out = os.path.join(folder, stem + "_corrected.png"), os.path.join(folder, stem + ".json")
        jobs.append({
            "index": index,
            "input": name,  # as given: the "input" of the JSON and of the report
            "path": os.path.abspath(name),  # what the worker opens
            "outputs": [image_out, json_out],  # as shown (relative to OUT as given)
            "targets": [os.path.abspath(image_out), os.path.abspath(json_out)],
        })
    return jobs


# --- The worker's Corrector ------------------------------------------------------------------

_LOCAL = {}  # the state when not run on a dask worker (a direct call, a test)


def worker_state(worker=None):
    """This worker's state: {"lock", "correctors", "built", "tasks"}. It lives on the dask
    Worker object (`worker`, default the one running this task), so it outlives the tasks
    (whatever module object their code was unpickled into) and is shared by the worker's
    threads."""
    if worker is None:
        try:
            from distributed import get_worker

            worker = get_worker()
        except (ImportError, ValueError):
            pass
    holder = _LOCAL if worker is None else worker.__dict__
    state = holder.get(WORKER_ATTRIBUTE)
    if state is None:  # dict.setdefault is atomic: two threads get the same state
        state = holder.setdefault(WORKER_ATTRIBUTE, {"lock": threading.Lock(), "correctors": {}, "built": 0, "tasks": 0})
    return state


def worker_corrector(backend="auto", voter="auto"):
    """The worker's one Corrector (per backend and voter), made by its first task and reused by
    every later one: making one opens the device and compiles the kernels (tens of ms on
    lavapipe, up to seconds on a GPU driver), which is more than some images take."""
    state = worker_state()
    with state["lock"]:
        c = state["correctors"].get((backend, voter))
        if c is None:
            c = straighten.Corrector(backend=backend, voter=voter)
            state["correctors"][(backend, voter)] = c
            state["built"] += 1
        return c


def forget_corrector(backend="auto", voter="auto"):
    """Drop the worker's Corrector after DeviceLost: the next task makes a new one."""
    state = worker_state()
    with state["lock"]:
        state["correctors"].pop((backend, voter), None)


def worker_stats(dask_worker=None):
    """What a worker did, for `client.run(worker_stats)` (which passes `dask_worker`): its
    process id, the Correctors it made, the tasks it ran and their adapters."""
    state = worker_state(dask_worker)
    with state["lock"]:
        return {
            "pid": os.getpid(),
            "correctors_built": state["built"],
            "tasks": state["tasks"],
            "adapters": sorted(c.adapter for c in state["correctors"].values()),
        }


# --- One task --------------------------------------------------------------------------------


def _reason(error, path):
    """The message without the path the worker opened (the CLI's "reason")."""
    text = str(error)
    return text[len(path) + 2 :] if text.startswith(path + ": ") else text


def correct_one(job, estimate_options=None, correct_options=None, backend="auto", voter="auto", force=False):
    """The task of one image: read, estimate, correct, write its two files. Never raises for a
    bad image: returns its record, {"index", "input", "status": "done" | "failed", "outputs" or
    "error" (the exception's class) and "reason", "worker", "pid", "corrector", "seconds"}."""
    t = time.perf_counter()
    record = {"index": job["index"], "input": job["input"], "pid": os.getpid()}
    try:
        from distributed import get_worker

        record["worker"] = get_worker().address
    except (ImportError, ValueError):
        record["worker"] = None
    state = worker_state()
    with state["lock"]:
        state["tasks"] += 1
    try:
        if not force:  # the cheap early check; commit() checks again
            for target, name in zip(job["targets"], job["outputs"]):
                if os.path.lexists(target):
                    raise Exists(f"{name} exists (use --force to overwrite, --skip-existing to skip)")
        c = worker_corrector(backend, voter)
        record["corrector"] = f"{os.getpid()}:{id(c):x}"
        image = straighten.read_image(job["path"])
        estimate = c.estimate(image, **(estimate_options or {}))
        corrected = c.correct(image, estimate, **(correct_options or {}))
        model_file, line = model_files(estimate, job["input"], job["outputs"])
        # The model file last: it marks the image as done (--skip-existing).
        commit(list(zip(job["targets"], [encode_png(corrected), model_file])), job["outputs"], force)
        record.update(status="done", outputs=list(job["outputs"]), json=line)
    except Exception as e:  # straighten.Error, Exists, OSError while writing, or a bug: one image
        if isinstance(e, straighten.DeviceLost):
            forget_corrector(backend, voter)
        reason = _reason(e, job["path"])
        if isinstance(e, OSError) and not isinstance(e, straighten.Error):
            reason = f"cannot write the outputs: {e.strerror or e}" + (f" ({e.filename})" if e.filename else "")
        record.update(status="failed", error=type(e).__name__, reason=reason)
    record["seconds"] = round(time.perf_counter() - t, 4)
    return record


# --- The batch (on the client) ---------------------------------------------------------------


def _send_by_value():
    """Have cloudpickle pickle this file's functions by value, as it does for a script run as
    __main__, whatever name it was imported under (importlib, a test)."""
    import cloudpickle

    module = sys.modules.get(__name__)
    if module is not None and __name__ != "__main__":
        cloudpickle.register_pickle_by_value(module)
    # Its encoding and writing half is imported, so it would go by reference: by value too.
    if dask_batch_files.__name__ not in cloudpickle.list_registry_pickle_by_value():
        cloudpickle.register_pickle_by_value(dask_batch_files)


class ByValue:
    """A function of this file that travels to the workers by value (cloudpickle, about 20 KB
    for correct_one and what it calls), so that a worker needs `straighten` and dask, not this
    recipe on its path. (dask pickles a task's function by reference unless it comes from
    __main__, and a worker that cannot import it fails the task.)"""

    def __init__(self, fn):
        import cloudpickle

        _send_by_value()
        self.fn, self.blob = fn, cloudpickle.dumps(fn)

    def __call__(self, *args, **kwargs):
        return self.fn(*args, **kwargs)

    def __reduce__(self):
        import cloudpickle

        return cloudpickle.loads, (self.blob,)


def stats(client):
    """worker_stats of every worker of `client`'s cluster: {address: {...}}."""
    return client.run(ByValue(worker_stats))



def correct_folder(
    client,
    inputs,
    output_dir,
    *,
    recursive=False,
    force=False,
    skip_existing=False,
    estimate_options=None,
    correct_options=None,
    backend="auto",
    voter="auto",
    in_flight=None,
    on_record=None,
):
    """Correct the images of `inputs` (a folder, or a list of folders and files) into
    `output_dir` on the cluster of `client`, one task per image; returns one record per input in
    input order (see correct_one; "skipped" ones, and a "failed" one per folder without
    images). `estimate_options` and `correct_options` are keywords of Corrector.estimate and
    Corrector.correct. At most `in_flight` tasks (default 4 per worker thread, at least 16) are
    on the cluster at once, so a folder of a million files does not flood the scheduler.
    `on_record(record)` is called as each one arrives (in completion order)."""
    from distributed import as_completed

    images, failures = list_inputs(inputs, output_dir, recursive)
    jobs = plan(images, output_dir)
    remove_stale_temporaries(os.path.dirname(job["targets"][0]) for job in jobs)
    records = []
    for f in failures:
        f["index"] = -1
        records.append(f)
        if on_record:
            on_record(f)
    todo = []
    for job in jobs:
        if skip_existing and os.path.exists(job["targets"][1]):
            r = {"index": job["index"], "input": job["input"], "status": "skipped", "reason": f"{job['outputs'][1]} exists"}
            records.append(r)
            if on_record:
                on_record(r)
        else:
            todo.append(job)
    if in_flight is None:
        threads = sum(client.nthreads().values()) or 1
        in_flight = max(16, 4 * threads)
    run = uuid.uuid4().hex[:8]
    task = ByValue(correct_one)
    options = {"estimate_options": estimate_options, "correct_options": correct_options, "backend": backend, "voter": voter, "force": force}

    futures = {}  # key: (future, job)
    completed = as_completed()

    def start(job):
        # pure=False and a key of our own: each image is one task, run once (dask would merge
        # two submissions of the same arguments into one).
        f = client.submit(task, job, **options, key=f"straighten-{run}-{job['index']}", pure=False, retries=0)
        futures[f.key] = (f, job)
        completed.add(f)

    pending = iter(todo)
    for job in itertools.islice(pending, in_flight):
        start(job)
    try:
        for f in completed:
            _, job = futures.pop(f.key)
            try:
                r = f.result()
            except Exception as e:  # the task did not return: its worker died (KilledWorker), ...
                r = {"index": job["index"], "input": job["input"], "status": "failed", "error": type(e).__name__, "reason": str(e) or type(e).__name__}
            f.release()
            records.append(r)
            if on_record:
                on_record(r)
            job = next(pending, None)
            if job is not None:
                start(job)
    except BaseException:  # Ctrl-C: no new task starts; those running finish their files
        client.cancel([f for f, _ in futures.values()])
        raise
    records.sort(key=lambda r: r["index"])
    return records


# --- Command line ----------------------------------------------------------------------------


def _size(text):
    w, x, h = text.lower().partition("x")
    if not (x and w.isdigit() and h.isdigit() and int(w) > 0 and int(h) > 0):
        raise argparse.ArgumentTypeError(f"expected WxH (e.g. 1920x1080), got {text!r}")
    return int(w), int(h)


def _uncertainty(text):
    v = float(text)
    if not v > 0:
        raise argparse.ArgumentTypeError(f"must be > 0 (inf disables the gate), got {text!r}")
    return v


def _positive(text):
    v = int(text)
    if v < 1:
        raise argparse.ArgumentTypeError(f"must be at least 1, got {text!r}")
    return v


def _json_line(record):
    if record["status"] == "done":
        return record["json"]
    flag = "failed" if record["status"] == "failed" else "skipped"
    return json.dumps({"input": record["input"], flag: True, "reason": record["reason"]}, ensure_ascii=False, separators=(",", ":"))


class _Report:
    """Prints each record as the CLI does, in input order: a line on stderr (a failure always,
    the others unless quiet), and with --json its JSON line on stdout."""

    def __init__(self, prog, quiet, as_json):
        self.prog, self.quiet, self.as_json = prog, quiet, as_json
        self.next, self.held = 0, {}
        self.counts = {"done": 0, "skipped": 0, "failed": 0}

    def __call__(self, record):
        self.counts[record["status"]] += 1
        if record["index"] < 0:
            self._print(record)
            return
        self.held[record["index"]] = record
        while self.next in self.held:
            self._print(self.held.pop(self.next))
            self.next += 1

    def _print(self, r):
        if self.as_json:
            print(_json_line(r), flush=True)
        if r["status"] == "failed":
            print(f"{self.prog}: {r['input']}: {r['reason']}", file=sys.stderr, flush=True)
        elif not self.quiet:
            detail = f"-> {r['outputs'][0]}" if r["status"] == "done" else f"skipped, {r['reason']}"
            print(f"{self.prog}: {r['input']}: {detail}", file=sys.stderr, flush=True)

    def summary(self):
        c = self.counts
        parts = [f"{c['done']} corrected"] + [f"{c[k]} {k}" for k in ("skipped", "failed") if c[k]]
        return f"{self.prog}: " + ", ".join(parts)


def main(argv=None):
    ap = argparse.ArgumentParser(prog="dask_batch.py", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("inputs", nargs="+", metavar="IN", help="image folders (or files)")
    ap.add_argument("-o", "--output-dir", required=True, metavar="OUT", help="where the outputs go (the relative folders of -r kept)")
    ap.add_argument("-r", "--recursive", action="store_true", help="descend into subfolders")
    where = ap.add_mutually_exclusive_group()
    where.add_argument("--workers", type=_positive, default=2, help="worker processes of the LocalCluster (default 2; with GPUs: one per GPU)")
    where.add_argument("--scheduler", metavar="ADDRESS", help="use a running cluster (tcp://host:8786) instead of a LocalCluster")
    ap.add_argument("--threads-per-worker", type=_positive, default=1, help="threads of each LocalCluster worker, sharing its Corrector (default 1)")
    ap.add_argument("--dashboard", metavar="ADDRESS", default=":0", help="address of the LocalCluster's HTTP server and dashboard (default :0, a free port; e.g. :8787)")
    ap.add_argument("--force", action="store_true", help="overwrite existing outputs")
    ap.add_argument("--skip-existing", action="store_true", help="skip the images whose <stem>.json exists (resume a batch)")
    ap.add_argument("--model", choices=["division", "polynomial"], default="division")
    ap.add_argument("--no-centre-opt", "--no-center-opt", action="store_true", help="keep the distortion centre at the image centre")
    ap.add_argument("--max-uncertainty", type=_uncertainty, metavar="PX", help="the CLI's gate (default its own; inf disables it)")
    ap.add_argument("--framing", choices=["authors", "same", "fit", "fill"], default="authors")
    ap.add_argument("--interpolation", choices=["bilinear", "bicubic", "lanczos3", "nearest"], default="bilinear")
    ap.add_argument("--output-size", type=_size, metavar="WxH")
    ap.add_argument("--backend", choices=["auto", "vulkan", "gl", "metal", "dx12"], default="auto")
    ap.add_argument("--voter", choices=["auto", "gpu", "cpu"], default="auto")
    ap.add_argument("--json", action="store_true", help="print the CLI's JSON line of each image on stdout")
    ap.add_argument("-q", "--quiet", action="store_true", help="print only failures, the summary and the JSON asked for")
    a = ap.parse_args(argv)

    estimate_options = {"model": a.model, "no_centre_opt": a.no_centre_opt}
    if a.max_uncertainty is not None:
        estimate_options["max_uncertainty"] = a.max_uncertainty
    correct_options = {"framing": a.framing, "interpolation": a.interpolation}
    if a.output_size:
        correct_options["output_size"] = a.output_size

    from distributed import Client, LocalCluster

    prog = os.path.basename(sys.argv[0]) if argv is None else "dask_batch.py"
    cluster = None
    try:
        if a.scheduler:
            client = Client(a.scheduler, timeout="30s")
        else:
            # Processes, not threads: each worker its own interpreter, device and Corrector.
            cluster = LocalCluster(n_workers=a.workers, threads_per_worker=a.threads_per_worker, processes=True, dashboard_address=a.dashboard)
            client = Client(cluster)
    except OSError as e:
        print(f"{prog}: cannot reach the cluster: {e}", file=sys.stderr)
        return 2
    report = _Report(prog, a.quiet, a.json)
    try:
        correct_folder(client, a.inputs, a.output_dir, recursive=a.recursive, force=a.force, skip_existing=a.skip_existing,
                       estimate_options=estimate_options, correct_options=correct_options, backend=a.backend, voter=a.voter,
                       on_record=report)
    except KeyboardInterrupt:
        print(f"{prog}: stopped; {report.summary()[len(prog) + 2:]}", file=sys.stderr)
        return 130
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
    print(report.summary(), file=sys.stderr)
    return 1 if report.counts["failed"] else 0


if __name__ == "__main__":
    sys.exit(main())
