"""jaxtyping runtime checking (with beartype) of ``photometry``, ``bound`` and ``startrack_jax``
in the whole test suite.

The import hook decorates every function and ``eqx.Module`` of the three packages (but the
modules in ``UNCHECKED``) as they are imported, so annotations such as ``Float[Array, "n 3"]``
are checked on every call (dtype, rank and named dimensions consistent within a call; inside
jit, at trace time). It must run before
any of them is first imported: ``tests/conftest.py`` calls ``install`` first thing, so every
test (and every xdist worker) uses the checked packages.
"""

import importlib
import os
import sys
from pathlib import Path

import jaxtyping
from beartype import BeartypeConf, BeartypeStrategy, beartype

PACKAGES = ("photometry", "bound", "startrack_jax")
# modules left unchecked, with the reason: the numpy oracle calls its small helpers once per
# candidate pair, and checked it ran 2× slower (tests/startrack_jax/test_starid_reference.py
# + test_starid_acceptance.py: 134 s against 69 s on this 2-core machine); the fixed-width
# field parsers run once per field of every catalogue record (1.5 M calls per Hipparcos-2
# load), and checked a solver database build took 30 s against 2.0 s unchecked (2.6 s with
# only these two modules exempt)
UNCHECKED = {"startrack_jax.starid.reference", "startrack_jax.catalog.fixed_width"}
# functions left unchecked (their own tests check their values), with the reason:
# the numpy oracle calls them once per observed pair it looks up (≈ 500 000 calls each in
# tests/startrack_jax/test_starid_pyramid.py); with jaxtyping's per-call signature binding that
# file and test_starid_acceptance.py took 183 s, against 149 s with no checks at all (one core)
SCALAR_HOT_PATH = {
    "startrack_jax.starid.kvector": ("kvector_query", "KVector.size"),
    "startrack_jax.starid.pairs": ("PairDatabase.pair_indices",),
}
ROOT = Path(__file__).resolve().parents[1]


def checked_modules() -> list[str]:
    """Every module of the packages but ``UNCHECKED``, as the hook's name list (module by
    module: a package's name would match all its submodules; the ``__init__`` modules define
    nothing)."""
    names = []
    for package in PACKAGES:
        for path in sorted((ROOT / package).rglob("*.py")):
            parts = path.relative_to(ROOT).with_suffix("").parts
            name = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
            if path.name != "__init__.py" and name not in UNCHECKED:
                names.append(name)
    return names


# PEP 484's numeric tower: an int is a valid ``float`` argument (beartype is stricter by
# default); every item of a container checked (``On``) rather than one drawn at random (O(1),
# beartype's default, draws from the ``random`` module, which hypothesis forbids in strategies)
checker = beartype(conf=BeartypeConf(is_pep484_tower=True, strategy=BeartypeStrategy.On))


def install() -> None:
    """Install the hook once, before any of the packages is imported (a package imported
    earlier, e.g. by a plugin, stays unchecked and ``test_precision`` skips its check)."""
    if os.environ.get("STARTRACK_TYPECHECK", "1") == "0":  # off, e.g. to time the checks
        return
    if getattr(install, "done", False) or any(p in sys.modules for p in PACKAGES):
        return
    jaxtyping.install_import_hook(checked_modules(), "tests.typecheck.checker")
    install.done = True
    for module, names in SCALAR_HOT_PATH.items():
        namespace = importlib.import_module(module)
        for name in names:
            owner, _, attribute = name.rpartition(".")
            scope = vars(getattr(namespace, owner)) if owner else vars(namespace)
            function = scope[attribute]
            function = function.fget if isinstance(function, property) else function
            function.__no_type_check__ = True  # the hook's wrapper then calls it unchecked


def unchecked(function):
    """``function`` without the hook's check: for tests of a function's own validation of
    arguments that violate its annotations (a float where an ``int`` is declared), which a
    user without the hook reaches."""
    return getattr(function, "__wrapped__", function)


def is_checked(function: object) -> bool:
    """True if ``function`` was wrapped by the hook (jaxtyping marks what it decorates)."""
    return hasattr(function, "__wrapped__")
