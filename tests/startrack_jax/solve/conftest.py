"""Shared fixtures: the eight real frames (tests/data/real_images, CC BY-SA 3.0 IGO, see its
README) and the solver databases, built once per session into a temporary cache."""

import json
from pathlib import Path

import pytest

from startrack_jax.solve import read_image, solver_databases

DATA = Path(__file__).resolve().parents[2] / "data" / "real_images"
REFERENCE = json.loads((DATA / "reference_solutions.json").read_text())
EPOCH = 2019.57  # 2019-07-29, the frames' date
SHAPE = (768, 1024)


@pytest.fixture(scope="session")
def frames():
    return {name: read_image(DATA / name) for name in REFERENCE}


@pytest.fixture(scope="session")
def cache(tmp_path_factory):
    return tmp_path_factory.mktemp("solver-cache")


@pytest.fixture(scope="session")
def fov_databases(cache):
    return solver_databases(SHAPE, fov_deg=11.4, epoch=EPOCH, cache_dir=cache)


@pytest.fixture(scope="session")
def range_databases(cache):
    return solver_databases(SHAPE, fov_range_deg=(8.0, 25.0), epoch=EPOCH, cache_dir=cache)
