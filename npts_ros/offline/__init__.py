"""
The offline replay engine, ROS-free: a recorded bag through the estimator into a report.

:func:`replay_offline` (:mod:`~npts_ros.offline.session`) writes the output folder
(:mod:`~npts_ros.offline.outputs`): ``predicted.csv``, ``metrics.json``, ``bag/`` and the
PSD plots (:mod:`~npts_ros.offline.figures`); :mod:`~npts_ros.offline.measured` the
comparison with measured IMUs,
:mod:`~npts_ros.offline.stop` how a stop request ends a run cleanly. The command line is
:mod:`npts_ros.tools.replay`.
"""

from npts_ros.offline.session import ReplayResult, replay_offline

__all__ = ['ReplayResult', 'replay_offline']
