"""
Vibration analysis: Welch PSD (rolling and whole-record) and ISO 2631-1 whole-body vibration.

Modules: ``psd`` (Welch, rolling Welch), ``weighting`` (ISO 2631-1 Annex A filters),
``wbv`` (clause 6 metrics, batch and streaming), ``guidance`` (Annex B caution zones).
Pure numpy/scipy: no ROS, no I/O.
"""

from npts_ros.vibration.guidance import (
    CREST_FACTOR_LIMIT,
    FIGURE_B1_RANGE_S,
    HEALTH_K_FACTORS,
    HealthGuidance,
    MTVV_RATIO_LIMIT,
    RMS_CAUTION_ZONE_10MIN,
    VDV_CAUTION_ZONE,
    VDV_RATIO_LIMIT,
    Zone,
    health_guidance,
    rms_caution_zone,
    zone,
)
from npts_ros.vibration.psd import (
    Detrend,
    RollingWelch,
    Window,
    band_rms,
    welch_psd,
)
from npts_ros.vibration.wbv import (
    EXPOSURE_INDEX_NOTE,
    TAU_S,
    WbvMeter,
    WbvMetrics,
    running_rms,
    wbv_metrics,
)
from npts_ros.vibration.weighting import (
    Q_BAND_LIMIT,
    Weighting,
    WeightingCoverage,
    WeightingFilter,
    WeightingParameters,
    analog_weighting,
    weighted,
    weighting_coverage,
    weighting_filter,
)

__all__ = [
    'CREST_FACTOR_LIMIT',
    'Detrend',
    'EXPOSURE_INDEX_NOTE',
    'FIGURE_B1_RANGE_S',
    'HEALTH_K_FACTORS',
    'HealthGuidance',
    'MTVV_RATIO_LIMIT',
    'Q_BAND_LIMIT',
    'RMS_CAUTION_ZONE_10MIN',
    'RollingWelch',
    'TAU_S',
    'VDV_CAUTION_ZONE',
    'VDV_RATIO_LIMIT',
    'WbvMeter',
    'WbvMetrics',
    'Weighting',
    'WeightingCoverage',
    'WeightingFilter',
    'WeightingParameters',
    'Window',
    'Zone',
    'analog_weighting',
    'band_rms',
    'health_guidance',
    'rms_caution_zone',
    'running_rms',
    'wbv_metrics',
    'weighted',
    'weighting_coverage',
    'weighting_filter',
    'welch_psd',
    'zone',
]
