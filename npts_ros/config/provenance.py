"""
Where a run's model parameters came from: the paper, a fit, or values given and assumed.

:func:`parameters_source` is what ``report.html``'s verdict and ``metrics.json``
``model.parameters_source`` say: ``'paper'`` when the parameters equal the paper's Tables I and III
(:data:`~npts_ros.physics.params.PAPER_PARAMETERS`), ``'fitted'`` when the params file is one
``python -m npts_ros fit`` wrote (its header comment, :func:`npts_ros.fit.outputs.
params_header`, starts with :data:`FIT_HEADER`) and its parameters are used unchanged,
``'assumed'`` otherwise (values typed into a params file: nobody measured them here).
"""

from __future__ import annotations

from pathlib import Path
from typing import Literal

from npts_ros.physics.params import PAPER_PARAMETERS, NptsParameters

#: The first words of the header ``fit`` writes at the top of its params file.
FIT_HEADER = 'Fitted by `python -m npts_ros fit`'

ParametersSource = Literal['paper', 'fitted', 'assumed']


def parameters_source(params: NptsParameters, params_file: str | Path | None) -> ParametersSource:
    """``'paper'``, ``'fitted'`` or ``'assumed'`` (module docstring); an unreadable file
    counts as not fitted."""
    if params == PAPER_PARAMETERS:
        return 'paper'
    if params_file is not None:
        try:
            with open(params_file, encoding='utf-8', errors='replace') as stream:
                head = stream.read(4096)
        except OSError:
            head = ''
        if any(line.lstrip('# ').startswith(FIT_HEADER) for line in head.splitlines()[:3]):
            return 'fitted'
    return 'assumed'
