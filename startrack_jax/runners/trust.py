"""Calibration of the identifier's false-match probability on hostile scenes (not in the
thesis): does P promise no more than it keeps?

P (``starid.acceptance``) is a p-value: for a wrong attitude, Pr(P ≤ α) ≤ α should hold. On
scene sets where every identification is wrong (random points, a mirrored sky) or where wrong
ones are known from the truth (gross: attitude error > 1°; thesis scenes with false stars, a
scale error), the runner counts the wrong answers with P ≤ α for every decade α and compares
the observed rate (per scene, with its Clopper–Pearson 95 % interval) with α. "Optimism" is
the observed rate over α in a decade with at least ``min_events`` wrong answers; the model
must not be optimistic by more than 2× (issue 11), in each set and in all sets pooled (a
mixture of sets keeps the promise if each set does, and events too rare in any one set to
reach ``min_events`` count there). "Hostile scenes" are all but the thesis scenes. Then the
Table 5.9 configuration with and without acceptance at ``threshold``: success, strict (a wrong
star) and gross rates. The identifier runs with the Table 5.9 switches plus the mirror test
(``mirror_test``: a mirrored sky is reported as ``MIRROR_IMAGE``, so it is no answer), and
``position_check`` and ``withhold_confusable`` if asked.

Every scene depends on (seed, scene index) only (the random points too: ``fold_in`` per
scene), so with ``checkpoint_dir`` each chunk of each scene set is a checksummed record
(``checkpoints.record_payload``) written as it is finished: an interrupted run loses only the
chunk in progress, and a later run with a larger ``n_scenes`` reuses every chunk on disk.
With a Dask client the missing records run as its tasks (``montecarlo_dask.task_results``)
and this process writes each as it arrives: the same records, whatever ran them.
"""

from __future__ import annotations

import contextlib
import dataclasses
import hashlib
import math
import re
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import matplotlib.pyplot as plt
import numpy as np
from scipy import stats

from startrack_jax import observe as ob
from startrack_jax.attitude import attitude_error as attitude_errors
from startrack_jax.checkpoints import (
    folder_lock,
    load_record,
    open_folder,
    record_payload,
    source_fingerprint,
    write_chunk,
)
from startrack_jax.montecarlo_dask import client_for, task_results
from startrack_jax.presets import thesis_setup
from startrack_jax.results import RunResult
from startrack_jax.starid import PyramidConfig, Status, identify

DECADES = tuple(10.0**-k for k in range(1, 13))
THESIS_SCENES = "thesis scenes"  # the one set with a sky and no hostility: not counted hostile
POOLED = "all sets pooled"


@dataclass(frozen=True)
class FalseMatchCalibration:
    """Attributes:
    n_scenes: scenes per hostile set. n_points: random points per random-point scene.
    false_star_rate: mean false stars per scene of the "false stars" set (and of the
        before/after comparison); more_false_star_rates: further "false stars" sets.
    scale_error: relative scale error of the "wrong scale" set (1 + scale_error);
        scale_below: a second such set at 1 − scale_error.
    double_fraction, double_sep_arcsec: the "close doubles" set (if the fraction is > 0):
        thesis scenes where each star has, with this probability, a false companion at a
        separation uniform in the interval [″], 0–2 mag fainter, without a colour.
    threshold: acceptance threshold of the before/after comparison.
    position_check, withhold_confusable: identify with those ``PyramidConfig`` switches (off
        in the thesis' v03).
    min_events: wrong answers a decade needs to count in the optimism factor.
    chunk: scenes per simulate/identify call (and per checkpoint record).
    checkpoint_dir: folder for the chunk records (resume / extend); "": none.
    scheduler, workers: the chunk records as Dask tasks on that scheduler or on a local
        cluster of that many workers (``startrack run --scheduler/--workers``, not in
        configs); the records and totals are the same wherever they ran.
    """

    n_scenes: int = 2_000_000
    n_points: int = 10
    false_star_rate: float = 10.0
    more_false_star_rates: tuple[float, ...] = ()
    scale_error: float = 0.02
    scale_below: bool = False
    double_fraction: float = 0.0
    double_sep_arcsec: tuple[float, float] = (30.0, 600.0)
    threshold: float = 1e-3
    position_check: bool = False
    withhold_confusable: bool = False
    min_events: int = 10
    chunk: int = 20_000
    checkpoint_dir: str = ""
    scheduler: str = ""
    workers: int = 0


