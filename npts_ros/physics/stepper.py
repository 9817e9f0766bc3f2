"""
Exact discretisation of the NPTS model and its per-sample and whole-array evaluation.

One discretisation serves the live node and the offline tools. The floor input is taken as
piecewise linear between IMU samples (first-order hold, the interpolation
``scipy.signal.lsim`` uses), which is exact for that input and is second-order accurate
for band-limited signals; zero-order hold is available too. The discrete matrices come from
the matrix exponential of the augmented system, as ``scipy.signal.cont2discrete`` builds
them, but the recursion is kept in the *physical* state::

    x[k+1] = Phi x[k] + Gamma_prev u[k] + Gamma_next u[k+1]
    y[k+1] = C x[k+1] + D u[k+1]

so that a new sample period (another IMU rate) re-discretises with no jump in the state.

Two ways to discretise, the same matrices to rounding: :func:`discretise` (``'expm'``, the
default) takes the matrix exponential of the augmented system, as scipy does, for any
system; :func:`discretise_modal` (``'modal'``) diagonalises ``A`` once per system and then
needs only scalar exponentials per period (~20 us instead of ~100 us), for a live estimator
whose period estimate is refined often. Long runs are evaluated mode by mode with
``scipy.signal.lfilter``; steps use one fused matrix product.
"""

from __future__ import annotations

import dataclasses
import math
from collections import OrderedDict
from typing import Literal

import numpy as np
import scipy.linalg
import scipy.signal
from numpy.typing import ArrayLike, NDArray

from npts_ros.errors import InputError, ParameterError
from npts_ros.physics.model import LinearSystem

Hold = Literal['foh', 'zoh']
InitialState = Literal['steady', 'rest']
Discretisation = Literal['expm', 'modal']

_SHORT_RUN = 12   # runs up to this length are stepped one by one (cheaper than the modal form)
_MAX_CONDITION = 1e8   # eigenvectors worse conditioned than this: no modal form
_SERIES_TERMS = 18
_SERIES_1 = np.array([1.0 / math.factorial(k + 1) for k in range(_SERIES_TERMS)])
_SERIES_2 = np.array([1.0 / math.factorial(k + 2) for k in range(_SERIES_TERMS)])


@dataclasses.dataclass(frozen=True)
class DiscreteModel:
    """
    The model discretised for one sample period ``dt_s`` (s).

    ``step`` is the fused matrix mapping ``[x[k], u[k], u[k+1]]`` to ``[x[k+1], y[k+1]]``;
    ``eigenvalues`` and ``eigenvectors`` of ``phi`` serve the modal evaluation of long runs
    (None when ``phi`` is too close to defective for it); ``modal`` is that evaluation's
    form when the model came from :func:`discretise_modal`.
    """

    dt_s: float
    hold: Hold
    phi: NDArray[np.float64]
    gamma_prev: NDArray[np.float64]
    gamma_next: NDArray[np.float64]
    C: NDArray[np.float64]
    D: NDArray[np.float64]
    step: NDArray[np.float64]
    eigenvalues: NDArray[np.complex128] | None
    eigenvectors: NDArray[np.complex128] | None
    modal: ModalForm | None = None


@dataclasses.dataclass(frozen=True)
class SystemModes:
    """
    Eigen-decomposition ``A = V diag(eigenvalues) V^-1`` of a continuous system, with
    ``inverse`` ``V^-1`` and ``modal_B`` ``V^-1 B`` (:func:`system_modes`).
    """

    eigenvalues: NDArray[np.complex128]
    eigenvectors: NDArray[np.complex128]
    inverse: NDArray[np.complex128]
    modal_B: NDArray[np.complex128]
    C: NDArray[np.float64]
    D: NDArray[np.float64]
    keep: list[int]              # one mode of each conjugate pair (see ModalForm)
    weight: NDArray[np.float64]  # 2 for a kept pair, 1 for a real mode


@dataclasses.dataclass(frozen=True)
class ModalForm:
    """
    The recursion of a :class:`DiscreteModel` in modal coordinates, for long runs.

    The modal state ``z = V^-1 x`` obeys ``z[k+1] = lambda z[k] + g_prev u[k] + g_next u[k+1]``,
    one first-order recursion per mode. For a real system complex modes come in conjugate
    pairs whose modal states are conjugate, so only one of each pair is kept (weight 2, the
    real part taken), halving the work. ``from_state``, ``from_prev``, ``from_next`` map the
    physical state and inputs to the kept modes; ``to_state`` and ``to_output`` map the kept
    modal states back (``x = Re(to_state @ z)``, ``y = Re(to_output @ z) + D u``).
    """

    eigenvalues: NDArray[np.complex128]
    from_state: NDArray[np.complex128]
    from_prev: NDArray[np.complex128]
    from_next: NDArray[np.complex128]
    to_state: NDArray[np.complex128]
    to_output: NDArray[np.complex128]


