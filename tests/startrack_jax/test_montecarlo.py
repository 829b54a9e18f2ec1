"""Monte Carlo of the Pyramid identifier (thesis §5.4): counts, chunking, resuming (after a real
SIGKILL too), the lock between processes, truncated scenes and the observation →
identification catalogue mapping."""

from __future__ import annotations

import dataclasses
import json
import math
import os
import re
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path
from types import SimpleNamespace

import jax
import numpy as np
import pytest

from startrack_jax import montecarlo as mc
from startrack_jax import presets
from startrack_jax.presets import thesis_setup
from startrack_jax.starid.config import PyramidConfig, Status
from startrack_jax.starid.reference import identify_reference
from tests.typecheck import unchecked

SEED = 20170727


@pytest.fixture(scope="module")
def setup():
    # Table 5.5's identifier (15 kernels, mirror test for all triads): fast and thesis-like
    return thesis_setup("position", PyramidConfig(max_kernels=15))


@pytest.fixture(scope="module")
def reference_run(setup):
    return mc.run_monte_carlo(setup, 250, SEED, chunk=100, progress=False)


# ----------------------------------------------------------------------------- id mapping


def test_identification_rows_by_identifier():
    got = mc.identification_rows([5, 3, 9, 1, 9], [9, 5, 7])
    np.testing.assert_array_equal(got, [1, -1, 0, -1, 0])
    np.testing.assert_array_equal(mc.identification_rows([1, 2], []), [-1, -1])
    with pytest.raises(ValueError, match="unique"):
        mc.identification_rows([1], [4, 4])


def test_thesis_id_map_points_at_the_same_stars(setup):
    db, index, id_map = setup.database, setup.index, setup.id_map
    rows = np.asarray(index.ids)[:-1]  # observation-catalogue row of each index entry
    vec, mag = np.asarray(index.vectors)[:-1], np.asarray(index.magnitudes)[:-1]
    mapped = id_map[rows]
    inside = mapped >= 0
    # every identification star is observable and mapped once; exactly the V <= 5 stars are
    assert inside.sum() == db.n_stars == 1653
    assert len(np.unique(mapped[inside])) == db.n_stars
    np.testing.assert_array_equal(inside, mag <= 5.0)
    np.testing.assert_array_equal(db.vectors[mapped[inside]], vec[inside])
    np.testing.assert_array_equal(db.magnitudes[mapped[inside]], mag[inside])
    colours = np.asarray(index.colours)[:-1]
    np.testing.assert_array_equal(np.nan_to_num(db.colours[mapped[inside]]), colours[inside])
    # by identifier, against the catalogues rebuilt here; and by identity, not by position
    merged = presets._merged_hipparcos2(0.05)
    observed = merged.select(np.flatnonzero(merged.magnitude("V") <= 7.0))
    assert len(id_map) == len(observed)
    ok = id_map >= 0
    np.testing.assert_array_equal(db.ids[id_map[ok]], observed.ids[ok])
    assert np.all(observed.magnitude("V")[~ok] > 5.0)
    perm = np.random.default_rng(0).permutation(db.n_stars)  # new row k holds old star perm[k]
    shuffled = mc.identification_rows(observed.ids, db.ids[perm])
    np.testing.assert_array_equal(shuffled, np.where(ok, perm.argsort()[np.maximum(id_map, 0)], -1))


def test_true_identities_of_simulated_scenes(setup):
    # noise-free star identities: the mapped truth of every real star in the database names a
    # catalogue star at the observed direction (rotated by the true attitude), within 0.1°
    scenes, truth = mc.simulate_range(setup, jax.random.PRNGKey(3), 0, 40)
    vec, mask, rows, att = scenes.vectors, scenes.mask, truth.ids, truth.attitudes
    truth = np.where(rows >= 0, setup.id_map[np.maximum(rows, 0)], -1)
    b, n = np.nonzero(mask & (truth >= 0))
    cat = setup.database.vectors[truth[b, n]]
    observed = np.einsum("bji,bj->bi", att[b], vec[b, n])  # tracker → catalogue frame
    assert len(b) > 300
    assert np.max(np.degrees(np.arccos(np.clip(np.sum(cat * observed, 1), -1, 1)))) < 0.1


# ----------------------------------------------------------------------------- counts


