"""Tracking metrics (ROS-free): one definition shared by evaluation, nodes and bag analysis.

It sits at the bottom of the package stack (omni_msgs_util, omni_sim, omni_ddpg_agent), so the
simulator's kinematics takes `wrap_angle` from here.
"""

from __future__ import annotations

import numpy as np


def wrap_angle(a: np.ndarray | float) -> np.ndarray | float:
    """Wrap angles (rad) to [-pi, pi)."""
    return (np.asarray(a) + np.pi) % (2.0 * np.pi) - np.pi


def tracking_metrics(t: np.ndarray, pose: np.ndarray, ref_pose: np.ndarray,
                     command: np.ndarray | None = None, settle: float = 5.0) -> dict[str, float]:
    """Errors of a run, from samples at times ``t`` (s).

    :param pose: ``(K, 3)`` actual x, y (m), phi (rad). :param ref_pose: ``(K, 3)``.
    :param command: optional ``(K, 3)`` wheel commands (rad/s) for the effort figures.
    :param settle: samples before ``t[0] + settle`` are left out of the RMSE, s.
    :returns: ``rmse_m`` (position RMSE after settling), ``max_error_m`` and
        ``heading_rmse_rad`` (after settling), ``final_error_m``, ``final_heading_error_rad``,
        ``samples``, ``duration_s`` and, with commands, ``effort_rms`` (RMS wheel
        command) and ``effort_max``.
    """
    t = np.asarray(t, dtype=float)
    pose, ref_pose = np.asarray(pose, dtype=float), np.asarray(ref_pose, dtype=float)
    if len(t) == 0:
        raise ValueError('no samples')
    err = np.hypot(ref_pose[:, 0] - pose[:, 0], ref_pose[:, 1] - pose[:, 1])
    eh = wrap_angle(ref_pose[:, 2] - pose[:, 2])
    after = t >= t[0] + settle
    if not after.any():
        after = np.ones_like(t, dtype=bool)
    out = {
        'rmse_m': float(np.sqrt(np.mean(err[after] ** 2))),
        'max_error_m': float(err[after].max()),
        'heading_rmse_rad': float(np.sqrt(np.mean(eh[after] ** 2))),
        'final_error_m': float(err[-1]),
        'final_heading_error_rad': float(abs(eh[-1])),
        'samples': int(len(t)),
        'duration_s': float(t[-1] - t[0]),
    }
    if command is not None and len(command):
        c = np.asarray(command, dtype=float)
        out['effort_rms'] = float(np.sqrt(np.mean(c**2)))
        out['effort_max'] = float(np.abs(c).max())
    return out


def format_table(rows: dict[str, dict[str, float]]) -> str:
    """A plain-text table: one row per run, columns as in `tracking_metrics`."""
    cols = [('rmse_m', 'RMSE [cm]', 100.0), ('max_error_m', 'max [cm]', 100.0),
            ('final_error_m', 'final [cm]', 100.0), ('heading_rmse_rad', 'heading [deg]',
                                                     180.0 / np.pi),
            ('effort_rms', 'effort RMS', 1.0)]
    name_w = max([len('run')] + [len(k) for k in rows])
    head = 'run'.ljust(name_w) + ''.join(f'  {h:>18}' for _, h, _ in cols)
    lines = [head, '-' * len(head)]
    for name, m in rows.items():
        cells = ''.join(f'  {m[k] * s:18.3f}' if k in m else f'  {"-":>18}' for k, _, s in cols)
        lines.append(name.ljust(name_w) + cells)
    return '\n'.join(lines)
