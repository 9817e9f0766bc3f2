"""
Preload of the local cluster's worker processes (Dask ``preload``): Ctrl-C is the batch's.

Ctrl-C in a terminal sends SIGINT to the whole process group, the local cluster's worker
processes included; each would then print its own traceback. The batch process handles it
(writes what was finished, closes the cluster, which stops the workers), so the workers
ignore SIGINT. Workers started by hand (``dask worker``) do not load this.
"""

from __future__ import annotations

import signal
from typing import Any


def dask_setup(worker: Any) -> None:
    """Called by Dask in each worker process at start: ignore SIGINT there."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