def _random_points(key: jax.Array, start: int, n: int, k: int, fov_deg: float) -> ob.Scenes:
    """Scenes ``start`` … ``start + n − 1`` of k uniform points in the square FOV, magnitudes
    uniform in [1, 5] (sorted): scene i from ``fold_in(key, i)`` alone."""
    half = math.tan(math.radians(fov_deg / 2))

    def scene(i):
        u = jax.random.uniform(jax.random.fold_in(key, i), (k, 3), jnp.float64)
        return u[:, :2] * (2 * half) - half, u[:, 2] * 4.0 + 1.0

    xy, m = (np.asarray(a) for a in jax.vmap(scene)(jnp.arange(start, start + n)))
    v = np.concatenate([xy, np.ones((n, k, 1))], -1)
    v /= np.linalg.norm(v, axis=-1, keepdims=True)
    # colours unknown (NaN passes the colour filters, as for a monochrome tracker)
    m = np.sort(m, axis=1)
    return ob.Scenes.from_arrays(v, m, np.ones((n, k), bool), np.full((n, k, 2), np.nan))


def _rescaled(scenes: ob.Scenes, factor: float) -> ob.Scenes:
    v = np.asarray(scenes.vectors)
    z = np.where(np.abs(v[..., 2:]) > 0, v[..., 2:], 1.0)
    w = np.concatenate([v[..., :2] / z * factor, np.ones_like(z)], -1)
    w /= np.linalg.norm(w, axis=-1, keepdims=True)
    return dataclasses.replace(scenes, vectors=np.where(np.asarray(scenes.mask)[..., None], w, v))


def _mirrored(scenes: ob.Scenes) -> ob.Scenes:
    return dataclasses.replace(scenes, vectors=np.asarray(scenes.vectors) * [-1.0, 1.0, 1.0])


def _with_close_doubles(
    key: jax.Array,
    start: int,
    scenes: ob.Scenes,
    truth: ob.Truth,
    fraction: float,
    sep_rad: np.ndarray,
) -> tuple[ob.Scenes, ob.Truth]:
    """Scenes ``start`` … with a false companion (truth id −1) beside each star with
    probability ``fraction``: separation uniform in ``sep_rad`` [rad], position angle
    uniform, 0–2 mag fainter, colour unknown (NaN); each scene re-sorted by magnitude. Scene
    i's companions come from ``fold_in(key, i)`` alone."""
    v, m, c = (np.asarray(a) for a in (scenes.vectors, scenes.magnitudes, scenes.colours))
    mask, ids = np.asarray(scenes.mask), np.asarray(truth.ids)
    b, n = mask.shape
    draw = jax.vmap(lambda i: jax.random.uniform(jax.random.fold_in(key, i), (n, 4), jnp.float64))
    u = np.asarray(draw(jnp.arange(start, start + b)))
    sep = sep_rad[0] + u[..., 1] * (sep_rad[1] - sep_rad[0])
    angle = 2 * np.pi * u[..., 2]
    with np.errstate(invalid="ignore", divide="ignore"):  # masked slots may hold zeros
        e1 = np.cross(v, np.array([0.0, 0.0, 1.0]))  # stars lie near +z: e1 is never ~0
        e1 /= np.linalg.norm(e1, axis=-1, keepdims=True)
        e2 = np.cross(v, e1)
        turn = np.cos(angle)[..., None] * e1 + np.sin(angle)[..., None] * e2
        w = np.cos(sep)[..., None] * v + np.sin(sep)[..., None] * turn
        w /= np.linalg.norm(w, axis=-1, keepdims=True)
    vv = np.concatenate([v, w], 1)
    mm = np.concatenate([m, m + 2.0 * u[..., 3]], 1)
    cc = np.concatenate([c, np.full_like(c, np.nan)], 1)
    kk = np.concatenate([mask, mask & (u[..., 0] < fraction)], 1)
    ii = np.concatenate([ids, np.full_like(ids, -1)], 1)
    order = np.argsort(np.where(kk, mm, np.inf), axis=1, kind="stable")

    def take(x: np.ndarray) -> np.ndarray:  # x re-ordered along the stars axis
        return np.take_along_axis(x, order.reshape(order.shape + (1,) * (x.ndim - 2)), 1)

    ii = np.where(take(kk), take(ii), -1)
    out = ob.Scenes(take(vv), take(mm), take(cc), take(kk))
    return out, dataclasses.replace(truth, ids=ii)


