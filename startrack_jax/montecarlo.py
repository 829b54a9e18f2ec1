"""Monte Carlo runs of a star identifier (thesis §5.4, Tables 5.3–5.9), chunked and resumable.

A run is the scenes 0 … n − 1 of ``observe.simulate`` under one PRNG key, each identified and
scored. Scores are integer counts per chunk of scenes, written to ``out_dir`` as one small JSON
per chunk (atomic, checksummed: ``checkpoints``) next to a manifest holding the run's
fingerprint; a later call with the same setup and seed reuses every chunk on disk, so an
interrupted run resumes and a finished one extends to more scenes. Counts of different chunks
simply add. The fingerprint covers the setup's data, the seed and the source of every project
module this one and the identifier import (``checkpoints.source_fingerprint``), so a chunk of
another run (or of edited code, the scoring here included) is never mixed in; a chunk that fails
its checks stops the run with its name; a lock keeps two runs out of one folder.

Independence of the chunking: scene i depends on (seed, i) only (``observe``), but XLA may
vectorise batches of different sizes differently (last-bit differences, which can flip a
borderline pair-tolerance test). Scenes are therefore always simulated in blocks of
``setup.block`` scenes aligned to multiples of ``block`` (``simulate(…, block, start=b·block)``)
and sliced, so every scene is computed by the same compiled call whatever the chunk size; the
sum of attitude errors is kept as an integer (nano-arcseconds), so it adds exactly.

Metrics (§5.4.3), over the *scored* scenes: scenes the simulator flagged ``truncated`` (a
capacity dropped stars) and scenes the identifier answered ``OVERFLOW`` are counted apart and
never scored. Attitude error: Eq. 4.8 (the thesis' first-order θ ≈ ‖C_E − C_T‖_F/√2) unless
``setup.exact_error``. Table columns: rate of error > 1° (both severe classes), rate of
error > 30°, success rate (attitude with error ≤ 1°), failure rate (no attitude: every status
but IDENTIFIED), mean error of the successes, run time; and per star (what PTASE could not
check) the correct and incorrect identifications as ``scoring`` defines them. A histogram of
the attitude errors of identified scenes has logarithmic bins (``HIST_EDGES_ARCSEC``).
"""

from __future__ import annotations

import contextlib
import dataclasses
import hashlib
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import jax
import numpy as np
from tqdm.auto import tqdm  # a widget in Jupyter, text elsewhere

from . import observe as ob
from .checkpoints import CheckpointError as CheckpointError  # re-exported
from .checkpoints import (
    chunk_name,
    chunk_payload,
    folder_lock,
    load_chunk,
    open_folder,
    source_fingerprint,
    write_chunk,
)
from .checkpoints import plan as _plan
from .errors import UsageError
from .montecarlo_dask import chunk_results
from .scoring import Score, score
from .scoring import identification_rows as identification_rows  # re-exported
from .starid.config import PyramidConfig, Status
from .starid.device_database import DeviceDatabase, prepare_database
from .starid.pairs import PairDatabase
from .starid.pyramid import identify

ARCSEC_PER_RAD = 180 * 3600 / math.pi
NAS_PER_ARCSEC = 10**9  # integer unit of the error sums (nano-arcsecond)
FORMAT_VERSION = 2  # 2: chunks carry a sha256; source-derived fingerprint
# [0, 0.1″), then 10 bins per decade from 0.1″ to 10⁶″ (Eq. 4.8 never exceeds 2 rad ≈ 4.1e5″)
HIST_EDGES_ARCSEC = np.concatenate([[0.0], np.logspace(-1, 6, 71)])

