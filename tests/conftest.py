"""Shared fixtures: every test session talks DDS on loopback only, on a domain of its own,
and node tests get a fresh `Runner` each (its own rclpy context and executor)."""

from __future__ import annotations

import os
import random

os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
os.environ.setdefault('ROS_DOMAIN_ID', str(random.Random(os.getpid()).randrange(1, 100)))

import pytest  # noqa: E402

from omni_ddpg_agent.runner import Runner  # noqa: E402


@pytest.fixture
def runner():
    """A Runner without a set-up: add nodes (``runner.add``, ``runner.add_setup``); every
    node it spins is destroyed after the test, then its executor and context."""
    with Runner() as r:
        yield r


@pytest.fixture
def sim_side():
    """A second Runner, on a context of its own (for a node that dies and comes back)."""
    with Runner() as r:
        yield r


@pytest.fixture
def ros_context(runner):
    """The runner's rclpy context, shut down after the test."""
    return runner.context


@pytest.fixture
def executor(runner):
    """The runner's executor: nodes added to it are destroyed after the test."""
    return runner.executor
