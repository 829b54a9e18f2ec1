"""The eight real frames against the independent solver's reference solutions.

Criteria (issue 10): image centre within 0.01°, FOV within 0.2 %, RMSE ≤ 10″, at least 80 %
of the reference's matched Hipparcos stars among ours; the WCS maps every matched star to
within 3 × RMSE of its catalogue position; hostile frames are never solved.
"""

import json
import math
from dataclasses import replace

import numpy as np
import pytest
from astropy.coordinates import SkyCoord
from astropy.io import fits
from astropy.wcs import WCS

from startrack_jax.cli import main
from startrack_jax.solve import extract_real_stars, solve_image, solve_stars

from .conftest import DATA, EPOCH, REFERENCE


def _check_against_reference(sol, ref):
    assert sol.status == "solved"
    centre = (
        SkyCoord(sol.ra_deg, sol.dec_deg, unit="deg")
        .separation(SkyCoord(ref["RA"], ref["Dec"], unit="deg"))
        .deg
    )
    assert centre < 0.01
    assert abs(sol.fov_deg / ref["FOV"] - 1) < 0.002
    assert sol.rmse_arcsec <= 10.0
    found = set(sol.matched_ids.tolist()) & set(ref["matched_hip"])
    assert len(found) >= 0.8 * len(ref["matched_hip"])
    assert sol.false_match_probability < 1e-9


@pytest.mark.parametrize("name", sorted(REFERENCE))
def test_solved_with_fov_hint(name, frames, fov_databases):
    frame = frames[name]
    sol = solve_image(frame.pixels, fov_databases, saturation=frame.saturation)
    _check_against_reference(sol, REFERENCE[name])
    # roll in tetra3's convention (difference wrapped to ±180°); 0.05° ≈ 4.5 px at the edge
    assert abs((sol.roll_deg - REFERENCE[name]["Roll"] + 180) % 360 - 180) < 0.05


@pytest.mark.parametrize("name", sorted(REFERENCE))
def test_solved_with_fov_range(name, frames, range_databases):
    frame = frames[name]
    _check_against_reference(
        solve_image(frame.pixels, range_databases, saturation=frame.saturation), REFERENCE[name]
    )


def test_extraction_finds_the_reference_stars(frames):
    fractions = []
    for name, ref in REFERENCE.items():
        stars = extract_real_stars(frames[name].pixels, frames[name].saturation)
        yx = np.asarray(ref["matched_centroids_yx"]) - 0.5  # tetra3 → our pixel convention
        d = np.hypot(stars.x[None] - yx[:, 1, None], stars.y[None] - yx[:, 0, None]).min(1)
        fractions.append(np.mean(d < 1.0))
    assert min(fractions) >= 0.8


def test_wcs_and_fits_header(frames, fov_databases, tmp_path):
    name = sorted(REFERENCE)[2]
    sol = solve_image(frames[name].pixels, fov_databases, saturation=frames[name].saturation)
    w = sol.wcs()
    assert w.wcs.ctype[0] == "RA---TAN-SIP"
    sky = w.pixel_to_world(sol.matched_xy[:, 0], sol.matched_xy[:, 1])
    db = fov_databases[0]
    row = {int(i): k for k, i in enumerate(db.verify_ids)}
    v = db.verify_vectors[[row[int(i)] for i in sol.matched_ids]]
    cat = SkyCoord(x=v[:, 0], y=v[:, 1], z=v[:, 2], representation_type="cartesian")
    sep = sky.separation(SkyCoord(cat.spherical.lon, cat.spherical.lat)).arcsec
    assert np.all(sep < 3 * sol.rmse_arcsec)
    path = tmp_path / "wcs.fits"
    fits.PrimaryHDU(frames[name].pixels.astype(np.uint16), header=sol.fits_header()).writeto(path)
    back = WCS(fits.getheader(path))
    x, y = np.array([0.0, 511.5, 1023.0]), np.array([0.0, 383.5, 767.0])
    a, b = w.pixel_to_world(x, y), back.pixel_to_world(x, y)
    assert np.all(a.separation(b).arcsec < 1e-6)
    centre = w.pixel_to_world(511.5, 383.5)
    assert centre.separation(SkyCoord(sol.ra_deg, sol.dec_deg, unit="deg")).arcsec < 1e-6


