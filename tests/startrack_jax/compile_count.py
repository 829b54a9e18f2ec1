"""XLA compilations so far in this process, from jax's public monitoring events (one
``backend_compile`` event per compiled program, with the jitted function's name): tests check
that a sweep compiles once."""

from __future__ import annotations

from collections import Counter

import jax

_EVENT = "/jax/core/compile/backend_compile_duration"
_count = [0]
_by_name: Counter = Counter()


def _listener(name: str, *args, **kwargs) -> None:
    if name == _EVENT:
        _count[0] += 1
        _by_name[str(kwargs.get("fun_name", ""))] += 1


jax.monitoring.register_event_duration_secs_listener(_listener)


def compiles(function: str | None = None) -> int:
    """Programs compiled by XLA in this process since this module was imported; with
    ``function``, only those of the jitted function of that name (e.g. ``"_simulate_batch"``)."""
    return _count[0] if function is None else _by_name[f"jit({function})"]