COUNT_KEYS = (
    "scenes",
    "truncated",
    "overflow",
    "scored",
    "status_identified",
    "status_no_match",
    "status_ambiguous",
    "status_too_few_stars",
    "status_gave_up",
    "status_rejected",
    "status_mirror_image",
    "error_gt_1deg",
    "error_gt_30deg",
    "success",
    "attitude_nonfinite",
    "success_error_sum_nas",
    "success_error_sq_sum_mas2",
    "stars_observed",
    "stars_false",
    "stars_not_in_identification_catalogue",
    "stars_identified",
    "stars_correct",
    "stars_incorrect",
    "stars_incorrect_false",
    "stars_incorrect_not_in_catalogue",
    "scenes_with_incorrect_star",
)
# "status_identified", …: every status but OVERFLOW (counted as "overflow", apart)
_STATUS_KEYS = {s: f"status_{s.name.lower()}" for s in Status if s != Status.OVERFLOW}


@dataclass(frozen=True)
class MonteCarloSetup:
    """Everything a run needs besides the seed.

    Attributes:
        index: ``observe.build_sky_index`` of the observation catalogue.
        observation: the simulator configuration.
        database: Pyramid's databases of the identification catalogue.
        pyramid: the identifier's switches.
        id_map: identification-catalogue row of each observation-catalogue row (−1: absent),
            ``(N_obs,)`` — ``Truth.ids`` index the observation catalogue.
        block: scenes per simulator call (aligned blocks, module docstring).
        exact_error: Eq. 4.7 instead of the thesis' Eq. 4.8.
        identifier: ``f(database, scenes, pyramid)`` returning ids ``(B, n)``, status ``(B,)``
            and attitudes ``(B, 3, 3)`` (default the batched JAX Pyramid, ``starid.identify``;
            ``starid.identify_reference`` gives the same outcomes, ~20× slower).
        label: free text stored in the manifest.
        database_tolerance_arcsec: δθ [″] to prepare the database for (None: the pyramid's);
            a larger one serves a δθ sweep with one compile, same outcomes.
        identifier_database: set on construction: ``database`` prepared once for
            ``starid.identify``, ``database`` itself for any other identifier.
    """

    index: ob.SkyIndex
    observation: ob.ObservationConfig
    database: PairDatabase
    pyramid: PyramidConfig
    id_map: np.ndarray
    block: int = 100
    exact_error: bool = False
    identifier: Callable[..., Any] = field(default=identify, compare=False)
    label: str = ""
    database_tolerance_arcsec: float | None = None
    identifier_database: PairDatabase | DeviceDatabase = field(
        init=False, repr=False, compare=False
    )

    def __post_init__(self) -> None:
        if self.block < 1:
            raise ValueError("block must be >= 1")
        ids = np.asarray(self.index.ids)
        if len(self.id_map) <= max(int(ids.max()), 0):
            raise ValueError("id_map must cover every observation-catalogue row of the index")
        tolerance = self.database_tolerance_arcsec or self.pyramid.tolerance_arcsec
        prepared = self.database
        if self.identifier is identify:
            prepared = prepare_database(self.database, tolerance)
        object.__setattr__(self, "identifier_database", prepared)

    def fingerprint(self, seed: int) -> str:
        """Hash of everything that determines the counts (seed included)."""
        h = hashlib.sha256()
        cfg = self.observation
        curves = cfg.curves or ob.analytic_curves()
        static = dataclasses.replace(cfg, curves=None)
        parts = [
            repr(static),
            repr(self.pyramid),
            str(self.block),
            str(self.exact_error),
            f"{getattr(self.identifier, '__module__', '')}."
            f"{getattr(self.identifier, '__qualname__', repr(self.identifier))}",
            str(int(seed)),
            str(FORMAT_VERSION),
            repr((curves.magx0, curves.step)),
            str(self.database.min_sep_deg),
            str(self.database.fov_deg),
            str(self.database.kvector.size),
        ]
        h.update("\n".join(parts).encode())
        roots = (__name__, getattr(self.identifier, "__module__", None) or __name__)
        h.update(source_fingerprint(roots).encode())  # chunks of other code never mix
        for a in (
            curves.detection,
            curves.centroid_sigma_px,
            curves.magnitude_sigma,
            curves.magnitude_bias,
            self.index.vectors,
            self.index.magnitudes,
            self.index.colours,
            self.index.ids,
            self.database.vectors,
            self.database.magnitudes,
            self.database.colours,
            self.database.pairs,
            self.id_map,
        ):
            h.update(np.ascontiguousarray(np.asarray(a)).tobytes())
        return h.hexdigest()


