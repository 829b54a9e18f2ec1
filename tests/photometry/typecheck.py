"""jaxtyping runtime checking (with beartype) of ``photometry`` and ``bound`` in their tests.

The import hook decorates every function and ``eqx.Module`` of the two packages as they are
imported, so annotations such as ``Float[Array, "n 3"]`` are checked on every call (dtype, rank
and named dimensions consistent within a call). It must run before either package is first
imported: ``tests/photometry/conftest.py`` and ``tests/bound/conftest.py`` call ``install`` at
collection, before their test modules import anything. In a run of the whole suite the first of
them to be collected installs it, and the rest of the suite then uses the checked packages too.
"""

import sys

import jaxtyping

PACKAGES = ("photometry", "bound")


def install() -> None:
    """Install the hook once. If a package was already imported (a run that collected another
    test directory first, e.g. ``pytest tests/startrack_jax tests/photometry``), it stays
    unchecked for that run and ``test_precision`` skips its check instead of failing."""
    if getattr(install, "done", False) or any(p in sys.modules for p in PACKAGES):
        return
    jaxtyping.install_import_hook(list(PACKAGES), "beartype.beartype")
    install.done = True


def is_checked(function: object) -> bool:
    """True if ``function`` was wrapped by the hook (jaxtyping marks what it decorates)."""
    return hasattr(function, "__wrapped__")