def _manual_counts(setup, n, seed, identifier=identify_reference):
    """Per-scene loop, independent of ``scoring.score``."""
    scenes, truth = mc.simulate_range(setup, jax.random.PRNGKey(seed), 0, n)
    vec, mag, col, mask = scenes.vectors, scenes.magnitudes, scenes.colours, scenes.mask
    rows, att, trunc = truth.ids, truth.attitudes, truth.truncated
    res = identifier(
        setup.database,
        SimpleNamespace(vectors=vec, magnitudes=mag, colours=col, mask=mask),
        setup.pyramid,
    )
    c = dict.fromkeys(
        [
            "truncated",
            "overflow",
            "ident",
            "gt1",
            "gt30",
            "ok",
            "stars",
            "got",
            "correct",
            "wrong_scenes",
        ],
        0,
    )
    err_sum = 0.0
    for s in range(n):
        if trunc[s]:
            c["truncated"] += 1
            continue
        if res.status[s] == Status.OVERFLOW:
            c["overflow"] += 1
            continue
        if res.status[s] == Status.IDENTIFIED:
            c["ident"] += 1
            e = math.degrees(math.sqrt(0.5 * np.sum((res.attitudes[s] - att[s]) ** 2)))
            if e > 1:
                c["gt1"] += 1
                c["gt30"] += e > 30
            else:
                c["ok"] += 1
                err_sum += e * 3600
        wrong = False
        for j in np.flatnonzero(mask[s]):
            c["stars"] += 1
            if res.ids[s, j] >= 0:
                c["got"] += 1
                true = setup.id_map[rows[s, j]] if rows[s, j] >= 0 else -1
                if true >= 0 and res.ids[s, j] == true:
                    c["correct"] += 1
                else:
                    wrong = True
        c["wrong_scenes"] += wrong
    return c, err_sum


def test_counts_of_a_tiny_run_add_up(setup, reference_run):
    r = reference_run
    c = r.counts
    assert r.n_scenes == c["scenes"] == 250 and r.chunks == ((0, 100), (100, 200), (200, 250))
    assert c["scenes"] == c["scored"] + c["truncated"] + c["overflow"]
    assert c["scored"] == sum(
        c[k]
        for k in (
            "status_identified",
            "status_no_match",
            "status_ambiguous",
            "status_too_few_stars",
            "status_gave_up",
        )
    )
    assert c["status_identified"] == c["success"] + c["error_gt_1deg"] + c["attitude_nonfinite"]
    assert c["error_gt_30deg"] <= c["error_gt_1deg"]
    assert int(r.histogram.sum()) == c["status_identified"] - c["attitude_nonfinite"]
    assert c["stars_identified"] == c["stars_correct"] + c["stars_incorrect"]
    assert (
        c["stars_incorrect"] >= c["stars_incorrect_false"] + c["stars_incorrect_not_in_catalogue"]
    )
    assert c["stars_observed"] >= c["stars_identified"] and c["stars_false"] == 0
    q = r.rates()
    assert q["success rate (attitude error < 1 deg)"] + q["rate of attitude error > 1 deg"] + q[
        "failure rate (no attitude)"
    ] == pytest.approx(1.0)
    assert q["success rate (attitude error < 1 deg)"] > 0.95
    assert 30 < q["mean attitude error of successes [arcsec]"] < 300
    # the same numbers from an independent per-scene loop
    m, err_sum = _manual_counts(setup, 250, SEED)
    assert (m["truncated"], m["overflow"]) == (c["truncated"], c["overflow"])
    assert (m["ident"], m["gt1"], m["gt30"], m["ok"]) == (
        c["status_identified"],
        c["error_gt_1deg"],
        c["error_gt_30deg"],
        c["success"],
    )
    assert (m["stars"], m["got"], m["correct"], m["wrong_scenes"]) == (
        c["stars_observed"],
        c["stars_identified"],
        c["stars_correct"],
        c["scenes_with_incorrect_star"],
    )
    assert q["mean attitude error of successes [arcsec]"] == pytest.approx(
        err_sum / m["ok"], rel=1e-9
    )


def test_chunk_size_does_not_change_the_metrics(setup, reference_run):
    r50 = mc.run_monte_carlo(setup, 250, SEED, chunk=50, progress=False)
    assert len(r50.chunks) == 5
    assert r50.counts == reference_run.counts
    np.testing.assert_array_equal(r50.histogram, reference_run.histogram)
    other = mc.run_monte_carlo(setup, 100, SEED + 1, chunk=100, progress=False)
    assert other.counts != mc.run_monte_carlo(setup, 100, SEED, chunk=100, progress=False).counts


