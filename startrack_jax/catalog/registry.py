"""Catalogues by name, for configs and the CLI: ``catalog_chunks(name, path)``."""

from __future__ import annotations

from collections.abc import Iterator

from ..errors import UsageError
from .table import StarTable


def catalog_chunks(name: str, path: str | None = None) -> Iterator[StarTable]:
    """Yield a catalogue as one or more ``StarTable`` chunks.

    ``hip2`` and ``gaia`` default to the packaged files; ``hip_main``, ``tycho2`` and ``2mass``
    need ``path`` (for 2MASS a glob or comma-separated list of ``psc_*.gz``; streamed).
    """
    from .gaia_bundle import load_gaia_bundle
    from .hipparcos2 import load_hipparcos2

    if name == "hip2":
        yield load_hipparcos2(path)
    elif name == "gaia":
        yield load_gaia_bundle(path)
    elif name in ("hip_main", "tycho2", "2mass"):
        if not path:
            raise UsageError(f"catalogue {name!r} is not packaged: give the path to its files")
        yield from _external(name, path)
    else:
        raise UsageError(f"unknown catalogue {name!r}; known: hip2, gaia, hip_main, tycho2, 2mass")


def _external(name: str, path: str) -> Iterator[StarTable]:
    import glob

    if name == "hip_main":
        from .hipparcos_main import load_hipparcos_main

        yield load_hipparcos_main(path)
    elif name == "tycho2":
        from .tycho2 import iter_tycho2

        yield from iter_tycho2(path)
    else:
        from .twomass import iter_2mass

        paths = sorted(p for part in path.split(",") for p in glob.glob(part))
        if not paths:
            raise UsageError(f"no 2MASS files match {path!r}")
        yield from iter_2mass(paths)
