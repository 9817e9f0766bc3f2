"""
The compensated hold: an inverse-sinc^2 equaliser on the input samples of the FOH stepper.

The first-order hold (:mod:`npts_ros.physics.stepper`) joins the input samples by straight
lines. For a band-limited input that is a low-pass of the samples, ``sinc^2(f / fs)``
(the Fourier transform of the triangle, normalised ``sinc(x) = sin(pi x) / (pi x)``): -1.16 dB
at ``fs / 5``, -0.66 dB at 30 Hz for a 200 Hz IMU. Its images above ``fs / 2`` fold back
onto the output samples; for a path that is mostly direct feedthrough (``D u``, e.g. the
surge to NPTS pitch acceleration) they restore what the low-pass took, since the straight
lines pass through the samples. So the equaliser acts on the state's drive only: the
stepper takes the equalised samples for ``x[k+1] = Phi x[k] + Gp ue[k] + Gn ue[k+1]`` and
the raw ones for ``y = C x + D u`` (:meth:`ModelStepper.run` ``direct``).

Equaliser: a symmetric (linear-phase, type I) FIR of :data:`EQUALISER_TAPS` taps,
maximally flat at DC: its response has the Taylor series of ``1 / sinc^2(f / fs)`` to
``(f / fs)^6``; from there it falls short by 0.012 dB at ``fs / 5`` (0.06 dB at ``fs / 4``).
Why not least squares (``scipy.signal.firls`` over ``0 .. fs / 5``): that leaves ~1e-4 of
relative error at low frequencies, and some cross paths are near-cancellations there (the
pitch rate to the NPTS heave at 1 Hz is ``C x + D u`` with ``|D| / |H|`` ~ 200), which
multiply it into a 0.7 dB error; maximally flat leaves 1e-11 at ``fs / 50``. In
normalised frequency the taps do not depend on the rate. Its delay is
:data:`EQUALISER_DELAY` = 3 samples (30 ms at 100 Hz): the equalised sample ``k`` is known
when sample ``k + 3`` arrives. :class:`HoldEqualiser` gives it out then, with whatever came
with sample ``k`` (its stamp, raw input, period), so the outputs carry their own sample's
stamp: the delay is compensated in the stamps and shows only as latency (3 samples).

Ends of a run: before the first sample the input is taken as the first sample, after the
last one (:meth:`HoldEqualiser.drain`, at a gap, a restart or the end of a record) as the
last sample. Across dropped samples (a hole bridged in one step) the FIR treats the samples
as evenly spaced, a small error for that one stretch.

Chunking: every output is the same sum in the same order, ``h0 x0 + h1 x1 + ... + h6 x6``
from the left, in IEEE doubles whether the block holds one row or many, so any chunking gives
bit-identical results (``test/test_equaliser.py``).
"""

from __future__ import annotations

import functools
import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from npts_ros.errors import InputError

#: Taps of the equaliser (odd: a whole-sample delay).
EQUALISER_TAPS = 7
#: Its delay, samples.
EQUALISER_DELAY = EQUALISER_TAPS // 2
#: Upper edge of the band it is meant for, fraction of the sample rate (fs / 5).
EQUALISER_BAND = 0.2


@functools.lru_cache(maxsize=1)
def equaliser_taps() -> NDArray[np.float64]:
    """
    The inverse-sinc^2 taps (module docstring): the symmetric FIR whose response
    ``c0 + 2 sum_n c_n cos(2 pi n x)`` (``x = f / fs``) has the Taylor series of
    ``1 / sinc^2(x)`` at 0 to the order ``x^(2 N)``, ``N`` = :data:`EQUALISER_DELAY`
    (maximally flat at DC: N + 1 linear equations in the N + 1 coefficients).
    """
    order = EQUALISER_DELAY
    # 1 / sinc^2(x) as a series in x^2: sinc(x) = sum_k (-1)^k (pi x)^(2k) / (2k + 1)!
    sinc = np.array([(-1) ** k * math.pi ** (2 * k) / math.factorial(2 * k + 1)
                     for k in range(order + 1)])
    square = np.convolve(sinc, sinc)[:order + 1]
    target = np.zeros(order + 1)
    target[0] = 1.0
    for k in range(1, order + 1):
        target[k] = -square[1:k + 1] @ target[k - 1::-1]
    # cos(2 pi n x) = sum_k (-1)^k (2 pi n x)^(2k) / (2k)!
    rows = np.array([[1.0 if k == 0 else 0.0]
                     + [2.0 * (-1) ** k * (2 * math.pi * n) ** (2 * k) / math.factorial(2 * k)
                        for n in range(1, order + 1)] for k in range(order + 1)])
    half = np.linalg.solve(rows, target)
    taps = np.concatenate([half[:0:-1], half])
    taps.setflags(write=False)
    return taps


