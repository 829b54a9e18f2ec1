"""Thesis values of a config's ``[expected]`` table, and how ours is compared with them.

An entry says what it claims and, for a claim of agreement, within what::

    "quantity" = { value = 0.003466, status = "agree", binomial = "scenes scored",
                   thesis_n = 5000000, note = "" }
    "quantity" = { value = 15513, status = "agree", tol = 0.05, rel = true,
                   why = "<one line: where this tolerance comes from>" }
    "quantity" = { value = 128.7, status = "differs: <the model difference>" }
    "quantity" = { value = 0.58, status = "not reproduced: <what is missing>" }

``status``:
    ``agree``: ours must lie within the tolerance; a run where it does not has failed.
    ``differs: <reason>``: a stated model difference; a tolerance, if given, is only reported.
    ``not reproduced: <reason>``: the thesis value is listed but we do not compute it (the
        quantity may be absent from the run).

Tolerances, one of:
    ``tol`` (absolute; relative to ``value`` with ``rel = true``; in decades, |log10(ours /
        value)| ≤ tol, with ``log = true``) with ``why``, its one-line justification (the
        rounding of a thesis input, the thesis' own wording, a statistic of ours).
    ``binomial = "<the run's quantity holding our number of trials>"`` and ``thesis_n`` (the
        thesis' trials; 0 when its value is exact, a design anchor or a theory): a Monte Carlo
        rate, compared by counting statistics (``binomial_z``); no hand-set width at all.
    ``sigma = "<the run's quantity holding our 1σ>"`` and ``thesis_sigma`` (the thesis'
        1σ, from its own counts), in decades with ``log = true``: z = difference / (σ_ours ⊕
        σ_thesis), |z| ≤ ``Z_MAX`` (e.g. a ratio of two Poisson counts, whose σ the run
        computes from its own events, so quick and full runs get the width their N allows; a
        non-finite σ — no event yet — decides nothing).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

#: |z| beyond which a rate differs from the thesis' (two-sided, ~0.27 % false alarms per entry).
Z_MAX = 3.0
#: Confidence of the one-sided upper limit quoted for a rate with zero events.
UPPER_LIMIT_CONFIDENCE = 0.95

STATUSES = ("agree", "differs", "not reproduced")


def binomial_z(p_ours: float, n_ours: float, p_thesis: float, n_thesis: float) -> float:
    """z of the difference of two binomial proportions (the pooled two-proportion test).

    With ``n_thesis`` = 0 the thesis value is taken as exact: z = (p − p₀) / √(p₀(1 − p₀)/n).
    Otherwise the pooled p̂ = (k_ours + k_thesis) / (n_ours + n_thesis) and
    z = (p_ours − p_thesis) / √(p̂(1 − p̂)(1/n_ours + 1/n_thesis)). With zero variance (both
    rates 0 or 1) z is 0 when the rates are equal and ±inf otherwise. The normal approximation
    is rough for a handful of events; a rate with zero events is quoted as an exact upper limit
    (``zero_event_upper_limit``) beside it.
    """
    if n_thesis > 0:
        pooled = (p_ours * n_ours + p_thesis * n_thesis) / (n_ours + n_thesis)
        var = pooled * (1 - pooled) * (1 / n_ours + 1 / n_thesis)
    else:
        var = p_thesis * (1 - p_thesis) / n_ours
    diff = p_ours - p_thesis
    if var <= 0:
        return 0.0 if diff == 0 else math.copysign(math.inf, diff)
    return diff / math.sqrt(var)


def zero_event_upper_limit(n: float, confidence: float = UPPER_LIMIT_CONFIDENCE) -> float:
    """The exact one-sided binomial upper limit on a rate after 0 events in ``n`` trials:
    the p with (1 − p)ⁿ = 1 − confidence (≈ 3/n at 95 %, the Poisson limit for large n)."""
    return -math.expm1(math.log1p(-confidence) / n)


@dataclass(frozen=True)
class Comparison:
    """Ours against one entry: ``within`` is None where there is no tolerance or no value;
    ``z`` only for binomial entries; ``upper_limit`` only for a binomial rate of 0 events."""

    ours: float | None
    within: bool | None
    z: float | None = None
    n: float | None = None
    upper_limit: float | None = None


@dataclass(frozen=True)
class Expected:
    """One ``[expected]`` entry (see the module docstring)."""

    quantity: str
    value: float
    status: str
    reason: str = ""
    tol: float | None = None
    rel: bool = False
    log: bool = False
    why: str = ""
    binomial: str = ""
    thesis_n: float = 0.0
    note: str = ""
    sigma: str = ""
    thesis_sigma: float = 0.0

    @property
    def has_tolerance(self) -> bool:
        return self.tol is not None or bool(self.binomial) or bool(self.sigma)

    def tolerance_text(self) -> str:
        """The tolerance in words, for the report."""
        if self.binomial:
            who = f"ours vs thesis N = {self.thesis_n:.3g}" if self.thesis_n else "thesis exact"
            return f"|z| ≤ {Z_MAX:g} (binomial, {who})"
        if self.sigma:
            scale = " in decades" if self.log else ""
            return f"|z| ≤ {Z_MAX:g} (σ{scale}: ours ⊕ thesis {self.thesis_sigma:.3g})"
        if self.tol is None:
            return ""
        if self.log:
            return f"±{self.tol:g} decade"
        return f"±{self.tol:g}" + (" (relative)" if self.rel else "")

    def within_tol(self, ours: float) -> bool:
        """Whether ``ours`` meets the ``tol`` tolerance (not for binomial entries)."""
        if self.log:
            return bool(
                ours > 0 and self.value > 0 and abs(math.log10(ours / self.value)) <= self.tol
            )
        limit = self.tol * abs(self.value) if self.rel else self.tol
        return bool(abs(ours - self.value) <= limit)

    def compare(self, quantities: Mapping[str, float]) -> Comparison:
        """Compare the run's ``quantities`` with this entry. A missing or non-finite value of
        ours, or of the binomial trial count, gives ``within`` None."""
        ours = quantities.get(self.quantity)
        if ours is None or not math.isfinite(ours):
            return Comparison(ours, None)
        if self.binomial:
            n = quantities.get(self.binomial)
            if n is None or not math.isfinite(n) or n <= 0:
                return Comparison(ours, None)
            z = binomial_z(ours, n, self.value, self.thesis_n)
            limit = zero_event_upper_limit(n) if round(ours * n) == 0 else None
            return Comparison(ours, abs(z) <= Z_MAX, z, n, limit)
        if self.sigma:
            sd = quantities.get(self.sigma)
            if sd is None or not math.isfinite(sd) or sd <= 0 or (self.log and ours <= 0):
                return Comparison(ours, None)  # e.g. no event yet: nothing to decide
            diff = math.log10(ours / self.value) if self.log else ours - self.value
            z = diff / math.hypot(sd, self.thesis_sigma)
            return Comparison(ours, abs(z) <= Z_MAX, z)
        if self.tol is None:
            return Comparison(ours, None)
        return Comparison(ours, self.within_tol(ours))
