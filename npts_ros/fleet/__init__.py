"""
Fleet scale: an archive of transports replayed on Dask into one table, a fleet report and a
joint fit (ROS-free; the command line is :mod:`npts_ros.tools.batch`).

One idea per module, in the order the data flow:

- :mod:`~npts_ros.fleet.discovery`: the bags of an archive and their unique names.
- :mod:`~npts_ros.fleet.digests`: file and settings digests that decide what to redo.
- :mod:`~npts_ros.fleet.task`: one bag through the replay's own code into its folder, as a row.
- :mod:`~npts_ros.fleet.engine`: the Dask client (local cluster or a scheduler), progress;
  :mod:`~npts_ros.fleet.workerinit` the local workers' preload.
- :mod:`~npts_ros.fleet.table`: ``transports.parquet`` and ``transports.csv``.
- :mod:`~npts_ros.fleet.metadata`: the user's table of bag name -> vehicle, route, ...
- :mod:`~npts_ros.fleet.jointfit`: one parameter set fitted to several bags, per-bag residuals.
- :mod:`~npts_ros.fleet.report`: ``fleet.html``.
- :mod:`~npts_ros.fleet.batch`: the whole run, as ``batch`` does it.
"""