def test_interrupted_run_resumes_and_extends(setup, reference_run, tmp_path):
    out = tmp_path / "mc"
    part = mc.run_monte_carlo(
        setup, 200, SEED, chunk=50, out_dir=out, progress=False, max_chunks=2
    )  # "interrupted" after 2 of 4 chunks
    assert part.n_scenes == 100 and part.computed == 100
    assert len(list(out.glob("chunk_*.json"))) == 2
    (out / "chunk_0000000100_0000000150.json.tmp99").write_text("{half a fi")  # a dead write
    full = mc.run_monte_carlo(setup, 200, SEED, chunk=50, out_dir=out, progress=False)
    assert full.computed == 100 and full.n_scenes == 200
    direct = mc.run_monte_carlo(setup, 200, SEED, chunk=200, progress=False)
    assert full.counts == direct.counts
    np.testing.assert_array_equal(full.histogram, direct.histogram)
    # a finished run extends to more scenes, with another chunk size, computing only the rest
    longer = mc.run_monte_carlo(setup, 250, SEED, chunk=100, out_dir=out, progress=False)
    assert longer.computed == 50 and longer.counts == reference_run.counts
    again = mc.run_monte_carlo(setup, 250, SEED, chunk=100, out_dir=out, progress=False)
    assert again.computed == 0 and again.counts == reference_run.counts
    assert again.seconds == pytest.approx(longer.seconds)
    chunk = json.loads((out / "chunk_0000000200_0000000250.json").read_text())
    assert chunk["counts"]["scenes"] == 50
    with pytest.raises(ValueError, match="another setup or seed"):
        mc.run_monte_carlo(setup, 250, SEED + 1, out_dir=out, progress=False)


def test_tampered_chunk_stops_the_run_naming_it(setup, tmp_path):
    out = tmp_path / "mc"
    mc.run_monte_carlo(setup, 100, SEED, chunk=50, out_dir=out, progress=False)
    path = out / "chunk_0000000050_0000000100.json"
    data = json.loads(path.read_text())
    data["counts"]["success"] += 1  # one changed digit
    path.write_text(json.dumps(data))
    with pytest.raises(mc.CheckpointError, match=f"{path}: corrupt .*checksum mismatch"):
        mc.run_monte_carlo(setup, 100, SEED, chunk=50, out_dir=out, progress=False)
    path.unlink()  # the documented remedy: the chunk is recomputed, the numbers are the same
    again = mc.run_monte_carlo(setup, 100, SEED, chunk=50, out_dir=out, progress=False)
    direct = mc.run_monte_carlo(setup, 100, SEED, chunk=100, progress=False)
    assert again.computed == 50 and again.counts == direct.counts


@pytest.mark.parametrize(
    "kwargs",
    [dict(n_scenes=2.5), dict(n_scenes=-1), dict(chunk=0), dict(seed=1.9), dict(max_chunks=-1)],
)
def test_run_arguments_are_integers(setup, kwargs):
    args = dict(n_scenes=10, seed=SEED, chunk=10) | kwargs
    with pytest.raises(ValueError, match="must be an integer"):
        unchecked(mc.run_monte_carlo)(setup, progress=False, **args)


def test_plan_covers_without_overlap():
    on_disk = {k: Path(f"{k}") for k in [(0, 50), (50, 100), (100, 300), (120, 170)]}
    plan = mc._plan(on_disk, 250, 100)  # (100, 300) ends past 250: not used
    assert [(s, e) for s, e, _ in plan] == [
        (0, 50),
        (50, 100),
        (100, 120),
        (120, 170),
        (170, 200),
        (200, 250),
    ]
    assert [p is None for *_, p in plan] == [False, False, True, False, True, True]


def test_truncated_and_overflowed_scenes_are_counted_apart(setup):
    small = dataclasses.replace(setup, observation=dataclasses.replace(setup.observation, n_max=12))
    r = mc.run_monte_carlo(small, 100, SEED, chunk=100, progress=False)
    scenes, truth = mc.simulate_range(small, jax.random.PRNGKey(SEED), 0, 100)
    mask, trunc = scenes.mask, truth.truncated
    assert 10 < trunc.sum() < 90
    assert r.counts["truncated"] == trunc.sum() and r.counts["scored"] == 100 - trunc.sum()
    assert r.counts["stars_observed"] == mask[~trunc].sum()
    m, _ = _manual_counts(small, 100, SEED)
    assert m["ident"] == r.counts["status_identified"] and m["got"] == r.counts["stars_identified"]

    def overflowing(db, scenes, cfg):  # a batched identifier whose capacity every 3rd scene hits
        res = identify_reference(db, scenes, cfg)
        res.status[::3] = Status.OVERFLOW
        return res

    flaky = dataclasses.replace(setup, identifier=overflowing)
    r = mc.run_monte_carlo(flaky, 90, SEED, chunk=45, progress=False)
    assert r.counts["overflow"] == 30 and r.counts["scored"] == 60
    m, _ = _manual_counts(setup, 90, SEED, overflowing)
    assert m["ident"] == r.counts["status_identified"] and m["stars"] == r.counts["stars_observed"]
    assert r.rates()["fraction of scenes overflowed (not scored)"] == pytest.approx(1 / 3)


