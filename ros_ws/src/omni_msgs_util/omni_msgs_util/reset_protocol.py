"""The simulator's reset reply, written and read in one place (ROS-free).

sim_node's ``~/reset`` service (std_srvs/Trigger) starts a new episode and answers with
``success`` and, in ``message``, the stamp of the episode's start::

    episode_start_ns=<integer nanoseconds>

`reset_reply` writes that message (sim_node), `parse_reset_reply` reads it (agent_node,
which acts again only on odometry of that episode or later).
"""

from __future__ import annotations

KEY = 'episode_start_ns'


class ResetReplyError(ValueError):
    """A reset reply that failed or that does not say when the new episode starts."""


def reset_reply(episode_start_ns: int) -> str:
    """The reply's message for an episode that starts at ``episode_start_ns`` (ns)."""
    if isinstance(episode_start_ns, bool) or not isinstance(episode_start_ns, int) \
            or episode_start_ns < 0:
        raise ValueError(f'episode start must be an integer >= 0 ns, got {episode_start_ns!r}')
    return f'{KEY}={episode_start_ns}'


def parse_reset_reply(success: bool, message: str) -> int:
    """The episode start (ns) of a reset reply; raises `ResetReplyError` saying what is
    wrong when the reset failed or the message is not ``episode_start_ns=<integer>``."""
    if not success:
        raise ResetReplyError(f'the simulator refused the reset: {message!r}')
    key, sep, value = message.strip().partition('=')
    if not sep or key != KEY:
        raise ResetReplyError(f"reset reply {message!r} is not '{KEY}=<integer ns>'")
    try:
        stamp = int(value)
    except ValueError:
        raise ResetReplyError(
            f"reset reply {message!r}: '{value}' is not an integer number of ns") from None
    if stamp < 0:
        raise ResetReplyError(f'reset reply {message!r}: the episode start is negative')
    return stamp
