"""Bad arguments and bad files for every offline tool: one line on stderr, exit 2, no output.

Each row runs ``python -m npts_ros <tool> ...`` as a user would, in its own folder. The rows
run two at a time (the machine has two cores) in one module fixture; each test then checks
its row: exit status 2, exactly one non-empty line on stderr, no traceback, the fragments
that say what was wrong, and, where the tool would write one, no output left behind. ``fit``
is being reworked elsewhere: only its generic command-line errors are here.
"""

from __future__ import annotations

import dataclasses
import os
import subprocess
import sys
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
import pytest
from replay_bags import road, write_road_bag

from npts_ros.bag.writer import RELIABLE_QOS, BagWriter


def _file(work: Path) -> None:
    (work / 'out').write_text('not a folder')


def _earlier_replay(work: Path) -> None:
    (work / 'out').mkdir()
    (work / 'out' / 'metrics.json').write_text('{}')


def _existing_bag(work: Path) -> None:
    (work / 'out').mkdir()
    (work / 'out' / 'metadata.yaml').write_text('{}')


def _not_a_bag(work: Path) -> None:
    (work / 'out').mkdir()
    (work / 'out' / 'notes.txt').write_text('mine')


@dataclasses.dataclass(frozen=True)
class Row:
    """A bad invocation: its arguments (``{bag}``-style names are files of :func:`files`)."""

    name: str
    argv: tuple[str, ...]
    fragments: tuple[str, ...]
    prepare: Callable[[Path], None] | None = None
    no_output: bool = True          # ``{out}`` must not exist afterwards


