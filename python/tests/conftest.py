"""Fixtures: the corrector (one device for the session) and the CLI's estimate of the example."""

import os

import pytest

import straighten
from helpers import EXAMPLE, run_cli


@pytest.fixture(scope="session")
def corrector():
    try:
        return straighten.Corrector()
    except straighten.NoAdapter as e:
        if os.environ.get("STRAIGHTEN_REQUIRE_GPU") == "1":
            pytest.fail(f"STRAIGHTEN_REQUIRE_GPU=1 but no adapter: {e}")
        pytest.skip(f"no GPU adapter ({e})")


@pytest.fixture(scope="session")
def example_json():
    """The CLI's `estimate --json` line for examples/building.png (absolute path)."""
    out = run_cli("estimate", "--json", EXAMPLE).stdout.strip().splitlines()
    assert len(out) == 1, out
    return out[0]


@pytest.fixture(scope="session")
def example_model_file(tmp_path_factory, example_json):
    p = tmp_path_factory.mktemp("model") / "building.json"
    p.write_text(example_json + "\n")
    return p
