"""Checking of incoming wheel commands (ROS-free): what the simulator does with bad input.

A command is rejected when it does not have exactly three values or any value is NaN or
infinite; otherwise values past the bound are clipped. Both are counted.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

REJECT_REASONS = ('wrong_length', 'non_finite')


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

    def check(self, values: np.ndarray) -> tuple[np.ndarray | None, str | None]:
        """Return ``(command, None)`` for a usable command (clipped to the bound) or
        ``(None, reason)`` for a rejected one."""
        values = np.asarray(values, dtype=np.float64).ravel()
        if values.shape[0] != self.size:
            reason = 'wrong_length'
        elif not np.isfinite(values).all():
            reason = 'non_finite'
        else:
            self.accepted += 1
            if np.any(np.abs(values) > self.bound):
                self.clipped += 1
                values = np.clip(values, -self.bound, self.bound)
            return values, None
        self.rejected[reason] += 1
        return None, reason

    def counts(self) -> dict[str, int]:
        return {'accepted': self.accepted, 'clipped': self.clipped,
                'rejected': self.rejected_total,
                **{f'rejected_{k}': v for k, v in self.rejected.items()}}
