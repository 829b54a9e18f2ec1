"""The Monte Carlo on a Dask LocalCluster of 2 workers: the same seeded totals, histogram and
checkpoints as one process, whatever the completion order."""

from __future__ import annotations

import json

import numpy as np
import pytest

from startrack_jax import montecarlo as mc
from startrack_jax.montecarlo_dask import client_for
from startrack_jax.presets import thesis_setup
from startrack_jax.starid import PyramidConfig

pytest.importorskip("distributed")


@pytest.fixture(scope="module")
def setup():
    # the Table 5.9 configuration (magnitude order, v03 with every filter)
    return thesis_setup("magnitude", PyramidConfig.v03())


def test_two_workers_equal_one_process(setup, tmp_path):
    one = mc.run_monte_carlo(
        setup, 1200, seed=3, chunk=150, out_dir=tmp_path / "one", progress=False
    )
    with client_for(workers=2) as client:
        two = mc.run_monte_carlo(
            setup, 1200, seed=3, chunk=150, out_dir=tmp_path / "two", progress=False, client=client
        )
    assert two.counts == one.counts
    np.testing.assert_array_equal(two.histogram, one.histogram)
    assert two.chunks == one.chunks and two.computed == 1200
    for a in sorted((tmp_path / "one").glob("chunk_*.json")):
        b = tmp_path / "two" / a.name
        ca, cb = json.loads(a.read_text()), json.loads(b.read_text())
        assert ca["counts"] == cb["counts"] and ca["histogram"] == cb["histogram"]
    # a resumed run on the checkpoints computes nothing and sums the same
    again = mc.run_monte_carlo(
        setup, 1200, seed=3, chunk=150, out_dir=tmp_path / "two", progress=False
    )
    assert again.computed == 0 and again.counts == one.counts


def test_bad_workers():
    from startrack_jax.errors import UsageError

    with pytest.raises(UsageError, match="workers"), client_for(workers=-1):
        pass


def test_cli_refuses_dask_for_an_experiment_without_a_monte_carlo(tmp_path, capsys):
    from pathlib import Path

    from startrack_jax.cli import main

    config = Path(__file__).resolve().parents[2] / "experiments" / "fig_7_3_bv_passbands.toml"
    assert main(["run", str(config), "--workers", "2", "--out", str(tmp_path)]) == 2
    assert "does not run on Dask" in capsys.readouterr().err
