"""The false-match calibration's chunk records: a rerun reads them instead of computing, a
longer run computes only the new chunks, a damaged record stops the run naming its file, and
the totals equal a run without checkpoints."""

from __future__ import annotations

import dataclasses
import json

import jax
import numpy as np
import pytest

from startrack_jax import montecarlo_dask
from startrack_jax.checkpoints import CheckpointError
from startrack_jax.runners import trust

SETS = 5 + 4  # hostile scene sets + (Table 5.9, with false stars) × (without, with acceptance)


@pytest.fixture(scope="module")
def plain():
    """A run without checkpoints: the totals every checkpointed run must equal."""
    params = trust.FalseMatchCalibration(n_scenes=60, chunk=30)
    return params, trust.run_false_match_calibration(params, 3).quantities


def _counting(monkeypatch):
    calls = []
    original = trust._chunk_outcomes

    def counted(*args):
        calls.append(len(args[2].mask))
        return original(*args)

    monkeypatch.setattr(trust, "_chunk_outcomes", counted)
    return calls


def test_records_resume_extend_and_equal_a_plain_run(plain, tmp_path, monkeypatch):
    params, expected = plain
    folder = tmp_path / "checkpoints"
    short = dataclasses.replace(params, n_scenes=30, checkpoint_dir=str(folder))
    calls = _counting(monkeypatch)
    trust.run_false_match_calibration(short, 3)
    assert calls == [30] * SETS  # one chunk of each set, each written as a record
    assert len(list(folder.glob("*.json"))) == SETS + 1  # + the manifest
    calls.clear()
    full = dataclasses.replace(params, checkpoint_dir=str(folder))
    got = trust.run_false_match_calibration(full, 3).quantities
    assert calls == [30] * SETS  # only the second chunk of each set was computed
    assert got == expected
    calls.clear()
    assert trust.run_false_match_calibration(full, 3).quantities == expected
    assert calls == []  # everything read back


def test_a_damaged_record_stops_the_run_naming_it(plain, tmp_path):
    params, _ = plain
    folder = tmp_path / "checkpoints"
    one = dataclasses.replace(params, n_scenes=30, checkpoint_dir=str(folder))
    trust.run_false_match_calibration(one, 3)
    record = folder / "random-points-0000000000-0000000030.json"
    data = json.loads(record.read_text())
    data["data"]["scenes"] = 31
    record.write_text(json.dumps(data))
    with pytest.raises(CheckpointError, match="random-points-0000000000-0000000030.json"):
        trust.run_false_match_calibration(one, 3)
    with pytest.raises(CheckpointError, match="another setup or seed"):
        trust.run_false_match_calibration(one, 4)  # another seed: the folder is refused


def test_random_points_depend_on_the_scene_index_only():
    key = jax.random.PRNGKey(0)
    whole = trust._random_points(key, 0, 10, 6, 20.0)
    tail = trust._random_points(key, 4, 6, 6, 20.0)
    np.testing.assert_array_equal(np.asarray(whole.vectors)[4:], np.asarray(tail.vectors))
    np.testing.assert_array_equal(np.asarray(whole.magnitudes)[4:], np.asarray(tail.magnitudes))
    assert np.all(np.diff(np.asarray(whole.magnitudes), axis=1) >= 0)


def test_dask_tasks_give_the_same_records_and_totals(plain, tmp_path):
    distributed = pytest.importorskip("distributed")
    params, expected = plain
    folder = tmp_path / "checkpoints"
    cfg = dataclasses.replace(params, checkpoint_dir=str(folder))
    with (  # in-process workers: the Dask path (scatter, tasks, completion order) and the
        # compilations of the plain run reused
        distributed.LocalCluster(
            n_workers=2,
            threads_per_worker=1,
            processes=False,
            dashboard_address=None,
            scheduler_kwargs=montecarlo_dask.QUIET_SCHEDULER,
        ) as cluster,
        distributed.Client(cluster) as client,
    ):
        got = trust.run_false_match_calibration(cfg, 3, client=client).quantities
    assert got == expected
    assert len(list(folder.glob("*.json"))) == 2 * SETS + 1
    assert trust.run_false_match_calibration(cfg, 3).quantities == expected  # read back


def test_pooled_optimism_counts_events_too_rare_for_any_one_set():
    # two sets of 1e6 scenes, 6 wrong answers each with P <= 1e-12: below min_events = 10 in
    # each set, 12 pooled, a rate 6e6 times the promise
    counts = np.zeros(len(trust.DECADES), int)
    counts[:] = 6
    assert trust._optimism(counts, 10**6, 10) == 0.0
    pooled = trust._optimism(2 * counts, 2 * 10**6, 10)
    assert pooled == pytest.approx(12 / 2e6 / trust.DECADES[-1])
