"""Durations in words, for progress lines and summaries."""

from __future__ import annotations

__all__ = ["duration"]


def duration(seconds: float) -> str:
    """3 s, 2 min 05 s, 1 h 03 min."""
    s = int(round(seconds))
    if s < 60:
        return f"{s} s"
    if s < 3600:
        return f"{s // 60} min {s % 60:02d} s"
    return f"{s // 3600} h {s % 3600 // 60:02d} min"
