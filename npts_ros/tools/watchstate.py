"""
What ``watch`` knows about the node it watches: which of its publishers is live, how old
its last /diagnostics are, whether it has stopped (ROS-free, so it is tested without ROS).

Every /diagnostics array of the node (its statuses are named ``<node>: ...``) is one
*source*, told apart by the ``instance`` value of its model status (host and process id,
:func:`npts_ros.node.diagnostics.model_status`): two nodes started with one name publish
statuses of the same names, and a watcher that merged them would show whichever spoke last
(the idle one, silently). A source's *progress* is the last time its input status's
``received`` count changed: the *live* source is, among those heard within
``stale_after_s``, the one that progressed last (else the one heard last).

After ``stale_after_s`` without /diagnostics (the node died, or stalled) the view says so:
the values shown are the last ones it sent, with their age, and every status shows STALE
instead of its last level, so a dead node never reads "input OK" under a fresh clock.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Iterable, Mapping

#: A status as watch keeps it: (level, message, values).
Status = tuple[int, str, Mapping[str, str]]
#: The level shown for statuses of a node that stopped publishing (diagnostic_msgs STALE).
STALE = 3
#: Periods of the node's /diagnostics (1 s by default) without one before it is stale.
STALE_PERIODS = 3.0


@dataclasses.dataclass
class Source:
    """One publisher of the node's statuses: what it sent last and when."""

    instance: str
    statuses: dict[str, Status]
    heard_s: float
    heard_wall: float
    progress_s: float | None = None
    received: str | None = None
    interval_s: float | None = None

    def age_s(self, now: float) -> float:
        """Seconds since its last /diagnostics."""
        return max(0.0, now - self.heard_s)


class NodeWatch:
    """
    The statuses of node ``node`` by source (module docstring).

    :param stale_after_s: seconds without /diagnostics after which a source is stale.
    :param adaptive: at least :data:`STALE_PERIODS` of the source's own /diagnostics
        period (the last interval between two of its arrays) instead.
    """

    def __init__(self, node: str, *, stale_after_s: float = 3.0,
                 adaptive: bool = False) -> None:
        """Nothing heard yet."""
        if not (stale_after_s > 0.0 and math.isfinite(stale_after_s)):
            msg = f'stale_after_s must be a finite number > 0, got {stale_after_s!r}'
            raise ValueError(msg)
        self.node = node
        self.stale_after_s = stale_after_s
        self.adaptive = adaptive
        self.sources: dict[str, Source] = {}

    def stale_after(self, source: Source) -> float:
        """Seconds without /diagnostics after which ``source`` is stale."""
        if not self.adaptive or source.interval_s is None:
            return self.stale_after_s
        return max(self.stale_after_s, STALE_PERIODS * source.interval_s)

    def is_stale(self, source: Source, now: float) -> bool:
        """Whether ``source`` has sent nothing for longer than :meth:`stale_after`."""
        return source.age_s(now) > self.stale_after(source)

    def add(self, statuses: Iterable[tuple[str, Status]], now: float,
            wall: float | None = None) -> None:
        """One /diagnostics array (``(name, status)`` pairs) received at ``now`` (monotonic,
        s) / ``wall`` (epoch, s); statuses of other nodes are ignored."""
        mine = {name: status for name, status in statuses
                if name.startswith(f'{self.node}: ')}
        if not mine:
            return
        model = mine.get(f'{self.node}: model')
        instance = (model[2].get('instance') if model is not None else None) or 'unnamed'
        source = self.sources.get(instance)
        if source is None:
            source = self.sources[instance] = Source(instance, {}, now, 0.0)
        source.statuses.update(mine)
        if now > source.heard_s:
            source.interval_s = now - source.heard_s
        source.heard_s, source.heard_wall = now, time.time() if wall is None else wall
        received = (mine.get(f'{self.node}: input') or (0, '', {}))[2].get('received')
        if received is not None and received != source.received:
            if source.received is not None or received not in ('0', ''):
                source.progress_s = now
            source.received = received

    def live(self, now: float) -> Source | None:
        """The live source (module docstring); None before any."""
        if not self.sources:
            return None
        fresh = [s for s in self.sources.values() if not self.is_stale(s, now)]
        if not fresh:
            return max(self.sources.values(), key=lambda s: s.heard_s)
        progressing = [s for s in fresh if s.progress_s is not None]
        if progressing:
            return max(progressing, key=lambda s: s.progress_s or 0.0)
        return max(fresh, key=lambda s: s.heard_s)

    def statuses(self, now: float) -> dict[str, Status]:
        """The live source's statuses; all STALE if it is (module docstring)."""
        source = self.live(now)
        if source is None:
            return {}
        if not self.is_stale(source, now):
            return dict(source.statuses)
        return {name: (STALE, message, values)
                for name, (_, message, values) in source.statuses.items()}

    def lines(self, now: float, *, nodes_named: int = 1) -> list[str]:
        """The view's lines about the source shown: its age, staleness, other sources.

        :param nodes_named: nodes of this name in the ROS graph now.
        """
        source = self.live(now)
        if source is None:
            return []
        age = source.age_s(now)
        clock = time.strftime('%H:%M:%S', time.localtime(source.heard_wall))
        lines = [f'last /diagnostics {age:.1f} s ago (at {clock})'
                 + ('' if source.instance == 'unnamed' else f', from {source.instance}')]
        if self.is_stale(source, now):
            lines.append(f'STALE: no /diagnostics from node {self.node!r} for {age:.0f} s '
                         '(stopped?): the values below are the last it sent, not live')
        others = [s for s in self.sources.values()
                  if s is not source and not self.is_stale(s, now)]
        count = max(nodes_named, 1 + len(others))
        if count > 1:
            described = '; '.join(
                f'{s.instance}: received {s.received or "-"}, '
                + ('idle' if s.progress_s is None or now - s.progress_s > self.stale_after(s)
                   else 'receiving') for s in others)
            lines.append(f'warning: {count} nodes are named {self.node!r}: showing the live '
                         f'one ({source.instance}, received {source.received or "-"})'
                         + (f'; other: {described}' if described else
                            ' (the other sends no /diagnostics this watch can tell apart)'))
        return lines