# ----------------------------------------------------------------------------- scoring


def tally(sc: Score) -> tuple[dict[str, int], np.ndarray]:
    """Integer counts (``COUNT_KEYS``) and the attitude-error histogram of a scored batch: the
    severity classes and per-star counts over the *scored* scenes only (module docstring)."""
    c = dict.fromkeys(COUNT_KEYS, 0)
    c["scenes"], c["truncated"] = len(sc.status), int(sc.truncated.sum())
    c["overflow"], c["scored"] = int(sc.overflow.sum()), int(sc.scored.sum())
    for s, key in _STATUS_KEYS.items():
        c[key] = int(np.sum(sc.scored & (sc.status == s)))
    ident = sc.scored & sc.identified
    err_arcsec = sc.error * ARCSEC_PER_RAD
    finite = ident & np.isfinite(sc.error)
    gt1 = finite & (err_arcsec > 3600.0)
    ok = finite & (err_arcsec <= 3600.0)
    c["error_gt_1deg"] = int(gt1.sum())
    c["error_gt_30deg"] = int(np.sum(gt1 & (err_arcsec > 108000.0)))
    c["success"], c["attitude_nonfinite"] = int(ok.sum()), int(np.sum(ident & ~finite))
    c["success_error_sum_nas"] = int(
        np.sum(np.rint(err_arcsec[ok] * NAS_PER_ARCSEC).astype(np.int64))
    )
    c["success_error_sq_sum_mas2"] = int(
        np.sum(np.rint((err_arcsec[ok] * 1e3) ** 2).astype(np.int64))
    )
    hist = np.histogram(err_arcsec[finite], HIST_EDGES_ARCSEC)[0].astype(np.int64)
    keep = sc.scored[:, None]  # per star, scored scenes only
    wrong = sc.incorrect & keep
    c["stars_observed"] = int(np.sum(sc.observed & keep))
    c["stars_false"] = int(np.sum(sc.false_star & keep))
    c["stars_not_in_identification_catalogue"] = int(np.sum(sc.not_in_catalogue & keep))
    c["stars_identified"], c["stars_correct"] = (
        int(np.sum(sc.got & keep)),
        int(np.sum(sc.correct & keep)),
    )
    c["stars_incorrect"] = int(wrong.sum())
    c["stars_incorrect_false"] = int(np.sum(wrong & sc.false_star))
    c["stars_incorrect_not_in_catalogue"] = int(np.sum(wrong & sc.not_in_catalogue))
    c["scenes_with_incorrect_star"] = int(np.sum(wrong.any(axis=1)))
    return c, hist


# ----------------------------------------------------------------------------- running


