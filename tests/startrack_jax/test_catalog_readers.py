"""Readers for hip_main.dat (I/239), Tycho-2 (I/259) and the 2MASS PSC on files written here in
the published layouts (values typed in by hand, close to the catalogued ones)."""

from __future__ import annotations

import gzip
import re
from pathlib import Path

import numpy as np
import pytest

from startrack_jax.catalog.hipparcos_main import load_hipparcos_main
from startrack_jax.catalog.table import MAS, StarTable, concatenate
from startrack_jax.catalog.twomass import PSC_SAMPLE_RECORD, iter_2mass, load_2mass
from startrack_jax.catalog.tycho2 import iter_tycho2, load_tycho2

# ---------------------------------------------------------------------------------------------
# writers


def _write(path: Path, lines: list[str]) -> Path:
    text = "".join(line + "\n" for line in lines)
    if path.suffix == ".gz":
        with gzip.open(path, "wt") as fh:
            fh.write(text)
    else:
        path.write_text(text)
    return path


# Last byte of each field H0..H77 (I/239 ReadMe); a '|' follows every field but the last.
_HIP_LAST = (
    1,
    14,
    16,
    28,
    40,
    46,
    48,
    50,
    63,
    76,
    78,
    86,
    95,
    104,
    111,
    118,
    125,
    132,
    139,
    145,
    151,
    157,
    163,
    169,
    175,
    181,
    187,
    193,
    199,
    203,
    209,
    216,
    223,
    229,
    236,
    242,
    244,
    251,
    257,
    259,
    264,
    269,
    271,
    273,
    281,
    288,
    294,
    298,
    300,
    306,
    312,
    320,
    322,
    324,
    326,
    337,
    339,
    342,
    345,
    347,
    349,
    351,
    354,
    358,
    366,
    372,
    378,
    383,
    385,
    387,
    389,
    396,
    407,
    418,
    429,
    434,
    447,
    449,
)
_HIP_TEXT = {
    0,
    2,
    3,
    4,
    7,
    10,
    36,
    39,
    42,
    43,
    48,
    52,
    53,
    54,
    55,
    56,
    59,
    60,
    61,
    62,
    68,
    69,
    70,
    72,
    73,
    74,
    76,
    77,
}  # A-format fields, left-justified


def _hip_line(fields: dict[int, str]) -> str:
    out, prev = [], -1
    for h, last in enumerate(_HIP_LAST):
        width = last - prev - 1 if h else last
        text = fields.get(h, "")
        assert len(text) <= width, (h, text)
        out.append(text.ljust(width) if h in _HIP_TEXT else text.rjust(width))
        prev = last
    return "|".join(out)


def _hip(hip: int, **fields: str) -> str:
    base = {0: "H", 1: str(hip), 31: str(hip)}
    return _hip_line(base | {int(k[1:]): v for k, v in fields.items()})


VEGA_HIP = _hip(
    91262,
    H3="18 36 56.19",
    H4="+38 46 58.8",
    H5="0.03",
    H7="H",
    H8="279.23410832",
    H9="38.78299311",
    H11="128.93",
    H12="201.02",
    H13="287.46",
    H32="0.003",
    H33="0.004",
    H34="0.030",
    H35="0.003",
    H36=" ",
    H37="-0.001",
    H38="0.005",
    H39="G",
    H40="0.01",
    H41="0.02",
    H42="A",
    H44="0.0868",
    H45="0.0015",
    H76="A0Vvar",
)
SIRIUS_HIP = _hip(
    32349,
    H3="06 45 09.25",
    H4="-16 42 47.3",
    H5="-1.44",
    H7="H",
    H8="101.28854105",
    H9="-16.71314306",
    H11="379.21",
    H12="-546.01",
    H13="-1223.08",
    H32="-1.088",
    H33="0.005",
    H34="-1.464",
    H35="0.004",
    H37="0.009",
    H38="0.006",
    H39="G",
    H40="-.03",
    H41="0.02",
    H44="-1.0876",
    H45="0.0022",
    H55="06451-1643",
    H76="A0m...",
)
ORBIT_HIP = _hip(
    55203,
    H5="3.79",
    H8="169.54553892",
    H9="31.52916400",
    H11="127.27",
    H12="-339.45",
    H13="-607.89",
    H37="0.590",
    H38="0.010",
    H44="3.8512",
    H45="0.0060",
    H55="11182+3132",
    H59="O",
)
NO_POSITION_HIP = _hip(1234, H5="9.50", H44="9.6172", H45="0.0090")

