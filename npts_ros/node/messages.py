"""
ROS-side conversions of the estimator node: IMU messages in, predictions and PSD out.

The node (:mod:`npts_ros.node.estimator_node`) is glue; what it converts lives here, so it
can be tested without a running graph:

* raw ``sensor_msgs/msg/Imu`` messages (CDR bytes, as a raw subscription takes them) ->
  :class:`~npts_ros.imu.samples.ImuArrays` (:func:`imu_arrays_from_raw`), decoded in one
  numpy pass by :func:`~npts_ros.msgs.cdr.decode_imu_cdr` (the offline replay's decoder),
  falling back to rclpy's deserialiser message by message (the estimator picks the sample
  times: :mod:`npts_ros.imu.stage`);
* :class:`~npts_ros.estimator.Predictions` -> serialised ``geometry_msgs/msg/AccelStamped``
  for ``npts/accel`` and ``neonate/accel`` (:func:`accel_stamped_raw`);
* the rolling PSD -> one self-describing ``std_msgs/msg/Float64MultiArray``
  (:func:`psd_message`, layout below) and back (:func:`psd_from_message`);
* (diagnostics are in :mod:`npts_ros.node.diagnostics`).

PSD message layout (``psd`` topic), all float64, row-major::

    data[0:8]            header: stamp_sec, stamp_nanosec (newest sample's header stamp),
                         fs_hz, nperseg, noverlap, segments (averaged now), n_segments (ring),
                         duration_s (data the estimate covers)
    data[8 + r*n + j]    row r, frequency bin j (n = nperseg // 2 + 1 bins)
    rows                 frequency_hz [Hz], floor_z_acc, npts_z_acc, neonate_z_acc
                         [(m/s^2)^2/Hz], npts_pitch_acc [(rad/s^2)^2/Hz]
    layout.data_offset   8 (the header; MultiArrayLayout's "padding elements at front")
    layout.dim[0]        rows: label lists 'name [unit]' separated by ', ', size 5
    layout.dim[1]        bins: label names the header fields, window and detrend, size n

One-sided density (``scipy.signal.welch(scaling='density')``), the Welch average of the last
``segments`` segments (:class:`~npts_ros.vibration.psd.RollingWelch`).
"""

from __future__ import annotations

import array
import dataclasses
import math
import re
from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from sensor_msgs.msg import Imu
from std_msgs.msg import Float64MultiArray, MultiArrayDimension

from npts_ros.errors import InputError
from npts_ros.estimator import (PSD_CHANNELS, PSD_UNITS, Estimator, output_index, Predictions)
from npts_ros.imu.samples import NS_PER_S, ImuArrays, imu_arrays_from_msgs
from npts_ros.msgs.cdr import (accel_stamped_cdr, accel_stamped_one, decode_imu_cdr,
                               receive_times)


#: Blocks of at most this many predictions are serialised with struct, not numpy.
_FEW = 4

#: Rows of the PSD message and their units.
PSD_ROWS: tuple[str, ...] = ('frequency_hz',) + PSD_CHANNELS
PSD_ROW_UNITS: tuple[str, ...] = ('Hz',) + PSD_UNITS
#: Header values in ``data[0:data_offset]`` of the PSD message, in order.
PSD_HEADER_FIELDS = ('stamp_sec', 'stamp_nanosec', 'fs_hz', 'nperseg', 'noverlap', 'segments',
                     'n_segments', 'duration_s')

# Only frequencies from here up count for the PSD peak (below ISO 2631-1's band).
_PSD_PEAK_FROM_HZ = 0.5


# --- IMU messages in ----------------------------------------------------------------------

def imu_arrays_from_raw(raws: Sequence[bytes], receive_time_ns: ArrayLike) -> ImuArrays:
    """
    Decode serialised (CDR) ``sensor_msgs/msg/Imu`` messages into :class:`ImuArrays`.

    Messages that cannot be decoded at all are left out: ``len(raws) - len(result)`` of them.

    :param raws: messages as a raw subscription takes them.
    :param receive_time_ns: (n,) reception time of each on the node's clock, ns.
    """
    receive = receive_times(receive_time_ns, len(raws))
    try:
        return decode_imu_cdr(raws, receive)
    except InputError:
        return _imu_arrays_one_by_one(raws, receive)


