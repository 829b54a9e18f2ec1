"""``benchmarks/device_check.py --quick`` runs on the CPU (as in CI) and finds the accelerator
layout's outcomes equal to the CPU layout's."""

import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_device_check_quick(tmp_path):
    run = subprocess.run(
        [
            sys.executable,
            str(ROOT / "benchmarks" / "device_check.py"),
            "--quick",
            "--out",
            str(tmp_path),
        ],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert run.returncode == 0, run.stderr[-2000:]
    out = json.loads((tmp_path / "device_check.json").read_text())
    assert out["outcomes_equal_cpu"] is True
    for key in ("scenes_per_s", "identifications_per_s", "frames_per_s", "fisher_stars_per_s"):
        assert out[key] > 0