_MAIN_SEPS = (
    13,
    15,
    28,
    41,
    49,
    57,
    61,
    65,
    70,
    75,
    83,
    91,
    94,
    98,
    102,
    106,
    110,
    117,
    123,
    130,
    136,
    140,
    142,
    152,
    165,
    178,
    183,
    188,
    194,
    200,
    202,
)
_SUPPL_SEPS = (13, 15, 28, 41, 49, 57, 63, 69, 75, 81, 83, 90, 96, 103, 109, 113, 115)


def _fixed(length: int, separators: tuple[int, ...], values: dict[tuple[int, int], str]) -> str:
    chars = [" "] * length
    for pos in separators:
        chars[pos - 1] = "|"
    for (first, last), text in values.items():
        assert len(text) <= last - first + 1, text
        chars[first - 1 : last] = text.rjust(last - first + 1)
    return "".join(chars)


def _tyc(tyc: tuple[int, int, int]) -> dict[tuple[int, int], str]:
    return {(1, 4): f"{tyc[0]:04d}", (6, 10): f"{tyc[1]:05d}", (12, 12): str(tyc[2])}


def _tyc2(
    tyc: tuple[int, int, int],
    pflag: str = " ",
    mean: tuple[str, str] = ("", ""),
    pm: tuple[str, str] = ("", ""),
    bt: tuple[str, str] = ("", ""),
    vt: tuple[str, str] = ("", ""),
    observed: tuple[str, str] = ("", ""),
    ep_1990: str = "1.67",
) -> str:
    """A catalog.dat record; the fields not read are filled with plausible values."""
    return _fixed(
        206,
        _MAIN_SEPS,
        _tyc(tyc)
        | {
            (14, 14): pflag,
            (16, 27): mean[0],
            (29, 40): mean[1],
            (42, 48): pm[0],
            (50, 56): pm[1],
            (58, 60): "68",
            (62, 64): "73",
            (66, 69): "1.7",
            (71, 74): "1.8",
            (76, 82): "1958.89",
            (84, 90): "1951.94",
            (92, 93): "4",
            (95, 97): "1.0",
            (99, 101): "1.0",
            (103, 105): "0.9",
            (107, 109): "1.0",
            (111, 116): bt[0],
            (118, 122): bt[1],
            (124, 129): vt[0],
            (131, 135): vt[1],
            (137, 139): "999",
            (153, 164): observed[0],
            (166, 177): observed[1],
            (179, 182): ep_1990,
            (184, 187): "1.54",
            (189, 193): "88.0",
            (195, 199): "100.8",
            (203, 206): "-0.2",
        },
    )


def _suppl(
    tyc: tuple[int, int, int],
    flag: str,
    pos: tuple[str, str],
    pm: tuple[str, str],
    mflag: str,
    bt: tuple[str, str],
    vt: tuple[str, str],
    hip: str = "",
) -> str:
    """A suppl_1.dat record."""
    return _fixed(
        122,
        _SUPPL_SEPS,
        _tyc(tyc)
        | {
            (14, 14): flag,
            (16, 27): pos[0],
            (29, 40): pos[1],
            (42, 48): pm[0],
            (50, 56): pm[1],
            (58, 62): "0.5",
            (64, 68): "0.5",
            (70, 74): "0.6" if pm[0] else "",
            (76, 80): "0.5" if pm[0] else "",
            (82, 82): mflag,
            (84, 89): bt[0],
            (91, 95): bt[1],
            (97, 102): vt[0],
            (104, 108): vt[1],
            (110, 112): "999",
            (116, 121): hip,
        },
    )


