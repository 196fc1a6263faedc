"""The loop-timing record behind `make bench`: latencies, deadline misses and period jitter."""

from __future__ import annotations

import numpy as np
import pytest

from hop_vmc.loop_timing import LoopTiming, loop_stats


def test_stats_of_a_known_schedule():
    period_ns = 2_000_000
    pub = np.arange(1000, dtype=np.int64) * period_ns
    lat = np.full(1000, 500_000, dtype=np.int64)
    lat[10] = 2_500_000          # later than the next cycle: a miss
    answered = pub + lat
    answered[20] = -1            # never answered: a miss
    stats = loop_stats({"published_ns": pub, "answered_ns": answered}, 0.002)
    assert stats["cycles"] == 1000
    assert stats["latency_p50_ms"] == pytest.approx(0.5)
    assert stats["latency_max_ms"] == pytest.approx(2.5)
    assert stats["deadline_miss_pct"] == pytest.approx(100 * 2 / 999)
    assert stats["unanswered_pct"] == pytest.approx(100 * 1 / 999)
    assert stats["period_p50_ms"] == pytest.approx(2.0) and stats["rate_hz"] == pytest.approx(500.0)
    window = loop_stats({"published_ns": pub, "answered_ns": answered}, 0.002, start_ns=pub[100], end_ns=pub[199])
    assert window["cycles"] == 100 and window["deadline_miss_pct"] == 0.0


def test_record_matches_commands_to_their_state(tmp_path):
    t = LoopTiming(capacity=100)
    for stamp in range(0, 10):
        t.published(stamp)
        t.answered(stamp)
        t.answered(stamp)       # a second command for the same state keeps the first time
    t.answered(999)              # a stamp never published is ignored
    t.answered(None)
    t.published(3)               # a state published again (the sim waiting at start) keeps its first time
    t.save(tmp_path / "t.npz")
    data = np.load(tmp_path / "t.npz")
    assert list(data["stamp_ns"]) == list(range(10))
    assert np.all(data["answered_ns"] >= data["published_ns"])
    with pytest.raises(ValueError):
        loop_stats({"published_ns": data["published_ns"][:2], "answered_ns": data["answered_ns"][:2]}, 0.002)
