"""
Steady-state Kalman filter over the state of the NPTS model (paper Eq. 31), ROS-free.

The model (:func:`npts_ros.physics.model.state_space`, exact FOH discretisation of
:func:`npts_ros.physics.stepper.discretise`) is driven by the *measured* floor inputs
``u = [z'', theta', x'']``::

    x[k+1] = Phi x[k] + Gamma_prev u[k] + Gamma_next u[k+1] + w[k]
    z[k+1] = H x[k+1] + J u[k+1] + v[k+1]

``z`` is what an IMU on the NPTS measures, gravity removed as for the floor: the vertical
specific force at its point ``x_p`` ahead of the NPTS centre of mass, ``q1'' - x_p q2''``
(rows ``C[0] - x_p C[1]``, ``D[0] - x_p D[1]``), and its gyro's pitch rate, the state
``q2'`` (row ``e_5``, no feedthrough).

Noise, all white, densities one-sided as :mod:`npts_ros.sim.sensor` (per-sample variance
``d^2 fs / 2``):

* floor IMU noise ``n_u`` enters through the input matrices: ``w = -(Gamma_prev n_u[k] +
  Gamma_next n_u[k+1])``, covariance ``Gamma_prev S_u Gamma_prev^T + Gamma_next S_u
  Gamma_next^T`` (its one-step correlation and its small correlation with ``v`` through
  ``J`` are left out: a steady-state gain, not an optimal one);
* model error: white accelerations on the NPTS heave and pitch rows (``s1'``, ``q2''``),
  densities ``model_heave`` (m/s^2/sqrt(Hz)) and ``model_pitch`` (rad/s^2/sqrt(Hz)),
  integrated over the period (``q dt``); this is what lets the filter follow an NPTS whose
  stretcher interface (K1, K2, C1, C2) differs from the configured one;
* NPTS IMU noise ``v`` plus the floor noise fed through ``J``: ``R = S_v + J S_u J^T``.

The prior covariance is the stabilising solution of the filter Riccati equation,
``scipy.linalg.solve_discrete_are(Phi^T, H^T, Q, R)``; the gain ``K = P H^T (H P H^T +
R)^-1`` is re-derived for every new period and every new model (:meth:`KalmanFilter.
set_system`).

Observability: the NPTS motion (``w1, w2, s1, q2'``) is measured, so errors of the
stretcher interface are corrected. The mattress (``k``, ``c``) acts on the NPTS only
through the neonate's reaction, ``m / (M + m)`` ~ 1 % of the NPTS's, far below the IMU noise:
the neonate's states (``w3, w3'``) are practically unobservable, the filter carries them
by the configured mattress, and a wrong mattress is not corrected (docs/kalman_and_options.md).
"""

from __future__ import annotations

import dataclasses
from collections import OrderedDict

import numpy as np
import scipy.linalg
from numpy.typing import ArrayLike, NDArray

from npts_ros.errors import ParameterError
from npts_ros.physics.model import LinearSystem
from npts_ros.physics.stepper import DiscreteModel, Hold, discretise
from npts_ros.sim.sensor import TYPICAL_ACCEL_NOISE_DENSITY, TYPICAL_GYRO_NOISE_DENSITY

_PITCH_RATE_STATE = 4          # q2' in npts_ros.physics.model.STATE_NAMES
#: Names of the measured channels, in order: NPTS vertical acc. (m/s^2), pitch rate (rad/s).
MEASUREMENT_NAMES = ('npts_z_acc', 'npts_pitch_rate')