FIRST_TYC2 = _tyc2(
    (1, 8, 1),
    mean=("2.31750494", "2.23184345"),
    pm=("-16.3", "-9.0"),
    bt=("12.146", "0.158"),
    vt=("12.146", "0.223"),
    observed=("2.31754222", "2.23186444"),
)
X_TYC2 = _tyc2(
    (1, 13, 1),
    pflag="X",
    bt=("11.891", "0.120"),
    vt=("10.703", "0.062"),
    observed=("1.12558008", "2.26739267"),
    ep_1990="1.61",
)
NO_BT_TYC2 = _tyc2(
    (1, 16, 1),
    mean=("1.05686490", "1.41823884"),
    pm=("-3.8", "4.3"),
    vt=("12.000", "0.187"),
    observed=("1.05684990", "1.41822107"),
)
VEGA_SUPPL = _suppl(
    (3105, 2070, 1),
    "H",
    ("279.23410832", "38.78299311"),
    ("201.0", "287.5"),
    " ",
    ("0.003", "0.004"),
    ("0.030", "0.003"),
    hip="91262",
)
SIRIUS_SUPPL = _suppl(
    (5949, 2777, 1),
    "H",
    ("101.28854105", "-16.71314306"),
    ("-546.0", "-1223.1"),
    "H",
    ("", ""),
    ("-1.088", "0.002"),
    hip="32349",
)
TYCHO1_SUPPL = _suppl(
    (4, 1, 2), "T", ("3.27851280", "1.47650021"), ("", ""), "V", ("", ""), ("11.234", "0.123")
)

# psc_aaa.gz line 1, as quoted in astrometry.net's 2MASS reader test
_PSC_FIELDS = PSC_SAMPLE_RECORD.split("|")
_PSC_INDEX = {
    "ra": 0,
    "decl": 1,
    "j_m": 6,
    "j_msigcom": 8,
    "h_m": 10,
    "h_msigcom": 12,
    "k_m": 14,
    "k_msigcom": 16,
    "ph_qual": 18,
    "rd_flg": 19,
    "cc_flg": 21,
}


def _psc(**fields: str) -> str:
    out = list(_PSC_FIELDS)
    for name, value in fields.items():
        out[_PSC_INDEX[name]] = value
    return "|".join(out)


PSC_1 = _psc()
PSC_U = _psc(
    ra="10.500000",
    decl="-60.250000",
    j_m="16.842",
    j_msigcom="\\N",
    ph_qual="UAB",
    rd_flg="022",
    cc_flg="0p0",
)


def _psc_rows(n: int) -> list[str]:
    return [_psc(ra=f"{10 + i:.6f}", decl=f"{-60 + i:.6f}") for i in range(n)]