def _chunk_outcomes(setup, cfg, scenes, truth):
    """(P of each identified scene or inf, gross wrong, strict wrong, identified)."""
    res = identify(setup.identifier_database, scenes, cfg)  # prepared once
    status = np.asarray(res.status)
    ok = status == Status.IDENTIFIED
    p = np.where(ok, np.asarray(res.false_match), np.inf)
    if truth is None:  # no true sky: every answer is wrong
        return p, ok, ok, ok
    err = np.full(len(ok), np.nan)
    err[ok] = attitude_errors(np.asarray(truth.attitudes)[ok], np.asarray(res.attitudes)[ok])
    gross = ok & (np.degrees(err) > 1.0)
    rows = np.asarray(truth.ids)
    true_id = np.where(rows >= 0, setup.id_map[np.maximum(rows, 0)], -1)
    ids = np.asarray(res.ids)
    strict = ok & np.any((ids >= 0) & (ids != true_id), axis=1)
    return p, gross, strict, ok


class _Records:
    """The run's chunk records in ``checkpoint_dir`` (none where it is ""): a record on disk is
    read and checked, a missing one computed and written at once (atomically)."""

    def __init__(self, p: FalseMatchCalibration, seed: int, stack: contextlib.ExitStack):
        h = hashlib.sha256()  # n_scenes left out: a longer run extends a shorter one's records
        where = dict(n_scenes=0, checkpoint_dir="", scheduler="", workers=0)
        h.update(repr(dataclasses.replace(p, **where)).encode())
        h.update(f"seed {int(seed)}\n".encode())
        h.update(source_fingerprint((__name__,)).encode())  # records of other code never mix
        self.fingerprint = h.hexdigest()
        self.folder = Path(p.checkpoint_dir) if p.checkpoint_dir else None
        if self.folder is not None:
            self.folder.mkdir(parents=True, exist_ok=True)
            stack.enter_context(folder_lock(self.folder))
            info = dict(label="false-match calibration", seed=int(seed), params=repr(p))
            open_folder(self.folder, self.fingerprint, info)

    def _path(self, job: tuple) -> Path | None:
        if self.folder is None:
            return None
        return self.folder / f"{re.sub(r'[^a-z0-9]+', '-', _record_name(job).lower())}.json"

    def read(self, jobs: list[tuple], check_for: Callable[[tuple], Callable]) -> dict:
        """job → data of every job whose record is on disk (each checked; a bad one raises
        ``CheckpointError`` naming its file)."""
        out = {}
        for job in jobs:
            path = self._path(job)
            if path is not None and path.exists():
                out[job] = load_record(path, self.fingerprint, _record_name(job), check_for(job))
        return out

    def write(self, job: tuple, data: Any) -> Any:
        """Writes job's record at once (atomically) if there is a folder; returns ``data``."""
        path = self._path(job)
        if path is not None:
            write_chunk(path, record_payload(self.fingerprint, _record_name(job), data))
        return data


def _record_name(job: tuple) -> str:
    return f"{job[1]} {job[2]:010d} {job[3]:010d}"  # job: (kind, set or comparison, start, stop)


def _wrong_p_check(n: int) -> Callable[[Any], str | None]:
    def check(data: Any) -> str | None:
        if not isinstance(data, dict) or set(data) != {"scenes", "wrong_p"}:
            return "not a {scenes, wrong_p} record"
        if data["scenes"] != n:
            return f"{data['scenes']!r} scenes, its range holds {n}"
        wp = data["wrong_p"]
        if not isinstance(wp, list) or len(wp) > n:
            return "wrong_p is not a list of at most one P per scene"
        if not all(isinstance(x, float | int) and 0 <= x <= 1 for x in wp):
            return "a P outside [0, 1]"
        return None

    return check


def _counts_check(n: int) -> Callable[[Any], str | None]:
    def check(data: Any) -> str | None:
        ok = isinstance(data, list) and len(data) == 4
        ok = ok and all(isinstance(x, int) and not isinstance(x, bool) and x >= 0 for x in data)
        if not ok:
            return "not four non-negative integer counts"
        scenes, success, strict, gross = data
        if scenes != n or success + gross > n or strict > n:
            return f"counts {data} do not fit {n} scenes"
        return None

    return check


def run_false_match_calibration(
    p: FalseMatchCalibration, seed: int, client: Any = None
) -> RunResult:
    """The calibration (module docstring); the chunk records run as tasks of ``client`` if
    given, else of the cluster ``p.scheduler``/``p.workers`` name, else in this process."""
    with contextlib.ExitStack() as stack:
        records = _Records(p, seed, stack)
        if client is None:
            client = stack.enter_context(client_for(p.scheduler or None, p.workers or None))
        return _calibrate(p, seed, records, client)


