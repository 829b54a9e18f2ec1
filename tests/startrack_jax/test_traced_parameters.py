"""Continuous parameters are traced: a sweep over them compiles once (issue 14, item 2; the
tracker's ``TrackingConfig`` is checked in ``test_tracking.py``)."""

from __future__ import annotations

import dataclasses

import jax
import numpy as np

from startrack_jax import observe as ob
from startrack_jax.catalog import load_hipparcos2

from .compile_count import compiles


def test_m_offset_sweep_compiles_the_simulator_once():
    hip = load_hipparcos2()
    # the index's p_min cut depends on m_offset: built once, at the most sensitive value
    base = ob.ObservationConfig(resolution=128, m_offset=0.0)
    index = ob.build_sky_index(hip.select(hip.magnitude("V") <= 7.0), base)
    key = jax.random.PRNGKey(0)
    counts = []
    ob.simulate(index, base, key, 64)  # compiles
    before = compiles()
    for m_offset in np.linspace(-1.0, 0.0, 6):
        scenes, _ = ob.simulate(index, dataclasses.replace(base, m_offset=m_offset), key, 64)
        counts.append(int(np.asarray(scenes.mask).sum()))
    assert compiles() == before
    # and the parameter does act: fewer detections at a less sensitive m_offset
    assert counts[0] < counts[-1]