def _assert_same(a: StarTable, b: StarTable) -> None:
    assert (a.catalog, a.epoch) == (b.catalog, b.epoch)
    for name in ("ids", "ra", "dec", "pm_ra", "pm_dec", "parallax"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
    for group in ("magnitudes", "magnitude_errors", "colours", "colour_errors", "flags"):
        ga, gb = getattr(a, group), getattr(b, group)
        assert ga.keys() == gb.keys()
        for key in ga:
            np.testing.assert_array_equal(ga[key], gb[key])


def _raises_at(path: Path, lineno: int):
    return pytest.raises(ValueError, match=re.escape(f"{path}:{lineno}:"))


# ---------------------------------------------------------------------------------------------
# Hipparcos main catalogue


def test_hip_writer_matches_the_published_layout():
    line = VEGA_HIP
    assert len(line) == 449 and line.count("|") == 77
    assert line[8:14] == " 91262" and line[51:63] == "279.23410832" and line[346] == " "
    assert SIRIUS_HIP[327:337] == "06451-1643" and ORBIT_HIP[346] == "O"


@pytest.mark.parametrize("suffix", [".dat", ".dat.gz"])
def test_hip_main_values_and_units(tmp_path, suffix):
    path = _write(
        tmp_path / f"hip_main{suffix}", [VEGA_HIP, NO_POSITION_HIP, "", SIRIUS_HIP, ORBIT_HIP]
    )
    t = load_hipparcos_main(path)
    assert t.catalog == "hip_main" and t.epoch == 1991.25
    np.testing.assert_array_equal(t.ids, [91262, 32349, 55203])  # HIP 1234 has no position
    assert t.ids.dtype == np.int64
    np.testing.assert_allclose(t.ra, np.radians([279.23410832, 101.28854105, 169.54553892]))
    np.testing.assert_allclose(t.dec, np.radians([38.78299311, -16.71314306, 31.52916400]))
    np.testing.assert_allclose(t.parallax, np.array([128.93, 379.21, 127.27]) * MAS)
    np.testing.assert_allclose(t.pm_ra, np.array([201.02, -546.01, -339.45]) * MAS)
    np.testing.assert_allclose(t.pm_dec, np.array([287.46, -1223.08, -607.89]) * MAS)
    np.testing.assert_allclose(t.pm_dec[1], -1223.08e-3 / 206264.80624709636)  # rad/yr
    np.testing.assert_allclose(t.magnitude("V"), [0.03, -1.44, 3.79])
    np.testing.assert_allclose(t.magnitude("Hp"), [0.0868, -1.0876, 3.8512])
    np.testing.assert_allclose(t.magnitude_errors["Hp"], [0.0015, 0.0022, 0.0060])
    np.testing.assert_allclose(t.magnitude("BT"), [0.003, -1.088, np.nan])  # blank -> NaN
    np.testing.assert_allclose(t.magnitude("VT"), [0.030, -1.464, np.nan])
    np.testing.assert_allclose(t.colour("B", "V"), [-0.001, 0.009, 0.590])
    np.testing.assert_allclose(t.colour_errors[("B", "V")], [0.005, 0.006, 0.010])
    np.testing.assert_allclose(t.colour("V", "I"), [0.01, -0.03, np.nan])
    np.testing.assert_allclose(t.colour_errors[("V", "I")], [0.02, 0.02, np.nan])
    # Sirius: CCDM identifier only; the third star: MultFlag O
    np.testing.assert_array_equal(t.flags["multiple"], [False, True, True])


def test_hip_main_without_positions_is_an_error(tmp_path):
    path = _write(tmp_path / "hip_main.dat", [NO_POSITION_HIP])
    with pytest.raises(ValueError, match="no records with a position"):
        load_hipparcos_main(path)


@pytest.mark.parametrize(
    "bad, reason",
    [
        (VEGA_HIP.replace("|", "", 1), "fields"),  # wrong field count
        (VEGA_HIP[:300], "fields"),  # truncated record
        (_hip(91262, H5="0.O3", H8="279.23410832", H9="38.78299311"), "H5"),  # non-numeric
        (_hip(91262, H8="279.23410832", H9="38.78299311", H12="2o1.02"), "H12"),
        (SIRIUS_HIP.replace(" 32349|", "      |", 1), "HIP"),  # blank HIP number
    ],
)
def test_hip_main_malformed(tmp_path, bad, reason):
    path = _write(tmp_path / "hip_main.dat", [VEGA_HIP, bad])
    with _raises_at(path, 2) as err:
        load_hipparcos_main(path)
    assert reason in str(err.value)


# ---------------------------------------------------------------------------------------------
# Tycho-2


def test_tycho2_writer_matches_the_published_layout():
    assert FIRST_TYC2.startswith("0001 00008 1| |  2.31750494|  2.23184345|  -16.3|   -9.0|")
    assert FIRST_TYC2.endswith("|  2.31754222|  2.23186444|1.67|1.54| 88.0|100.8| |-0.2")
    assert len(FIRST_TYC2) == 206 and len(VEGA_SUPPL) == 122
    assert VEGA_SUPPL.startswith("3105 02070 1|H|279.23410832| 38.78299311|  201.0|  287.5|")


def test_tycho2_main_values_and_units(tmp_path):
    path = _write(tmp_path / "catalog.dat", [FIRST_TYC2, X_TYC2, NO_BT_TYC2])
    t = load_tycho2(path)
    assert t.catalog == "tycho2" and t.epoch == 2000.0
    np.testing.assert_array_equal(t.ids, [1_000_081, 1_000_131, 1_000_161])
    # mean J2000 positions, except the pflag-X star at its observed position
    np.testing.assert_allclose(t.ra, np.radians([2.31750494, 1.12558008, 1.05686490]))
    np.testing.assert_allclose(t.dec, np.radians([2.23184345, 2.26739267, 1.41823884]))
    np.testing.assert_allclose(t.pm_ra, np.array([-16.3, np.nan, -3.8]) * MAS)
    np.testing.assert_allclose(t.pm_dec, np.array([-9.0, np.nan, 4.3]) * MAS)
    assert np.isnan(t.parallax).all()
    np.testing.assert_array_equal(t.flags["observed_epoch"], [False, True, False])
    np.testing.assert_array_equal(t.flags["supplement"], [False, False, False])
    np.testing.assert_allclose(t.magnitude("BT"), [12.146, 11.891, np.nan])
    np.testing.assert_allclose(t.magnitude("VT"), [12.146, 10.703, 12.000])
    np.testing.assert_allclose(t.magnitude_errors["VT"], [0.223, 0.062, 0.187])
    np.testing.assert_allclose(t.colour("BT", "VT"), [0.0, 1.188, np.nan], atol=1e-12)
    assert np.isnan(t.magnitude("Hp")).all()


def test_tycho2_chunks_and_gzip(tmp_path):
    rows = [FIRST_TYC2, X_TYC2, NO_BT_TYC2, FIRST_TYC2, X_TYC2]
    plain = _write(tmp_path / "catalog.dat", rows)
    chunks = list(iter_tycho2(plain, chunk_rows=2))
    assert [len(c) for c in chunks] == [2, 2, 1]
    _assert_same(concatenate(chunks), load_tycho2(plain))
    # CDS ships the main file in gzip pieces: read in order, as one catalogue
    pieces = [
        _write(tmp_path / "tyc2.dat.00.gz", rows[:3]),
        _write(tmp_path / "tyc2.dat.01", rows[3:]),
    ]
    _assert_same(load_tycho2(pieces), load_tycho2(plain))


def test_tycho2_supplement(tmp_path):
    main = _write(tmp_path / "catalog.dat", [FIRST_TYC2])
    suppl = _write(tmp_path / "suppl_1.dat", [VEGA_SUPPL, SIRIUS_SUPPL, TYCHO1_SUPPL])
    t = load_tycho2(main, supplement=suppl)
    np.testing.assert_array_equal(t.ids, [1_000_081, 3105_020_701, 5949_027_771, 4_000_012])
    np.testing.assert_array_equal(t.flags["supplement"], [False, True, True, True])
    np.testing.assert_array_equal(t.flags["observed_epoch"], [False, False, False, True])
    # Hipparcos rows moved from J1991.25 to J2000 along their proper motion
    dt = 2000.0 - 1991.25
    ra0, dec0 = np.radians([279.23410832, 101.28854105]), np.radians([38.78299311, -16.71314306])
    pm_ra, pm_dec = np.array([201.0, -546.0]) * MAS, np.array([287.5, -1223.1]) * MAS
    np.testing.assert_allclose(t.dec[1:3], dec0 + pm_dec * dt, rtol=0, atol=1e-9)
    np.testing.assert_allclose(t.ra[1:3], ra0 + pm_ra * dt / np.cos(dec0), rtol=0, atol=1e-9)
    assert np.all(np.abs(t.dec[1:3] - dec0) > 1e-5)  # really moved (Sirius: 10.7 arcsec)
    np.testing.assert_allclose(t.pm_dec[1:3], pm_dec)
    # the Tycho-1 row (no proper motion) stays at J1991.25
    np.testing.assert_allclose([t.ra[3], t.dec[3]], np.radians([3.27851280, 1.47650021]))
    assert np.isnan(t.pm_ra[3])
    # mflag H: the VT field holds Hp
    np.testing.assert_allclose(t.magnitude("Hp"), [np.nan, np.nan, -1.088, np.nan])
    np.testing.assert_allclose(t.magnitude("VT"), [12.146, 0.030, np.nan, 11.234])
    np.testing.assert_allclose(t.magnitude("BT"), [12.146, 0.003, np.nan, np.nan])


@pytest.mark.parametrize(
    "bad, reason",
    [
        (FIRST_TYC2[:150], "150 bytes"),  # truncated record
        (FIRST_TYC2[:40] + FIRST_TYC2[41:] + " ", "'|' at byte 41"),  # shifted field
        (FIRST_TYC2.replace("  -16.3|", "  -1G.3|"), "pmRA"),  # non-numeric
        (
            FIRST_TYC2.replace("| |  2.31750494|  2.23184345|", "| |            |            |"),
            "blank position",
        ),
        (FIRST_TYC2.replace("| |", "|Q|", 1), "pflag"),
    ],
)
def test_tycho2_malformed(tmp_path, bad, reason):
    path = _write(tmp_path / "catalog.dat", [FIRST_TYC2, "", bad])
    with _raises_at(path, 3) as err:
        load_tycho2(path)
    assert reason in str(err.value)


def test_tycho2_supplement_malformed(tmp_path):
    main = _write(tmp_path / "catalog.dat", [FIRST_TYC2])
    suppl = _write(tmp_path / "suppl_1.dat", [VEGA_SUPPL, VEGA_SUPPL.replace("201.0", "2x1.0")])
    with _raises_at(suppl, 2) as err:
        load_tycho2(main, supplement=suppl)
    assert "pmRA" in str(err.value)
    _write(suppl, [FIRST_TYC2])  # a main-catalogue record in the supplement
    with _raises_at(suppl, 1):
        load_tycho2(main, supplement=suppl)


# ---------------------------------------------------------------------------------------------
# 2MASS PSC


def test_2mass_values_and_units(tmp_path):
    path = _write(tmp_path / "psc_aaa.gz", [PSC_1, PSC_U])
    t = load_2mass(path)
    assert t.catalog == "2mass" and t.epoch == 2000.0
    np.testing.assert_array_equal(t.ids, [0, 1])
    assert t.ids.dtype == np.int64
    np.testing.assert_allclose(t.ra, np.radians([1.119851, 10.5]))
    np.testing.assert_allclose(t.dec, np.radians([-89.91861, -60.25]))
    for col in (t.pm_ra, t.pm_dec, t.parallax):
        assert np.isnan(col).all()
    # ph_qual "U": the J value is an upper limit -> NaN; errors are msigcom (not cmsig)
    np.testing.assert_allclose(t.magnitude("J"), [12.467, np.nan])
    np.testing.assert_allclose(t.magnitude("H"), [12.131, 12.131])
    np.testing.assert_allclose(t.magnitude("Ks"), [11.963, 11.963])
    np.testing.assert_allclose(t.magnitude_errors["J"], [0.021, np.nan])  # "\N" -> NaN
    np.testing.assert_allclose(t.magnitude_errors["Ks"], [0.025, 0.025])
    np.testing.assert_allclose(t.colour("J", "Ks"), [0.504, np.nan])
    np.testing.assert_array_equal(t.flags["ph_qual_A_all"], [True, False])
    np.testing.assert_array_equal(t.flags["cc_clean"], [True, False])


def test_2mass_streams_chunks_across_files(tmp_path):
    rows = _psc_rows(8)
    paths = [_write(tmp_path / "psc_aaa.gz", rows[:5]), _write(tmp_path / "psc_aab", rows[5:])]
    chunks = list(iter_2mass(paths, chunk_rows=3))
    assert [len(c) for c in chunks] == [3, 3, 2]  # the second chunk spans both files
    np.testing.assert_array_equal(np.concatenate([c.ids for c in chunks]), np.arange(8))
    whole = load_2mass(paths)
    _assert_same(concatenate(chunks), whole)
    np.testing.assert_allclose(whole.ra, np.radians(10.0 + np.arange(8)))


def test_2mass_iterator_is_lazy(tmp_path):
    path = _write(tmp_path / "psc_aaa.gz", _psc_rows(4) + [_psc(j_m="12.4.7")])
    chunks = iter_2mass(path, chunk_rows=2)
    assert len(next(chunks)) == 2 and len(next(chunks)) == 2  # read before the bad line
    with _raises_at(path, 5):
        next(chunks)


@pytest.mark.parametrize(
    "bad, reason",
    [
        ("|".join(_PSC_FIELDS[:59]), "60 '|'-separated fields, found 59"),  # wrong field count
        (PSC_1[:120], "fields"),  # truncated record
        (_psc(h_msigcom="0.0x6"), "H msigcom"),  # non-numeric
        (_psc(ra="\\N"), "null position"),
    ],
)
def test_2mass_malformed(tmp_path, bad, reason):
    good = _write(tmp_path / "psc_aaa.gz", [PSC_1])
    path = _write(tmp_path / "psc_aab.gz", [PSC_1, PSC_U, bad])
    with _raises_at(path, 3) as err:
        load_2mass([good, path])
    assert reason in str(err.value)
