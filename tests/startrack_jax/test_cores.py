"""``cores.pin_to_one_core``: every thread of the process on one core, before jax starts only;
``cores.set_cpu_compiler_flags``: flags XLA accepts, that leave outcomes unchanged."""

import json
import os
import subprocess
import sys

import numpy as np
import pytest

from startrack_jax.cores import CPU_COMPILER_FLAGS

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


FLAGS_CHILD = """
import json, os
from startrack_jax.cores import set_cpu_compiler_flags
changed = set_cpu_compiler_flags()
import jax.numpy as jnp
jnp.arange(10.0).sum().block_until_ready()  # XLA reads (and would abort on) the flags here
print(json.dumps({"changed": changed, "flags": os.environ.get("XLA_FLAGS", ""),
                  "again": set_cpu_compiler_flags()}))
"""


@pytest.mark.parametrize("own", ["", "--xla_backend_optimization_level=3"])
def test_compiler_flags_are_added_keep_a_users_own_and_xla_accepts_them(own):
    env = {**os.environ, "XLA_FLAGS": own}
    out = subprocess.run(
        [sys.executable, "-c", FLAGS_CHILD],
        capture_output=True,
        text=True,
        env=env,
        timeout=120,
    )
    assert out.returncode == 0, out.stderr[-2000:]  # an unknown flag aborts the process
    got = json.loads(out.stdout.strip().splitlines()[-1])
    flags = got["flags"].split()
    assert got["changed"] and not got["again"]  # nothing once the backend runs
    assert "--xla_cpu_use_fusion_emitters=false" in flags
    level = [f for f in flags if f.startswith("--xla_backend_optimization_level")]
    assert level == [own or "--xla_backend_optimization_level=1"]  # a user's own flag stays


def test_compiler_flags_only_under_the_jaxlib_they_were_tested_with(monkeypatch):
    import jaxlib
    from jax._src import xla_bridge

    from startrack_jax import cores

    monkeypatch.setattr(xla_bridge, "backends_are_initialized", lambda: False)
    monkeypatch.setenv("XLA_FLAGS", "")
    monkeypatch.setattr(jaxlib, "__version__", "99.1.0")
    assert not cores.set_cpu_compiler_flags() and os.environ["XLA_FLAGS"] == ""
    monkeypatch.setattr(jaxlib, "__version__", cores.FLAGS_TESTED_WITH_JAXLIB[0] + ".7")
    monkeypatch.setattr(cores, "_accelerator_plugins", lambda: ["xla_cuda12"])
    assert cores.set_cpu_compiler_flags()  # with an accelerator plugin: the CPU-only flag
    assert os.environ["XLA_FLAGS"].split() == list(cores.CPU_COMPILER_FLAGS[:1])


OUTCOME_CHILD = """
import sys
import jax, numpy as np
from startrack_jax import observe as ob
from startrack_jax.presets import thesis_setup
from startrack_jax.starid import PyramidConfig, identify
setup = thesis_setup("magnitude", PyramidConfig.v03(), false_star_rate=2.0)
scenes = ob.simulate(setup.index, setup.observation, jax.random.PRNGKey(3), 100)[0]
out = identify(setup.identifier_database, scenes, setup.pyramid)
np.savez(sys.argv[1], vectors=scenes.vectors, status=out.status, ids=out.ids,
         attitudes=out.attitudes)
"""


def test_compiler_flags_leave_scenes_and_identifications_unchanged(tmp_path):
    """The suite's flags (conftest) against XLA's defaults, the Table 5.9 setup: the same
    scenes, statuses and identities; attitudes to rounding (two compilations of one SVD)."""
    runs = {}
    for name, flags in (("defaults", ""), ("flags", " ".join(CPU_COMPILER_FLAGS))):
        path = tmp_path / f"{name}.npz"
        env = {**os.environ, "XLA_FLAGS": flags, "JAX_ENABLE_COMPILATION_CACHE": "false"}
        subprocess.run(
            [sys.executable, "-c", OUTCOME_CHILD, str(path)], env=env, check=True, timeout=300
        )
        runs[name] = np.load(path)
    a, b = runs["defaults"], runs["flags"]
    assert np.array_equal(a["vectors"], b["vectors"], equal_nan=True)
    assert np.array_equal(a["status"], b["status"]) and np.array_equal(a["ids"], b["ids"])
    assert (a["status"] == 0).mean() > 0.9  # the comparison is about identified scenes
    np.testing.assert_allclose(a["attitudes"], b["attitudes"], rtol=0, atol=1e-12)