def discretise(system: LinearSystem, dt_s: float, *, hold: Hold = 'foh') -> DiscreteModel:
    """
    Discretise ``system`` exactly for the sample period ``dt_s`` (s).

    :param hold: ``'foh'`` (input linear between samples) or ``'zoh'`` (input held).
    """
    if not (np.isfinite(dt_s) and dt_s > 0.0):
        raise InputError(f'sample period must be a positive number of seconds, got {dt_s}')
    n_states, n_inputs = system.B.shape
    if hold == 'foh':
        # As scipy.signal.cont2discrete(method='foh'): expm of [[A, B, 0], [0, 0, I], [0, 0, 0]].
        block = np.zeros((n_states + 2 * n_inputs,) * 2)
        block[:n_states, :n_states] = system.A * dt_s
        block[:n_states, n_states:n_states + n_inputs] = system.B * dt_s
        block[n_states:n_states + n_inputs, n_states + n_inputs:] = np.eye(n_inputs)
        exp = scipy.linalg.expm(block)
        phi = exp[:n_states, :n_states]
        gamma_zoh = exp[:n_states, n_states:n_states + n_inputs]
        gamma_ramp = exp[:n_states, n_states + n_inputs:]
        gamma_prev, gamma_next = gamma_zoh - gamma_ramp, gamma_ramp
    elif hold == 'zoh':
        phi, gamma_zoh, *_ = scipy.signal.cont2discrete(
            (system.A, system.B, system.C, system.D), dt_s, method='zoh')
        gamma_prev, gamma_next = gamma_zoh, np.zeros_like(gamma_zoh)
    else:
        raise ParameterError(f"hold must be 'foh' or 'zoh', got {hold!r}")
    step = _fused_step(phi, gamma_prev, gamma_next, system.C, system.D)
    eigenvalues, eigenvectors = np.linalg.eig(phi)
    if np.linalg.cond(eigenvectors) > _MAX_CONDITION:   # nearly defective: no modal form
        eigenvalues = eigenvectors = None
    return DiscreteModel(dt_s=float(dt_s), hold=hold, phi=phi, gamma_prev=gamma_prev,
                         gamma_next=gamma_next, C=system.C, D=system.D, step=step,
                         eigenvalues=eigenvalues, eigenvectors=eigenvectors)


def system_modes(system: LinearSystem) -> SystemModes | None:
    """The eigen-decomposition of ``system.A`` for :func:`discretise_modal`, or None if
    ``A`` is too close to defective for it (then use :func:`discretise`)."""
    eigenvalues, eigenvectors = np.linalg.eig(system.A)
    if np.linalg.cond(eigenvectors) > _MAX_CONDITION:
        return None
    inverse = np.linalg.inv(eigenvectors)
    keep, weight = _conjugate_pairs(eigenvalues, eigenvectors)
    return SystemModes(eigenvalues=eigenvalues, eigenvectors=eigenvectors, inverse=inverse,
                       modal_B=inverse @ system.B, C=system.C, D=system.D, keep=keep,
                       weight=weight)