def simulate_range(
    setup: MonteCarloSetup, key: jax.Array, start: int, stop: int
) -> tuple[ob.Scenes, ob.Truth]:
    """Scenes ``start … stop − 1`` and their truth (numpy-backed), simulated in aligned blocks
    (module docstring)."""
    b = setup.block
    parts = [
        jax.tree.map(np.asarray, ob.simulate(setup.index, setup.observation, key, b, start=first))
        for first in range(start // b * b, stop, b)
    ]
    cut = slice(start - start // b * b, stop - start // b * b)
    return jax.tree.map(lambda *xs: np.concatenate(xs)[cut], *parts)


def run_chunk(
    setup: MonteCarloSetup, key: jax.Array, start: int, stop: int
) -> tuple[dict[str, int], np.ndarray]:
    """Simulate, identify and score scenes ``start … stop − 1``."""
    scenes, truth = simulate_range(setup, key, start, stop)
    res = setup.identifier(setup.identifier_database, scenes, setup.pyramid)
    return tally(score(scenes, truth, res, setup.id_map, setup.exact_error))


@dataclass(frozen=True)
class MonteCarloResult:
    """Summed counts of a run over scenes 0 … ``n_scenes`` − 1.

    Attributes:
        n_scenes: scenes simulated (scored + truncated + overflow).
        counts: ``COUNT_KEYS`` → int.
        histogram: counts per bin of ``edges_arcsec`` (attitude errors of identified scenes).
        edges_arcsec: histogram bin edges [″].
        seconds: wall time of simulation + identification + scoring, summed over the chunks
            (chunks from an earlier call included; compilation excluded).
        chunks: (start, stop) of the chunks summed.
        computed: scenes computed by this call (the others came from disk).
    """

    n_scenes: int
    counts: dict[str, int]
    histogram: np.ndarray
    edges_arcsec: np.ndarray
    seconds: float
    chunks: tuple[tuple[int, int], ...]
    computed: int = 0

    def rates(self) -> dict[str, float]:
        """The Tables 5.3–5.9 columns and the per-star rates (fractions, not %)."""
        c = self.counts
        n = max(c["scored"], 1)
        n_ok = max(c["success"], 1)
        mean = c["success_error_sum_nas"] / NAS_PER_ARCSEC / n_ok if c["success"] else math.nan
        mean_sq = c["success_error_sq_sum_mas2"] / 1e6 / n_ok
        sd = math.sqrt(max(mean_sq - mean**2, 0.0)) if c["success"] else math.nan
        stars, got = max(c["stars_observed"], 1), max(c["stars_identified"], 1)
        return {
            "rate of attitude error > 1 deg": c["error_gt_1deg"] / n,
            "rate of attitude error > 30 deg": c["error_gt_30deg"] / n,
            "success rate (attitude error < 1 deg)": c["success"] / n,
            "failure rate (no attitude)": (c["scored"] - c["status_identified"]) / n,
            "mean attitude error of successes [arcsec]": mean,
            "run time per 1e6 scenes [s]": self.seconds / max(self.n_scenes, 1) * 1e6,
            "rate of attitude error > 1 deg, 1-sigma": math.sqrt(c["error_gt_1deg"]) / n,
            "rate of attitude error > 30 deg, 1-sigma": math.sqrt(c["error_gt_30deg"]) / n,
            "std of attitude error of successes [arcsec]": sd,
            "rate of scenes with a misidentified star": c["scenes_with_incorrect_star"] / n,
            "star correct identification rate (per observed star)": c["stars_correct"] / stars,
            "star incorrect identification rate (per observed star)": c["stars_incorrect"] / stars,
            "star incorrect identification rate (per identified star)": c["stars_incorrect"] / got,
            "fraction of observed stars not in the identification catalogue": c[
                "stars_not_in_identification_catalogue"
            ]
            / stars,
            "fraction of scenes truncated (not scored)": c["truncated"] / max(self.n_scenes, 1),
            "fraction of scenes overflowed (not scored)": c["overflow"] / max(self.n_scenes, 1),
        }


def run_monte_carlo(
    setup: MonteCarloSetup,
    n_scenes: int,
    seed: int,
    chunk: int = 1000,
    out_dir: str | Path | None = None,
    progress: bool = True,
    max_chunks: int | None = None,
    client: Any = None,
) -> MonteCarloResult:
    """Run (or resume, or extend) the Monte Carlo of ``setup`` over scenes 0 … n − 1.

    Args:
        setup: ``presets.thesis_setup(...)`` or any ``MonteCarloSetup``.
        n_scenes: scenes in the run.
        seed: PRNG seed (scene i uses ``fold_in(PRNGKey(seed), i)``).
        chunk: scenes per chunk (the unit of checkpointing); results do not depend on it.
        out_dir: folder for the manifest and chunk files; None: nothing is written.
        progress: a progress bar (tqdm.auto: a widget in Jupyter, text elsewhere).
        max_chunks: stop after computing this many new chunks (an interrupted run; the result
            then covers only the chunks done, ``n_scenes`` is their scene count).
        client: a ``dask.distributed.Client``: chunks run as its tasks (``montecarlo_dask``);
            checkpoints and totals are those of a run in this process, bit for bit.

    Raises:
        UsageError (a ``ValueError``): ``n_scenes``, ``chunk``, ``seed`` or ``max_chunks`` not
            integers in range.
        CheckpointError (a ``UsageError``): ``out_dir`` holds a run with another setup or
            seed, is used by another run at the same time (lock), or holds a chunk that fails
            its checks (``checkpoints.load_chunk``; the run stops, naming the file).
    """
    for name, value, lo in (
        ("n_scenes", n_scenes, 0),
        ("chunk", chunk, 1),
        ("seed", seed, 0),
        ("max_chunks", 0 if max_chunks is None else max_chunks, 0),
    ):
        if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < lo:
            raise UsageError(f"{name} must be an integer >= {lo}, got {value!r}")
    fp = setup.fingerprint(seed)
    out = None if out_dir is None else Path(out_dir)
    with contextlib.ExitStack() as stack:
        existing: dict[tuple[int, int], Path] = {}
        if out is not None:
            out.mkdir(parents=True, exist_ok=True)
            stack.enter_context(folder_lock(out))
            existing = open_folder(
                out,
                fp,
                dict(
                    seed=int(seed),
                    label=setup.label,
                    format=FORMAT_VERSION,
                    pyramid=repr(setup.pyramid),
                    observation=repr(dataclasses.replace(setup.observation, curves=None)),
                    edges_arcsec=HIST_EDGES_ARCSEC.tolist(),
                ),
            )
        return _run_plan(
            setup,
            seed,
            fp,
            _plan(existing, n_scenes, chunk),
            n_scenes,
            chunk,
            out,
            progress,
            max_chunks,
            client,
        )


def _run_plan(
    setup: MonteCarloSetup,
    seed: int,
    fp: str,
    plan,
    n_scenes: int,
    chunk: int,
    out: Path | None,
    progress: bool,
    max_chunks: int | None,
    client: Any = None,
) -> MonteCarloResult:
    key = jax.random.PRNGKey(seed)
    todo = [(s, e) for s, e, p in plan if p is None]
    todo = todo if max_chunks is None else todo[:max_chunks]
    if todo and client is None:  # compile the simulator and identifier outside timed chunks
        warm = ob.simulate(setup.index, setup.observation, key, setup.block)[0]
        size = min(chunk, n_scenes)
        tiled = jax.tree.map(lambda x: np.resize(np.asarray(x), (size,) + x.shape[1:]), warm)
        jax.block_until_ready(setup.identifier(setup.database, tiled, setup.pyramid).status)
    counts = dict.fromkeys(COUNT_KEYS, 0)
    hist = np.zeros(len(HIST_EDGES_ARCSEC) - 1, np.int64)
    seconds, used, done = 0.0, [], {}
    n_todo = sum(e - s for s, e, p in plan if p is None)
    bar = tqdm(
        total=n_scenes,
        initial=n_scenes - n_todo,
        unit="scene",
        disable=not progress,
        desc="Monte Carlo",
        dynamic_ncols=True,
    )
    try:  # each finished chunk is checkpointed at once, wherever it ran
        for (s, e), (c, h, dt) in chunk_results(run_chunk, setup, key, todo, client):
            if out is not None:
                write_chunk(out / chunk_name(s, e), chunk_payload(fp, s, e, c, h, dt))
            done[(s, e)] = (c, h, dt)
            bar.update(e - s)
    finally:
        bar.close()
    for s, e, p in plan:  # tallies in plan order: exact, whatever the completion order
        if p is not None:
            c, h, dt = load_chunk(p, fp, s, e, COUNT_KEYS, len(hist))
        elif (s, e) in done:
            c, h, dt = done[(s, e)]
        else:
            break  # max_chunks reached
        for k in COUNT_KEYS:
            counts[k] += int(c[k])
        hist += h
        seconds += float(dt)
        used.append((s, e))
    computed = sum(e - s for s, e in done)
    n_done = sum(e - s for s, e in used)
    return MonteCarloResult(
        n_done, counts, hist, HIST_EDGES_ARCSEC.copy(), seconds, tuple(used), computed
    )
