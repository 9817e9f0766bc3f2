"""The Foxglove layouts in config/ name topics and fields the node and the replay really have."""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest
import yaml

from npts_ros.msgs import topics
from npts_ros.node.messages import foxglove_psd_paths

REPO = Path(__file__).resolve().parents[1]
LIVE = json.loads((REPO / 'config' / 'foxglove_live.json').read_text())
BAG = json.loads((REPO / 'config' / 'foxglove_bag.json').read_text())


def _panel_ids(node: object) -> list[str]:
    if isinstance(node, str):
        return [node]
    assert isinstance(node, dict)
    return _panel_ids(node['first']) + _panel_ids(node['second'])


def _paths(layout: dict) -> list[str]:
    out = []
    for config in layout['configById'].values():
        out += [p['value'] for p in config.get('paths', [])]
        if 'xAxisPath' in config:
            out.append(config['xAxisPath']['value'])
    return out


def _message_types() -> dict[str, object]:
    geometry = pytest.importorskip('geometry_msgs.msg')
    sensor = pytest.importorskip('sensor_msgs.msg')
    std = pytest.importorskip('std_msgs.msg')
    return {'/npts/accel': geometry.AccelStamped(), '/neonate/accel': geometry.AccelStamped(),
            '/floor/imu': sensor.Imu(), '/npts/imu': sensor.Imu(), '/neonate/imu': sensor.Imu(),
            '/psd': std.Float64MultiArray()}


@pytest.mark.parametrize('layout', [LIVE, BAG], ids=['live', 'bag'])
def test_every_panel_is_laid_out_and_every_field_exists(layout):
    assert sorted(_panel_ids(layout['layout'])) == sorted(layout['configById'])
    messages = _message_types()
    for path in _paths(layout):
        topic, _, fields = path.partition('.')
        value = messages[topic]
        for name in re.sub(r'\[.*\]$', '', fields).split('.'):
            value = getattr(value, name)          # AttributeError: no such field


def test_live_layout_uses_the_nodes_topics_and_the_psd_layout():
    published = {'/' + t.lstrip('/') for t in (topics.NPTS_ACCEL_TOPIC,
                                               topics.NEONATE_ACCEL_TOPIC, topics.PSD_TOPIC,
                                               topics.DIAGNOSTICS_TOPIC)}
    used = {p.partition('.')[0] for p in _paths(LIVE)}
    used |= {c['topicToRender'] for c in LIVE['configById'].values() if 'topicToRender' in c}
    assert used <= published
    params = yaml.safe_load((REPO / 'config' / 'npts_pitch.yaml').read_text())
    nperseg = params['estimator']['ros__parameters']['psd']['nperseg']
    expected = foxglove_psd_paths('/psd', nperseg // 2 + 1)
    psd = LIVE['configById']['Plot!psd']
    assert psd['xAxisPath']['value'] == expected['frequency_hz']
    assert {p['label']: p['value'] for p in psd['paths']} == {
        k: expected[k] for k in ('floor_z_acc', 'npts_z_acc', 'neonate_z_acc')}
    names = {c.get('selectedName') for c in LIVE['configById'].values()} - {None}
    assert names == {'estimator: neonate vibration', 'estimator: events'}


def test_bag_layout_topics_are_in_a_replays_output_bag(tmp_path):
    from npts_ros.offline import replay_offline

    result = replay_offline(REPO / 'bags' / 'arterial_b70', tmp_path / 'out', plots=False)
    assert {p.partition('.')[0] for p in _paths(BAG)} <= set(result.metrics.output.bag_topics)
