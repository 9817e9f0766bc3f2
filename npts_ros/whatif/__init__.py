"""
``whatif``: the model under variants of its parameters on recorded floor motion, compared.

The floor motion of each bag is read and prepared once (:mod:`~npts_ros.whatif.floor`);
each variant (:mod:`~npts_ros.whatif.variants`) re-runs only the model and the metrics
(:mod:`~npts_ros.whatif.evaluation`), giving the figures ``replay --params VARIANT.yaml``
gives; :mod:`~npts_ros.whatif.optimisation` searches bounds for the least exposure;
:mod:`~npts_ros.whatif.run` runs it all on the fleet engine, resumably, into ``whatif.csv``
/ ``.parquet`` (:mod:`~npts_ros.whatif.table`) and ``whatif.html``
(:mod:`~npts_ros.whatif.html`). Dask, pyarrow and matplotlib are imported only inside
functions. docs/whatif.md.
"""
