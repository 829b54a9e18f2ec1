"""Tracking mode on simulated slews (issue 11; not in the thesis): ``starid.track`` frame after
frame against the lost-in-space Pyramid on the same frames.

``n_sequences`` trackers run side by side (the batch), each through ``n_frames`` frames of a
slew (``sequences.slew_sequences``) observed with the Table 5.9 observation model. Frame 0 of
every sequence, and every frame whose prior is missing or too old, goes to the lost-in-space
identifier (``tracking.reacquire``); every other frame is tracked from the previous frame's
answer (no propagation: the prior lags by one frame's slew, so the prior error bound is
``prior_error_deg`` per frame since the last answer). A fraction ``lost_frame_rate`` of frames
is blank (no star: a blinded or dropped frame), to measure reacquisition. The same frames also
go through ``identify`` alone, for the rates and the time per frame side by side; times are
the identifiers' calls only (simulation excluded; frame 0, which compiles, not timed), on this
machine.
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass

import jax
import jax.numpy as jnp
import matplotlib.pyplot as plt
import numpy as np

from startrack_jax import observe as ob
from startrack_jax.montecarlo import tally
from startrack_jax.presets import thesis_setup
from startrack_jax.results import RunResult
from startrack_jax.scoring import Score, score
from startrack_jax.sequences import slew_sequences
from startrack_jax.starid import PyramidConfig, Status, identify, prepare_database
from startrack_jax.starid.tracking import TrackingConfig, prepare_tracking, reacquire, track


@dataclass(frozen=True)
class TrackingSequences:
    """Attributes:
    n_sequences: trackers in the batch. n_frames: frames per sequence.
    rate_deg_s: slew rate [deg/s]. frame_rate_hz: frames per second.
    jitter_arcsec: per-axis attitude jitter per frame [″].
    prior_error_deg: the tracker's bound on its prior's error per frame of age [deg].
    max_window_deg: the tracking table's widest window; an older prior is not used.
    lost_frame_rate: fraction of blank frames. false_star_rate: mean false stars per frame.
    centroid_sigma_arcsec, k_sigma, max_false_match: ``TrackingConfig``.
    max_false_match_lost_in_space: the lost-in-space identifier's acceptance (None: off).
    withhold_confusable: the confusable-star rule in both identifiers (``TrackingConfig`` and
        ``PyramidConfig``'s switch of that name).
    """

    n_sequences: int = 10_000
    n_frames: int = 100
    rate_deg_s: float = 1.0
    frame_rate_hz: float = 10.0
    jitter_arcsec: float = 10.0
    prior_error_deg: float = 0.2
    max_window_deg: float = 1.0
    lost_frame_rate: float = 0.01
    false_star_rate: float = 0.0
    centroid_sigma_arcsec: float = 100.0
    k_sigma: float = 5.0
    max_false_match: float = 1e-6
    max_false_match_lost_in_space: float | None = None
    withhold_confusable: bool = False


def _timed(f):
    t0 = time.perf_counter()
    out = jax.block_until_ready(f())
    return out, time.perf_counter() - t0


def _tally(sc: Score, extra=None) -> dict[str, int]:
    """Scene and star counts (``montecarlo.tally``) of the scored frames of one
    ``scoring.Score``, restricted to the ``extra`` frames."""
    rows = slice(None) if extra is None else np.flatnonzero(extra)
    c, _ = tally(Score(*(np.asarray(x)[rows] for x in sc)))
    return {
        "frames": c["scored"],
        "identified": c["status_identified"],
        "gross": c["error_gt_1deg"],
        "strict": c["scenes_with_incorrect_star"],
        "stars_identified": c["stars_identified"],
        "stars_incorrect": c["stars_incorrect"],
    }


def _add(total: dict[str, int], part: dict[str, int]) -> None:
    for k, v in part.items():
        total[k] = total.get(k, 0) + v


def run_tracking_sequences(p: TrackingSequences, seed: int) -> RunResult:
    pyramid = dataclasses.replace(
        PyramidConfig.v03(),
        mirror_test=True,
        max_false_match=p.max_false_match_lost_in_space,
        withhold_confusable=p.withhold_confusable,
    )
    setup = thesis_setup("magnitude", pyramid)
    obs = dataclasses.replace(setup.observation, false_stars=ob.FalseStars(p.false_star_rate))
    device_db = prepare_database(setup.database, pyramid.tolerance_arcsec)
    tdb = prepare_tracking(setup.database, p.max_window_deg)
    cfg = TrackingConfig(
        p.centroid_sigma_arcsec,
        p.k_sigma,
        p.max_false_match,
        withhold_confusable=p.withhold_confusable,
    )
    rng = np.random.default_rng(seed)
    key = jax.random.PRNGKey(seed)
    s = p.n_sequences
    att = slew_sequences(rng, s, p.n_frames, p.rate_deg_s, p.frame_rate_hz, p.jitter_arcsec)
    blank = rng.random((p.n_frames, s)) < p.lost_frame_rate
    tight_deg = p.k_sigma * p.centroid_sigma_arcsec / 3600
    estimate = np.full((s, 3, 3), np.nan)
    age = np.zeros(s)
    tracked, lis_only, after_blank, mode = {}, {}, {}, {"tracked": 0, "lost in space": 0}
    by_track, by_fallback, gross_events = {}, {}, []
    t_track = t_lis = 0.0
    n_timed = 0
    for t in range(p.n_frames):
        scenes, truth = ob.simulate(setup.index, obs, key, s, jnp.asarray(att[:, t]), start=t * s)
        scenes = ob.Scenes(
            scenes.vectors,
            scenes.magnitudes,
            scenes.colours,
            scenes.mask & ~jnp.asarray(blank[t])[:, None],
        )
        bound = p.prior_error_deg * np.maximum(age, 1)
        fresh = np.isfinite(estimate[:, 0, 0]) & (bound + tight_deg <= p.max_window_deg)
        prior = np.where(fresh[:, None, None], estimate, np.nan)
        err = np.where(fresh, bound, 0.0)
        out, dt = _timed(lambda: track(tdb, scenes, prior, err, cfg))  # noqa: B023
        out = reacquire(out, scenes, device_db, pyramid)
        lis, dt_lis = _timed(lambda: identify(device_db, scenes, pyramid))  # noqa: B023
        if t > 0:  # frame 0 compiles both
            t_track, t_lis, n_timed = t_track + dt, t_lis + dt_lis, n_timed + s
        sc_track, sc_lis = (
            score(scenes, truth, out, setup.id_map),
            score(scenes, truth, lis, setup.id_map),
        )
        _add(tracked, _tally(sc_track, ~blank[t]))
        _add(lis_only, _tally(sc_lis, ~blank[t]))
        if t > 0:
            _add(after_blank, _tally(sc_track, blank[t - 1] & ~blank[t]))
        ok = np.asarray(out.status) == Status.IDENTIFIED
        via_lis = np.asarray(out.lost_in_space)
        mode["tracked"] += int(np.sum(ok & ~via_lis))
        mode["lost in space"] += int(np.sum(ok & via_lis))
        _add(by_track, _tally(sc_track, ~blank[t] & ~via_lis))
        _add(by_fallback, _tally(sc_track, ~blank[t] & via_lis))
        for i in np.flatnonzero(ok & ~(np.degrees(np.nan_to_num(sc_track.error, nan=0.0)) <= 1.0)):
            gross_events.append(
                dict(
                    frame=t,
                    sequence=int(i),
                    lost_in_space=bool(via_lis[i]),
                    error_deg=float(np.degrees(sc_track.error[i])),
                    false_match=float(out.false_match[i]),
                    n_matched=int(out.n_matched[i]),
                    prior_age=int(age[i]),
                    prior_error_bound_deg=float(err[i]),
                )
            )
        estimate = np.where(ok[:, None, None], np.asarray(out.attitudes), estimate)
        age = np.where(ok, 1, age + 1)
    q: dict[str, float] = {"frames": float(s * p.n_frames), "blank frames": float(blank.sum())}
    for label, c in (("tracking", tracked), ("lost in space", lis_only)):
        q[f"success rate, {label}"] = (c["identified"] - c["gross"]) / c["frames"]
        q[f"strict misidentification rate, {label}"] = c["strict"] / c["frames"]
        q[f"gross misidentifications (> 1 deg), {label}"] = float(c["gross"])
        q[f"wrong stars per identified star, {label}"] = c["stars_incorrect"] / max(
            c["stars_identified"], 1
        )
    q["gross misidentifications, frames answered by tracking"] = float(by_track.get("gross", 0))
    q["gross misidentifications, frames answered by the fallback"] = float(
        by_fallback.get("gross", 0)
    )
    q["strict misidentification rate, frames answered by tracking"] = by_track.get(
        "strict", 0
    ) / max(by_track.get("identified", 0), 1)
    q["frames answered by tracking"] = float(mode["tracked"])
    q["frames answered by the lost-in-space fallback"] = float(mode["lost in space"])
    q["identified rate in the frame after a blank frame"] = after_blank.get("identified", 0) / max(
        after_blank.get("frames", 0), 1
    )
    if n_timed:
        q["time per frame [us], tracking (track call, no fallback)"] = t_track / n_timed * 1e6
        q["time per frame [us], lost in space"] = t_lis / n_timed * 1e6
        q["tracking speed-up over lost in space"] = t_lis / t_track
    fig, ax = plt.subplots(figsize=(6, 3.5))
    labels = ["success", "strict misID", "wrong stars / star"]
    for i, (label, c) in enumerate((("tracking", tracked), ("lost in space", lis_only))):
        vals = [
            (c["identified"] - c["gross"]) / c["frames"],
            c["strict"] / c["frames"],
            c["stars_incorrect"] / max(c["stars_identified"], 1),
        ]
        ax.bar(np.arange(3) + 0.38 * i, np.maximum(vals, 1e-9), 0.38, label=label)
    ax.set(
        xticks=np.arange(3) + 0.19,
        xticklabels=labels,
        yscale="log",
        title=f"{s} slews × {p.n_frames} frames, {p.rate_deg_s:g}°/s at {p.frame_rate_hz:g} Hz",
    )
    ax.legend(fontsize=8)
    fig.tight_layout()
    rows = [
        dict(mode=label, **c)
        for label, c in (
            ("tracking", tracked),
            ("lost in space", lis_only),
            ("tracking, frame after a blank", after_blank),
            ("tracking, answered by track", by_track),
            ("tracking, answered by the fallback", by_fallback),
        )
    ]
    return RunResult(q, {"counts": rows, "gross_events": gross_events}, {"tracking": fig})


__all__ = ["TrackingSequences", "run_tracking_sequences"]
