"""
Benchmarks of npts_ros against baselines measured in the same run (issue 7).

``make bench`` (``python -m bench``) runs, in order, with progress on stdout:

* ``core``: the model stepper per sample and over whole arrays (against a bare numpy
  matrix-vector product and ``scipy.signal.dlsim``), and the :class:`Estimator` on one-row
  calls (the live path) and on blocks (the replay path), against the stepper alone;
* ``offline``: a 278 s, 1 kHz synthetic bag through ``python -m npts_ros replay`` end to
  end, against merely reading and deserialising the same bag with rosbags; peak RSS;
* ``live``: the estimator node in its own process fed by a publisher process at rising
  rates, against a bare rclpy relay node with the same executor: highest rate with no lost
  message, publish-to-receipt latency (p50, p99), CPU share;
* ``memory``: the node's RSS over a long feed at a high rate, and the core's over an hour
  of 1 kHz data.

Results go to ``bench/results.json`` (keys of issue 7, plus details) and a table with the
ratios. Nothing here is part of ``make test``; every ROS process runs with
``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` and a ``ROS_DOMAIN_ID`` drawn for the run, and
every loop and child process is bounded in time.
"""
