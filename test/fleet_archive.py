"""
A small archive of synthetic transports for the fleet tests (``python -m npts_ros synth``).

Two vehicles, different roads and speeds, a bare .mcap, a truncated .mcap and a file that is
no bag; 4 s each at 200-400 Hz (the bare and truncated copies 20 s: several MCAP chunks), so
a batch over it takes seconds.
"""

from __future__ import annotations

import shutil
from pathlib import Path

from npts_ros.cli import main

#: relative folder -> (road class, speed km/h, rate Hz, seed, with measured IMUs)
ROADS = {
    'vanA/2026-01/b50': ('B', 50.0, 200.0, 1, False),
    'vanA/2026-01/c70': ('C', 70.0, 200.0, 2, True),
    'vanB/c90': ('C', 90.0, 400.0, 3, False),
    'vanB/d40': ('D', 40.0, 200.0, 4, True),
}
#: A bag long enough (52 000 samples) for the replay's own output process.
LONG = ('vanB/long', 'C', 60.0, 400.0, 6, 130.0)
#: vehicle of each bag name in the metadata table
VEHICLE = {'vanA/2026-01/b50': 'A', 'vanA/2026-01/c70': 'A', 'vanB/c90': 'B',
           'vanB/d40': 'B', 'vanB/bare.mcap': 'B', 'vanB/truncated.mcap': 'B',
           'vanB/unreadable.db3': 'B', 'vanB/long': 'B'}


def synth(path: Path, road: str, speed: float, rate: float, seed: int, measured: bool,
          duration: float = 4.0, params: Path | None = None) -> Path:
    """One synthetic rosbag2 folder at ``path``."""
    args = ['synth', '-o', str(path), '--duration', str(duration), '--rate', str(rate),
            '--road-class', road, '--speed-kmh', str(speed), '--seed', str(seed)]
    if measured:
        args.append('--with-measured')
    if params is not None:
        args += ['--params', str(params)]
    assert main(args) == 0
    return path


def build_archive(root: Path) -> Path:
    """The archive (module docstring) under ``root/archive``; returns it."""
    archive = root / 'archive'
    for name, (road, speed, rate, seed, measured) in ROADS.items():
        synth(archive / name, road, speed, rate, seed, measured)
    name, road, speed, rate, seed, duration = LONG
    synth(archive / name, road, speed, rate, seed, False, duration=duration)
    spare = synth(root / 'spare', 'B', 60.0, 200.0, 5, False, duration=20.0)
    (mcap,) = spare.glob('*.mcap')
    shutil.copy(mcap, archive / 'vanB' / 'bare.mcap')
    data = mcap.read_bytes()
    (archive / 'vanB' / 'truncated.mcap').write_bytes(data[:int(len(data) * 0.6)])
    (archive / 'vanB' / 'unreadable.db3').write_bytes(b'this is not a bag\n' * 100)
    (archive / 'vanB' / 'notes.txt').write_text('not a bag: ignored\n')
    return archive


def write_metadata(path: Path) -> Path:
    """The metadata CSV (bag, vehicle, route) of the archive."""
    lines = ['bag,vehicle,route']
    lines += [f'{name},{vehicle},{"urban" if "b50" in name or "d40" in name else "highway"}'
              for name, vehicle in VEHICLE.items()]
    path.write_text('\n'.join(lines) + '\n')
    return path
