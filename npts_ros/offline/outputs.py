"""
The output folder of an offline replay: its file names and who may replace them.

``OUT/predicted.csv``, ``OUT/metrics.json``, ``OUT/bag/`` (rosbag2, mcap) and the PSD plots
(:data:`~npts_ros.offline.figures.PLOTS`). :func:`check_output` refuses to mix two replays in
one folder unless asked to overwrite, and then removes the earlier replay's files.
"""

from __future__ import annotations

import shutil
from pathlib import Path

from npts_ros.errors import BagError
from npts_ros.offline.figures import PLOTS

#: File names inside OUT.
PREDICTED_CSV = 'predicted.csv'
METRICS_JSON = 'metrics.json'
BAG = 'bag'
#: Every name a replay writes in OUT.
OUTPUT_NAMES = (BAG, PREDICTED_CSV, METRICS_JSON, *PLOTS.values())


def check_output(out: Path, *, overwrite: bool) -> None:
    """
    Refuse to mix two replays in one folder unless asked to overwrite.

    :raises BagError: OUT holds a replay's files and ``overwrite`` is False, or OUT is a file.
    """
    present = [out / name for name in OUTPUT_NAMES if (out / name).exists()]
    if present and not overwrite:
        names = ', '.join(p.name for p in present)
        msg = (f'output folder {out} already holds a replay ({names}): choose another -o or '
               'pass --overwrite')
        raise BagError(msg)
    if out.exists() and not out.is_dir():
        msg = f'output {out} exists and is not a folder'
        raise BagError(msg)
    for path in present:
        if path.is_dir():
            shutil.rmtree(path)
        else:
            path.unlink()
