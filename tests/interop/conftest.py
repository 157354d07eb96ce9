"""Fixtures of the interop suite: straighten's binary, the example's model (estimated by the CLI
on examples/building.png) and synthetic models of each type, and `export` run as a user would."""

import json
import os
import re
import subprocess
from pathlib import Path

import pytest

from model import Model

ROOT = Path(__file__).resolve().parents[2]
BIN = Path(os.environ.get("STRAIGHTEN", ROOT / "target" / "release" / "straighten"))

# Synthetic models: mild and strong, both types, the centre off the middle; one with k2 = 0
# (COLMAP's SIMPLE_DIVISION holds it exactly).
SYNTHETIC = {
    "division1": Model(640, 480, "division", -6e-7, 0.0, 327.25, 236.5),
    "division": Model.from_normalized("division", 0.3, 0.05, 331.0, 232.0, 640, 480),
    "polynomial": Model.from_normalized("polynomial", 0.25, 0.05, 310.0, 245.0, 640, 480),
    # The example's polynomial estimate (README's reference figures): strong.
    "polynomial_strong": Model.from_normalized("polynomial", 1.848, 0.194, 531.3, 348.6, 1072, 712),
    # A circular fisheye like checker_board.png: the model is defined over its image circle (p1 at
    # the rim) and folds the black corners.
    "fisheye_circle": Model.from_normalized("division", 2.0, 0.16, 727.0, 700.0, 1440, 1376, circle=(725.0, 702.0, 533.0)),
}
MODELS = ["building"] + list(SYNTHETIC)


def run(*args, cwd=None, check=True):
    p = subprocess.run([str(BIN), *map(str, args)], cwd=cwd, capture_output=True, text=True)
    if check and p.returncode != 0:
        raise AssertionError(f"straighten {' '.join(map(str, args))}: exit {p.returncode}\n{p.stderr}")
    return p


@pytest.fixture(scope="session")
def work(tmp_path_factory):
    assert BIN.exists(), f"{BIN} missing: cargo build --release first"
    return tmp_path_factory.mktemp("interop")


@pytest.fixture(scope="session")
def building_json(work):
    """The example's model as `straighten estimate --json` writes it."""
    out = run("estimate", "--json", ROOT / "examples" / "building.png").stdout.strip().splitlines()[0]
    p = work / "building.json"
    p.write_text(out)
    return p


def model_path(name, work, building_json):
    if name == "building":
        return building_json
    p = work / f"{name}.json"
    p.write_text(json.dumps(SYNTHETIC[name].json()))
    return p


@pytest.fixture(params=MODELS)
def model_file(request, work, building_json):
    return model_path(request.param, work, building_json)


STATED = re.compile(r"forward max (\S+) px, RMS (\S+) px; inverse max (\S+) px, RMS (\S+) px")


class Export:
    """`straighten export --to FORMAT model.json -o DIR`: the files, each with the note printed
    for it, and the residual the note states."""

    def __init__(self, model_json, fmt, out, *extra, check=True):
        self.proc = run("export", "--to", fmt, model_json, "-o", out, "--force", *extra, check=check)
        self.files = {}
        for line in self.proc.stdout.splitlines():
            name, _, note = line.partition(": ")
            self.files[Path(name)] = note
        self.model = Model.load(model_json)

    def file(self, suffix):
        (p,) = [p for p in self.files if p.name.endswith(suffix)]
        return p

    def stated(self, suffix):
        m = STATED.search(self.files[self.file(suffix)])
        assert m, self.files
        fmax, frms, imax, irms = (float(v) for v in m.groups())
        return {"forward_max": fmax, "forward_rms": frms, "inverse_max": imax, "inverse_rms": irms}


def within(measured, stated, what, rel=6e-3, abs_=2e-3):
    """A measured residual agrees with the stated one (the same grid): at most it, up to the
    rounding of the printed figure."""
    assert measured <= stated * (1 + rel) + abs_, f"{what}: measured {measured:.4g} px, stated {stated:.4g} px"
