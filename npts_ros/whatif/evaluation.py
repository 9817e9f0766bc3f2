"""
One variant on one prepared floor motion: the figures a ``replay --params VARIANT.yaml`` gives.

:func:`evaluate_variant` re-runs the stepper calls of :class:`~npts_ros.whatif.floor.
PreparedFloor` with the variant's model (the stepper the estimator builds for it: the same
system of paper Eq. 31, lever arm, surge moment and hold), feeds the outputs to ISO 2631-1 Wk
meters built at the rates the replay's were (:class:`~npts_ros.vibration.wbv.WbvMeter`,
combined over a rate change as the estimator does) and takes the replay's whole-record PSD
(:func:`~npts_ros.offline.predicted.predicted_spectra`). The model's own neonate heave
transmissibility ``|H(f)|`` (neonate vertical acceleration per floor vertical acceleration,
:meth:`~npts_ros.physics.model.LinearSystem.frequency_response`) gives the peak and its
frequency.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from numpy.typing import NDArray

from npts_ros.errors import InputError
from npts_ros.estimator import Estimator, Predictions, rate_problem
from npts_ros.offline.predicted import predicted_spectra
from npts_ros.physics.model import (
    INPUT_NAMES,
    OUTPUT_NAMES,
    modal_analysis,
)
from npts_ros.physics.params import NptsParameters
from npts_ros.report.spectra import psd_peak_hz
from npts_ros.vibration.wbv import WbvMeter, WbvMetrics, combine_metrics
from npts_ros.whatif.floor import PreparedFloor
from npts_ros.whatif.variants import Variant, static_deflection_mm

#: Transmissibility grid: this many log-spaced frequencies from TRANSMISSIBILITY_MIN_HZ to
#: the lower of TRANSMISSIBILITY_MAX_HZ and the Nyquist frequency (0.1 % apart).
TRANSMISSIBILITY_POINTS = 4000
TRANSMISSIBILITY_MIN_HZ = 0.1
TRANSMISSIBILITY_MAX_HZ = 80.0
_FLOOR_Z = INPUT_NAMES.index('floor_z_acc')
_NPTS_Z = OUTPUT_NAMES.index('npts_z_acc')
_NEONATE_Z = OUTPUT_NAMES.index('neonate_z_acc')
_PSD_NEONATE_ROW = 3       # offline.predicted.CHANNELS


@dataclasses.dataclass(frozen=True)
class VariantFigures:
    """
    What one variant gives on one bag: ISO 2631-1 Wk figures (``neonate``, ``npts``: a_w and
    MTVV m/s^2, VDV m/s^1.75), their PSD peaks (Hz, None without a spectrum), the neonate's
    record PSD (``psd_f_hz`` Hz, ``neonate_psd`` (m/s^2)^2/Hz; None without one), the
    model's neonate heave transmissibility ``|H|`` on ``transmissibility_f_hz`` and its peak
    (dimensionless, at ``peak_transmissibility_hz``), and the static deflection (mm).
    """

    neonate: WbvMetrics
    npts: WbvMetrics
    neonate_psd_peak_hz: float | None
    npts_psd_peak_hz: float | None
    psd_f_hz: NDArray[np.float64] | None
    neonate_psd: NDArray[np.float64] | None
    transmissibility_f_hz: NDArray[np.float64]
    neonate_transmissibility: NDArray[np.float64]
    peak_transmissibility: float
    peak_transmissibility_hz: float
    static_deflection_mm: float


def variant_stepper(variant: Variant):  # noqa: ANN201 - ModelStepper
    """The stepper the estimator builds for the variant's settings (a fresh state)."""
    return Estimator(variant.params, variant.settings.estimator)._stepper  # noqa: SLF001


def top_mode_hz(params: NptsParameters) -> float:
    """The model's highest natural frequency, Hz (:func:`~npts_ros.physics.model.modal_analysis`;
    an over-damped mode's is ``sqrt(l1 l2) / 2 pi`` of its two real eigenvalues)."""
    return float(np.max(modal_analysis(params).natural_frequencies_hz))


def check_variant_rate(prepared: PreparedFloor, variant: Variant) -> None:
    """:raises InputError: the bag's rate cannot drive the variant's model (as replay)."""
    for fs in prepared.meter_rates_hz:
        problem = rate_problem(fs, variant.params)
        if problem is not None:
            raise InputError(f'variant {variant.name!r} on bag {prepared.bag}: {problem}')


