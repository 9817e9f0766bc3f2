"""``modes``: natural frequencies, damping and mode shapes of the NPTS model, any kind."""

from __future__ import annotations

import argparse
import json

import numpy as np

from npts_ros.config import load_parameters
from npts_ros.physics.kinds import coordinate_labels, modal_analysis_of
from npts_ros.physics.model import ModalAnalysis
from npts_ros.physics.model3d import KINDS
from npts_ros.physics.params import ASSUMED_SYMBOLS, PAPER_PARAMETERS

#: The paper's eigenvalue results (Sec. V): natural and damped natural frequencies, Hz.
PAPER_NATURAL_HZ = (7.93, 9.26, 12.41)
PAPER_DAMPED_HZ = (7.82, 9.05, 12.20)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Declare the ``modes`` options."""
    parser.add_argument('--params', metavar='FILE',
                        help='ROS 2 params file (default: the paper\'s Tables I and III)')
    parser.add_argument('--json', action='store_true',
                        help='print the JSON contract instead of the table')
    parser.add_argument('--kind', choices=KINDS, default='pitch',
                        help='model kind (docs/model3d.md): pitch (the paper\'s, default), '
                             'roll, 3d or 7dof; the 3-D kinds use assumed parameters '
                             f'({", ".join(ASSUMED_SYMBOLS)})')


def run(args: argparse.Namespace) -> int:
    """Print the modal table or JSON."""
    params = load_parameters(args.params) if args.params else PAPER_PARAMETERS
    kind = getattr(args, 'kind', 'pitch')
    modes = modal_analysis_of(params, kind)
    if args.json:
        data = modes.as_json_dict()
        if kind != 'pitch':
            data = {'kind': kind, **data}
        print(json.dumps(data, indent=2))
    else:
        print(format_table(modes, compare_with_paper=args.params is None and kind == 'pitch',
                           kind=kind))
    return 0


def format_table(modes: ModalAnalysis, *, compare_with_paper: bool = True,
                 kind: str = 'pitch') -> str:
    """A readable modal table, with the paper's values alongside when they apply."""
    head = (f'{"mode":>4}  {"natural Hz":>10}  {"damped Hz":>9}  {"undamped Hz":>11}  '
            f'{"zeta":>6}  {"dominant coordinate":<26}')
    if compare_with_paper:
        head += f'  {"paper nat.":>10}  {"paper damp.":>11}'
    lines = [head, '-' * len(head)]
    for i in range(len(modes.natural_frequencies_hz)):
        line = (f'{i + 1:>4}  {modes.natural_frequencies_hz[i]:>10.2f}  '
                f'{modes.damped_natural_frequencies_hz[i]:>9.2f}  '
                f'{modes.undamped_natural_frequencies_hz[i]:>11.2f}  '
                f'{modes.damping_ratios[i]:>6.3f}  {modes.dominant_coordinates[i]:<26}')
        if compare_with_paper:
            line += f'  {PAPER_NATURAL_HZ[i]:>10.2f}  {PAPER_DAMPED_HZ[i]:>11.2f}'
        lines.append(line)
    lines.append('')
    if kind == 'pitch':
        lines.append('mode shapes |q1 (m), q2 (rad), q3 (m)| relative to the floor, '
                     'largest-energy coordinate = 1:')
    else:
        lines.append(f'kind {kind}; parameters {", ".join(ASSUMED_SYMBOLS)} are ASSUMED '
                     '(docs/model3d.md)')
        lines.append(f'mode shapes |{", ".join(coordinate_labels(kind))}| (m, rad) relative '
                     'to the floor, largest-energy coordinate = 1:')
    for i in range(modes.mode_shapes.shape[1]):
        mags = ', '.join(f'{v:.3f}' for v in np.abs(modes.mode_shapes[:, i]))
        lines.append(f'  mode {i + 1}: [{mags}]')
    return '\n'.join(lines)
