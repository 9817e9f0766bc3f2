"""
The Foxglove layouts in config/ name topics and fields the node and the replay really have,
and their panels behave as meant by the published layout format.

The format is that of the open-source Foxglove Studio, kept by its fork Lichtblick
(github.com/lichtblick-suite/lichtblick; Foxglove's own repository is archived empty). The
keys and values below are copied from these files of it, with their meaning:

* ``packages/suite-base/src/panels/Plot/utils/config.ts``: ``PlotConfig`` (the Plot panel's
  keys), ``PlotPath`` (a series' keys), ``PlotXAxisVal``: ``timestamp`` (receive time or
  header stamp since start), ``index``, ``custom`` (x values *accumulated* over every message)
  and ``currentCustom`` (x from a path, "only the latest message is used": Foxglove's
  "Latest"), ``PlotLegendDisplay``;
* ``packages/suite-base/src/util/time.ts``: ``TimestampMethod`` ``receiveTime`` | ``headerStamp``;
* ``packages/suite-base/src/util/layout.ts``: the panel title key ``lichtblickPanelTitle``
  (Foxglove's ``@foxglove/studio-base`` ``util/layout`` has ``foxglovePanelTitle``; a layout
  sets both, a bare ``title`` is no key of either and shows nothing);
* ``packages/message-path/src/grammar.ne``: a path may end in a modifier ``.@NAME``; slices
  ``[a:b]`` include both ends (``useCachedGetMessagePathDataItems.ts``: ``i <= endIdx``);
* ``packages/suite-base/src/panels/Plot/constants.ts`` and ``utils/mathFunctions.ts``: the
  modifiers the Plot panel applies to each value (``log10`` among them): Plot has no log axis,
  a log10 modifier is its log scale;
* ``packages/suite-base/src/panels/DiagnosticStatus/types.ts``,
  ``.../DiagnosticSummary/types.ts``: the diagnostics panels' keys.
"""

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
        fields = re.sub(r'\.@\w+$', '', fields)          # the Plot panel's value modifier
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
        k: expected[k] + '.@log10' for k in ('floor_z_acc', 'npts_z_acc', 'neonate_z_acc')}
    names = {c.get('selectedName') for c in LIVE['configById'].values()} - {None}
    assert names == {'estimator: neonate vibration', 'estimator: events'}


def test_bag_layout_topics_are_in_a_replays_output_bag(tmp_path):
    from npts_ros.offline import replay_offline

    result = replay_offline(REPO / 'bags' / 'arterial_b70', tmp_path / 'out', plots=False)
    assert {p.partition('.')[0] for p in _paths(BAG)} <= set(result.metrics.output.bag_topics)


# --- the published layout format (module docstring: the Lichtblick files these come from) ---

PLOT_KEYS = {'paths', 'minXValue', 'maxXValue', 'minYValue', 'maxYValue', 'showLegend',
             'legendDisplay', 'showPlotValuesInLegend', 'showXAxisLabels', 'showYAxisLabels',
             'isSynced', 'xAxisVal', 'xAxisPath', 'xAxisLabel', 'yAxisLabel',
             'followingViewWidth', 'sidebarDimension', 'showSidebar', 'sidebarWidth',
             'lichtblickPanelTitle', 'foxglovePanelTitle'}
PLOT_PATH_KEYS = {'value', 'enabled', 'color', 'label', 'timestampMethod', 'showLine',
                  'lineSize'}
X_AXIS_VALS = {'timestamp', 'index', 'custom', 'currentCustom'}
TIMESTAMP_METHODS = {'receiveTime', 'headerStamp'}
LEGEND_DISPLAYS = {'floating', 'top', 'left', 'none'}
MATH_MODIFIERS = {'abs', 'acos', 'asin', 'atan', 'ceil', 'cos', 'log', 'log1p', 'log2',
                  'log10', 'round', 'sign', 'sin', 'sqrt', 'tan', 'trunc', 'negative',
                  'deg2rad', 'rad2deg'}
PANEL_KEYS = {
    'DiagnosticSummary': {'minLevel', 'pinnedIds', 'topicToRender', 'hardwareIdFilter',
                          'sortByLevel', 'secondsUntilStale'},
    'DiagnosticStatusPanel': {'selectedHardwareId', 'selectedName', 'splitFraction',
                              'topicToRender', 'numericPrecision', 'secondsUntilStale'},
}


def _slice_length(path: str) -> int:
    start, end = map(int, re.search(r'\[(\d+):(\d+)\]', path).groups())
    return end - start + 1                                  # both ends included


@pytest.mark.parametrize('layout', [LIVE, BAG], ids=['live', 'bag'])
def test_every_panel_config_is_in_the_published_format(layout):
    for panel, config in layout['configById'].items():
        kind = panel.partition('!')[0]
        if kind != 'Plot':
            assert set(config) <= PANEL_KEYS[kind], panel
            continue
        assert set(config) <= PLOT_KEYS, (panel, set(config) - PLOT_KEYS)
        assert config['foxglovePanelTitle'] == config['lichtblickPanelTitle'] != ''
        assert config['xAxisVal'] in X_AXIS_VALS and config['legendDisplay'] in LEGEND_DISPLAYS
        for path in config['paths']:
            assert set(path) <= PLOT_PATH_KEYS and path['timestampMethod'] in TIMESTAMP_METHODS
            modifier = re.search(r'\.@(\w+)$', path['value'])
            assert modifier is None or modifier.group(1) in MATH_MODIFIERS, path


@pytest.mark.parametrize('layout', [LIVE, BAG], ids=['live', 'bag'])
def test_time_plots_use_receive_time(layout):
    """Header stamps may come from another epoch (replay --live sends a bag's 2023 stamps
    now; an IMU may stamp time since boot): the plots follow receive time, which is the
    live connection's clock and an output bag's log time, Foxglove's own timeline."""
    for panel, config in layout['configById'].items():
        if panel.startswith('Plot!') and config['xAxisVal'] == 'timestamp':
            assert {p['timestampMethod'] for p in config['paths']} == {'receiveTime'}, panel


def test_the_psd_panel_shows_the_latest_spectrum_on_a_log_scale():
    from npts_ros.offline.figures import PLOT_MAX_HZ

    psd = LIVE['configById']['Plot!psd']
    # currentCustom: only the latest /psd message (custom would accumulate every one)
    assert psd['xAxisVal'] == 'currentCustom' and not psd['isSynced']
    # log10 of each value: six decades on one readable axis; the labels say so
    assert all(p['value'].endswith('.@log10') for p in psd['paths'])
    assert 'log10' in psd['yAxisLabel'] and 'log10' in psd['lichtblickPanelTitle']
    assert psd['xAxisLabel'] == 'frequency (Hz)' and '@' not in psd['xAxisPath']['value']
    nfreq = _slice_length(psd['xAxisPath']['value'])
    assert all(_slice_length(p['value']) == nfreq for p in psd['paths'])
    assert psd['minXValue'] == 0 and psd['maxXValue'] == PLOT_MAX_HZ   # as report.html's PSDs
