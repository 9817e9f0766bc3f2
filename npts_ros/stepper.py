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
"""

from __future__ import annotations

import dataclasses
from collections import OrderedDict
from typing import Literal

import numpy as np
import scipy.linalg
import scipy.signal
from numpy.typing import ArrayLike, NDArray

from npts_ros.errors import InputError
from npts_ros.model import LinearSystem

Hold = Literal['foh', 'zoh']
InitialState = Literal['steady', 'rest']

_SHORT_RUN = 32   # runs up to this length are stepped one by one (cheaper than the modal form)


@dataclasses.dataclass(frozen=True)
class DiscreteModel:
    """
    The model discretised for one sample period ``dt_s`` (s).

    ``step`` is the fused matrix mapping ``[x[k], u[k], u[k+1]]`` to ``[x[k+1], y[k+1]]``;
    ``eigenvalues`` and ``eigenvectors`` of ``phi`` serve the modal evaluation of long runs
    (None when ``phi`` is too close to defective for it).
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
        raise ValueError(f"hold must be 'foh' or 'zoh', got {hold!r}")
    step = np.block([
        [phi, gamma_prev, gamma_next],
        [system.C @ phi, system.C @ gamma_prev, system.C @ gamma_next + system.D],
    ])
    eigenvalues, eigenvectors = np.linalg.eig(phi)
    if np.linalg.cond(eigenvectors) > 1e8:   # nearly defective: no trustworthy modal form
        eigenvalues = eigenvectors = None
    return DiscreteModel(dt_s=float(dt_s), hold=hold, phi=phi, gamma_prev=gamma_prev,
                         gamma_next=gamma_next, C=system.C, D=system.D, step=step,
                         eigenvalues=eigenvalues, eigenvectors=eigenvectors)


class ModelStepper:
    """
    Streaming evaluation of the discretised model, one sample or a whole array at a time.

    The first input after construction or :meth:`reset` sets the initial state: the steady
    state for that input held constant (``initial='steady'``, no start-up transient) or
    rest relative to the floor (``'rest'``). Both :meth:`step` and :meth:`run` continue
    from the current state and give the same numbers (to float rounding).
    """

    def __init__(self, system: LinearSystem, *, hold: Hold = 'foh',
                 initial: InitialState = 'steady', cache_size: int = 8) -> None:
        if initial not in ('steady', 'rest'):
            raise ValueError(f"initial must be 'steady' or 'rest', got {initial!r}")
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
        """Physical state (see :data:`npts_ros.model.STATE_NAMES`); None before any input."""
        return None if self._state is None else self._state.copy()

    def set_system(self, system: LinearSystem) -> None:
        """Swap in a new model (e.g. new parameters), keeping the physical state."""
        self._system = system
        self._cache.clear()
        self._steady_gain = -np.linalg.solve(system.A, system.B)

    def reset(self, state: ArrayLike | None = None) -> None:
        """Forget the past; the next input re-initialises unless ``state`` is given."""
        self._state = None if state is None else np.array(state, dtype=float)
        self._last_input = None

    def discrete(self, dt_s: float) -> DiscreteModel:
        """The discretisation for ``dt_s`` (s), cached per period."""
        key = float(dt_s)
        model = self._cache.get(key)
        if model is None:
            model = discretise(self._system, key, hold=self._hold)
            self._cache[key] = model
            if len(self._cache) > self._cache_size:
                self._cache.popitem(last=False)
        else:
            self._cache.move_to_end(key)
        return model

    def step(self, u: ArrayLike, dt_s: float) -> NDArray[np.float64]:
        """
        Advance by one sample period ``dt_s`` (s) to the new input ``u`` and return the outputs.

        :param u: ``[floor_z_acc (m/s^2), floor_pitch_rate (rad/s), floor_x_acc (m/s^2)]``.
        :returns: ``[npts_z_acc (m/s^2), npts_pitch_acc (rad/s^2), neonate_z_acc (m/s^2)]``.
        """
        u = np.asarray(u, dtype=float)
        if self._last_input is None:
            return self._start(u)
        model = self.discrete(dt_s)
        n = self._system.A.shape[0]
        out = model.step @ np.concatenate([self._state, self._last_input, u])
        self._state = out[:n]
        self._last_input = u
        return out[n:]

    def run(self, u: ArrayLike, dt_s: float) -> NDArray[np.float64]:
        """
        Run a whole array of inputs ``u`` (n, 3) at the constant period ``dt_s`` (s).

        Returns the outputs (n, 3) and leaves the stepper in the state after the last sample,
        exactly as ``n`` calls of :meth:`step` would. The recursion is evaluated mode by mode
        with ``scipy.signal.lfilter`` (the eigen-decomposition of ``Phi``), which is fast and
        agrees with the step-by-step product to float rounding.
        """
        u = np.asarray(u, dtype=float)
        if u.ndim != 2 or u.shape[1] != self._system.B.shape[1]:
            raise InputError(f'inputs must have shape (n, {self._system.B.shape[1]}), '
                             f'got {u.shape}')
        if len(u) == 0:
            return np.empty((0, self._system.C.shape[0]))
        outputs = np.empty((len(u), self._system.C.shape[0]))
        first = 0
        if self._last_input is None:
            outputs[0] = self._start(u[0])
            first = 1
        if first == len(u):
            return outputs
        if len(u) - first <= _SHORT_RUN:         # a few samples: the fused product is faster
            for k in range(first, len(u)):
                outputs[k] = self.step(u[k], dt_s)
            return outputs
        model = self.discrete(dt_s)
        previous = np.vstack([self._last_input, u[first:-1]])
        drive = previous @ model.gamma_prev.T + u[first:] @ model.gamma_next.T
        states = _linear_recursion(model, self._state, drive)
        outputs[first:] = states @ model.C.T + u[first:] @ model.D.T
        self._state = states[-1].copy()
        self._last_input = u[-1].copy()
        return outputs

    def _start(self, u: NDArray[np.float64]) -> NDArray[np.float64]:
        if self._state is None:
            self._state = (self._steady_gain @ u if self._initial == 'steady'
                           else np.zeros(self._system.A.shape[0]))
        self._last_input = u
        return self._system.C @ self._state + self._system.D @ u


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
