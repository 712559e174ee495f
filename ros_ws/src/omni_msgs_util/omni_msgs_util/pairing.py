"""Pairing of two message streams by equal stamps (ROS-free): odometry with reference.

Only messages with exactly the same stamp (integer nanoseconds) are paired, so a
consumer never combines an odometry with a reference of another time. Unpaired
messages older than the newest pair are dropped; at most ``max_pending`` are kept per
stream.
"""

from __future__ import annotations

from collections import OrderedDict
from typing import Any


class StampPairer:
    """Collects ``first`` and ``second`` items by stamp and hands out complete pairs."""

    def __init__(self, max_pending: int = 64) -> None:
        if max_pending < 1:
            raise ValueError('max_pending must be >= 1')
        self.max_pending = max_pending
        self._pending: tuple[OrderedDict[int, Any], OrderedDict[int, Any]] = (
            OrderedDict(), OrderedDict())
        self.last_paired_ns: int | None = None
        self.dropped = 0

    def add_first(self, stamp_ns: int, item: Any) -> tuple[int, Any, Any] | None:
        return self._add(0, stamp_ns, item)

    def add_second(self, stamp_ns: int, item: Any) -> tuple[int, Any, Any] | None:
        return self._add(1, stamp_ns, item)

    def _add(self, side: int, stamp_ns: int, item: Any) -> tuple[int, Any, Any] | None:
        mine, other = self._pending[side], self._pending[1 - side]
        if stamp_ns in other:
            partner = other.pop(stamp_ns)
            self._forget_older(stamp_ns)
            self.last_paired_ns = stamp_ns
            return (stamp_ns, item, partner) if side == 0 else (stamp_ns, partner, item)
        mine[stamp_ns] = item  # a later message of the same stamp replaces the earlier
        while len(mine) > self.max_pending:
            mine.popitem(last=False)
            self.dropped += 1
        return None

    def _forget_older(self, stamp_ns: int) -> None:
        for pending in self._pending:
            for s in [s for s in pending if s < stamp_ns]:
                del pending[s]
                self.dropped += 1

    def clear(self) -> None:
        for pending in self._pending:
            pending.clear()
