"""``cores.pin_to_one_core``: every thread of the process on one core, before jax starts only."""

import json
import os
import subprocess
import sys

import pytest

CHILD = """
import json, os
from startrack_jax.cores import pin_to_one_core
chosen = pin_to_one_core(1)
import jax.numpy as jnp
jnp.arange(1000.0).sum().block_until_ready()  # jax's backend and its threads start here
threads = {t: sorted(os.sched_getaffinity(int(t))) for t in os.listdir("/proc/self/task")}
print(json.dumps({"chosen": chosen, "threads": threads, "again": pin_to_one_core(0)}))
"""


@pytest.mark.skipif(not hasattr(os, "sched_setaffinity"), reason="no affinity call here")
def test_pins_every_thread_and_changes_nothing_once_jax_runs():
    allowed = sorted(os.sched_getaffinity(0))  # the child inherits this set
    out = subprocess.run(
        [sys.executable, "-c", CHILD], capture_output=True, text=True, check=True, timeout=120
    )
    got = json.loads(out.stdout.strip().splitlines()[-1])
    assert got["chosen"] == allowed[1 % len(allowed)]  # core 1 of the allowed set (modulo)
    assert len(got["threads"]) > 1  # jax started threads of its own …
    assert all(cores == [got["chosen"]] for cores in got["threads"].values())  # … all pinned
    assert got["again"] is None  # after jax's first computation: nothing changed
