"""What counts as a correct identification, defined once (thesis §5.4.3, per star and per scene).

``score(scenes, truth, result, id_map)`` compares an identifier's answer with the simulator's
truth and returns a ``Score``, a named pytree of per-scene and per-star masks; the Monte Carlo
(``montecarlo.tally``) and the runners count from it.

Definitions:

* A scene is *scored* unless the simulator flagged it ``truncated`` (a capacity dropped stars)
  or the identifier answered ``OVERFLOW``; the Monte Carlo counts both apart, never as failures.
* A scene is *identified* when its status is ``IDENTIFIED``; its attitude error is Eq. 4.8
  (θ ≈ ‖C_E − C_T‖_F/√2) or, with ``exact_error``, Eq. 4.7 (``attitude.attitude_error``).
* The *true id* of an observed star is the identification-catalogue row of its
  observation-catalogue row (``id_map``), −1 for false stars and for stars absent from the
  identification catalogue (e.g. fainter than its limit).
* An observed star with an id ≥ 0 is *correct* iff that id equals its true id ≥ 0, otherwise
  *incorrect*: a false star or a star outside the identification catalogue that receives an id
  is incorrect.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np

from .attitude import attitude_error
from .starid.config import Status


class Score(NamedTuple):
    """Per-scene ``(B,)`` and per-star ``(B, n)`` outcomes (numpy; module docstring).

    Attributes:
        truncated: simulator flag; overflow: status ``OVERFLOW`` (and not truncated);
        scored: neither; status: the identifier's ``Status`` values (int64);
        identified: status ``IDENTIFIED`` (scored or not);
        error: attitude error [rad] of identified scenes, NaN elsewhere;
        observed: real entries (``scenes.mask``); true_ids: true identification-catalogue row
            (−1: false star, padding or not in the identification catalogue);
        false_star, not_in_catalogue: observed entries of those kinds;
        got: observed entries given an id; correct, incorrect: ``got`` split by the truth.
    """

    truncated: np.ndarray
    overflow: np.ndarray
    scored: np.ndarray
    status: np.ndarray
    identified: np.ndarray
    error: np.ndarray
    observed: np.ndarray
    true_ids: np.ndarray
    false_star: np.ndarray
    not_in_catalogue: np.ndarray
    got: np.ndarray
    correct: np.ndarray
    incorrect: np.ndarray


def score(scenes: Any, truth: Any, result: Any, id_map, exact_error: bool = False) -> Score:
    """Score an identifier's ``result`` (``ids (B, n)`` identification-catalogue rows or −1,
    ``status (B,)``, ``attitudes (B, 3, 3)``) against the simulator's ``truth``.

    Args:
        scenes: what the identifier saw, ``Scenes`` or anything with its ``mask`` (the only
            field read).
        truth: the simulator's ``Truth`` (``ids`` are observation-catalogue rows), or anything
            with its ``ids``, ``attitudes`` and ``truncated``.
        result: ``starid.identify`` or ``identify_reference`` output, or anything with those
            three fields.
        id_map: observation-catalogue row → identification-catalogue row (−1: absent),
            ``identification_rows``.
        exact_error: Eq. 4.7 instead of Eq. 4.8.
    """
    mask = np.asarray(scenes.mask, bool)
    rows = np.asarray(truth.ids, np.int64)
    ids = np.asarray(result.ids, np.int64)
    status = np.asarray(result.status, np.int64)
    truncated = np.asarray(truth.truncated, bool)
    overflow = (status == Status.OVERFLOW) & ~truncated
    identified = status == Status.IDENTIFIED
    error = np.full(len(status), np.nan)
    if identified.any():  # numpy, matrix by matrix: independent of the batch (attitude_error)
        error[identified] = attitude_error(
            np.asarray(truth.attitudes, np.float64)[identified],
            np.asarray(result.attitudes, np.float64)[identified],
            exact_error,
        )
    true_ids = np.where(rows >= 0, np.asarray(id_map)[np.maximum(rows, 0)], -1)
    got = mask & (ids >= 0)
    correct = got & (ids == true_ids) & (true_ids >= 0)
    return Score(
        truncated=truncated,
        overflow=overflow,
        scored=~truncated & ~overflow,
        status=status,
        identified=identified,
        error=error,
        observed=mask,
        true_ids=true_ids,
        false_star=mask & (rows < 0),
        not_in_catalogue=mask & (rows >= 0) & (true_ids < 0),
        got=got,
        correct=correct,
        incorrect=got & ~correct,
    )


def identification_rows(observation_ids, identification_ids) -> np.ndarray:
    """Row of the identification catalogue holding each observation-catalogue row's star (by
    catalogue identifier, e.g. HIP number), −1 where the star is not in it.

    Raises:
        ValueError: if the identification catalogue repeats an identifier.
    """
    obs = np.asarray(observation_ids, dtype=np.int64)
    ident = np.asarray(identification_ids, dtype=np.int64)
    order = np.argsort(ident, kind="stable")
    ids_sorted = ident[order]
    if np.any(ids_sorted[1:] == ids_sorted[:-1]):
        raise ValueError("identification catalogue identifiers must be unique")
    if len(ident) == 0:
        return np.full(len(obs), -1, np.int64)
    pos = np.minimum(np.searchsorted(ids_sorted, obs), len(ident) - 1)
    return np.where(ids_sorted[pos] == obs, order[pos], -1).astype(np.int64)