def _base(p: FalseMatchCalibration) -> PyramidConfig:
    """The identifier: the Table 5.9 switches (v03), the mirror test, the position check and
    the confusable stars withheld if asked; no acceptance."""
    return dataclasses.replace(
        PyramidConfig.v03(),
        mirror_test=True,
        position_check=p.position_check,
        withhold_confusable=p.withhold_confusable,
    )


def _scene_sets(setup, p: FalseMatchCalibration, seed: int) -> dict[str, Callable]:
    """Scene set name → make(start, n) → (scenes, truth or None where there is no sky)."""
    fov = setup.observation.fov_deg
    key = jax.random.PRNGKey(seed)
    points_key = jax.random.fold_in(key, 0x504F494E)  # "POIN": apart from the simulator's
    doubles_key = jax.random.fold_in(key, 0x44424C45)  # "DBLE"

    def simulated(obs, start, n):
        return _simulated(setup, obs, seed, start, n)

    def rescaled(factor):
        def make(start, n):
            scenes, truth = simulated(setup.observation, start, n)
            return _rescaled(scenes, factor), truth

        return make

    def doubled(start, n):
        scenes, truth = simulated(setup.observation, start, n)
        sep = np.radians(np.asarray(p.double_sep_arcsec) / 3600)
        return _with_close_doubles(doubles_key, start, scenes, truth, p.double_fraction, sep)

    def false_stars(rate):
        return lambda s, n: simulated(_with_false_stars(setup, rate), s, n)

    sets = {
        "random points": lambda s, n: (_random_points(points_key, s, n, p.n_points, fov), None),
        "mirrored sky": lambda s, n: (_mirrored(simulated(setup.observation, s, n)[0]), None),
        f"scale {1 + p.scale_error:g}": rescaled(1 + p.scale_error),
        f"false stars {p.false_star_rate:g}": false_stars(p.false_star_rate),
        THESIS_SCENES: lambda s, n: simulated(setup.observation, s, n),
    }
    if p.scale_below:  # the sets added after the first five
        sets[f"scale {1 - p.scale_error:g}"] = rescaled(1 - p.scale_error)
    for rate in p.more_false_star_rates:
        sets[f"false stars {rate:g}"] = false_stars(rate)
    if p.double_fraction > 0:
        sets["close doubles"] = doubled
    return sets


def _simulated(setup, obs: ob.ObservationConfig, seed: int, start: int, n: int):
    """Scenes ``start`` … ``start + n − 1`` of ``obs`` and their truth: one key for all."""
    return ob.simulate(setup.index, obs, jax.random.PRNGKey(seed), n, start=start)


def _with_false_stars(setup, rate: float) -> ob.ObservationConfig:
    return dataclasses.replace(setup.observation, false_stars=ob.FalseStars(rate=rate))


def _comparisons(setup, p: FalseMatchCalibration) -> dict[str, tuple[Any, PyramidConfig]]:
    """Before/after tag → (observation config, identifier config)."""
    out = {}
    for label, obs in (
        ("Table 5.9", setup.observation),
        ("with false stars", _with_false_stars(setup, p.false_star_rate)),
    ):
        for accept in (None, p.threshold):
            tag = f"{label}, {'no acceptance' if accept is None else f'P < {accept:g}'}"
            out[tag] = obs, dataclasses.replace(_base(p), max_false_match=accept)
    return out


def _record(
    setup, p: FalseMatchCalibration, seed: int, kind: str, name: str, start: int, stop: int
):
    """One chunk record's data (a Dask task or a call here): ``kind`` "wrong_p" gives the P of
    every wrong answer of scene set ``name``; "counts" gives [scenes, success, strict, gross]
    of comparison ``name``."""
    if kind == "wrong_p":
        scenes, truth = _scene_sets(setup, p, seed)[name](start, stop - start)
        prob, gross, _, _ = _chunk_outcomes(setup, _base(p), scenes, truth)
        return dict(scenes=stop - start, wrong_p=[float(x) for x in prob[gross]])
    obs, cfg = _comparisons(setup, p)[name]
    scenes, truth = _simulated(setup, obs, seed, start, stop - start)
    _, gross, strict, ok = _chunk_outcomes(setup, cfg, scenes, truth)
    return [stop - start, *(int(np.sum(x)) for x in (ok & ~gross, strict, gross))]