def discretise_modal(modes: SystemModes, dt_s: float, *, hold: Hold = 'foh') -> DiscreteModel:
    """
    :func:`discretise` through the eigen-decomposition of ``A``: the same model, to rounding.

    ``Phi = V diag(e^{lambda dt}) V^-1``; the zero-order-hold and ramp input matrices are
    ``V diag(dt phi_1(lambda dt)) V^-1 B`` and ``V diag(dt phi_2(lambda dt)) V^-1 B`` with
    ``phi_1(z) = (e^z - 1) / z`` and ``phi_2(z) = (e^z - 1 - z) / z^2``, the integrals
    ``int_0^dt e^{lambda (dt - s)} (1, s / dt) ds`` that :func:`discretise` takes by ``expm``.

    :param modes: :func:`system_modes` of the continuous system.
    :param hold: ``'foh'`` or ``'zoh'``.
    """
    if not (np.isfinite(dt_s) and dt_s > 0.0):
        raise InputError(f'sample period must be a positive number of seconds, got {dt_s}')
    if hold not in ('foh', 'zoh'):
        raise ParameterError(f"hold must be 'foh' or 'zoh', got {hold!r}")
    z = modes.eigenvalues * dt_s
    growth = np.exp(z)
    phi_1, phi_2 = _phi_functions(z)
    vectors = modes.eigenvectors
    phi = ((vectors * growth) @ modes.inverse).real
    if hold == 'foh':
        modal_prev = (dt_s * (phi_1 - phi_2))[:, np.newaxis] * modes.modal_B
        modal_next = (dt_s * phi_2)[:, np.newaxis] * modes.modal_B
    else:
        modal_prev = (dt_s * phi_1)[:, np.newaxis] * modes.modal_B
        modal_next = np.zeros_like(modal_prev)
    gamma_prev = (vectors @ modal_prev).real
    gamma_next = (vectors @ modal_next).real
    keep = modes.keep
    to_state = vectors[:, keep] * modes.weight
    modal = ModalForm(eigenvalues=growth[keep], from_state=modes.inverse[keep],
                      from_prev=modal_prev[keep], from_next=modal_next[keep],
                      to_state=to_state, to_output=modes.C @ to_state)
    return DiscreteModel(dt_s=float(dt_s), hold=hold, phi=phi, gamma_prev=gamma_prev,
                         gamma_next=gamma_next, C=modes.C, D=modes.D,
                         step=_fused_step(phi, gamma_prev, gamma_next, modes.C, modes.D),
                         eigenvalues=growth, eigenvectors=vectors, modal=modal)


def _phi_functions(z: NDArray[np.complex128]) -> tuple[NDArray[np.complex128],
                                                       NDArray[np.complex128]]:
    """``(e^z - 1) / z`` and ``(e^z - 1 - z) / z^2``, by their series near 0 (no cancellation)."""
    small = np.abs(z) < 0.5
    zs = np.where(small, z, 0.0)
    # Series sum z^k / (k + 1)! and z^k / (k + 2)!, k < 18: below 1e-21 of the sum at 0.5.
    powers = np.cumprod(np.repeat(zs[:, np.newaxis], _SERIES_TERMS - 1, axis=1), axis=1)
    phi_1 = _SERIES_1[0] + powers @ _SERIES_1[1:]
    phi_2 = _SERIES_2[0] + powers @ _SERIES_2[1:]
    zl = np.where(small, 1.0, z)
    minus_one = np.expm1(zl)
    return (np.where(small, phi_1, minus_one / zl),
            np.where(small, phi_2, (minus_one - zl) / (zl * zl)))


def _conjugate_pairs(eigenvalues: NDArray[np.complex128],
                     eigenvectors: NDArray[np.complex128]) -> tuple[list[int], NDArray]:
    """Modes to keep and their weights: one of each exactly conjugate pair (weight 2)."""
    keep, weight = [], []
    i = 0
    while i < len(eigenvalues):
        lam = eigenvalues[i]
        paired = bool(lam.imag != 0.0 and i + 1 < len(eigenvalues)
                      and eigenvalues[i + 1] == np.conj(lam)
                      and np.array_equal(eigenvectors[:, i + 1], np.conj(eigenvectors[:, i])))
        keep.append(i)
        weight.append(2.0 if paired else 1.0)
        i += 2 if paired else 1
    return keep, np.array(weight)


def _fused_step(phi: NDArray[np.float64], gamma_prev: NDArray[np.float64],
                gamma_next: NDArray[np.float64], C: NDArray[np.float64],
                D: NDArray[np.float64]) -> NDArray[np.float64]:
    """``[[phi, gamma_prev, gamma_next], [C phi, C gamma_prev, C gamma_next + D]]``."""
    return np.concatenate([np.concatenate([phi, gamma_prev, gamma_next], axis=1),
                           np.concatenate([C @ phi, C @ gamma_prev, C @ gamma_next + D], axis=1)])


