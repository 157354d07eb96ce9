"""One Corrector used from several threads: the same results as a loop, and the interpreter lock
released while the device works."""

import threading
import time
from concurrent.futures import ThreadPoolExecutor

import numpy as np

import straighten
from helpers import EXAMPLE


def images():
    """Eight different images made from the example (flips, crops, grey, 16 bits)."""
    a = straighten.read_image(EXAMPLE)
    return [
        a,
        np.ascontiguousarray(a[:, ::-1]),
        np.ascontiguousarray(a[::-1]),
        np.ascontiguousarray(a[40:, 60:]),
        np.ascontiguousarray(a[:650, :1000]),
        a[..., 1].copy(),
        a.astype(np.uint16) * 257,
        np.ascontiguousarray(a[20:690, ::-1]),
    ]


def test_a_pool_of_four_threads_gives_the_results_of_a_loop(corrector):
    ims = images()
    loop = [corrector.estimate(im).to_json() for im in ims]
    with ThreadPoolExecutor(max_workers=4) as pool:
        pooled = list(pool.map(lambda im: corrector.estimate(im).to_json(), ims))
    assert pooled == loop
    assert len(set(loop)) == len(loop)
    model = corrector.estimate(ims[0]).model
    with ThreadPoolExecutor(max_workers=4) as pool:
        corrected = list(pool.map(lambda _: corrector.correct(ims[0], model), range(4)))
    first = corrector.correct(ims[0], model)
    assert all(np.array_equal(c, first) for c in corrected)


def test_the_interpreter_runs_other_threads_during_an_estimate(corrector):
    """While one thread estimates, another keeps running Python. Were the lock held, the main
    thread could only run between the two calls, a handful of times at most; released, it runs
    all along (one iteration per millisecond of sleep, for the whole estimate)."""
    big = np.ascontiguousarray(np.repeat(np.repeat(straighten.read_image(EXAMPLE), 2, axis=0), 2, axis=1))
    started, done = threading.Event(), threading.Event()

    results = []

    def work():
        started.set()
        try:
            results.append(corrector.estimate(big))
            results.append(corrector.estimate(big))
        finally:
            done.set()

    t = threading.Thread(target=work)
    t.start()
    started.wait()
    ticks = 0
    while not done.is_set():
        time.sleep(0.001)
        ticks += 1
    t.join()
    assert len(results) == 2
    assert ticks >= 20, ticks
