"""Reader for the original Hipparcos main catalogue (ESA 1997; CDS I/239 ``hip_main.dat``).

Layout from the CDS ReadMe of I/239, "Byte-by-byte Description of file: hip_main.dat": 78
fields H0–H77 separated by '|' (the bars sit at fixed byte positions; a record is split on them
and field Hk is index k). Used: H1 HIP; H5 Vmag; H8/H9 RAdeg/DEdeg [deg, ICRS, epoch J1991.25];
H11 Plx [mas]; H12/H13 pmRA (μ_α cos δ)/pmDE [mas/yr]; H32/H33 BTmag/e_BTmag; H34/H35
VTmag/e_VTmag; H37/H38 B−V/e_B−V; H40/H41 V−I/e_V−I; H44/H45 Hpmag/e_Hpmag [mag]; H55 CCDM
identifier; H59 MultFlag [CGOVX].

Policies: blank numeric fields are NaN (the published file has blank photometry, parallaxes
and proper motions); any other field must be a finite number within the ranges of
``fixed_width`` (e.g. Dec in [−90°, 90°], magnitudes in [−30, 40]), else the read fails naming
file, line and field. Entries with a blank H8 or H9 (263 in the published
file: no astrometric solution) are skipped without error, so ``len(table)`` can be below the
record count. ``multiple`` is set where H59 or H55 is non-blank (a double/multiple-system
solution, or a CCDM component). The ReadMe numbers the CCDM identifier H55 (H58 is Ncomp).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .fixed_width import (
    COLOUR,
    DEC_DEG,
    MAGNITUDE,
    MAGNITUDE_ERROR,
    PARALLAX,
    PROPER_MOTION,
    RA_DEG,
    Limit,
    RecordError,
    number,
    parse_chunks,
    split,
)
from .hipparcos2 import HIPPARCOS_EPOCH
from .table import MAS, StarTable

_FIELDS = 78  # H0..H77
# (column, H field) read as numbers
_NUMERIC = (
    ("hip", 1),
    ("v", 5),
    ("ra", 8),
    ("dec", 9),
    ("plx", 11),
    ("pm_ra", 12),
    ("pm_dec", 13),
    ("bt", 32),
    ("e_bt", 33),
    ("vt", 34),
    ("e_vt", 35),
    ("b_v", 37),
    ("e_b_v", 38),
    ("v_i", 40),
    ("e_v_i", 41),
    ("hp", 44),
    ("e_hp", 45),
)
_CCDM, _MULT_FLAG = 55, 59
_NAMES = tuple(name for name, _ in _NUMERIC) + ("multiple",)
_LIMITS = dict(
    hip=Limit(1, 999_999, integer=True),
    v=MAGNITUDE,
    ra=RA_DEG,
    dec=DEC_DEG,
    plx=PARALLAX,
    pm_ra=PROPER_MOTION,
    pm_dec=PROPER_MOTION,
    bt=MAGNITUDE,
    e_bt=MAGNITUDE_ERROR,
    vt=MAGNITUDE,
    e_vt=MAGNITUDE_ERROR,
    b_v=COLOUR,
    e_b_v=MAGNITUDE_ERROR,
    v_i=COLOUR,
    e_v_i=MAGNITUDE_ERROR,
    hp=MAGNITUDE,
    e_hp=MAGNITUDE_ERROR,
)
_CHUNK_ROWS = 200_000  # more than the 118 218 published records: one chunk


def _parse(record: str) -> tuple[float | bool, ...] | None:
    fields = split(record, _FIELDS)
    if not fields[1].strip():
        raise RecordError("blank HIP number (H1)")
    if not fields[8].strip() or not fields[9].strip():
        return None  # no astrometric solution
    multiple = bool(fields[_MULT_FLAG].strip() or fields[_CCDM].strip())
    return tuple(number(fields[h], f"H{h} ({name})") for name, h in _NUMERIC) + (multiple,)


def load_hipparcos_main(path: str | Path) -> StarTable:
    """Read ``hip_main.dat`` (plain or gzip) into a ``StarTable`` at epoch J1991.25.

    Entries without a position are skipped (see the module docstring); a malformed record
    (wrong field count, non-numeric, non-finite or out-of-range field, blank HIP) raises
    ``ValueError`` (``CatalogError``) naming the file, line and field.
    """
    path = Path(path)
    chunks = list(parse_chunks([path], _parse, _NAMES, _CHUNK_ROWS, _LIMITS))
    if not chunks:
        raise ValueError(f"{path}: no records with a position")
    c = {name: np.concatenate([chunk[name] for chunk in chunks]) for name in _NAMES}
    return StarTable(
        catalog="hip_main",
        ids=c["hip"].astype(np.int64),
        ra=np.radians(c["ra"]),
        dec=np.radians(c["dec"]),
        epoch=HIPPARCOS_EPOCH,
        pm_ra=c["pm_ra"] * MAS,
        pm_dec=c["pm_dec"] * MAS,
        parallax=c["plx"] * MAS,
        magnitudes={"V": c["v"], "BT": c["bt"], "VT": c["vt"], "Hp": c["hp"]},
        magnitude_errors={"BT": c["e_bt"], "VT": c["e_vt"], "Hp": c["e_hp"]},
        colours={("B", "V"): c["b_v"], ("V", "I"): c["v_i"]},
        colour_errors={("B", "V"): c["e_b_v"], ("V", "I"): c["e_v_i"]},
        flags={"multiple": c["multiple"] > 0.5},
    )
