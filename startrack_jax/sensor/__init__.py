"""Pixel-level image simulation and processing for star trackers (thesis §3.6, §4.4, ch. 6,
app. B.2).

Rendering (``camera``, ``rendering``): a ``Camera`` (the §4.4 STAR-1000 ``star1000_camera``, the
§3.6 Foveon ``foveon_camera``), its fixed pattern ``SensorState`` (``sensor_state``), a
``StarField`` working catalogue, ``render`` (noisy ADU frames + truth), ``expected_image``
(noiseless, differentiable). ``curves``: Figs 4.6–4.9 measured on rendered frames, as
``observe.ObservationCurves``. ``night_test``: the §3.6 Cygnus test, Tables 3.3–3.4.
Processing (``processing``, ``segmentation``): column bias, background, extraction, centroids.
"""

from ..attitude import pointing_attitude as pointing_attitude
from .camera import Camera as Camera
from .camera import foveon_camera as foveon_camera
from .camera import star1000_camera as star1000_camera
from .centroids import window_centroid as window_centroid
from .curves import CurveSimulation as CurveSimulation
from .curves import ImageCurves as ImageCurves
from .curves import default_image_curves as default_image_curves
from .curves import image_curves as image_curves
from .fixed_pattern import SensorState as SensorState
from .fixed_pattern import ideal_state as ideal_state
from .fixed_pattern import sensor_state as sensor_state
from .night_test import NightTestResult as NightTestResult
from .night_test import night_test as night_test
from .processing import correct_column_bias as correct_column_bias
from .processing import estimate_background as estimate_background
from .processing import extract_stars as extract_stars
from .rendering import Frame as Frame
from .rendering import RenderTruth as RenderTruth
from .rendering import StarField as StarField
from .rendering import digitise as digitise
from .rendering import expected_image as expected_image
from .rendering import expected_image_pixels as expected_image_pixels
from .rendering import project as project
from .rendering import render as render
from .rendering import render_pixels as render_pixels
from .rendering import sample_electrons as sample_electrons
from .rendering import star_electrons as star_electrons