# ----------------------------------------------------------------------------- processes

CHUNK = 50  # the subprocess's chunks: 5 for the 250 scenes of ``reference_run``


def _start_run(out: Path, log: Path) -> subprocess.Popen:
    """``run_monte_carlo`` of the module's setup (250 scenes, SEED) into ``out``, in another
    process. It pauses after each chunk written, so that a chunk on disk means it is mid-run
    (the pause changes when it works, never what it computes)."""
    script = textwrap.dedent(f"""
        import time
        from startrack_jax import montecarlo as mc
        from startrack_jax.starid.config import PyramidConfig
        from startrack_jax.presets import thesis_setup
        setup = thesis_setup("position", PyramidConfig(max_kernels=15))
        write = mc.write_chunk
        def paced(path, payload):
            write(path, payload)
            time.sleep(0.5)
        mc.write_chunk = paced
        mc.run_monte_carlo(setup, 250, {SEED}, chunk={CHUNK}, out_dir={str(out)!r},
                           progress=False)
    """)
    with log.open("w") as err:
        return subprocess.Popen(
            [sys.executable, "-c", script], stdout=subprocess.DEVNULL, stderr=err
        )


def _first_chunk(proc: subprocess.Popen, out: Path, log: Path) -> list[Path]:
    """Wait until ``proc`` has written a chunk; the chunk files then."""
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline:
        chunks = sorted(out.glob("chunk_*.json"))
        if chunks:
            return chunks
        assert proc.poll() is None, f"the run ended early:\n{log.read_text()}"
        time.sleep(0.005)
    proc.kill()
    proc.wait()
    raise AssertionError(f"no chunk after 120 s:\n{log.read_text()}")


def test_sigkilled_run_resumes_to_the_uninterrupted_numbers(setup, reference_run, tmp_path):
    out, log = tmp_path / "mc", tmp_path / "run.log"
    proc = _start_run(out, log)
    try:
        _first_chunk(proc, out, log)
        os.kill(proc.pid, signal.SIGKILL)  # mid-run: no handler, no cleanup
    finally:
        proc.wait(timeout=60)
    assert proc.returncode == -signal.SIGKILL
    done = len(list(out.glob("chunk_*.json")))
    assert 1 <= done < 250 // CHUNK  # it was killed mid-run
    resumed = mc.run_monte_carlo(setup, 250, SEED, chunk=CHUNK, out_dir=out, progress=False)
    assert resumed.computed == 250 - done * CHUNK  # the killed run's chunks are used
    assert resumed.counts == reference_run.counts  # and the totals are exact
    np.testing.assert_array_equal(resumed.histogram, reference_run.histogram)
    assert len(list(out.glob("chunk_*.json"))) == 250 // CHUNK
    again = mc.run_monte_carlo(setup, 250, SEED, chunk=CHUNK, out_dir=out, progress=False)
    assert again.computed == 0 and again.counts == reference_run.counts


def test_a_second_process_cannot_use_a_running_folder(setup, reference_run, tmp_path):
    # the failure: two runs with different seeds into one folder overwrote each
    # other's chunks. Now the second stops before reading or writing anything.
    out, log = tmp_path / "mc", tmp_path / "run.log"
    proc = _start_run(out, log)
    try:
        _first_chunk(proc, out, log)
        for seed in (SEED + 1, SEED):
            with pytest.raises(
                mc.CheckpointError,
                match=re.escape(f"{out} is in use by another Monte Carlo run (PID {proc.pid})"),
            ):
                mc.run_monte_carlo(setup, 250, seed, chunk=CHUNK, out_dir=out, progress=False)
        assert proc.poll() is None  # the refusals did not disturb the running one
        assert proc.wait(timeout=120) == 0, log.read_text()
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert json.loads((out / "manifest.json").read_text())["seed"] == SEED
    finished = mc.run_monte_carlo(setup, 250, SEED, chunk=CHUNK, out_dir=out, progress=False)
    assert finished.computed == 0 and finished.counts == reference_run.counts
    np.testing.assert_array_equal(finished.histogram, reference_run.histogram)