def _imu_arrays_one_by_one(raws: Sequence[bytes], receive: NDArray[np.int64]) -> ImuArrays:
    """Fallback for what the numpy decoder refuses: rclpy's deserialiser, one message each."""
    from rclpy.serialization import deserialize_message

    msgs, kept = [], []
    for i, raw in enumerate(raws):
        try:
            msgs.append(deserialize_message(raw, Imu))
        except Exception:  # noqa: BLE001 - any undecodable message is counted, not fatal
            continue
        kept.append(i)
    return imu_arrays_from_msgs(msgs, receive[kept])


# --- predictions out ----------------------------------------------------------------------

def accel_stamped_raw(predictions: Predictions, *,
                      frame_id: str) -> tuple[list[bytes], list[bytes]]:
    """
    Serialised ``geometry_msgs/msg/AccelStamped`` for ``npts/accel`` and ``neonate/accel``.

    ``npts/accel``: ``accel.linear.z`` NPTS centre-of-mass vertical acceleration (m/s^2),
    ``accel.angular.y`` NPTS pitch acceleration (rad/s^2); ``neonate/accel``:
    ``accel.linear.z`` neonate vertical acceleration (m/s^2). REP 103 vehicle frame, gravity
    removed; the other components are 0 (not estimated). Header stamp: the sample's stamp.
    """
    count = len(predictions)
    outputs = predictions.outputs
    if count <= _FEW:
        npts_z, pitch, neonate_z = (output_index(name) for name in
                                    ('npts_z_acc', 'npts_pitch_acc', 'neonate_z_acc'))
        rows = list(zip(predictions.stamp_ns.tolist(), outputs.tolist(), strict=True))
        return ([accel_stamped_one(t, (0.0, 0.0, o[npts_z]), (0.0, o[pitch], 0.0),
                                   frame_id=frame_id) for t, o in rows],
                [accel_stamped_one(t, (0.0, 0.0, o[neonate_z]), (0.0, 0.0, 0.0),
                                   frame_id=frame_id) for t, o in rows])
    npts_linear = np.zeros((count, 3))
    npts_angular = np.zeros((count, 3))
    neonate_linear = np.zeros((count, 3))
    npts_linear[:, 2] = outputs[:, output_index('npts_z_acc')]
    npts_angular[:, 1] = outputs[:, output_index('npts_pitch_acc')]
    neonate_linear[:, 2] = outputs[:, output_index('neonate_z_acc')]
    stamps = predictions.stamp_ns
    return (accel_stamped_cdr(stamps, npts_linear, npts_angular, frame_id=frame_id),
            accel_stamped_cdr(stamps, neonate_linear, np.zeros((count, 3)), frame_id=frame_id))


# --- PSD ----------------------------------------------------------------------------------

@dataclasses.dataclass(frozen=True)
class PsdSnapshot:
    """
    One rolling-PSD estimate with what it needs to be read (see the module docstring).

    ``f_hz`` (n,) frequency bins; ``psd`` channel name -> (n,) one-sided density in
    ``units[channel]``; ``stamp_ns`` header stamp of the newest sample in it; ``fs_hz`` the
    sample rate; ``nperseg``/``noverlap`` the segmenting; ``segments`` segments averaged,
    of ``n_segments``; ``duration_s`` the data it covers; ``window``, ``detrend`` as scipy.
    """

    stamp_ns: int
    f_hz: NDArray[np.float64]
    psd: dict[str, NDArray[np.float64]]
    units: dict[str, str]
    fs_hz: float
    nperseg: int
    noverlap: int
    segments: int
    n_segments: int
    duration_s: float
    window: str
    detrend: str

    def peak_hz(self, channel: str) -> float:
        """Frequency of the PSD maximum of ``channel`` above 0.5 Hz (NaN if none)."""
        band = self.f_hz >= _PSD_PEAK_FROM_HZ
        if not band.any():
            return math.nan
        return float(self.f_hz[band][int(np.argmax(self.psd[channel][band]))])


def psd_snapshot(estimator: Estimator, *, window: str, detrend: str) -> PsdSnapshot | None:
    """The estimator's current rolling PSD, or None before the first segment."""
    result = estimator.psd()
    rolling = estimator.psd_estimator
    if result is None or rolling is None or estimator.newest_stamp_ns is None:
        return None
    f_hz, values = result
    start, stop = rolling.data_window
    return PsdSnapshot(
        stamp_ns=int(estimator.newest_stamp_ns), f_hz=np.asarray(f_hz, dtype=float),
        psd={c: np.asarray(values[i], dtype=float) for i, c in enumerate(PSD_CHANNELS)},
        units=dict(zip(PSD_CHANNELS, PSD_UNITS)), fs_hz=float(rolling.fs),
        nperseg=rolling.nperseg, noverlap=rolling.noverlap, segments=rolling.segments_ready,
        n_segments=rolling.n_segments, duration_s=(stop - start) / rolling.fs,
        window=str(window), detrend=str(detrend))


