"""
ISO 2631-1:1997 health guidance: the Annex B caution zones and the clause 6 checks.

ISO 2631-1's health guidance applies primarily to seated persons in normal health (clause
7.2.1 says the health effects on standing, reclining or recumbent persons are not known).
For a recumbent neonate in an incubator the figures are exposure indices for comparison
with the literature and with adult guidance, not a health verdict
(:data:`EXPOSURE_INDEX_NOTE`). Wk serves the neonate's vertical axis here as such a
comparison index.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Literal

from npts_ros.errors import ParameterError
from npts_ros.vibration.wbv import EXPOSURE_INDEX_NOTE, WbvMetrics
from npts_ros.vibration.weighting import weighting_key

#: VDV bounds of the health guidance caution zone, m/s^1.75 (Annex B, B.3.1, Figure B.1).
VDV_CAUTION_ZONE = (8.5, 17.0)

#: R.m.s. bounds of the caution zone at 10 min, m/s^2: Figure B.1's Eq. (B.1) lines
#: a_w T^(1/2) = const pass through 3 and 6 m/s^2 at 10 min (0.43-0.87 m/s^2 at 8 h).
RMS_CAUTION_ZONE_10MIN = (3.0, 6.0)

#: Exposure durations Figure B.1 spans, s (10 min to 24 h). Outside it is extrapolation.
FIGURE_B1_RANGE_S = (600.0, 86400.0)

#: Thresholds beyond which the basic (r.m.s.) method may underestimate effects
#: (6.2.1: crest factor 9; 6.3.3: MTVV/a_w 1.5 and VDV/(a_w T^(1/4)) 1.75).
CREST_FACTOR_LIMIT = 9.0
MTVV_RATIO_LIMIT = 1.5
VDV_RATIO_LIMIT = 1.75

#: Multiplying factors k for health, seated (clause 7.2): 1.0 for z with Wk, 1.4 for x, y with Wd.
HEALTH_K_FACTORS = {'k': 1.0, 'd': 1.4}

Zone = Literal['below', 'caution', 'above']


def rms_caution_zone(exposure_s: float) -> tuple[float, float]:
    """
    R.m.s. bounds of the health guidance caution zone for a daily exposure (Annex B).

    Eq. (B.1), ``a_w1 T1^(1/2) = a_w2 T2^(1/2)``, through Figure B.1's bounds of 3 and
    6 m/s^2 at 10 min: ``(3, 6) * sqrt(600 s / T)``, e.g. 0.43 and 0.87 m/s^2 at 8 h.
    Figure B.1 spans 10 min to 24 h (:data:`FIGURE_B1_RANGE_S`); the guidance rests
    mainly on 4 h to 8 h exposures and shorter ones are to be treated with extreme caution.

    :param exposure_s: daily exposure duration T, s, > 0.
    :returns: ``(lower, upper)`` weighted r.m.s., m/s^2.
    """
    if not math.isfinite(exposure_s) or exposure_s <= 0.0:
        raise ParameterError(f'exposure_s must be finite and > 0 s, got {exposure_s!r}')
    scale = math.sqrt(FIGURE_B1_RANGE_S[0] / exposure_s)
    return RMS_CAUTION_ZONE_10MIN[0] * scale, RMS_CAUTION_ZONE_10MIN[1] * scale


def zone(value: float, bounds: tuple[float, float]) -> Zone | None:
    """'below', 'caution' (bounds inclusive) or 'above' the zone; ``None`` for NaN."""
    if math.isnan(value):
        return None
    if value < bounds[0]:
        return 'below'
    return 'caution' if value <= bounds[1] else 'above'


@dataclasses.dataclass(frozen=True)
class HealthGuidance:
    """
    Where an exposure lies relative to ISO 2631-1 Annex B's caution zones (Figure B.1).

    ``rms_bounds`` (m/s^2) and ``rms_zone`` compare ``k * a_w`` with Eq. (B.1)'s zone for
    ``exposure_s``; ``vdv_daily`` (m/s^1.75) is the VDV extrapolated to the daily
    exposure, ``vdv * (exposure_s / duration_s)^(1/4)`` (the measured period taken as
    representative), compared with 8.5 to 17 m/s^1.75 (``vdv_zone``). ``record_s`` is the
    duration the figures cover, s; ``extrapolated`` is True when ``exposure_s`` differs from
    it (then ``vdv_daily`` is an extrapolation from ``record_s``, not a measured VDV).
    ``basic_method_adequate`` is False when 6.2.1/6.3.3 call for the additional methods
    (crest factor > 9, MTVV/a_w > 1.5 or VDV/(a_w T^(1/4)) > 1.75); then prefer the
    VDV form. ``within_figure_range`` is False outside 10 min to 24 h. ``note`` is
    :data:`EXPOSURE_INDEX_NOTE`: for a neonate these are exposure indices only.
    """

    exposure_s: float
    k_factor: float
    rms_bounds: tuple[float, float]
    rms_zone: Zone | None
    vdv_daily: float
    vdv_bounds: tuple[float, float]
    vdv_zone: Zone | None
    basic_method_adequate: bool
    within_figure_range: bool
    record_s: float = math.nan
    extrapolated: bool = True
    note: str = EXPOSURE_INDEX_NOTE

    def as_dict(self) -> dict[str, object]:
        """Plain-JSON dict; NaN becomes ``None``, bound pairs become lists."""
        out: dict[str, object] = {}
        for field in dataclasses.fields(self):
            value = getattr(self, field.name)
            if isinstance(value, tuple):
                value = list(value)
            elif isinstance(value, float) and not math.isfinite(value):
                value = None
            out[field.name] = value
        return out


def health_guidance(
    metrics: WbvMetrics, exposure_s: float, *, k_factor: float | None = None,
) -> HealthGuidance:
    """
    Evaluate Annex B's health guidance caution zones for a daily exposure duration.

    :param metrics: figures of a Wk (vertical) or Wd (horizontal) channel.
    :param exposure_s: daily exposure duration, s.
    :param k_factor: multiplying factor (clause 7.2); default 1.0 for Wk, 1.4 for Wd.
    :returns: zones for the r.m.s. (Eq. B.1) and VDV forms.
    :raises ParameterError: for We/Wf channels (no health guidance) or a bad duration.
    """
    key = weighting_key(metrics.weighting)
    if key not in HEALTH_K_FACTORS:
        raise ParameterError(f'health guidance (Annex B) needs a Wk or Wd channel, got '
                             f'{metrics.weighting}')
    k = HEALTH_K_FACTORS[key] if k_factor is None else float(k_factor)
    bounds = rms_caution_zone(exposure_s)
    nan = float('nan')
    if metrics.samples == 0:
        vdv_daily, adequate = nan, False
    else:
        vdv_daily = k * metrics.vdv * (exposure_s / metrics.duration_s) ** 0.25
        ratios_ok = (
            metrics.crest_factor <= CREST_FACTOR_LIMIT
            and not metrics.mtvv > MTVV_RATIO_LIMIT * metrics.a_w
            and metrics.vdv <= VDV_RATIO_LIMIT * metrics.a_w * metrics.duration_s ** 0.25)
        adequate = bool(ratios_ok)
    return HealthGuidance(
        exposure_s=float(exposure_s), k_factor=k, rms_bounds=bounds,
        rms_zone=zone(k * metrics.a_w, bounds), vdv_daily=vdv_daily,
        vdv_bounds=VDV_CAUTION_ZONE, vdv_zone=zone(vdv_daily, VDV_CAUTION_ZONE),
        basic_method_adequate=adequate,
        within_figure_range=FIGURE_B1_RANGE_S[0] <= exposure_s <= FIGURE_B1_RANGE_S[1],
        record_s=float(metrics.duration_s),
        extrapolated=not math.isclose(exposure_s, metrics.duration_s, rel_tol=1e-9))


def exposure_for(stated_s: float, record_s: float) -> float:
    """
    The exposure duration the caution zones judge, s: ``stated_s`` when one is stated
    (> 0, a daily total), else the record's own duration ``record_s`` (the transport as
    recorded: no extrapolation, ``vdv_daily`` is the measured VDV).
    """
    return float(stated_s) if stated_s > 0.0 else float(record_s)
