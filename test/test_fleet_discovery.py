"""Finding the bags of an archive and naming them uniquely (npts_ros.fleet.discovery)."""

from __future__ import annotations

import pytest

from npts_ros.errors import ParameterError
from npts_ros.fleet.discovery import find_bags


def touch(path, text='x'):
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text)
    return path


def rosbag2(folder):
    touch(folder / 'metadata.yaml')
    touch(folder / f'{folder.name}_0.mcap')
    return folder


def test_finds_every_kind_recursively_and_not_inside_a_rosbag2_folder(tmp_path):
    rosbag2(tmp_path / 'a' / 'run1')
    touch(tmp_path / 'a' / 'b' / 'loose.mcap')
    touch(tmp_path / 'a' / 'old.db3')
    touch(tmp_path / 'ros1' / 'drive.bag')
    touch(tmp_path / 'a' / 'notes.txt')
    touch(tmp_path / 'a' / 'run1' / 'nested' / 'inner.mcap')     # part of run1, not a bag
    found = {bag.name: bag.path for bag in find_bags([tmp_path])}
    assert found == {'a/run1': tmp_path / 'a' / 'run1', 'a/b/loose.mcap':
                     tmp_path / 'a' / 'b' / 'loose.mcap', 'a/old.db3': tmp_path / 'a' / 'old.db3',
                     'ros1/drive.bag': tmp_path / 'ros1' / 'drive.bag'}


def test_same_file_names_in_two_archives_get_distinct_names(tmp_path):
    for site in ('north', 'south'):
        touch(tmp_path / site / 'day1' / 'road.mcap')
    names = [b.name for b in find_bags([tmp_path / 'north', tmp_path / 'south'])]
    assert names == ['north/day1/road.mcap', 'south/day1/road.mcap']
    # two archives with the same folder name: the second is numbered
    touch(tmp_path / 'x' / 'data' / 'r.mcap')
    touch(tmp_path / 'y' / 'data' / 'r.mcap')
    names = [b.name for b in find_bags([tmp_path / 'x' / 'data', tmp_path / 'y' / 'data'])]
    assert names == ['data-2/r.mcap', 'data/r.mcap']


def test_a_bag_given_directly_and_the_output_folder_skipped(tmp_path):
    bag = rosbag2(tmp_path / 'one')
    assert [(b.name, b.path) for b in find_bags([bag])] == [('one', bag)]
    rosbag2(tmp_path / 'out' / 'bags' / 'one' / 'bag')       # a replay's own output bag
    names = [b.name for b in find_bags([tmp_path], exclude=tmp_path / 'out')]
    assert names == ['one']


def test_errors_name_the_archive(tmp_path):
    with pytest.raises(ParameterError, match='does not exist'):
        find_bags([tmp_path / 'missing'])
    touch(tmp_path / 'empty' / 'readme.txt')
    with pytest.raises(ParameterError, match='no bag found in .*empty'):
        find_bags([tmp_path / 'empty'])
    with pytest.raises(ParameterError, match='neither a folder nor a bag'):
        find_bags([tmp_path / 'empty' / 'readme.txt'])
    touch(tmp_path / 'a' / 'r.mcap')
    with pytest.raises(ParameterError, match='given twice'):
        find_bags([tmp_path / 'a', tmp_path / 'a'])


def test_an_archive_inside_another_is_refused(tmp_path):
    touch(tmp_path / 'all' / 'sub' / 'r.mcap')
    with pytest.raises(ParameterError, match='is in two of the archives'):
        find_bags([tmp_path / 'all', tmp_path / 'all' / 'sub'])


def test_only_regular_files_are_bags_and_the_others_are_named(tmp_path):
    import os
    rosbag2(tmp_path / 'run1')
    os.mkfifo(tmp_path / 'pipe.mcap')                       # opening it would block
    (tmp_path / 'loop.mcap').symlink_to('loop.mcap')        # resolve() raises on it
    (tmp_path / 'gone.db3').symlink_to('nowhere.db3')
    (tmp_path / 'null.bag').symlink_to('/dev/null')
    touch(tmp_path / 'real.mcap')
    (tmp_path / 'link.mcap').symlink_to('real.mcap')        # a link to a bag is that bag
    (tmp_path / 'sub').mkdir()
    (tmp_path / 'sub' / 'up').symlink_to('..')              # a folder loop: not searched
    found = {b.name: b.problem for b in find_bags([tmp_path])}
    assert set(found) == {'run1', 'pipe.mcap', 'loop.mcap', 'gone.db3', 'null.bag',
                          'real.mcap', 'link.mcap'}
    assert found['run1'] is None and found['real.mcap'] is None
    assert found['link.mcap'] is None
    assert 'FIFO' in found['pipe.mcap'] and 'not a regular file' in found['pipe.mcap']
    assert 'symbolic link' in found['loop.mcap'] and 'loops' in found['loop.mcap']
    assert 'does not exist' in found['gone.db3']
    assert 'a device' in found['null.bag']
    assert all('\n' not in (p or '') for p in found.values())


def test_output_equal_to_the_archive_and_earlier_batch_outputs_are_never_searched(tmp_path):
    from npts_ros.fleet.discovery import OUTPUT_MARKER
    rosbag2(tmp_path / 'run1')
    rosbag2(tmp_path / 'bags' / 'run1' / 'bag')             # a batch's output in the archive
    touch(tmp_path / OUTPUT_MARKER)
    # -o equal to the archive: its own bags/ is the output, the rest is the archive
    assert [b.name for b in find_bags([tmp_path], exclude=tmp_path)] == ['run1']
    # the same archive as a later run sees it (marked), without -o there
    assert [b.name for b in find_bags([tmp_path], exclude=tmp_path / 'elsewhere')] == ['run1']
    # an earlier batch's output below an archive (marked): skipped whole
    outer = tmp_path / 'outer'
    rosbag2(outer / 'drive')
    rosbag2(outer / 'old-out' / 'bags' / 'drive' / 'bag')
    touch(outer / 'old-out' / 'stray.mcap')
    touch(outer / 'old-out' / OUTPUT_MARKER)
    assert [b.name for b in find_bags([outer])] == ['drive']