def psd_message(snapshot: PsdSnapshot) -> Float64MultiArray:
    """The PSD as one ``std_msgs/msg/Float64MultiArray`` (layout: module docstring)."""
    nfreq = len(snapshot.f_hz)
    sec, nanosec = divmod(snapshot.stamp_ns, NS_PER_S)
    header = np.array([sec, nanosec, snapshot.fs_hz, snapshot.nperseg, snapshot.noverlap,
                       snapshot.segments, snapshot.n_segments, snapshot.duration_s], dtype=float)
    table = np.vstack([snapshot.f_hz] + [snapshot.psd[c] for c in PSD_CHANNELS])
    msg = Float64MultiArray()
    msg.layout.data_offset = len(PSD_HEADER_FIELDS)
    msg.layout.dim = [
        MultiArrayDimension(
            label=', '.join(f'{name} [{unit}]' for name, unit in zip(PSD_ROWS, PSD_ROW_UNITS)),
            size=len(PSD_ROWS), stride=len(PSD_ROWS) * nfreq),
        MultiArrayDimension(
            label=(f'frequency bin; data[0:{len(PSD_HEADER_FIELDS)}] = '
                   f'{", ".join(PSD_HEADER_FIELDS)}; window={snapshot.window}; '
                   f'detrend={snapshot.detrend}; scaling=density (one-sided)'),
            size=nfreq, stride=nfreq),
    ]
    data = array.array('d')
    data.frombytes(np.concatenate([header, table.reshape(-1)]).astype('<f8').tobytes())
    msg.data = data
    return msg


def psd_from_message(msg: Any) -> PsdSnapshot:
    """
    Read a PSD message back (rclpy message or rosbags dataclass alike).

    :raises InputError: the message does not have the documented layout.
    """
    dims = list(msg.layout.dim)
    offset = int(msg.layout.data_offset)
    if len(dims) != 2 or offset != len(PSD_HEADER_FIELDS):
        raise InputError(f'PSD message: expected 2 dims and data_offset '
                         f'{len(PSD_HEADER_FIELDS)}, got {len(dims)} and {offset}')
    rows, bins = int(dims[0].size), int(dims[1].size)
    data = np.asarray(msg.data, dtype=float)
    if rows != len(PSD_ROWS) or len(data) != offset + rows * bins:
        raise InputError(f'PSD message: expected {len(PSD_ROWS)} rows and '
                         f'{offset + rows * bins} values, got {rows} and {len(data)}')
    names = [item.split(' [')[0] for item in dims[0].label.split(', ')]
    units = [item.split(' [', 1)[1].rstrip(']') for item in dims[0].label.split(', ')]
    header = dict(zip(PSD_HEADER_FIELDS, data[:offset].tolist()))
    table = data[offset:].reshape(rows, bins)
    settings = dict(re.findall(r'(window|detrend)=([^;]*)', dims[1].label))
    return PsdSnapshot(
        stamp_ns=int(header['stamp_sec']) * NS_PER_S + int(header['stamp_nanosec']),
        f_hz=table[0], psd={n: table[i] for i, n in enumerate(names) if i},
        units={n: u for i, (n, u) in enumerate(zip(names, units)) if i},
        fs_hz=header['fs_hz'], nperseg=int(header['nperseg']),
        noverlap=int(header['noverlap']), segments=int(header['segments']),
        n_segments=int(header['n_segments']), duration_s=header['duration_s'],
        window=settings.get('window', ''), detrend=settings.get('detrend', ''))


def foxglove_psd_paths(topic: str, nfreq: int) -> dict[str, str]:
    """Foxglove message paths (inclusive slices) of each PSD row, for x/y Plot panels."""
    start = len(PSD_HEADER_FIELDS)
    return {row: f'{topic}.data[{start + r * nfreq}:{start + (r + 1) * nfreq - 1}]'
            for r, row in enumerate(PSD_ROWS)}
