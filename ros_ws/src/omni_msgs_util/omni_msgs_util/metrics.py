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
        command), ``effort_max`` and the smoothness figures of `command_smoothness`
        (``command_tv_per_s``, ``command_hf_share``).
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
        out.update(command_smoothness(t, c, settle=settle))
    return out


def command_smoothness(t: np.ndarray, command: np.ndarray, settle: float = 5.0,
                       cutoff_hz: float = 5.0) -> dict[str, float]:
    """How smooth a command series is, after settling: a controller that chatters is not a
    good controller even when its tracking error is small.

    :param t: ``(K,)`` sample times, s, at a constant rate (the control rate, 50 Hz in the
        simulator; the median step is taken as the sampling period).
    :param command: ``(K, n)`` commands (wheel speeds in rad/s for the velocity drive, the
        drive inputs u for the voltage drive).
    :param settle: samples before ``t[0] + settle`` are left out, s (all are kept if none
        is after).
    :param cutoff_hz: the frequency above which command energy counts as chatter, Hz.
    :returns: ``command_tv_per_s``: total variation per second, the sum over the ``n``
        channels of ``sum_k |u[k+1] - u[k]|`` divided by the duration (rad/s^2 for wheel
        speeds; 0 for fewer than two samples); ``command_hf_share``: the share of the
        energy of the mean-removed series above ``cutoff_hz`` (FFT of each channel, energy
        summed over the channels; 0 for a constant series), in [0, 1].
    """
    t = np.asarray(t, dtype=float)
    c = np.asarray(command, dtype=float)
    if c.ndim == 1:
        c = c[:, None]
    if len(t) != len(c):
        raise ValueError(f'{len(t)} times for {len(c)} commands')
    if len(t) == 0:
        raise ValueError('no samples')
    after = t >= t[0] + settle
    if not after.any():
        after = np.ones_like(t, dtype=bool)
    t, c = t[after], c[after]
    if len(t) < 2 or t[-1] <= t[0]:
        return {'command_tv_per_s': 0.0, 'command_hf_share': 0.0}
    tv = float(np.abs(np.diff(c, axis=0)).sum() / (t[-1] - t[0]))
    dt = float(np.median(np.diff(t)))
    spectrum = np.abs(np.fft.rfft(c - c.mean(axis=0), axis=0)) ** 2
    freq = np.fft.rfftfreq(len(c), dt)
    total = float(spectrum.sum())
    share = float(spectrum[freq > cutoff_hz].sum() / total) if total > 0.0 else 0.0
    return {'command_tv_per_s': tv, 'command_hf_share': share}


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