ROWS = (
    # --- replay
    Row('replay-no-bag', ('replay',), ('required: bag',)),
    Row('replay-unknown-option', ('replay', '{bag}', '--bogus'), ('unrecognized', '--bogus')),
    Row('replay-no-output', ('replay', '{bag}'), ('-o OUT',)),
    Row('replay-missing-bag', ('replay', '{missing}', '-o', '{out}'), ('does not exist',)),
    Row('replay-text-file', ('replay', '{text}', '-o', '{out}'), ('not a bag', 'notes.txt')),
    Row('replay-binary-mcap', ('replay', '{garbage_mcap}', '-o', '{out}'), ('garbage.mcap',)),
    Row('replay-no-imu-topic', ('replay', '{strings}', '-o', '{out}'),
        ('no sensor_msgs/msg/Imu topic', '/chatter')),
    Row('replay-unknown-topic', ('replay', '{bag}', '-o', '{out}', '--imu-topic', 'nope'),
        ('nope',)),
    Row('replay-params-binary', ('replay', '{bag}', '-o', '{out}', '--params', '{binary}'),
        ('blob.yaml', 'not UTF-8')),
    Row('replay-params-yaml', ('replay', '{bag}', '-o', '{out}', '--params', '{bad_yaml}'),
        ('bad.yaml', 'not valid YAML')),
    Row('replay-params-value', ('replay', '{bag}', '-o', '{out}', '--params', '{bad_value}'),
        ('negative.yaml', 'M', '-3')),
    Row('replay-mounting', ('replay', '{bag}', '-o', '{out}', '--mounting', 'up'),
        ('--mounting',)),
    Row('replay-time-source', ('replay', '{bag}', '-o', '{out}', '--time-source', 'gps'),
        ('invalid choice', 'gps')),
    Row('replay-chunk-size', ('replay', '{bag}', '-o', '{out}', '--chunk-size', '0'),
        ('--chunk-size', 'got 0')),
    Row('replay-output-file', ('replay', '{bag}', '-o', '{out}'), ('not a folder',),
        _file, no_output=False),
    Row('replay-earlier-replay', ('replay', '{bag}', '-o', '{out}'),
        ('already holds a replay', '--overwrite'), _earlier_replay, no_output=False),
    Row('replay-fifo', ('replay', '{fifo}', '-o', '{out}'),
        ('pipe.mcap', 'FIFO', 'not a regular file')),
    Row('replay-link-loop', ('replay', '{loop}', '-o', '{out}'),
        ('loop.mcap', 'symbolic link', 'loops')),
    Row('replay-damaged-bag', ('replay', '{truncated}', '-o', '{out}', '--no-plots'),
        ('damaged', 'cut.mcap', 'unreadable record')),
    # issue 25, item 9: these were tracebacks or hangs
    Row('replay-output-in-proc', ('replay', '{bag}', '-o', '/proc/npts_ros_out'),
        ('cannot create output folder /proc/npts_ros_out', 'nothing written')),
    Row('replay-live-bad-remap', ('replay', '{bag}', '--live', '--no-wait', '--remap',
                                  '/floor/imu:=bad//name'),
        ('--remap /floor/imu:=bad//name', "must not contain repeated '/'")),
    Row('replay-params-bad-topic', ('replay', '{bag}', '-o', '{out}', '--params',
                                    '{bad_topic}'),
        ('validation.neonate_topic', 'bad//topic', 'not a ROS topic name')),
    Row('replay-params-npts-is-floor', ('replay', '{bag}', '-o', '{out}', '--params',
                                        '{npts_is_floor}'),
        ('estimation.npts_topic', "the floor IMU's topic")),
    Row('batch-scheduler-garbage', ('batch', '{bag}', '-o', '{out}', '--scheduler', 'garbage'),
        ("--scheduler 'garbage'", 'HOST:PORT')),
    Row('batch-fit-band-reversed', ('batch', '{bag}', '-o', '{out}', '--fit', '--fit-band',
                                    '10', '5'), ('--fit', '0 < f_lo < f_hi')),
    Row('batch-fit-nperseg', ('batch', '{bag}', '-o', '{out}', '--fit', '--fit-nperseg', '1'),
        ('--fit', 'nperseg must be an integer >= 2')),
    Row('watch-timeout-nan', ('watch', '--once', '--timeout', 'nan'), ('--timeout', 'nan')),
    # --- synth
    Row('synth-no-output', ('synth',), ('required: -o/--output',)),
    Row('synth-duration-text', ('synth', '-o', '{out}', '--duration', 'abc'),
        ('--duration', 'invalid float value')),
    Row('synth-duration-negative', ('synth', '-o', '{out}', '--duration', '-1'),
        ('--duration', '> 0')),
    Row('synth-duration-huge', ('synth', '-o', '{out}', '--duration', '1e12'),
        ('4e+14 samples', 'limit of 4 GiB')),
    Row('synth-rate-zero', ('synth', '-o', '{out}', '--rate', '0'), ('--rate',)),
    Row('synth-rate-too-low', ('synth', '-o', '{out}', '--rate', '1', '--duration', '10'),
        ('fs/2 = 0.5 Hz',)),
    Row('synth-seed-negative', ('synth', '-o', '{out}', '--seed', '-1'), ('--seed', '>= 0')),
    Row('synth-start-negative', ('synth', '-o', '{out}', '--start-time', '-5'),
        ('--start-time',)),
    Row('synth-start-too-late', ('synth', '-o', '{out}', '--start-time', '1e12'),
        ('int32',)),
    Row('synth-jitter-negative', ('synth', '-o', '{out}', '--stamp-jitter', '-1'),
        ('--stamp-jitter',)),
    Row('synth-speed-negative', ('synth', '-o', '{out}', '--speed-kmh', '-5'),
        ('speed_kmh',)),
    Row('synth-brake-duration', ('synth', '-o', '{out}', '--brake', '1', '-1', '10'),
        ('duration_s',)),
    Row('synth-params-binary', ('synth', '-o', '{out}', '--with-measured', '--params',
                                '{binary}'), ('not UTF-8',)),
    Row('synth-existing', ('synth', '-o', '{out}', '--duration', '1'),
        ('already exists', '--overwrite'), _existing_bag, no_output=False),
    Row('synth-overwrite-not-a-bag', ('synth', '-o', '{out}', '--duration', '1',
                                      '--overwrite'), ('not a bag folder',), _not_a_bag,
        no_output=False),
    # --- modes
    Row('modes-unknown-option', ('modes', '--bogus'), ('unrecognized', '--bogus')),
    Row('modes-params-binary', ('modes', '--params', '{binary}'), ('not UTF-8',)),
    Row('modes-params-folder', ('modes', '--params', '{folder}'), ('cannot read params file',)),
    Row('modes-params-yaml', ('modes', '--params', '{bad_yaml}'), ('not valid YAML',)),
    # --- demo (offline part: the live part needs ROS)
    Row('demo-missing-bag', ('demo', '--offline-only', '--bag', '{missing}', '-o', '{out}'),
        ('does not exist',)),
    Row('demo-output-file', ('demo', '--offline-only', '--bag', '{bag}', '-o', '{out}'),
        ('not a folder',), _file, no_output=False),
    # --- fit: generic command-line errors only
    Row('fit-nothing', ('fit',), ('required', 'BAG', '-o/--output')),
    Row('fit-unknown-option', ('fit', '{bag}', '-o', '{work}/fit.yaml', '--bogus'),
        ('unrecognized', '--bogus')),
    Row('fit-band-arity', ('fit', '{bag}', '-o', '{work}/fit.yaml', '--band', '1'),
        ('--band', 'expected 2 arguments')),
    Row('fit-band-reversed', ('fit', '{bag}', '-o', '{work}/fit.yaml', '--band', '10', '5'),
        ('0 < f_lo < f_hi',)),
    Row('fit-min-coherence', ('fit', '{bag}', '-o', '{work}/fit.yaml', '--min-coherence',
                              '2'), ('min_coherence',)),
)


