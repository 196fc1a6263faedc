"""Schedules of the launcher: `0.5@0,0.3@8` = height 0.5 from t = 0 s, 0.3 from t = 8 s. Pure Python."""

from __future__ import annotations

import math


def parse_schedule(text: str) -> list[tuple[float, float]]:
    """[(t_s, value)] sorted by time; ValueError with the offending item otherwise."""
    items: list[tuple[float, float]] = []
    if not text.strip():
        return items
    for part in text.split(","):
        value, sep, at = part.strip().partition("@")
        if not sep:
            raise ValueError(f"schedule item {part!r} is not value@seconds")
        try:
            v, t = float(value), float(at)
        except ValueError as err:
            raise ValueError(f"schedule item {part!r} is not value@seconds") from err
        if not (math.isfinite(v) and math.isfinite(t) and t >= 0.0):
            raise ValueError(f"schedule item {part!r} needs finite numbers and a time >= 0")
        items.append((t, v))
    return sorted(items)


def format_schedule(items: list[tuple[float, float]]) -> str:
    return ",".join(f"{v:g}@{t:g}" for t, v in items)
