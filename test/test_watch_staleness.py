"""What ``watch`` shows when the node stops, never came, or has a twin of the same name
(npts_ros.tools.watchstate, ROS-free: arrivals are given with their times)."""

from __future__ import annotations

import pytest

from npts_ros.tools.watch import render_view
from npts_ros.tools.watchstate import STALE, NodeWatch


def array(node: str, *, received: int, instance: str | None = 'host pid 1',
          level: int = 0) -> list:
    """One /diagnostics array of ``node`` as watch receives it."""
    model = {'period_s': '0.005'} | ({'instance': instance} if instance else {})
    return [(f'{node}: input', (level, 'input OK', {'received': str(received),
                                                    'rate_hz': '200'})),
            (f'{node}: neonate vibration', (0, 'a_w 0.3', {'a_w': '0.3'})),
            (f'{node}: model', (0, 'stepping at 200 Hz', model)),
            ('other: input', (2, 'not mine', {}))]


def test_every_view_says_how_old_the_diagnostics_are():
    watch = NodeWatch('estimator', stale_after_s=3.0)
    assert watch.live(0.0) is None and watch.lines(0.0) == [] and watch.statuses(0.0) == {}
    watch.add(array('estimator', received=200), now=10.0, wall=0.0)
    (line,) = watch.lines(10.4)
    assert line.startswith('last /diagnostics 0.4 s ago') and 'host pid 1' in line
    assert watch.statuses(10.4)['estimator: input'][0] == 0
    assert 'other: input' not in watch.statuses(10.4)


def test_a_node_that_stopped_shows_its_last_values_as_stale_not_ok():
    watch = NodeWatch('estimator', stale_after_s=3.0)
    for k in range(3):
        watch.add(array('estimator', received=200 * (k + 1)), now=float(k))
    # 3 s after the last array: still live; after that the node is taken as stopped
    assert watch.statuses(5.0)['estimator: input'][0] == 0
    statuses = watch.statuses(9.5)
    assert {level for level, _, _ in statuses.values()} == {STALE}
    assert statuses['estimator: input'][2]['received'] == '600'      # the last values
    lines = watch.lines(9.5)
    assert lines[0].startswith('last /diagnostics 7.5 s ago')
    assert lines[1].startswith("STALE: no /diagnostics from node 'estimator' for 8 s")
    view = render_view(statuses, None, node='estimator', stamp='12:00:00')
    assert 'input    STALE' in view and 'input    OK' not in view


def test_the_stale_limit_follows_the_nodes_own_period_when_adaptive():
    watch = NodeWatch('estimator', stale_after_s=3.0, adaptive=True)
    watch.add(array('estimator', received=1), now=0.0)
    watch.add(array('estimator', received=2), now=5.0)        # diagnostics every 5 s
    source = watch.live(5.0)
    assert watch.stale_after(source) == pytest.approx(15.0)     # three of its periods
    assert not watch.is_stale(source, 19.0) and watch.is_stale(source, 21.0)


def test_two_nodes_of_one_name_are_named_and_the_live_one_is_shown():
    watch = NodeWatch('estimator', stale_after_s=3.0)
    for k in range(4):
        now = float(k)
        # the live node receives samples; the idle twin answers last each round
        watch.add(array('estimator', received=200 * (k + 1), instance='a pid 7'), now)
        watch.add(array('estimator', received=0, instance='b pid 9', level=1), now + 0.5)
    live = watch.live(3.6)
    assert live.instance == 'a pid 7'
    assert watch.statuses(3.6)['estimator: input'][2]['received'] == '800'
    lines = watch.lines(3.6, nodes_named=2)
    warning = next(line for line in lines if line.startswith('warning:'))
    assert "2 nodes are named 'estimator'" in warning
    assert 'showing the live one (a pid 7, received 800)' in warning
    assert 'b pid 9: received 0, idle' in warning


def test_a_twin_without_an_instance_is_still_counted_from_the_graph():
    watch = NodeWatch('estimator', stale_after_s=3.0)
    watch.add(array('estimator', received=5, instance=None), now=0.0)
    (age, warning) = watch.lines(0.5, nodes_named=2)
    assert "2 nodes are named 'estimator'" in warning and 'cannot' not in age


def test_bad_stale_limits_are_refused():
    for bad in (0.0, -1.0, float('nan'), float('inf')):
        with pytest.raises(ValueError, match='stale_after_s'):
            NodeWatch('estimator', stale_after_s=bad)