@dataclasses.dataclass(frozen=True)
class NoiseLevels:
    """
    White-noise densities of the filter, one-sided (the datasheet convention).

    :param floor_accel: floor accelerometer, (m/s^2)/sqrt(Hz).
    :param floor_gyro: floor gyro, (rad/s)/sqrt(Hz).
    :param npts_accel: NPTS accelerometer, (m/s^2)/sqrt(Hz).
    :param npts_gyro: NPTS gyro, (rad/s)/sqrt(Hz).
    :param model_heave: model error as NPTS heave acceleration, (m/s^2)/sqrt(Hz).
    :param model_pitch: model error as NPTS pitch acceleration, (rad/s^2)/sqrt(Hz).
    """

    floor_accel: float = TYPICAL_ACCEL_NOISE_DENSITY
    floor_gyro: float = TYPICAL_GYRO_NOISE_DENSITY
    npts_accel: float = TYPICAL_ACCEL_NOISE_DENSITY
    npts_gyro: float = TYPICAL_GYRO_NOISE_DENSITY
    model_heave: float = 0.003
    model_pitch: float = 0.2

    def __post_init__(self) -> None:
        """All finite, the measurement noise > 0 (R must be positive definite)."""
        for field in dataclasses.fields(self):
            value = float(getattr(self, field.name))
            if not np.isfinite(value) or value < 0.0:
                raise ParameterError(f'noise density {field.name} must be finite and >= 0, '
                                     f'got {value}')
            object.__setattr__(self, field.name, value)
        if self.npts_accel <= 0.0 or self.npts_gyro <= 0.0:
            raise ParameterError('the NPTS IMU noise densities must be > 0')


def density_from_variance(variance: float, fs: float) -> float:
    """One-sided density ``sqrt(2 sigma^2 / fs)`` from a per-sample variance at ``fs`` Hz."""
    return float(np.sqrt(2.0 * variance / fs))


@dataclasses.dataclass(frozen=True)
class SteadyStateGain:
    """
    The filter for one period: the discrete model, measurement rows, noise and gain.

    ``H`` (2, 6), ``J`` (2, 3) the measurement rows; ``Q`` (6, 6), ``R`` (2, 2) the
    noise covariances per step; ``P`` (6, 6) the steady prior covariance; ``K`` (6, 2).
    """

    model: DiscreteModel
    H: NDArray[np.float64]
    J: NDArray[np.float64]
    Q: NDArray[np.float64]
    R: NDArray[np.float64]
    P: NDArray[np.float64]
    K: NDArray[np.float64]


