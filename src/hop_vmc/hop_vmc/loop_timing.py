"""Timing of the control loop as the node that closes it sees it. Pure Python and numpy.

The simulator (or the driver) notes the wall time at which it publishes each joint state and the
time at which the first command answering that state (matched by the stamp the command carries)
arrives. From these: the loop latency per cycle, the cycles whose command came later than the
next cycle (deadline misses, a command that never came counts too), and the period jitter of the
publishing loop. Used by `make bench` through the nodes' `bench.timing_file` parameter.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import numpy as np

#: a command answers one of the last few states; older stamps are forgotten (a bounded index)
ANSWERABLE_STATES = 64


class LoopTiming:
    """Bounded record of (stamp, publish time, first command time), monotonic ns."""

    def __init__(self, capacity: int = 500 * 600) -> None:
        self._stamps = np.zeros(capacity, dtype=np.int64)
        self._published = np.zeros(capacity, dtype=np.int64)
        self._answered = np.full(capacity, -1, dtype=np.int64)
        self._index: dict[int, int] = {}
        self._n = 0

    def published(self, stamp_ns: int) -> None:
        if self._n >= self._stamps.size or stamp_ns in self._index:
            return
        i = self._n
        self._stamps[i], self._published[i] = stamp_ns, time.monotonic_ns()
        self._index[stamp_ns] = i
        self._n += 1
        if len(self._index) > ANSWERABLE_STATES:
            self._index.pop(int(self._stamps[i - ANSWERABLE_STATES]), None)

    def answered(self, stamp_ns: int | None) -> None:
        if stamp_ns is None:
            return
        i = self._index.get(stamp_ns)
        if i is not None and self._answered[i] < 0:
            self._answered[i] = time.monotonic_ns()

    def save(self, path: Path | str) -> None:
        n = self._n
        np.savez(path, stamp_ns=self._stamps[:n], published_ns=self._published[:n], answered_ns=self._answered[:n])


def loop_stats(data: Any, period_s: float, start_ns: int | None = None, end_ns: int | None = None) -> dict[str, float]:
    """p50/p99/max latency [ms], deadline misses [%] and period p50/p99/max [ms] over the cycles
    published in [start_ns, end_ns] (monotonic ns); a cycle without a command is a miss."""
    pub = np.asarray(data["published_ns"])
    ans = np.asarray(data["answered_ns"])
    sel = np.ones(pub.size, dtype=bool)
    if start_ns is not None:
        sel &= pub >= start_ns
    if end_ns is not None:
        sel &= pub <= end_ns
    pub, ans = pub[sel], ans[sel]
    if pub.size < 3:
        raise ValueError(f"only {pub.size} cycles in the window")
    got = ans >= 0
    latency_ms = (ans[got] - pub[got]) * 1e-6
    late = ~got | ((ans - pub) * 1e-9 > period_s)
    period_ms = np.diff(pub) * 1e-6
    return {
        "cycles": float(pub.size),
        "latency_p50_ms": float(np.percentile(latency_ms, 50)) if latency_ms.size else float("nan"),
        "latency_p99_ms": float(np.percentile(latency_ms, 99)) if latency_ms.size else float("nan"),
        "latency_max_ms": float(latency_ms.max()) if latency_ms.size else float("nan"),
        "deadline_miss_pct": float(100.0 * late[:-1].mean()),   # the last cycle has no "next" yet
        "unanswered_pct": float(100.0 * (~got[:-1]).mean()),
        "period_p50_ms": float(np.percentile(period_ms, 50)),
        "period_p99_ms": float(np.percentile(period_ms, 99)),
        "period_max_ms": float(period_ms.max()),
        "rate_hz": float((pub.size - 1) / ((pub[-1] - pub[0]) * 1e-9)),
    }
