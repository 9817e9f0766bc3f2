"""
The local cluster's scheduler and workers without an HTTP server.

Dask's scheduler always listens for HTTP (the dashboard, ``/health``, Prometheus metrics):
``dashboard_address=None`` only drops the dashboard pages and still binds port 8787 (a
second cluster on the machine then warns "Port 8787 is already in use" on stderr and takes
another port), and every worker listens on a port of its own. A batch needs none of it: it
talks to its cluster over Dask's own protocol on loopback. :class:`NoHttpScheduler` and
:class:`NoHttpWorker` keep the HTTP routing table Dask's other parts expect but never
listen, so the local cluster opens no HTTP port at all (imported only to start one: it
loads ``distributed``).
"""

from __future__ import annotations

from typing import Any

from distributed import Scheduler, Worker
from distributed.http.routing import RoutingApplication


def _routes_only(node: Any, routes: Any) -> None:
    node.http_application = RoutingApplication(routes)


class NoHttpScheduler(Scheduler):
    """A Dask scheduler that serves no HTTP (module docstring)."""

    def start_http_server(self, routes: Any, dashboard_address: Any, default_port: int = 0,
                          ssl_options: Any = None) -> None:
        """Keep the routes, open no port."""
        _routes_only(self, routes)


class NoHttpWorker(Worker):
    """A Dask worker that serves no HTTP (module docstring)."""

    def start_http_server(self, routes: Any, dashboard_address: Any, default_port: int = 0,
                          ssl_options: Any = None) -> None:
        """Keep the routes, open no port."""
        _routes_only(self, routes)
