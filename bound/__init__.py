"""Cramér-Rao lower bounds on star-tracker attitude error (Fialho 2017, ch. 7, app. E).

float64: importing this package (or ``photometry``, which it imports) turns on JAX's
``jax_enable_x64`` for the whole process; the public functions raise a ``RuntimeError`` if it
was turned off afterwards (``photometry.precision``). Units: SI and radians throughout (θ in
rad, F in rad⁻²); astropy Quantities and SkyCoords are accepted at the public functions and
converted (``photometry.units``).
"""

from photometry.precision import enable_x64

enable_x64()

from .attitude import attitude_fisher as attitude_fisher  # noqa: E402
from .attitude import g_constant as g_constant  # noqa: E402
from .attitude import theta_from_g as theta_from_g  # noqa: E402
from .attitude import theta_rms as theta_rms  # noqa: E402
from .attitude import trace_of_covariance as trace_of_covariance  # noqa: E402
from .catalogs import FisherAccumulator as FisherAccumulator  # noqa: E402
from .catalogs import StarModel as StarModel  # noqa: E402
from .catalogs import accumulate as accumulate  # noqa: E402
from .catalogs import catalog_bound as catalog_bound  # noqa: E402
from .catalogs import star_parameters as star_parameters  # noqa: E402
from .fisher import centroid_fisher as centroid_fisher  # noqa: E402
from .fisher import centroid_fisher_band as centroid_fisher_band  # noqa: E402
from .fisher import centroid_fisher_spectrum as centroid_fisher_spectrum  # noqa: E402
from .fisher import expected_photons as expected_photons  # noqa: E402
from .sky import boresight_frames as boresight_frames  # noqa: E402
from .sky import fov_bound as fov_bound  # noqa: E402
from .sky import sky_map as sky_map  # noqa: E402
from .trackers import Tracker as Tracker  # noqa: E402
from .trackers import load_trackers as load_trackers  # noqa: E402
from .uncertainty import theta_with_uncertainty as theta_with_uncertainty  # noqa: E402
