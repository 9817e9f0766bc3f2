"""
ISO 2631-1:1997 in three axes for a recumbent person, and rotational comfort figures.

For a person lying on a horizontal surface the standard weights the horizontal axes (x, y)
with Wd and the vertical axis (z) with Wk, each with the multiplying factor k = 1, and
combines them into the vibration total value (clause 6.5, Eq. 10)::

    a_v = sqrt(k_x^2 a_wx^2 + k_y^2 a_wy^2 + k_z^2 a_wz^2)

Rotational vibration (roll, pitch angular acceleration, rad/s^2) is weighted with We; the
only multiplying factors the standard gives are the *seated* comfort ones (Table 1, supporting
seat surface: 0.63 m/rad roll, 0.40 m/rad pitch). No recumbent factors exist; the rotational
figures here use the seated ones and say so (:data:`ROTATIONAL_NOTE`). For a neonate all of
these are exposure indices (:data:`npts_ros.vibration.wbv.EXPOSURE_INDEX_NOTE`).

:func:`three_axis_metrics` is the batch computation (each axis by
:func:`npts_ros.vibration.wbv.wbv_metrics`); :class:`ThreeAxisMeter` is its streaming twin
(one :class:`npts_ros.vibration.wbv.WbvMeter` per axis) and gives the same numbers.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping

import numpy as np
from numpy.typing import ArrayLike

from npts_ros.errors import InputError
from npts_ros.vibration.wbv import TAU_S, WbvMeter, WbvMetrics, wbv_metrics

#: Recumbent translational axes: (weighting, multiplying factor k) (ISO 2631-1, 6.5 / 8.2).
RECUMBENT_AXES: dict[str, tuple[str, float]] = {'x': ('d', 1.0), 'y': ('d', 1.0),
                                                'z': ('k', 1.0)}
#: Rotational axes: We with the seated comfort factors, m/rad (Table 1, seat surface).
ROTATIONAL_AXES: dict[str, tuple[str, float]] = {'roll': ('e', 0.63), 'pitch': ('e', 0.40)}
#: What the rotational figures are.
ROTATIONAL_NOTE = ('ISO 2631-1:1997 gives rotational multiplying factors only for a seated '
                   'person (Table 1: 0.63 roll, 0.40 pitch); no recumbent factors exist, so '
                   'these rotational comfort figures use the seated ones.')


@dataclasses.dataclass(frozen=True)
class ThreeAxisMetrics:
    """
    Per-axis ISO 2631-1 figures and their vector sums.

    ``axes`` maps ``'x' 'y' 'z'`` (and ``'roll' 'pitch'`` when given) to
    :class:`WbvMetrics`; ``factors`` the multiplying factor of each; ``a_v`` the
    translational vibration total value, m/s^2 (Eq. 10); ``a_v_rotational`` the rotational
    one with the seated factors (m/s^2 equivalent; NaN without rotational channels).
    """

    axes: Mapping[str, WbvMetrics]
    factors: Mapping[str, float]
    a_v: float
    a_v_rotational: float
    rotational_note: str = ROTATIONAL_NOTE

    def as_dict(self) -> dict[str, object]:
        """Plain-JSON dict (NaN becomes None), per axis as :meth:`WbvMetrics.as_dict`."""
        def clean(v: float) -> float | None:
            return v if math.isfinite(v) else None
        return {'a_v': clean(self.a_v), 'a_v_rotational': clean(self.a_v_rotational),
                'factors': dict(self.factors),
                'axes': {k: m.as_dict() for k, m in self.axes.items()},
                'rotational_note': self.rotational_note}


def _vector_sum(axes: Mapping[str, WbvMetrics], spec: Mapping[str, tuple[str, float]]) -> float:
    present = [k for k in spec if k in axes]
    if not present:
        return float('nan')
    return math.sqrt(sum((spec[k][1] * axes[k].a_w) ** 2 for k in present))


def _assemble(axes: dict[str, WbvMetrics]) -> ThreeAxisMetrics:
    factors = {k: (RECUMBENT_AXES | ROTATIONAL_AXES)[k][1] for k in axes}
    return ThreeAxisMetrics(axes=axes, factors=factors, a_v=_vector_sum(axes, RECUMBENT_AXES),
                            a_v_rotational=_vector_sum(axes, ROTATIONAL_AXES))


def three_axis_metrics(x: ArrayLike, y: ArrayLike, z: ArrayLike, fs: float, *,
                       roll: ArrayLike | None = None, pitch: ArrayLike | None = None,
                       tau_s: float = TAU_S, skip_s: float = 0.0) -> ThreeAxisMetrics:
    """
    Batch figures of a recumbent person's three axes (and rotations, if given).

    :param x: longitudinal acceleration, m/s^2 (Wd); :param y: lateral (Wd);
        :param z: vertical (Wk); all 1-D, the same length, at ``fs`` Hz.
    :param roll: roll angular acceleration, rad/s^2 (We, seated factor 0.63); optional.
    :param pitch: pitch angular acceleration, rad/s^2 (We, seated factor 0.40); optional.
    :param tau_s: running r.m.s. time for MTVV, s; :param skip_s: settling time, s.
    """
    channels = {'x': x, 'y': y, 'z': z, 'roll': roll, 'pitch': pitch}
    given = {k: np.asarray(v, dtype=float) for k, v in channels.items() if v is not None}
    lengths = {k: v.shape for k, v in given.items()}
    if len(set(lengths.values())) != 1:
        raise InputError(f'the axes must have the same length, got {lengths}')
    spec = RECUMBENT_AXES | ROTATIONAL_AXES
    return _assemble({k: wbv_metrics(v, fs, weighting=spec[k][0], tau_s=tau_s,
                                     skip_s=skip_s) for k, v in given.items()})


class ThreeAxisMeter:
    """
    Streaming twin of :func:`three_axis_metrics`: one :class:`WbvMeter` per axis.

    ``push`` takes samples as rows ``[x, y, z]`` or ``[x, y, z, roll, pitch]`` (the
    columns chosen at construction); any chunking gives the batch numbers to rounding.
    """

    def __init__(self, fs: float, *, rotational: bool = False, tau_s: float = TAU_S,
                 skip_s: float = 0.0) -> None:
        spec = RECUMBENT_AXES | (ROTATIONAL_AXES if rotational else {})
        self._names = tuple(spec)
        self._meters = [WbvMeter(fs, weighting=spec[k][0], tau_s=tau_s, skip_s=skip_s)
                        for k in self._names]

    @property
    def axes(self) -> tuple[str, ...]:
        """The columns ``push`` expects, in order."""
        return self._names

    def reset(self) -> None:
        """Return every axis to rest."""
        for meter in self._meters:
            meter.reset()

    def push(self, samples: ArrayLike) -> None:
        """Filter and accumulate rows (n, len(axes)) or one row (len(axes),)."""
        data = np.atleast_2d(np.asarray(samples, dtype=float))
        if data.ndim != 2 or data.shape[1] != len(self._names):
            raise InputError(f'samples must be rows of {len(self._names)} columns '
                             f'({", ".join(self._names)}), got shape {np.shape(samples)}')
        for meter, column in zip(self._meters, data.T):
            meter.push(column)

    def metrics(self) -> ThreeAxisMetrics:
        """Figures over everything pushed since reset."""
        return _assemble({k: m.metrics() for k, m in zip(self._names, self._meters)})