def variant_outputs(prepared: PreparedFloor, variant: Variant) -> NDArray[np.float64]:
    """The variant's model outputs (n, 3) for the prepared floor motion (module docstring)."""
    check_variant_rate(prepared, variant)
    stepper = variant_stepper(variant)
    parts = []
    for run in prepared.runs:
        if run.restart:
            stepper.reset()
        parts.append(stepper.run(run.u, run.period_s, periods=run.periods, direct=run.direct))
    outputs = np.vstack(parts) if parts else np.empty((0, 3))
    if not np.isfinite(outputs).all():
        raise InputError(f'variant {variant.name!r} on bag {prepared.bag}: the model state '
                         'is not finite (an unstable model?)')
    return outputs


def variant_metrics(prepared: PreparedFloor, variant: Variant,
                    outputs: NDArray[np.float64]) -> tuple[WbvMetrics, WbvMetrics]:
    """The NPTS and neonate Wk figures, meters restarted where the replay's were."""
    tau_s = variant.settings.estimator.wbv_tau_s
    parts: dict[str, list[WbvMetrics]] = {'npts': [], 'neonate': []}
    meters: list[WbvMeter] = []
    meter_fs = math.nan
    start = 0
    for run in prepared.runs:
        if run.meter_fs_hz != meter_fs:
            for name, meter in zip(('npts', 'neonate'), meters):
                parts[name].append(meter.metrics())
            meter_fs = run.meter_fs_hz
            meters = [WbvMeter(meter_fs, weighting='k', tau_s=tau_s) for _ in range(2)]
        block = outputs[start:start + len(run.u)][:, [_NPTS_Z, _NEONATE_Z]]
        WbvMeter.push_many(meters, block)
        start += len(run.u)
    for name, meter in zip(('npts', 'neonate'), meters):
        parts[name].append(meter.metrics())
    return combine_metrics(parts['npts']), combine_metrics(parts['neonate'])


def neonate_transmissibility(variant: Variant, fs_hz: float
                             ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """``(f_hz, |H|)``: the variant model's neonate heave per floor heave acceleration."""
    top = TRANSMISSIBILITY_MAX_HZ if not math.isfinite(fs_hz) else min(
        TRANSMISSIBILITY_MAX_HZ, fs_hz / 2.0)
    f_hz = np.geomspace(TRANSMISSIBILITY_MIN_HZ, top, TRANSMISSIBILITY_POINTS)
    response = variant_stepper(variant).system.frequency_response(f_hz)
    return f_hz, np.abs(response[:, _NEONATE_Z, _FLOOR_Z])


def evaluate_variant(prepared: PreparedFloor, variant: Variant) -> VariantFigures:
    """
    The variant's figures on the prepared bag (module docstring).

    :raises InputError: the rate cannot drive the variant's model, or its state diverged.
    """
    outputs = variant_outputs(prepared, variant)
    npts, neonate = variant_metrics(prepared, variant, outputs)
    top_mode = top_mode_hz(variant.params)
    spectra = predicted_spectra(Predictions(stamp_ns=prepared.stamp_ns, floor=prepared.floor,
                                            outputs=outputs), prepared.fs_hz, top_mode).spectra
    f_t, h = neonate_transmissibility(variant, prepared.fs_hz)
    peak = int(np.argmax(h))
    return VariantFigures(
        neonate=neonate, npts=npts,
        neonate_psd_peak_hz=(None if spectra is None else
                             psd_peak_hz(spectra.f_hz, spectra.psd[_PSD_NEONATE_ROW])),
        npts_psd_peak_hz=None if spectra is None else psd_peak_hz(spectra.f_hz,
                                                                    spectra.psd[1]),
        psd_f_hz=None if spectra is None else spectra.f_hz,
        neonate_psd=None if spectra is None else spectra.psd[_PSD_NEONATE_ROW],
        transmissibility_f_hz=f_t, neonate_transmissibility=h,
        peak_transmissibility=float(h[peak]), peak_transmissibility_hz=float(f_t[peak]),
        static_deflection_mm=static_deflection_mm(variant.params))
