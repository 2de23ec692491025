"""Prometheus metrics at ``GET /metrics``: requests, latencies, binds, filter time.

Each app has its own registry (tests build many apps in one process). With ``oil serve
--workers N`` each worker process counts its own requests: a scrape reaches one worker
(prometheus-client's multiprocess mode is not used; run one worker per container to
scrape them all). The bind counters and the filter histogram are fed from the bind's
worker thread through :data:`CURRENT` (set per request by the request middleware).
"""

from __future__ import annotations

from contextvars import ContextVar

from prometheus_client import CollectorRegistry, Counter, Histogram, generate_latest
from prometheus_client.exposition import CONTENT_TYPE_LATEST

__all__ = ["CONTENT_TYPE_LATEST", "CURRENT", "Metrics", "count_bind", "observe_filter"]

_LATENCY_BUCKETS = (0.005, 0.01, 0.025, 0.05, 0.1, 0.25, 0.5, 1.0, 2.5, 5.0, 10.0, 30.0)


class Metrics:
    """One app's counters and histograms."""

    def __init__(self) -> None:
        self.registry = CollectorRegistry()
        self.requests = Counter(
            "oil_requests",
            "HTTP requests answered",
            ["method", "route", "status"],
            registry=self.registry,
        )
        self.latency = Histogram(
            "oil_request_duration_seconds",
            "HTTP request duration (first byte in to last byte out)",
            ["method", "route"],
            buckets=_LATENCY_BUCKETS,
            registry=self.registry,
        )
        self.binds = Counter(
            "oil_binds",
            "new binds stored, by the filter's decision (accepted, rejected, ...)",
            ["status"],
            registry=self.registry,
        )
        self.filter_seconds = Histogram(
            "oil_bind_filter_duration_seconds",
            "bind pipeline time per new bind (filter, fingerprints, coverage)",
            buckets=_LATENCY_BUCKETS,
            registry=self.registry,
        )

    def observe_request(self, method: str, route: str, status: int, seconds: float) -> None:
        self.requests.labels(method, route, str(status)).inc()
        self.latency.labels(method, route).observe(seconds)

    def render(self) -> bytes:
        return generate_latest(self.registry)


#: The metrics of the app serving the current request (None: metrics off).
CURRENT: ContextVar[Metrics | None] = ContextVar("oil_metrics", default=None)


def observe_filter(seconds: float) -> None:
    m = CURRENT.get()
    if m is not None:
        m.filter_seconds.observe(seconds)


def count_bind(status: str) -> None:
    m = CURRENT.get()
    if m is not None:
        m.binds.labels(status).inc()
