"""Experiment runners, by config ``kind``: parameter dataclass and function(params, seed)."""

from . import (
    appendix,
    bound,
    catalogue,
    centroid_estimation,
    montecarlo,
    photometry,
    sensor,
    sensor_processing,
    starid,
    sweeps,
    tracking,
    trust,
)

RUNNERS = {
    "passband_curves": (photometry.PassbandCurves, photometry.run_passband_curves),
    "blackbody_magnitudes": (photometry.BlackbodyMagnitudes, photometry.run_blackbody_magnitudes),
    "colour_temperature": (photometry.ColourTemperature, photometry.run_colour_temperature),
    "discrimination_power": (photometry.DiscriminationPower, photometry.run_discrimination_power),
    "blackbody_parameters": (photometry.BlackbodyParameters, photometry.run_blackbody_parameters),
    "centroid_bound_table": (bound.CentroidBoundTable, bound.run_centroid_bound_table),
    "information_curves": (bound.InformationCurves, bound.run_information_curves),
    "temperature_limits": (bound.TemperatureLimits, bound.run_temperature_limits),
    "sky_map": (bound.SkyMap, bound.run_sky_map),
    "commercial_trackers": (bound.CommercialTrackers, bound.run_commercial_trackers),
    "catalogue_statistics": (catalogue.CatalogueStatistics, catalogue.run_catalogue_statistics),
    "star_counts": (catalogue.StarCounts, catalogue.run_star_counts),
    "colour_colour": (catalogue.ColourColour, catalogue.run_colour_colour),
    "observation_model": (catalogue.ObservationModel, catalogue.run_observation_model),
    "kernel_metrics": (starid.KernelMetrics, starid.run_kernel_metrics),
    "kvector_size_timing": (starid.KvectorSizeTiming, starid.run_kvector_size_timing),
    "feature_reductions": (starid.FeatureReductions, starid.run_feature_reductions),
    "identification_accuracy": (starid.IdentificationAccuracy, starid.run_identification_accuracy),
    "pyramid_monte_carlo": (montecarlo.PyramidMonteCarlo, montecarlo.run_pyramid_monte_carlo),
    "column_bias_figure": (
        sensor_processing.ColumnBiasFigure,
        sensor_processing.run_column_bias_figure,
    ),
    "column_bias_sweep": (
        sensor_processing.ColumnBiasSweep,
        sensor_processing.run_column_bias_sweep,
    ),
    "observation_model_from_images": (
        sensor.ImageObservationModel,
        sensor.run_image_observation_model,
    ),
    "night_test": (sensor.NightTest, sensor.run_night_test),
    "false_match_calibration": (trust.FalseMatchCalibration, trust.run_false_match_calibration),
    "tracking_sequences": (tracking.TrackingSequences, tracking.run_tracking_sequences),
    "configuration_sweep": (sweeps.ConfigurationSweep, sweeps.run_configuration_sweep),
    "aberration_residuals": (appendix.AberrationResiduals, appendix.run_aberration_residuals),
    "gravitational_deflection": (
        appendix.GravitationalDeflection,
        appendix.run_gravitational_deflection,
    ),
    "magnitude_scale": (appendix.MagnitudeScale, appendix.run_magnitude_scale),
    "centroid_estimation": (
        centroid_estimation.CentroidEstimation,
        centroid_estimation.run_centroid_estimation,
    ),
}
