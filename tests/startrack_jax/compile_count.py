"""XLA compilations so far in this process, from jax's public monitoring events (one
``backend_compile`` event per compiled program): tests check that a sweep compiles once."""

from __future__ import annotations

import jax

_EVENT = "/jax/core/compile/backend_compile_duration"
_count = [0]


def _listener(name: str, *args, **kwargs) -> None:
    if name == _EVENT:
        _count[0] += 1


jax.monitoring.register_event_duration_secs_listener(_listener)


def compiles() -> int:
    """Programs compiled by XLA in this process since this module was imported."""
    return _count[0]
