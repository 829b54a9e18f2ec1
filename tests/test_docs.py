"""The documentation site builds with warnings as errors (``mkdocs build --strict``): every
page, every notebook, and the API reference rendered from the docstrings. The notebooks are
not executed here (the same run executes them with nbmake); ``mkdocs build --strict`` alone
executes them."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).parents[1]


def test_the_site_builds_strictly_with_pages_notebooks_and_api(tmp_path):
    site = tmp_path / "site"
    env = dict(os.environ, STARTRACK_DOCS_EXECUTE="false", NO_MKDOCS_2_WARNING="1")
    run = subprocess.run(
        [sys.executable, "-m", "mkdocs", "build", "--strict", "--site-dir", str(site)],
        cwd=ROOT,
        env=env,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert run.returncode == 0, run.stderr[-4000:]
    for page in ("index.html", "ARCHITECTURE/index.html", "REPRODUCTION/index.html"):
        assert (site / page).is_file(), page
    notebooks = sorted(p.stem for p in (ROOT / "notebooks").glob("*.ipynb"))
    assert notebooks and all((site / "notebooks" / n / "index.html").is_file() for n in notebooks)
    # the API reference is the docstrings: a function and its documented arguments appear
    api = (site / "api" / "starid" / "index.html").read_text()
    assert "identify_reference" in api and "prepare_database" in api
    assert "the largest δθ the identifier will be run with" in api
    assert not (ROOT / ".cache" / "mkdocs-jupyter").exists()  # nothing written outside the site
