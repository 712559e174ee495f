"""Checking of incoming wheel commands (ROS-free): what the simulator does with bad input.

A command is rejected when it does not have exactly three values or any value is NaN or
infinite; otherwise values past the bound are clipped, each to the bound, or (``scale``,
for the wheel speeds of a body twist) all three by the one factor that brings the largest
to the bound, so that the robot keeps the twist's direction and its rotation to
translation ratio. Both are counted. A node counts here
too the commands it refused before conversion (`CommandFilter.refuse`: over its size limit,
or not decodable).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

REJECT_REASONS = ('wrong_length', 'non_finite', 'oversize', 'malformed')


@dataclass
class CommandFilter:
    """Validates commands and keeps the counts.

    :param bound: largest accepted magnitude per wheel (rad/s, or u in voltage mode).
    :param size: number of values a command must have.
    """

    bound: float
    size: int = 3
    accepted: int = 0
    clipped: int = 0
    rejected: dict[str, int] = field(default_factory=lambda: dict.fromkeys(REJECT_REASONS, 0))

    @property
    def rejected_total(self) -> int:
        return sum(self.rejected.values())

    def check(self, values: Sequence[float],
              scale: bool = False) -> tuple[list[float] | None, str | None]:
        """Return ``(command, None)`` for a usable command (clipped to the bound, or with
        ``scale`` scaled to it as a whole) or ``(None, reason)`` for a rejected one. Plain
        Python on purpose: this runs once per message, on three numbers."""
        if len(values) != self.size:
            reason = 'wrong_length'
        elif not all(math.isfinite(v) for v in values):
            reason = 'non_finite'
        else:
            self.accepted += 1
            b = self.bound
            out = [float(v) for v in values]
            if any(v > b or v < -b for v in out):
                self.clipped += 1
                if scale:
                    peak = max(abs(v) for v in out)  # (v / peak first: no subnormal factor)
                    out = [min(max(v / peak * b, -b), b) for v in out]
                else:
                    out = [min(max(v, -b), b) for v in out]
            return out, None
        self.rejected[reason] += 1
        return None, reason

    def refuse(self, reason: str) -> None:
        """Count a command refused before `check` saw it (``'oversize'``, ``'malformed'``)."""
        if reason not in self.rejected:
            raise ValueError(f'unknown reason {reason!r}')
        self.rejected[reason] += 1

    def counts(self) -> dict[str, int]:
        return {'accepted': self.accepted, 'clipped': self.clipped,
                'rejected': self.rejected_total,
                **{f'rejected_{k}': v for k, v in self.rejected.items()}}