class HoldEqualiser:
    """
    The equaliser, streaming: samples in, equalised samples out :data:`EQUALISER_DELAY` later.

    :meth:`push` takes a block of input rows ``u`` (n, c) and any companion arrays of n rows
    (stamps, periods ...) and returns the rows it completes: ``(ue, u, *companions)`` of the
    oldest held samples, ``ue`` equalised, ``u`` raw. :meth:`drain` returns the held rest (the
    future taken as the last sample) and starts a new run; :meth:`reset` forgets them.
    """

    def __init__(self) -> None:
        """No samples yet."""
        taps = equaliser_taps()
        self._taps = taps
        self._taps_list = taps.tolist()
        self._history: NDArray[np.float64] | None = None   # the last 2 N inputs (padded)
        self._held: list[NDArray] | None = None            # raw rows and companions held

    @property
    def delay(self) -> int:
        """Delay, samples."""
        return EQUALISER_DELAY

    @property
    def held(self) -> int:
        """Samples given in and not yet out."""
        return 0 if self._held is None else len(self._held[0])

    def reset(self) -> None:
        """Forget everything held (a failed block: the held samples are lost)."""
        self._history = None
        self._held = None

    def push(self, u: ArrayLike, *companions: ArrayLike) -> tuple[NDArray, ...]:
        """
        Equalise a block; return ``(ue, u, *companions)`` of the samples it completes.

        :param u: (n, c) input rows.
        :param companions: arrays of n rows that go with the samples.
        """
        rows = np.asarray(u, dtype=float)
        if rows.ndim != 2:
            raise InputError(f'equaliser input must be (n, c), got shape {rows.shape}')
        extra = [np.asarray(c) for c in companions]
        if any(len(c) != len(rows) for c in extra):
            raise InputError('equaliser companions must have as many rows as the input')
        if self._held is None:
            self._held = [rows[:0]] + [c[:0] for c in extra]
        elif len(self._held) != 1 + len(extra):
            raise InputError('equaliser companions changed within a run')
        if not len(rows):
            return (rows.copy(), rows.copy(), *[c[:0].copy() for c in extra])
        if self._history is None:                         # a run starts: the past is u[0]
            self._history = np.repeat(rows[:1], EQUALISER_DELAY, axis=0)
        return self._emit(rows, extra)

    def drain(self) -> tuple[NDArray, ...]:
        """The held samples, the future taken as the last sample; a new run starts after."""
        if self._held is None or self._history is None or not self.held:
            out = (np.empty((0, 0)), np.empty((0, 0)),
                   *([] if self._held is None else [h[:0].copy() for h in self._held[1:]]))
            self.reset()
            return out
        pad = np.repeat(self._history[-1:], EQUALISER_DELAY, axis=0)
        out = self._emit(pad, [], padding=True)
        self.reset()
        return out

    def _emit(self, rows: NDArray[np.float64], extra: list[NDArray], *,
              padding: bool = False) -> tuple[NDArray, ...]:
        """Append ``rows`` (and their companions, unless they are the end's padding) and
        give out every held sample whose window is now complete."""
        assert self._history is not None and self._held is not None
        window = np.concatenate([self._history, rows])
        count = max(len(window) - 2 * EQUALISER_DELAY, 0)
        if count == 1:                        # the live path: Python floats, same order
            taps = self._taps_list
            value = []
            for col in window.T.tolist():
                acc = taps[0] * col[0]
                for j in range(1, EQUALISER_TAPS):
                    acc = acc + taps[j] * col[j]
                value.append(acc)
            equalised = np.array([value])
        else:
            equalised = self._taps[0] * window[0:count]
            for j in range(1, EQUALISER_TAPS):
                equalised += self._taps[j] * window[j:j + count]
        self._history = window[count:]
        held = self._held if padding else [
            np.concatenate([h, r]) for h, r in zip(self._held, [rows, *extra])]
        self._held = [h[count:] for h in held]
        return (equalised, *[h[:count] for h in held])
