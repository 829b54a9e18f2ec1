"""Frame reading: formats, luminance, and clear errors."""

import numpy as np
import pytest
from astropy.io import fits
from PIL import Image

from startrack_jax.solve import ImageError, read_image
from startrack_jax.solve.image_io import LUMINANCE_WEIGHTS

from .conftest import DATA, REFERENCE


def test_png_16_bit_and_tiff_agree(tmp_path):
    frame = read_image(DATA / sorted(REFERENCE)[0])
    assert frame.pixels.shape == (768, 1024) and frame.saturation == 65535.0
    Image.fromarray(frame.pixels.astype(np.uint16)).save(tmp_path / "f.tiff")
    np.testing.assert_array_equal(read_image(tmp_path / "f.tiff").pixels, frame.pixels)


def test_fits_and_colour(tmp_path):
    a = np.arange(32 * 40, dtype=np.uint16).reshape(32, 40)
    fits.PrimaryHDU(a).writeto(tmp_path / "f.fits")
    np.testing.assert_array_equal(read_image(tmp_path / "f.fits").pixels, a)
    rgb = np.random.default_rng(0).integers(0, 255, (20, 30, 3), dtype=np.uint8)
    Image.fromarray(rgb).save(tmp_path / "c.png")
    got = read_image(tmp_path / "c.png")
    np.testing.assert_allclose(got.pixels, rgb @ LUMINANCE_WEIGHTS)
    assert got.saturation == 255.0


def test_errors(tmp_path):
    with pytest.raises(ImageError, match="no such file"):
        read_image(tmp_path / "missing.png")
    src = (DATA / sorted(REFERENCE)[0]).read_bytes()
    (tmp_path / "cut.png").write_bytes(src[: len(src) // 3])
    with pytest.raises(ImageError, match="cut.png"):
        read_image(tmp_path / "cut.png")
    Image.fromarray(np.zeros((1, 1), np.uint8)).save(tmp_path / "one.png")
    with pytest.raises(ImageError, match="too small"):
        read_image(tmp_path / "one.png")
    bad = np.ones((32, 32))
    bad[3, 4] = np.nan
    fits.PrimaryHDU(bad).writeto(tmp_path / "nan.fits")
    with pytest.raises(ImageError, match="non-finite"):
        read_image(tmp_path / "nan.fits")
    (tmp_path / "text.jpg").write_text("not an image")
    with pytest.raises(ImageError, match="text.jpg"):
        read_image(tmp_path / "text.jpg")
