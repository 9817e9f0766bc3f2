"""
``OUT/bag``: the rosbag2 (mcap) an offline replay writes beside its report.

It holds the input IMU topics (``/floor/imu`` and, when the bag has them, ``/npts/imu``,
``/neonate/imu``) with their header stamps set to the sample times used, and the predicted
``/npts/accel`` and ``/neonate/accel`` (geometry_msgs/AccelStamped, frame ``base_link``),
each stamped with its input sample's time and written at that sample's bag receive time, so
``ros2 bag play`` replays the predictions in step with their inputs. Its ``custom_data``
says whether it covers the whole input (:data:`COMPLETE_KEY`) and, if not, why
(:data:`INCOMPLETE_KEY`).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from npts_ros.bag.bulk import BulkBagWriter
from npts_ros.errors import OutputError
from npts_ros.estimator import Predictions
from npts_ros.imu.samples import ImuArrays
from npts_ros.msgs.cdr import accel_stamped_records, imu_arrays_cdr, imu_arrays_records
from npts_ros.msgs.topics import ACCEL_STAMPED_TYPE, IMU_TYPE

#: Output topics, stored absolute as ros2 bag record stores them.
FLOOR_OUT_TOPIC = '/floor/imu'
NPTS_OUT_TOPIC = '/npts/accel'
NEONATE_OUT_TOPIC = '/neonate/accel'
#: frame_id of the predicted accelerations (vehicle frame, REP 103).
OUTPUT_FRAME_ID = 'base_link'
#: custom_data keys: ``'true'``/``'false'``, and the reason of a partial bag.
COMPLETE_KEY = 'npts_ros.replay.complete'
INCOMPLETE_KEY = 'npts_ros.replay.incomplete'


def measured_out_topic(key: str) -> str:
    """Output topic of a measured IMU (``'npts'`` -> ``/npts/imu``)."""
    return f'/{key}/imu'


class OutputBag:
    """
    The output bag being written; :meth:`close` writes its index and metadata.

    :param path: folder to create.
    :param measured_keys: keys of the measured IMUs copied (``'npts'``, ``'neonate'``).
    :param time_source: which input times are the sample times.
    """

    def __init__(self, path: Path, measured_keys: Sequence[str], *,
                 time_source: str) -> None:
        """Create the bag and its topics."""
        self.time_source = time_source
        self.writer = BulkBagWriter(path)
        self.writer.add_topic(FLOOR_OUT_TOPIC, IMU_TYPE)
        for key in measured_keys:
            self.writer.add_topic(measured_out_topic(key), IMU_TYPE)
        self.writer.add_topic(NPTS_OUT_TOPIC, ACCEL_STAMPED_TYPE)
        self.writer.add_topic(NEONATE_OUT_TOPIC, ACCEL_STAMPED_TYPE)
        self._times = _BagTimes()

    @property
    def message_counts(self) -> dict[str, int]:
        """Messages written per topic."""
        return self.writer.message_counts

    def write_floor(self, chunk: ImuArrays) -> None:
        """Copy floor IMU samples (the estimator's input, in the order it gets them)."""
        self._times.feed(chunk.time_ns(self.time_source), chunk.receive_time_ns)
        self.write_imu(FLOOR_OUT_TOPIC, chunk)

    def write_imu(self, topic: str, chunk: ImuArrays) -> None:
        """Copy IMU samples with their header stamps set to the sample times used."""
        times = chunk.time_ns(self.time_source)
        stamped = dataclasses.replace(chunk, header_stamp_ns=times)
        records = imu_arrays_records(stamped)
        if records is None:         # several frame_ids: messages of several lengths
            self.writer.write_many(topic, chunk.receive_time_ns, imu_arrays_cdr(stamped))
        else:
            self.writer.write_records(topic, chunk.receive_time_ns, records)

    def write_predictions(self, predictions: Predictions) -> None:
        """The predicted accelerations, at their input samples' bag times."""
        bag_ns = self._times.match(predictions.stamp_ns)
        zeros = np.zeros(len(predictions))
        out = predictions.outputs
        self.writer.write_records(NPTS_OUT_TOPIC, bag_ns, accel_stamped_records(
            predictions.stamp_ns, np.column_stack([zeros, zeros, out[:, 0]]),
            np.column_stack([zeros, out[:, 1], zeros]), frame_id=OUTPUT_FRAME_ID))
        self.writer.write_records(NEONATE_OUT_TOPIC, bag_ns, accel_stamped_records(
            predictions.stamp_ns, np.column_stack([zeros, zeros, out[:, 2]]),
            np.zeros((len(out), 3)), frame_id=OUTPUT_FRAME_ID))

    def mark(self, incomplete: str | None) -> None:
        """Record in the metadata whether the bag is complete (``incomplete`` None) or why not."""
        self.writer.set_custom_data(COMPLETE_KEY, 'true' if incomplete is None else 'false')
        if incomplete is not None:
            self.writer.set_custom_data(INCOMPLETE_KEY, ' '.join(incomplete.split()))

    def close(self) -> None:
        """Write the index and metadata.yaml (idempotent)."""
        self.writer.close()


class _BagTimes:
    """Bag receive times of the fed samples, to stamp each prediction's output message."""

    def __init__(self) -> None:
        self._times = np.empty(0, np.int64)
        self._bag = np.empty(0, np.int64)

    def feed(self, times_ns: NDArray[np.int64], bag_ns: NDArray[np.int64]) -> None:
        self._times = np.concatenate([self._times, times_ns])
        self._bag = np.concatenate([self._bag, bag_ns])

    def match(self, stamps_ns: NDArray[np.int64]) -> NDArray[np.int64]:
        """
        Bag times of predictions (an in-order subsequence of the fed samples: the
        prediction's stamp is its input sample's time in the source the input stage chose,
        the one :class:`OutputBag` was given).

        :raises OutputError: a prediction's stamp is not among the fed sample times (the
            estimator used another time source); nothing of the predictions is written.
        """
        n = len(stamps_ns)
        if n <= len(self._times) and np.array_equal(self._times[:n], stamps_ns):
            used = n
            bag = self._bag[:n]
        else:
            positions = []
            j = 0
            times = self._times.tolist()
            for stamp in stamps_ns.tolist():
                while j < len(times) and times[j] != stamp:
                    j += 1
                if j == len(times):
                    msg = (f'output bag: prediction at {stamp / 1e9:.9f} s has no input sample '
                           'at that time (the estimator and the output bag use different '
                           'sample times)')
                    raise OutputError(msg)
                positions.append(j)
                j += 1
            bag = self._bag[positions]
            used = j
        self._times, self._bag = self._times[used:], self._bag[used:]
        return bag