def measurement_rows(system: LinearSystem, npts_imu_x_m: float = 0.0
                     ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """``(H, J)``: the NPTS IMU's vertical acc. ``q1'' - x_p q2''`` and pitch rate ``q2'``."""
    h = np.vstack([system.C[0] - npts_imu_x_m * system.C[1],
                   np.eye(system.A.shape[0])[_PITCH_RATE_STATE]])
    j = np.vstack([system.D[0] - npts_imu_x_m * system.D[1], np.zeros(system.B.shape[1])])
    return h, j


def model_error_covariance(system: LinearSystem, mass: NDArray[np.float64],
                           noise: NoiseLevels) -> NDArray[np.float64]:
    """
    Continuous covariance rate (6, 6) of the model error, per second.

    A white generalised force error ``F = [M11 a_z, M22 a_theta, 0]`` on the NPTS heave and
    pitch coordinates (an interface force the configured K1, K2, C1, C2 do not give) moves
    every acceleration by ``M^-1 F``, the neonate's relative one too (its inertia holds it
    back while the NPTS moves); ``a`` has the one-sided densities ``model_heave``,
    ``model_pitch`` (continuous intensity ``d^2 / 2``). Signs of REP 103 and SAE drop out.
    """
    n = system.A.shape[0]
    g = np.zeros((n, 2))
    g[n // 2:, :] = np.linalg.solve(mass, np.diag(mass)[:, None] * np.eye(3)[:, :2])
    intensity = np.diag([noise.model_heave ** 2, noise.model_pitch ** 2]) / 2.0
    return g @ intensity @ g.T


def design_gain(system: LinearSystem, dt_s: float, noise: NoiseLevels, *,
                npts_imu_x_m: float = 0.0, hold: Hold = 'foh',
                mass: NDArray[np.float64] | None = None) -> SteadyStateGain:
    """
    The steady-state gain for ``system`` at the period ``dt_s`` (s) (module docstring).

    :param npts_imu_x_m: NPTS IMU position ahead of the NPTS centre of mass, m.
    :param mass: the model's mass matrix (Eq. 31), for the model-error directions; None:
        model error on the NPTS heave and pitch rows alone.
    """
    model = discretise(system, dt_s, hold=hold)
    if mass is None:
        mass = np.diag([1.0, 1.0, 1.0])
    fs = 1.0 / dt_s
    h, j = measurement_rows(system, npts_imu_x_m)
    s_u = np.diag(np.array([noise.floor_accel, noise.floor_gyro, noise.floor_accel]) ** 2
                  * fs / 2.0)
    q = model.gamma_prev @ s_u @ model.gamma_prev.T + model.gamma_next @ s_u @ model.gamma_next.T
    q += model_error_covariance(system, mass, noise) * dt_s
    r = np.diag(np.array([noise.npts_accel, noise.npts_gyro]) ** 2 * fs / 2.0) + j @ s_u @ j.T
    q = (q + q.T) / 2.0
    p = scipy.linalg.solve_discrete_are(model.phi.T, h.T, q, r)
    gain = p @ h.T @ np.linalg.inv(h @ p @ h.T + r)
    return SteadyStateGain(model=model, H=h, J=j, Q=q, R=r, P=p, K=gain)


class KalmanFilter:
    """
    The steady-state filter of the module docstring, one floor sample at a time.

    The first input after construction or :meth:`reset` starts from the steady state for it
    (as :class:`~npts_ros.physics.stepper.ModelStepper` ``initial='steady'``). A step without
    a measurement is the open-loop model's step.

    :param system: continuous model (REP 103, the estimator's floor IMU position).
    :param noise: noise densities.
    :param npts_imu_x_m: NPTS IMU position ahead of the NPTS centre of mass, m.
    :param mass: the model's mass matrix (:func:`~npts_ros.physics.model.mass_matrix`), for
        the directions of the model error (:func:`model_error_covariance`).
    """

    def __init__(self, system: LinearSystem, noise: NoiseLevels, *,
                 npts_imu_x_m: float = 0.0, hold: Hold = 'foh', cache_size: int = 4,
                 mass: ArrayLike | None = None) -> None:
        """No state until the first input."""
        self._mass = None if mass is None else np.asarray(mass, dtype=float)
        self._noise, self._x_p, self._hold = noise, float(npts_imu_x_m), hold
        self._cache: OrderedDict[float, SteadyStateGain] = OrderedDict()
        self._cache_size = cache_size
        self._state: NDArray[np.float64] | None = None
        self._last_input: NDArray[np.float64] | None = None
        self.set_system(system)

    @property
    def state(self) -> NDArray[np.float64] | None:
        """Filtered state (:data:`~npts_ros.physics.model.STATE_NAMES`), None before data."""
        return None if self._state is None else self._state.copy()

    def set_system(self, system: LinearSystem, mass: ArrayLike | None = None) -> None:
        """A new model: the gains are re-derived at the next step; the state is kept."""
        if mass is not None:
            self._mass = np.asarray(mass, dtype=float)
        self._system = system
        self._cache.clear()
        self._steady_gain = -np.linalg.solve(system.A, system.B)

    def set_noise(self, noise: NoiseLevels) -> None:
        """New noise densities: the gains are re-derived at the next step; the state is kept."""
        self._noise = noise
        self._cache.clear()

    def reset(self) -> None:
        """Forget the state; the next input starts from its steady state."""
        self._state = self._last_input = None

    def gain(self, dt_s: float) -> SteadyStateGain:
        """The steady-state filter for the period ``dt_s`` (s), cached per period."""
        key = float(dt_s)
        found = self._cache.get(key)
        if found is None:
            found = design_gain(self._system, key, self._noise, npts_imu_x_m=self._x_p,
                                hold=self._hold, mass=self._mass)  # type: ignore[arg-type]
            self._cache[key] = found
            if len(self._cache) > self._cache_size:
                self._cache.popitem(last=False)
        return found

    def step(self, u: ArrayLike, dt_s: float,
             z: ArrayLike | None = None) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """
        Advance to the input ``u`` (3,) over ``dt_s`` (s), correct by ``z`` (2,) if given.

        :returns: ``(filtered outputs (3,), innovation (2,) or NaN)``: outputs
            :data:`~npts_ros.physics.model.OUTPUT_NAMES` of the filtered state.
        """
        u = np.asarray(u, dtype=float)
        system = self._system
        if self._state is None or self._last_input is None:
            self._state = self._steady_gain @ u
            self._last_input = u
            innovation = np.full(2, np.nan)
            if z is not None:           # the first sample: correct the steady state too
                g = self.gain(dt_s)
                innovation = np.asarray(z, dtype=float) - g.H @ self._state - g.J @ u
                self._state = self._state + g.K @ innovation
            return system.C @ self._state + system.D @ u, innovation
        g = self.gain(dt_s)
        model = g.model
        prior = model.phi @ self._state + model.gamma_prev @ self._last_input \
            + model.gamma_next @ u
        if z is None:
            innovation = np.full(2, np.nan)
            self._state = prior
        else:
            innovation = np.asarray(z, dtype=float) - g.H @ prior - g.J @ u
            self._state = prior + g.K @ innovation
        self._last_input = u
        return system.C @ self._state + system.D @ u, innovation


def innovation_covariance(gain: SteadyStateGain) -> NDArray[np.float64]:
    """``S = H P H^T + R`` (2, 2): the covariance the innovations should have."""
    return gain.H @ gain.P @ gain.H.T + gain.R


def innovation_statistics(innovation: ArrayLike, s: ArrayLike,
                          max_lag: int = 50) -> dict[str, object]:
    """
    Consistency of a filter from its innovations ``(k, 2)`` (rows of NaN left out, in
    order) against their covariance ``S`` (:func:`innovation_covariance`):

    * ``nis_mean``: the mean normalised innovation squared ``nu^T S^-1 nu``, 2 (the number
      of measurements) for a filter whose noise levels match the data; well above: the
      filter trusts its model too much (model noise too low); well below: too little;
    * ``nis_per_channel``: ``mean nu_i^2 / S_ii``, 1 each when consistent;
    * ``lag1_autocorrelation`` per channel, 0 for white innovations, and
      ``outside_95_fraction``: the fraction of the normalised autocorrelations at lags
      1..``max_lag`` outside ``+-1.96 / sqrt(k)``, about 0.05 for white innovations (a
      coloured innovation says the gain leaves information in it).
    """
    nu = np.asarray(innovation, dtype=float)
    nu = nu[np.all(np.isfinite(nu), axis=1)]
    s = np.asarray(s, dtype=float)
    if len(nu) < max_lag + 2:
        return {'samples': int(len(nu))}
    nis = np.einsum('ki,ij,kj->k', nu, np.linalg.inv(s), nu)
    centred = nu - nu.mean(axis=0)
    lag1, outside = [], []
    bound = 1.96 / np.sqrt(len(nu))
    for c in range(nu.shape[1]):
        x = centred[:, c]
        size = 1 << int(np.ceil(np.log2(2 * len(x))))
        spec = np.fft.rfft(x, size)
        acf = np.fft.irfft(spec * np.conj(spec), size)[:max_lag + 1]
        acf = acf / acf[0] if acf[0] > 0 else acf
        lag1.append(float(acf[1]))
        outside.append(float(np.mean(np.abs(acf[1:]) > bound)))
    return {'samples': int(len(nu)), 'nis_mean': float(np.mean(nis)),
            'nis_expected': float(nu.shape[1]),
            'nis_per_channel': [float(v) for v in np.mean(nu ** 2, axis=0) / np.diag(s)],
            'lag1_autocorrelation': lag1, 'outside_95_fraction': outside,
            'max_lag': max_lag}
