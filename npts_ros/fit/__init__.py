"""
Parameter identification: fit the Table III stiffness and damping to measured PSDs.

Least squares (:func:`scipy.optimize.least_squares` over log-parameters, from a screened
multi-start) of the model's Welch-consistent predicted frequency response or spectra
against the measured ones, judged against their noise; the modules, in the order the data
flow:

- :mod:`npts_ros.fit.bagdata`: a bag's IMUs on one time grid (:func:`~npts_ros.fit.bagdata.
  read_fit_data`).
- :mod:`npts_ros.fit.spectra`: Welch cross-spectral matrix of the floor inputs, target
  spectra, coherence (:func:`measured_spectra`).
- :mod:`npts_ros.fit.predictor`: expected Welch spectra of the model (:class:`SpectrumPredictor`).
- :mod:`npts_ros.fit.band`: the fit band and its checks against the data (:func:`check_band`).
- :mod:`npts_ros.fit.noise`: each residual's noise level and the Welch bin correlation.
- :mod:`npts_ros.fit.multistart`: the global search (screened multi-start, least squares).
- :mod:`npts_ros.fit.identify`: the fit itself (:func:`fit_parameters`, :func:`check_free`).
- :mod:`npts_ros.fit.confidence`: standard errors and identifiability (:class:`ParameterEstimate`).
- :mod:`npts_ros.fit.result`: the outcome, report and summary (:class:`FitResult`).
- :mod:`npts_ros.fit.outputs`: the params file, JSON report and plots ``fit`` writes.

The public names are re-exported here: ``from npts_ros.fit import fit_parameters``.
"""

from npts_ros.fit.band import check_band
from npts_ros.fit.confidence import ParameterEstimate
from npts_ros.fit.identify import Loss, check_fit_options, check_free, fit_parameters
from npts_ros.fit.predictor import SpectrumPredictor, welch_kernels
from npts_ros.fit.result import FitResult
from npts_ros.fit.spectra import (GOOD_COHERENCE, TARGET_INFO, TARGETS, MeasuredSpectra,
                                  Spectrum, TargetInfo, coherent_output_psd, measured_spectra)

__all__ = [
    'GOOD_COHERENCE',
    'TARGETS',
    'TARGET_INFO',
    'FitResult',
    'Loss',
    'MeasuredSpectra',
    'ParameterEstimate',
    'Spectrum',
    'SpectrumPredictor',
    'TargetInfo',
    'check_band',
    'check_fit_options',
    'check_free',
    'coherent_output_psd',
    'fit_parameters',
    'measured_spectra',
    'welch_kernels',
]