HOSTILE = sorted(REFERENCE)[:2]


@pytest.mark.parametrize("name", HOSTILE)
def test_mirrored_frame_is_reported_not_solved(name, frames, fov_databases):
    frame = frames[name]
    sol = solve_image(frame.pixels[:, ::-1], fov_databases, saturation=frame.saturation)
    assert sol.status == "mirror_image" and sol.attitude is None


@pytest.mark.parametrize("name", HOSTILE)
def test_shuffled_stars_and_noise_not_solved(name, frames, fov_databases):
    rng = np.random.default_rng(7)
    stars = extract_real_stars(frames[name].pixels, frames[name].saturation)
    shuffled = replace(stars, x=rng.uniform(0, 1023, len(stars)), y=rng.uniform(0, 767, len(stars)))
    assert solve_stars(shuffled, 1024, 768, fov_databases).status == "not_solved"
    noise = rng.normal(3000.0, 150.0, (768, 1024))
    assert solve_image(noise, fov_databases).status == "not_solved"


def test_wrong_fov_not_solved(frames, cache):
    from startrack_jax.solve import solver_databases

    name = HOSTILE[0]
    dbs = solver_databases((768, 1024), fov_deg=11.4 * 1.3, epoch=EPOCH, cache_dir=cache)
    assert (
        solve_image(frames[name].pixels, dbs, saturation=frames[name].saturation).status
        == "not_solved"
    )


def test_flat_frames_not_solved(fov_databases):
    assert solve_image(np.zeros((768, 1024)), fov_databases).status == "not_solved"
    assert (
        solve_image(np.full((768, 1024), 65535.0), fov_databases, saturation=65535.0).status
        == "not_solved"
    )


def test_cli_json_lines(cache, capsys):
    name = str(DATA / sorted(REFERENCE)[0])
    rc = main(
        [
            "solve",
            name,
            str(DATA / "README.md"),
            "--fov",
            "11.4",
            "--json",
            "--epoch",
            str(EPOCH),
            "--cache",
            str(cache),
        ]
    )
    out = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
    assert rc == 2  # one file could not be read
    keys = {
        "file",
        "status",
        "ra_deg",
        "dec_deg",
        "roll_deg",
        "fov_deg",
        "n_matches",
        "false_match_probability",
        "rmse_arcsec",
        "time_s",
    }
    assert [set(o) for o in out] == [keys, keys]
    assert out[0]["status"] == "solved" and out[1]["status"] == "not_solved"
    assert math.isfinite(out[0]["ra_deg"]) and out[1]["ra_deg"] is None


@pytest.mark.parametrize(
    "argv",
    [
        ["--fov", "0"],
        ["--fov", "200"],
        ["--fov-range", "20", "10"],
        ["--fov", "10", "--threshold", "-1"],
    ],
)
def test_cli_bad_arguments(argv, capsys):
    assert main(["solve", "x.png", *argv]) == 2
    err = capsys.readouterr().err
    assert err.startswith("startrack: error:") and "Traceback" not in err


@pytest.mark.parametrize("hint", [11.0, 11.9])
def test_rough_fov_hint_solves(hint, frames, cache):
    # a hint a few per cent off the true 11.42° (−3.7 %, +4.2 %) is within the ±5 % band
    from startrack_jax.solve import solver_databases

    name = sorted(REFERENCE)[4]
    dbs = solver_databases((768, 1024), fov_deg=hint, epoch=EPOCH, cache_dir=cache)
    _check_against_reference(
        solve_image(frames[name].pixels, dbs, saturation=frames[name].saturation), REFERENCE[name]
    )


def test_thesis_extractor_is_an_option(frames, fov_databases):
    # the §3.6.3 flat-background extractor also solves a frame, from fewer stars
    name = sorted(REFERENCE)[2]
    f = frames[name]
    thesis = solve_image(f.pixels, fov_databases, saturation=f.saturation, extractor="thesis")
    mesh = solve_image(f.pixels, fov_databases, saturation=f.saturation)
    _check_against_reference(thesis, REFERENCE[name])
    assert thesis.n_extracted < mesh.n_extracted
    with pytest.raises(ValueError, match="extractor"):
        solve_image(f.pixels, fov_databases, extractor="sep")