class ModelStepper:
    """
    Streaming evaluation of the discretised model, one sample or a whole array at a time.

    The first input after construction or :meth:`reset` sets the initial state: the steady
    state for that input held constant (``initial='steady'``, no start-up transient) or
    rest relative to the floor (``'rest'``). Both :meth:`step` and :meth:`run` continue
    from the current state and give the same numbers (to float rounding).
    ``discretisation`` chooses :func:`discretise` (``'expm'``) or :func:`discretise_modal`
    (``'modal'``, cheaper per new period; falls back to ``'expm'`` for a nearly defective
    ``A``).
    """

    def __init__(self, system: LinearSystem, *, hold: Hold = 'foh',
                 initial: InitialState = 'steady', cache_size: int = 8,
                 discretisation: Discretisation = 'expm') -> None:
        if initial not in ('steady', 'rest'):
            raise ParameterError(f"initial must be 'steady' or 'rest', got {initial!r}")
        if discretisation not in ('expm', 'modal'):
            raise ParameterError(f"discretisation must be 'expm' or 'modal', got {discretisation!r}")
        self._discretisation: Discretisation = discretisation
        self._hold: Hold = hold
        self._initial: InitialState = initial
        self._cache_size = cache_size
        self._cache: OrderedDict[float, DiscreteModel] = OrderedDict()
        self.set_system(system)
        self._state: NDArray[np.float64] | None = None
        self._last_input: NDArray[np.float64] | None = None

    @property
    def system(self) -> LinearSystem:
        """The continuous system being stepped."""
        return self._system

    @property
    def state(self) -> NDArray[np.float64] | None:
        """Physical state (see :data:`npts_ros.physics.model.STATE_NAMES`); None before any input."""
        return None if self._state is None else self._state.copy()

    def set_system(self, system: LinearSystem) -> None:
        """Swap in a new model (e.g. new parameters), keeping the physical state."""
        self._system = system
        self._cache.clear()
        self._steady_gain = -np.linalg.solve(system.A, system.B)
        self._modes = system_modes(system) if self._discretisation == 'modal' else None

    def reset(self, state: ArrayLike | None = None) -> None:
        """Forget the past; the next input re-initialises unless ``state`` is given."""
        self._state = None if state is None else np.array(state, dtype=float)
        self._last_input = None

    def discrete(self, dt_s: float) -> DiscreteModel:
        """The discretisation for ``dt_s`` (s), cached per period."""
        key = float(dt_s)
        model = self._cache.get(key)
        if model is None:
            model = (discretise(self._system, key, hold=self._hold) if self._modes is None
                     else discretise_modal(self._modes, key, hold=self._hold))
            self._cache[key] = model
            if len(self._cache) > self._cache_size:
                self._cache.popitem(last=False)
        else:
            self._cache.move_to_end(key)
        return model

    def step(self, u: ArrayLike, dt_s: float, *,
             direct: ArrayLike | None = None) -> NDArray[np.float64]:
        """
        Advance by one sample period ``dt_s`` (s) to the new input ``u`` and return the outputs.

        :param u: ``[floor_z_acc (m/s^2), floor_pitch_rate (rad/s), floor_x_acc (m/s^2)]``.
        :param direct: the input of the direct term ``D u`` if it is not ``u`` (the
            compensated hold drives the state with equalised samples and ``D`` with the raw
            ones, :mod:`npts_ros.physics.equaliser`).
        :returns: ``[npts_z_acc (m/s^2), npts_pitch_acc (rad/s^2), neonate_z_acc (m/s^2)]``.
        """
        u = np.asarray(u, dtype=float)
        if self._last_input is None:
            return self._start(u, direct)
        model = self.discrete(dt_s)
        n = self._system.A.shape[0]
        out = model.step @ np.concatenate([self._state, self._last_input, u])
        self._state = out[:n]
        self._last_input = u
        if direct is not None:
            return out[n:] + model.D @ (np.asarray(direct, dtype=float) - u)
        return out[n:]

    def run(self, u: ArrayLike, dt_s: float, *, periods: ArrayLike | None = None,
            direct: ArrayLike | None = None) -> NDArray[np.float64]:
        """
        Run a whole array of inputs ``u`` (n, 3) at the constant period ``dt_s`` (s).

        Returns the outputs (n, 3) and leaves the stepper in the state after the last sample,
        exactly as ``n`` calls of :meth:`step` would. The recursion is evaluated mode by mode
        with ``scipy.signal.lfilter`` (the eigen-decomposition of ``Phi``), which is fast and
        agrees with the step-by-step product to float rounding.

        :param periods: (n,) whole periods from the previous sample to each sample (1
            normally; ``m + 1`` after ``m`` dropped samples): such a sample is reached in one
            step of ``periods * dt_s``, the first-order hold bridging the hole, so the
            model's time stays the samples' time. None: all 1.
        :param direct: (n, 3) inputs of the direct term ``D u`` if they are not ``u``
            (:meth:`step`).
        """
        if periods is not None:
            long = np.flatnonzero(np.asarray(periods) > 1)
            if len(long):
                return self._run_with_holes(
                    np.asarray(u, dtype=float), dt_s, np.asarray(periods), long,
                    None if direct is None else np.asarray(direct, dtype=float))
        u = np.asarray(u, dtype=float)
        d_in = u if direct is None else np.asarray(direct, dtype=float)
        if u.ndim != 2 or u.shape[1] != self._system.B.shape[1]:
            raise InputError(f'inputs must have shape (n, {self._system.B.shape[1]}), '
                             f'got {u.shape}')
        if len(u) == 0:
            return np.empty((0, self._system.C.shape[0]))
        outputs = np.empty((len(u), self._system.C.shape[0]))
        first = 0
        if self._last_input is None:
            outputs[0] = self._start(u[0], None if direct is None else d_in[0])
            first = 1
        if first == len(u):
            return outputs
        if len(u) - first <= _SHORT_RUN:         # a few samples: the fused product is faster
            for k in range(first, len(u)):
                outputs[k] = self.step(u[k], dt_s,
                                       direct=None if direct is None else d_in[k])
            return outputs
        model = self.discrete(dt_s)
        previous = np.vstack([self._last_input, u[first:-1]])
        if model.modal is not None:
            outputs[first:], self._state = _modal_run(model.modal, self._state, previous,
                                                      u[first:])
            outputs[first:] += d_in[first:] @ model.D.T
        else:
            drive = previous @ model.gamma_prev.T + u[first:] @ model.gamma_next.T
            states = _linear_recursion(model, self._state, drive)
            outputs[first:] = states @ model.C.T + d_in[first:] @ model.D.T
            self._state = states[-1].copy()
        self._last_input = u[-1].copy()
        return outputs

    def _run_with_holes(self, u: NDArray[np.float64], dt_s: float, periods: NDArray[np.int64],
                        long: NDArray[np.intp],
                        direct: NDArray[np.float64] | None = None) -> NDArray[np.float64]:
        """:meth:`run` split at the samples after holes, each reached in one longer step."""
        parts, start = [], 0
        d_in = u if direct is None else direct
        for j in long.tolist():
            if j > start:
                parts.append(self.run(u[start:j], dt_s,
                                      direct=None if direct is None else d_in[start:j]))
            parts.append(self.step(u[j], float(periods[j]) * dt_s,
                                   direct=None if direct is None else d_in[j])[np.newaxis])
            start = j + 1
        if start < len(u):
            parts.append(self.run(u[start:], dt_s,
                                  direct=None if direct is None else d_in[start:]))
        return np.vstack(parts)

    def _start(self, u: NDArray[np.float64],
               direct: ArrayLike | None = None) -> NDArray[np.float64]:
        if self._state is None:
            self._state = (self._steady_gain @ u if self._initial == 'steady'
                           else np.zeros(self._system.A.shape[0]))
        self._last_input = u
        return self._system.C @ self._state + self._system.D @ (
            u if direct is None else np.asarray(direct, dtype=float))


