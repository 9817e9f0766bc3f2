"""
Settings of the estimation pipeline (:class:`EstimatorConfig`); the model parameters are separate.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from npts_ros.errors import ParameterError
from npts_ros.imu.gravity import GRAVITY_CUTOFF_HZ
from npts_ros.imu.guards import MAX_ANGULAR_VELOCITY_RAD_S, MAX_SPECIFIC_FORCE_M_S2
from npts_ros.imu.stamps import DEFAULT_GAP_FACTOR
from npts_ros.physics.model import DEFAULT_SURGE_MOMENT, SURGE_MOMENTS

_IDENTITY = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))
#: ``hold`` choices: the discretisation's two, and FOH with the inverse-sinc^2 equaliser.
HOLDS = ('foh', 'zoh', 'compensated')


@dataclasses.dataclass(frozen=True)
class EstimatorConfig:
    """
    Settings of the pipeline (the model parameters are separate: :class:`NptsParameters`).

    :param mounting: (3, 3) vehicle_from_sensor rotation (REP 103 vehicle frame).
    :param mounting_mode: ``'fixed'`` (``mounting``) or ``'auto'`` (roll and pitch from the
        gravity direction over the first ``mounting_auto_s``; the yaw of ``mounting`` kept).
    :param mounting_auto_s: data averaged for the auto mounting, s.
    :param imu_position_m: floor IMU position relative to the model's reference point (the
        floor under the NPTS centre of mass), REP 103 (x forward, y left, z up), m.
    :param tilt_warn_deg: gravity further than this from the vehicle's up axis after the
        mounting rotation is reported (upside down or tilted), deg.
    :param time_source: ``'header'``, ``'receive'`` or ``'auto'`` (:mod:`npts_ros.imu.stage`).
    :param gravity_cutoff_hz: cutoff of the gravity tracker, Hz.
    :param hold: input interpolation between samples, ``'foh'``, ``'zoh'`` or
        ``'compensated'`` (FOH with the inverse-sinc^2 equaliser of
        :mod:`npts_ros.physics.equaliser`: outputs 3 samples later, stamped with their own
        sample's time).
    :param gap_factor: a sample later than the stamp line predicts by this many periods
        (beyond the stamp pattern's own spread) is a gap.
    :param period_tolerance: relative move of the period estimate that changes the period in
        use (and re-discretises).
    :param warmup_samples: samples of a run before its period is trusted.
    :param psd_nperseg: PSD segment length, samples (paper: 1000).
    :param psd_noverlap: PSD overlap, samples (None: 50 %, the paper's).
    :param psd_segments: segments averaged by the rolling PSD.
    :param psd_window: scipy window name.
    :param psd_detrend: ``'constant'``, ``'linear'`` or ``False``.
    :param wbv_tau_s: running r.m.s. integration time (ISO 2631-1 6.3.1), s.
    :param exposure_s: daily exposure duration for the Annex B caution zones, s; 0 (the
        default): the transport as recorded (each channel's duration so far).
    :param full_scale_m_s2: accelerometer full scale; samples at it are refused (clipped).
    :param max_specific_force_m_s2: plausibility limit per component, m/s^2.
    :param max_angular_velocity_rad_s: plausibility limit per component, rad/s.
    :param surge_moment: the model's surge moment, ``'dalembert'`` (``(M r + m h) x''``, the
        default) or ``'paper'`` (``Iy x'' / r``), :func:`npts_ros.physics.model.state_space`.
    """

    mounting: tuple[tuple[float, float, float], ...] = _IDENTITY
    mounting_mode: str = 'fixed'
    mounting_auto_s: float = 5.0
    imu_position_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    tilt_warn_deg: float = 10.0
    time_source: str = 'auto'
    gravity_cutoff_hz: float = GRAVITY_CUTOFF_HZ
    hold: str = 'foh'
    gap_factor: float = DEFAULT_GAP_FACTOR
    period_tolerance: float = 5e-4
    warmup_samples: int = 32
    psd_nperseg: int = 1000
    psd_noverlap: int | None = None
    psd_segments: int = 8
    psd_window: str = 'hann'
    psd_detrend: str | bool = 'constant'
    wbv_tau_s: float = 1.0
    exposure_s: float = 0.0
    full_scale_m_s2: float | None = None
    max_specific_force_m_s2: float = MAX_SPECIFIC_FORCE_M_S2
    max_angular_velocity_rad_s: float = MAX_ANGULAR_VELOCITY_RAD_S
    surge_moment: str = DEFAULT_SURGE_MOMENT

    def __post_init__(self) -> None:
        """Check the settings that the pipeline's parts do not check themselves."""
        mounting = np.asarray(self.mounting, dtype=float)
        if mounting.shape != (3, 3) or not np.allclose(mounting @ mounting.T, np.eye(3),
                                                       atol=1e-6):
            raise ParameterError(f'mounting must be a (3, 3) rotation matrix, got '
                                 f'{mounting.tolist()}')
        object.__setattr__(self, 'mounting', tuple(map(tuple, mounting.tolist())))
        object.__setattr__(self, 'imu_position_m',
                           tuple(float(v) for v in self.imu_position_m))
        if self.mounting_mode not in ('fixed', 'auto'):
            raise ParameterError(f"mounting_mode must be 'fixed' or 'auto', got "
                                 f'{self.mounting_mode!r}')
        if self.time_source not in ('header', 'receive', 'auto'):
            raise ParameterError(f"time_source must be 'header', 'receive' or 'auto', got "
                                 f'{self.time_source!r}')
        if self.warmup_samples < 2:
            raise ParameterError(f'warmup_samples must be >= 2, got {self.warmup_samples}')
        if not 0.0 < self.period_tolerance < 0.5:
            raise ParameterError(f'period_tolerance must be in (0, 0.5), got '
                                 f'{self.period_tolerance}')
        if self.hold not in HOLDS:
            raise ParameterError(f"hold must be 'foh', 'zoh' or 'compensated', got "
                                 f'{self.hold!r}')
        if self.surge_moment not in SURGE_MOMENTS:
            raise ParameterError(f"surge_moment must be 'paper' or 'dalembert', got "
                                 f'{self.surge_moment!r}')
        if not math.isfinite(self.exposure_s) or self.exposure_s < 0:
            raise ParameterError(f'exposure_s must be finite and >= 0 (0: as recorded), got '
                                 f'{self.exposure_s}')
        for name in ('mounting_auto_s', 'tilt_warn_deg',
                     'max_specific_force_m_s2', 'max_angular_velocity_rad_s'):
            value = getattr(self, name)
            if not math.isfinite(value) or value <= 0:
                raise ParameterError(f'{name} must be finite and > 0, got {value}')
