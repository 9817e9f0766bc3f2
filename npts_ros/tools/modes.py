"""``modes``: natural frequencies, damping and mode shapes of the NPTS model."""

from __future__ import annotations

import argparse
import json

import numpy as np

from npts_ros.physics.model import ModalAnalysis, modal_analysis
from npts_ros.config import load_parameters
from npts_ros.physics.params import PAPER_PARAMETERS

#: The paper's eigenvalue results (Sec. V): natural and damped natural frequencies, Hz.
PAPER_NATURAL_HZ = (7.93, 9.26, 12.41)
PAPER_DAMPED_HZ = (7.82, 9.05, 12.20)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Declare the ``modes`` options."""
    parser.add_argument('--params', metavar='FILE',
                        help='ROS 2 params file (default: the paper\'s Tables I and III)')
    parser.add_argument('--json', action='store_true',
                        help='print the JSON contract instead of the table')


def run(args: argparse.Namespace) -> int:
    """Print the modal table or JSON."""
    params = load_parameters(args.params) if args.params else PAPER_PARAMETERS
    modes = modal_analysis(params)
    if args.json:
        print(json.dumps(modes.as_json_dict(), indent=2))
    else:
        print(format_table(modes, compare_with_paper=args.params is None))
    return 0


def format_table(modes: ModalAnalysis, *, compare_with_paper: bool = True) -> str:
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
    lines.append('mode shapes |q1 (m), q2 (rad), q3 (m)| relative to the floor, '
                 'largest-energy coordinate = 1:')
    for i in range(modes.mode_shapes.shape[1]):
        mags = ', '.join(f'{v:.3f}' for v in np.abs(modes.mode_shapes[:, i]))
        lines.append(f'  mode {i + 1}: [{mags}]')
    return '\n'.join(lines)
