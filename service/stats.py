"""Timing statistics: a rolling window per phase for /v1/stats (count, mean, p50, p95, p99 in ms)
and the same samples as Prometheus histograms for /metrics, with request counts and pool gauges."""

from __future__ import annotations

from collections import deque

from prometheus_client import CollectorRegistry, Counter, Gauge, Histogram

from renderer.gl.timing import FRAME_PHASES

# seconds; from a tiny frame on a GPU to a large llvmpipe bake
PHASE_BUCKETS = (0.001, 0.0025, 0.005, 0.01, 0.025, 0.05, 0.1, 0.25, 0.5, 1.0, 2.5, 5.0, 10.0, 30.0, 60.0, 120.0)


def percentile(sorted_values: list[float], fraction: float) -> float:
    """Linear interpolation between closest ranks (numpy's default), `fraction` in [0, 1]."""
    if len(sorted_values) == 1:
        return sorted_values[0]
    position = fraction * (len(sorted_values) - 1)
    low = int(position)
    high = min(low + 1, len(sorted_values) - 1)
    return sorted_values[low] + (sorted_values[high] - sorted_values[low]) * (position - low)


class RollingWindow:
    def __init__(self, size: int):
        self.samples: deque[float] = deque(maxlen=size)
        self.total = 0

    def add(self, value_ms: float) -> None:
        self.samples.append(value_ms)
        self.total += 1

    def summary(self) -> dict:
        values = sorted(self.samples)
        if not values:
            return {"count": 0, "total": self.total, "mean": None, "p50": None, "p95": None, "p99": None}
        return {"count": len(values), "total": self.total, "mean": round(sum(values) / len(values), 3),
                "p50": round(percentile(values, 0.50), 3), "p95": round(percentile(values, 0.95), 3),
                "p99": round(percentile(values, 0.99), 3)}


class ServiceStats:
    def __init__(self, window: int, pool):
        self.window = window
        self.pool = pool
        self.phases: dict[str, RollingWindow] = {}
        self.capture_by_strategy: dict[str, RollingWindow] = {}
        self.registry = CollectorRegistry()
        self.phase_seconds = Histogram("probe_phase_seconds", "Time per render phase (capture per strategy)",
                                       ["phase", "strategy"], buckets=PHASE_BUCKETS, registry=self.registry)
        self.requests = Counter("probe_http_requests_total", "HTTP requests by route template and status",
                                ["method", "route", "status"], registry=self.registry)
        self.request_seconds = Histogram("probe_http_request_duration_seconds", "HTTP request duration",
                                         ["method", "route"], buckets=PHASE_BUCKETS, registry=self.registry)
        self.worker_events = Counter("probe_worker_events_total", "Worker processes that became ready or died",
                                     ["event"], registry=self.registry)
        queue_depth = Gauge("probe_queue_depth", "Requests waiting for a worker", registry=self.registry)
        queue_depth.set_function(lambda: pool.queue_depth)
        workers_alive = Gauge("probe_workers_alive", "Workers with a context, idle or busy", registry=self.registry)
        workers_alive.set_function(lambda: pool.workers_alive)

    def _window(self, table: dict, key: str) -> RollingWindow:
        if key not in table:
            table[key] = RollingWindow(self.window)
        return table[key]

    def add(self, phase: str, value_ms: float, strategy: str = "") -> None:
        if phase == "capture":
            self._window(self.capture_by_strategy, strategy or "unknown").add(value_ms)
        else:
            self._window(self.phases, phase).add(value_ms)
        self.phase_seconds.labels(phase=phase, strategy=strategy).observe(value_ms / 1000.0)

    def record_frame(self, stats: dict, queue_wait_ms: float) -> None:
        self.add("queue_wait", queue_wait_ms)
        phases = stats.get("phases_ms", {})
        for phase in FRAME_PHASES:
            if isinstance(phases.get(phase), (int, float)):
                self.add(phase, float(phases[phase]), stats.get("strategy", "") if phase == "capture" else "")
        for name, ms in stats.get("parts_ms", {}).items():  # capture.shadow_maps, shade.opaque, …
            if isinstance(ms, (int, float)):
                self.add(name, float(ms))
        if isinstance(stats.get("frame_ms"), (int, float)):
            self.add("frame", float(stats["frame_ms"]))

    def record_job(self, kind: str, queue_wait_ms: float, worker_ms: float) -> None:
        """Queue wait and worker time of a job that is not a frame (bake, scene info, upload check)."""
        self.add("queue_wait", queue_wait_ms)
        self.add(kind, worker_ms)

    def summary(self) -> dict:
        phases = {phase: self._window(self.phases, phase).summary() for phase in ("queue_wait",) + FRAME_PHASES
                  if phase != "capture"}
        phases["capture"] = {strategy: window.summary() for strategy, window in sorted(self.capture_by_strategy.items())}
        for phase, window in sorted(self.phases.items()):
            phases.setdefault(phase, window.summary())
        vendor, renderer = self.pool.gl_identity()
        return {"window": self.window, "unit": "ms", "phases": phases,
                "gl": {"vendor": vendor, "renderer": renderer},
                "queue": {"depth": self.pool.queue_depth, "capacity": self.pool.settings.queue_size},
                "workers": [slot.describe() for slot in self.pool.slots]}