def files(root: Path) -> dict[str, Path]:
    """The shared inputs of the rows."""
    names = {'bag': write_road_bag(root / 'road', road(2000), measured=False),
             'missing': root / 'absent', 'text': root / 'notes.txt',
             'binary': root / 'blob.yaml', 'bad_yaml': root / 'bad.yaml',
             'bad_value': root / 'negative.yaml', 'folder': root,
             'garbage_mcap': root / 'garbage.mcap', 'strings': root / 'strings',
             'truncated': root / 'cut' / 'cut.mcap', 'fifo': root / 'pipe.mcap',
             'loop': root / 'loop.mcap', 'bad_topic': root / 'topic.yaml',
             'npts_is_floor': root / 'npts_floor.yaml'}
    os.mkfifo(names['fifo'])              # a reader opening it would wait for a writer
    names['loop'].symlink_to('loop.mcap')
    names['text'].write_text('hello')
    names['binary'].write_bytes(bytes(range(256)) * 4)
    names['bad_yaml'].write_text('estimator: [unclosed\n')
    names['bad_value'].write_text('estimator:\n  ros__parameters:\n    model:\n      M: -3\n')
    names['bad_topic'].write_text('estimator:\n  ros__parameters:\n    validation:\n'
                                  '      neonate_topic: bad//topic\n')
    names['npts_is_floor'].write_text('estimator:\n  ros__parameters:\n    estimation:\n'
                                      '      mode: kalman\n      npts_topic: floor/imu\n')
    names['garbage_mcap'].write_bytes(np.random.default_rng(0).bytes(5000))
    with BagWriter(names['strings']) as bag:
        bag.add_topic('chatter', 'std_msgs/msg/String', qos=RELIABLE_QOS)
        bag.write_message('chatter', 1, bag.typestore.types['std_msgs/msg/String']('hi'))
    (mcap,) = names['bag'].glob('*.mcap')
    names['truncated'].parent.mkdir()
    raw = mcap.read_bytes()
    names['truncated'].write_bytes(raw[:len(raw) * 2 // 3])
    return names


@pytest.fixture(scope='module')
def results(tmp_path_factory) -> dict[str, tuple[Path, subprocess.CompletedProcess[str]]]:
    root = tmp_path_factory.mktemp('cli')
    inputs = files(root / 'inputs')

    def run(row: Row) -> tuple[Path, subprocess.CompletedProcess[str]]:
        work = root / row.name
        work.mkdir()
        if row.prepare is not None:
            row.prepare(work)
        names = {**{k: str(v) for k, v in inputs.items()}, 'out': str(work / 'out'),
                 'work': str(work)}
        argv = [part.format(**names) for part in row.argv]
        result = subprocess.run([sys.executable, '-m', 'npts_ros', *argv], cwd=work,
                                capture_output=True, text=True, timeout=300)
        return work, result

    with ThreadPoolExecutor(max_workers=2) as pool:
        return dict(zip([r.name for r in ROWS], pool.map(run, ROWS), strict=True))


@pytest.mark.parametrize('row', ROWS, ids=[r.name for r in ROWS])
def test_one_line_exit_2_and_no_output(results, row):
    work, result = results[row.name]
    assert 'Traceback' not in result.stderr, result.stderr
    lines = [line for line in result.stderr.splitlines() if line.strip()]
    assert len(lines) == 1, result.stderr
    assert result.returncode == 2, result.stderr
    tool = row.argv[0]
    assert lines[0].startswith(f'npts_ros {tool}: error: '), lines[0]
    for fragment in row.fragments:
        assert fragment in lines[0], lines[0]
    if row.no_output:
        assert not (work / 'out').exists() and not (work / 'out').is_symlink()
    assert not (work / 'missing').exists()