def _modal_run(modal: ModalForm, x0: NDArray[np.float64], previous: NDArray[np.float64],
               u: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """
    ``C x[1..n]`` and ``x[n]`` of the recursion from ``x[0] = x0``, by its kept modes.

    Each kept mode is one first-order recursion, run by ``scipy.signal.lfilter``.
    """
    drive = modal.from_prev @ previous.T + modal.from_next @ u.T      # (modes, n)
    start = modal.from_state @ x0
    for i, lam in enumerate(modal.eigenvalues):
        drive[i], _ = scipy.signal.lfilter([1.0], [1.0, -lam], drive[i], zi=[lam * start[i]])
    return (modal.to_output @ drive).real.T, (modal.to_state @ drive[:, -1]).real


def _linear_recursion(model: DiscreteModel, x0: NDArray[np.float64],
                      drive: NDArray[np.float64]) -> NDArray[np.float64]:
    """States ``x[1..n]`` of ``x[k] = phi x[k-1] + drive[k-1]`` from ``x[0] = x0``."""
    if model.eigenvalues is None or model.eigenvectors is None:
        states = np.empty_like(drive)
        x = x0
        for k, d in enumerate(drive):
            x = model.phi @ x + d
            states[k] = x
        return states
    vectors = model.eigenvectors
    modal_drive = np.linalg.solve(vectors, drive.T)           # (n_states, n)
    modal_x0 = np.linalg.solve(vectors, x0.astype(complex))
    modal = np.empty_like(modal_drive)
    for i, lam in enumerate(model.eigenvalues):
        modal[i], _ = scipy.signal.lfilter([1.0], [1.0, -lam], modal_drive[i],
                                           zi=[lam * modal_x0[i]])
    return (vectors @ modal).real.T
