"""Vectorised, differentiable black-body synthetic photometry.

Fialho (2017), ch. 3.6.6, 7.2 and app. C.

float64: importing this package turns on JAX's ``jax_enable_x64`` for the whole process (it
changes JAX's default dtypes for the rest of the session too); public functions raise a
``RuntimeError`` if it was turned off afterwards (``photometry.precision``).

Units: plain numbers are SI ([m], [K], [s], [rad]) as each docstring says; astropy Quantities are
converted and a wrong physical type is refused (``photometry.units``). Bands are names
(packaged, or added with ``register_band``) or ``Passband`` objects, also from speclite, synphot
and colour-science (``Passband.from_speclite`` / ``from_synphot`` /
``from_spectral_distribution``).
"""

import importlib.metadata

from .precision import enable_x64

enable_x64()

from .bands import band_names as band_names  # noqa: E402
from .bands import passband as passband  # noqa: E402
from .bands import register_band as register_band  # noqa: E402
from .bands import register_bands as register_bands  # noqa: E402
from .bands import unregister_band as unregister_band  # noqa: E402
from .bands import vega_magnitude as vega_magnitude  # noqa: E402
from .colour import ColourRanking as ColourRanking  # noqa: E402
from .colour import ColourTemperatureRelation as ColourTemperatureRelation  # noqa: E402
from .colour import colour_index as colour_index  # noqa: E402
from .colour import colour_temperature_relation as colour_temperature_relation  # noqa: E402
from .colour import dilution_factor as dilution_factor  # noqa: E402
from .colour import discrimination_power as discrimination_power  # noqa: E402
from .colour import rank_colour_indices as rank_colour_indices  # noqa: E402
from .colour import temperature_from_colour as temperature_from_colour  # noqa: E402
from .foveon import foveon_passbands as foveon_passbands  # noqa: E402
from .foveon import layer_quantum_efficiency as layer_quantum_efficiency  # noqa: E402
from .foveon import passbands_from_qe_table as passbands_from_qe_table  # noqa: E402
from .passbands import Passband as Passband  # noqa: E402
from .passbands import passband_from_csv as passband_from_csv  # noqa: E402
from .passbands import passband_from_table as passband_from_table  # noqa: E402
from .passbands import pchip as pchip  # noqa: E402
from .planck import photon_exitance as photon_exitance  # noqa: E402
from .planck import spectral_exitance as spectral_exitance  # noqa: E402
from .spectra import Spectrum as Spectrum  # noqa: E402
from .spectra import band_flux as band_flux  # noqa: E402
from .spectra import reference_spectrum as reference_spectrum  # noqa: E402
from .synthetic import PhotometricSystem as PhotometricSystem  # noqa: E402
from .synthetic import blackbody_magnitudes as blackbody_magnitudes  # noqa: E402
from .synthetic import photometric_system as photometric_system  # noqa: E402
from .synthetic import spectrum_magnitudes as spectrum_magnitudes  # noqa: E402
from .synthetic import system_magnitudes as system_magnitudes  # noqa: E402

__version__ = importlib.metadata.version("startrack-jax")