def _calibrate(p: FalseMatchCalibration, seed: int, records: _Records, client: Any) -> RunResult:
    setup = thesis_setup("magnitude", _base(p))
    chunks = [(s, min(s + p.chunk, p.n_scenes)) for s in range(0, p.n_scenes, p.chunk)]
    names = list(_scene_sets(setup, p, seed))
    jobs = [("wrong_p", name, s, e) for name in names for s, e in chunks]
    jobs += [("counts", tag, s, e) for tag in _comparisons(setup, p) for s, e in chunks]
    checks = {"wrong_p": _wrong_p_check, "counts": _counts_check}
    data = records.read(jobs, lambda job: checks[job[0]](job[3] - job[2]))
    todo = [(p, seed, *job) for job in jobs if job not in data]
    for (_, _, *job), got in task_results(_record, setup, todo, client):
        data[tuple(job)] = records.write(tuple(job), got)

    rows, q, curves = [], {}, {}
    worst = 0.0
    for name in names:
        parts = [data[("wrong_p", name, s, e)] for s, e in chunks]
        wp = np.array([x for part in parts for x in part["wrong_p"]], np.float64)
        n_total = sum(part["scenes"] for part in parts)
        counts = np.array([np.sum(wp <= a) for a in DECADES])
        curves[name] = (counts, n_total)
        rows += _decade_rows(name, counts, n_total)
        worst = max(worst, _optimism(counts, n_total, p.min_events))
        q[f"wrong answers with P <= {p.threshold:g}, {name}"] = float(np.sum(wp <= p.threshold))
    pooled = sum(c for c, _ in curves.values()), sum(n for _, n in curves.values())
    rows += _decade_rows(POOLED, *pooled)
    q["largest optimism factor (decades with enough events)"] = worst
    q["largest optimism factor, all sets pooled"] = _optimism(*pooled, p.min_events)
    q["hostile scenes"] = float(sum(n for k, (_, n) in curves.items() if k != THESIS_SCENES))
    for tag in _comparisons(setup, p):
        tot = np.sum([data[("counts", tag, s, e)] for s, e in chunks], axis=0)
        q[f"success rate, {tag}"] = tot[1] / tot[0]
        q[f"strict misidentification rate, {tag}"] = tot[2] / tot[0]
        q[f"gross misidentifications, {tag}"] = float(tot[3])
    curves[POOLED] = pooled
    return RunResult(q, {"reliability": rows}, {"reliability": _figure(curves, p.n_scenes)})


def _decade_rows(name: str, counts: np.ndarray, n_total: int) -> list[dict[str, Any]]:
    """One row per decade α: wrong answers with P ≤ α, per scene, Clopper–Pearson 95 %."""
    rows = []
    for a, c in zip(DECADES, counts):
        hi = stats.beta.ppf(0.975, c + 1, n_total - c) if c < n_total else 1.0
        lo = stats.beta.ppf(0.025, c, n_total - c + 1) if c > 0 else 0.0
        row = dict(set=name, alpha=a, wrong_with_p_le_alpha=int(c), scenes=n_total)
        rows.append(row | dict(rate=c / n_total, rate_lo95=lo, rate_hi95=hi))
    return rows


def _optimism(counts: np.ndarray, n_total: int, min_events: int) -> float:
    """The largest observed rate / α over the decades with at least ``min_events`` events."""
    return max((c / n_total / a for a, c in zip(DECADES, counts) if c >= min_events), default=0.0)


def _figure(curves: dict[str, tuple[np.ndarray, int]], n_scenes: int):
    """Wrong answers with P ≤ α per scene against α, one line per scene set."""
    fig, ax = plt.subplots(figsize=(6, 4.5))
    a = np.array(DECADES)
    ax.plot(a, a, "k--", lw=1, label="promise: rate = α")
    for name, (counts, n_total) in curves.items():
        rate = counts / n_total
        shown = counts > 0
        ax.plot(a[shown], rate[shown], "o-", ms=4, label=name)
        if np.any(~shown):  # no event: the 95 % upper limit, drawn as an arrow marker
            ax.plot(a[~shown], np.full(np.sum(~shown), 3.0 / n_total), "v", ms=5, alpha=0.5)
    ax.set(
        xscale="log",
        yscale="log",
        xlabel="predicted false-match probability α",
        ylabel="wrong answers with P ≤ α, per scene",
        title=f"{n_scenes} scenes per set; ▽ = no event (95 % upper limit 3/N)",
    )
    ax.legend(fontsize=7)
    fig.tight_layout()
    return fig


__all__ = ["FalseMatchCalibration", "run_false_match_calibration"]
