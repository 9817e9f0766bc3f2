"""File and settings digests (npts_ros.fleet.digests)."""

from __future__ import annotations

import hashlib
import os

from npts_ros.config import load_settings
from npts_ros.fleet.digests import END_BYTES, file_digest, model_digest, settings_digest


def test_file_digest_follows_size_mtime_and_the_ends(tmp_path):
    path = tmp_path / 'road.mcap'
    data = bytes(range(256)) * (3 * END_BYTES // 256)           # 3 MiB
    path.write_bytes(data)
    os.utime(path, ns=(1_700_000_000_000_000_000, 1_700_000_000_000_000_000))
    first = file_digest(path)
    assert first.startswith('size-mtime-sha256-1MiB-ends:')
    assert file_digest(path) == first                           # stable
    # the same content and mtime elsewhere: the same digest (a copy keeps its results)
    copy = tmp_path / 'copy' / 'road.mcap'
    copy.parent.mkdir()
    copy.write_bytes(data)
    os.utime(copy, ns=(1_700_000_000_000_000_000, 1_700_000_000_000_000_000))
    assert file_digest(copy) == first

    def changed(new: bytes, mtime_ns: int = 1_700_000_000_000_000_000) -> str:
        path.write_bytes(new)
        os.utime(path, ns=(mtime_ns, mtime_ns))
        return file_digest(path)
    assert changed(data, 1_700_000_001_000_000_000) != first    # touched
    assert changed(data[:-1]) != first                          # truncated
    assert changed(b'!' + data[1:]) != first                    # header edited
    assert changed(data[:-1] + b'!') != first                   # summary edited
    # by design the middle is not read: an edit there with size and mtime kept is missed
    middle = bytearray(data)
    middle[len(data) // 2] ^= 0xFF
    assert changed(bytes(middle)) == first
    assert file_digest(tmp_path / 'missing.mcap') is None


def test_folder_digest_covers_every_file_and_its_name(tmp_path):
    folder = tmp_path / 'bag'
    folder.mkdir()
    (folder / 'metadata.yaml').write_text('a')
    (folder / 'bag_0.mcap').write_bytes(b'data')
    before = file_digest(folder)
    (folder / 'metadata.yaml').write_text('b')
    os.utime(folder / 'metadata.yaml', ns=(0, 0))
    assert file_digest(folder) != before
    renamed = file_digest(folder)
    (folder / 'bag_0.mcap').rename(folder / 'bag_1.mcap')
    assert file_digest(folder) != renamed


def test_small_file_digest_is_the_sha256_of_its_stat_and_bytes(tmp_path):
    path = tmp_path / 'tiny.bag'
    path.write_bytes(b'abc')
    st = path.stat()
    expected = hashlib.sha256(f'tiny.bag\0{st.st_size}\0{st.st_mtime_ns}\0'.encode()
                              + b'abc').hexdigest()
    assert file_digest(path) == f'size-mtime-sha256-1MiB-ends:{expected}'


def test_settings_digest_changes_with_any_setting_or_output_option(tmp_path):
    base = load_settings()
    options = {'imu_topic': None, 'plots': True}
    digest = settings_digest(base, options)
    assert settings_digest(load_settings(), dict(options)) == digest
    assert settings_digest(base.replace({'metrics.exposure_s': 3600.0}), options) != digest
    assert settings_digest(base.replace({'model.k': 9000.0}), options) != digest
    assert settings_digest(base, {**options, 'plots': False}) != digest
    assert model_digest(base.params) != model_digest(base.replace({'model.k': 9000.0}).params)
    assert model_digest(base.params) == model_digest(
        base.replace({'metrics.exposure_s': 3600.0}).params)


def test_content_digest_names_copies_whatever_their_names_and_mtimes(tmp_path):
    from npts_ros.fleet.digests import content_digest
    data = bytes(range(256)) * (3 * END_BYTES // 256)
    one, two, other = tmp_path / 'a.mcap', tmp_path / 'b' / 'copy.mcap', tmp_path / 'c.mcap'
    two.parent.mkdir()
    one.write_bytes(data)
    two.write_bytes(data)
    other.write_bytes(data[:-1] + b'!')
    os.utime(two, ns=(5, 5))
    assert file_digest(one) != file_digest(two)                 # names and mtimes differ
    assert content_digest(one) == content_digest(two)           # the bytes do not
    assert content_digest(one) != content_digest(other)
    # the same with two rosbag2 folders of different names
    for folder in (tmp_path / 'r1', tmp_path / 'r2'):
        folder.mkdir()
        (folder / 'metadata.yaml').write_text('m')
        (folder / 'bag_0.mcap').write_bytes(data[:1000])
    assert content_digest(tmp_path / 'r1') == content_digest(tmp_path / 'r2')


def test_a_fifo_has_no_digest_and_is_never_opened(tmp_path):
    from npts_ros.fleet.digests import content_digest
    os.mkfifo(tmp_path / 'pipe.mcap')                   # open() would wait for a writer
    assert file_digest(tmp_path / 'pipe.mcap') is None
    assert content_digest(tmp_path / 'pipe.mcap') is None
    folder = tmp_path / 'bag'
    folder.mkdir()
    (folder / 'metadata.yaml').write_text('m')
    os.mkfifo(folder / 'bag_0.mcap')
    assert file_digest(folder) is None
