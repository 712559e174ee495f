"""Many robots side by side under namespaces: every node under ``__ns:=/robotN`` (topics,
the reset service and its client, the recorder's default topics follow the namespace;
``/clock`` and ``/diagnostics`` stay global), in one process (``robots:=4``) and in separate
processes, with no crosstalk, and each robot tracks its reference."""

from __future__ import annotations

import os
import subprocess
import sys
import time

import numpy as np
import pytest
from nav_msgs.msg import Odometry
from rclpy.node import Node
from rclpy.parameter import Parameter
from trajectory_msgs.msg import MultiDOFJointTrajectory

from omni_ddpg_agent.ros.runner import Runner
from omni_ddpg_agent.ros.setups import nodes
from omni_msgs_util import conversions as conv
from omni_msgs_util import topics
from omni_msgs_util.analysis import analyze
from omni_msgs_util.bag_dir import RecordedBag

ROBOTS = 4


def topic_names(bag) -> set[str]:
    with RecordedBag(bag) as recorded:
        return {t['name'] for t in recorded.summary()['topics']}


def test_set_up_of_several_robots():
    specs = nodes('run_policy', {'robots': '3', 'namespace': 'fleet', 'bag': 'x.mcap'})
    assert [s.key for s in specs] == ['recorder_node'] + [
        f'fleet/robot{i}/{exe}' for i in (1, 2, 3)
        for exe in ('sim_node', 'reference_node', 'agent_node')]
    recorded = specs[0].parameters['topics']
    assert '/fleet/robot3/odom' in recorded and recorded.count('/clock') == 1
    assert '/diagnostics' in recorded
    single = nodes('train', {'namespace': '/robot1/'})
    assert {s.namespace for s in single} == {'/robot1'}
    with pytest.raises(ValueError, match='lockstep'):
        nodes('run_policy', {'robots': '2', 'lockstep': 'true'})
    with pytest.raises(ValueError, match='namespace'):
        nodes('run_policy', {'namespace': '1robot'})
    with pytest.raises(ValueError, match='robots'):
        nodes('run_policy', {'robots': '0'})


@pytest.mark.slow  # about 20 s: two robots in one process are in make test (test_fleet)
def test_four_robots_in_one_process_track_without_crosstalk(tmp_path):
    bag = tmp_path / 'fleet.mcap'
    with Runner('run_policy', {'robots': str(ROBOTS), 'bag': str(bag)}) as r:
        # 12 s at 50 Hz, and more than 500 commands taken from each agent (on busy cores an
        # agent of the one process can miss a few pairs of the first 600)
        assert r.spin_until(lambda: all(
            r.node(f'robot{i}/sim_node').tick >= 600
            and r.node(f'robot{i}/agent_node').commands > 500
            and r.node(f'robot{i}/sim_node').filter.accepted > 500
            for i in range(1, ROBOTS + 1)), 90.0)
        sims = [r.node(f'robot{i}/sim_node') for i in range(1, ROBOTS + 1)]
        agents = [r.node(f'robot{i}/agent_node') for i in range(1, ROBOTS + 1)]
        graph = r.nodes[0]
        for i, (sim, agent) in enumerate(zip(sims, agents, strict=True), 1):
            ns = f'/robot{i}'
            assert sim.get_namespace() == ns
            # one simulator per odometry topic, one agent per command topic
            assert graph.count_publishers(f'{ns}/odom') == 1
            assert graph.count_publishers(f'{ns}/wheel_cmd') == 1
            # each agent hears its own robot only: no more odometries than its robot sent
            assert agent.odom_input.received <= sim.odom_published
            assert agent.commands > 500 and sim.filter.accepted > 500
        assert graph.count_publishers('/odom') == 0 and graph.count_publishers('/wheel_cmd') == 0
        assert graph.count_publishers(topics.DIAGNOSTICS) >= 2 * ROBOTS  # global, shared
    names = topic_names(bag)
    assert {f'/robot{i}/odom' for i in range(1, ROBOTS + 1)} <= names
    for i in range(1, ROBOTS + 1):  # each robot tracks its circle
        rmse = analyze(bag, settle=5.0, namespace=f'/robot{i}')['metrics']['rmse_m']
        assert rmse < 0.02, (i, rmse)


# --- separate processes --------------------------------------------------------------

class Tracks(Node):
    """Listens to every robot's odometry and reference and pairs them by stamp, keeping for
    each reference the episode it belongs to and its time in that episode."""

    SETTLE_S = 8.0  # PID's wind-up from the 1 m start decays over about 8 s (to ~2 cm)

    def __init__(self, context, spaces: list[str]) -> None:
        super().__init__('fleet_probe', context=context)
        self.odom = {ns: {} for ns in spaces}
        self.refs = {ns: {} for ns in spaces}
        for ns in spaces:
            self.create_subscription(Odometry, f'{ns}/odom', lambda m, ns=ns: self._odom(ns, m),
                                     topics.reliable(100))
            self.create_subscription(MultiDOFJointTrajectory, f'{ns}/reference',
                                     lambda m, ns=ns: self._ref(ns, m), topics.reliable(100))

    def _odom(self, ns: str, msg: Odometry) -> None:
        stamp, state = conv.odometry_state(msg)
        self.odom[ns][stamp] = state[:2]

    def _ref(self, ns: str, msg: MultiDOFJointTrajectory) -> None:
        ref = conv.reference_arrays(msg)
        self.refs[ns][ref.stamp_ns] = (ref.pose[:2], ref.stamp_ns - ref.time_from_start_ns,
                                       ref.time_from_start_ns / 1e9)

    def rmse(self, ns: str) -> tuple[float, float]:
        """RMSE (m) over the pairs of the latest episode after its first `SETTLE_S` s, and
        how many seconds of such pairs there are. Pairs from before the agent's reset of the
        simulator, or from the reset's own transient, never count: under load on 2 cores a
        robot's reset can come seconds after another's."""
        refs = self.refs[ns]
        if not refs:
            return float('inf'), 0.0
        episode = refs[max(refs)][1]
        stamps = sorted(s for s in set(self.odom[ns]) & set(refs)
                        if refs[s][1] == episode and refs[s][2] >= self.SETTLE_S)
        if not stamps:
            return float('inf'), 0.0
        err = [np.linalg.norm(self.odom[ns][s] - refs[s][0]) for s in stamps]
        return float(np.sqrt(np.mean(np.square(err)))), (stamps[-1] - stamps[0]) / 1e9


@pytest.mark.slow  # make test: four robots in one process
def test_four_robots_in_separate_processes_track_without_crosstalk(tmp_path):
    env = {**os.environ, 'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST'}
    spaces = [f'/robot{i}' for i in range(1, ROBOTS + 1)]
    procs = []

    def start(module: str, ns: str, *params: str) -> None:
        args = [sys.executable, '-m', module, '--ros-args', '-r', f'__ns:={ns}']
        for p in params:
            args += ['-p', p]
        procs.append(subprocess.Popen(args, env=env, stdout=subprocess.DEVNULL,
                                      stderr=subprocess.STDOUT))

    bag = tmp_path / 'robot1.mcap'
    try:
        with Runner(extra=[lambda ctx: Tracks(ctx, spaces)]) as r:
            start('omni_msgs_util.recorder_node', '/robot1', f'output:={bag}')
            for ns in spaces:
                start('omni_sim.sim_node', ns)
                start('omni_sim.reference_node', ns)
                # pid: torch in four more processes would only slow the start on 2 cores;
                # reset_on_start: the agent's reset client must find its own simulator
                start('omni_ddpg_agent.ros.agent_node', ns, 'policy:=pid', 'reset_on_start:=true')
            probe = r.node('fleet_probe')
            assert r.spin_until(lambda: all(probe.rmse(ns)[1] >= 6.0 for ns in spaces)
                                or any(p.poll() is not None for p in procs), 180.0), \
                {ns: probe.rmse(ns) for ns in spaces}
            assert all(p.poll() is None for p in procs), [p.returncode for p in procs]
            for ns in spaces:
                rmse, seconds = probe.rmse(ns)
                assert rmse < 0.05, (ns, rmse, seconds)  # about 2 cm, decaying
            graph = r.node('fleet_probe')
            for ns in spaces:
                assert graph.count_publishers(f'{ns}/odom') == 1
                assert graph.count_publishers(f'{ns}/wheel_cmd') == 1
                # its simulator (and robot1's recorder)
                assert graph.count_subscribers(f'{ns}/wheel_cmd') == (2 if ns == '/robot1' else 1)
            assert graph.count_publishers('/odom') == 0
            services = dict(graph.get_service_names_and_types())
            assert {f'{ns}/sim_node/reset' for ns in spaces} <= set(services)
    finally:
        for p in procs:
            p.terminate()
        deadline = time.monotonic() + 30
        for p in procs:
            try:
                p.wait(timeout=max(0.1, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                p.kill()
    assert all(p.returncode == 0 for p in procs), [p.returncode for p in procs]
    names = topic_names(bag)
    assert '/robot1/odom' in names and not any(n.startswith('/robot2') for n in names)


def test_each_robot_has_its_own_tf_frames_and_robot_state_publisher():
    specs = nodes('run_policy', {'robots': '2'})
    sims = [s for s in specs if s.executable == 'sim_node']
    assert [s.parameters['frame_prefix'] for s in sims] == ['robot1/', 'robot2/']
    assert 'frame_prefix' not in nodes('run_policy', {})[0].parameters
    from omni_ddpg_agent.ros.setups import launch_only
    extra = launch_only('run_policy', {'robots': '2', 'rviz': 'true', 'urdf': '<robot/>',
                                       'rviz_config': 'omni.rviz'})
    rsp = [s for s in extra if s.executable == 'robot_state_publisher']
    assert [(s.namespace, s.parameters['frame_prefix']) for s in rsp] == [
        ('/robot1', 'robot1/'), ('/robot2', 'robot2/')]
    assert all(s.parameters['robot_description'] == '<robot/>' for s in rsp)
    assert [s.executable for s in extra][-1] == 'rviz2'
    # a replay gets the robot: its description, and the wheels' TF on the bag's clock
    [replay_rsp] = launch_only('replay', {'bag': 'x', 'urdf': '<robot/>'})
    assert replay_rsp.executable == 'robot_state_publisher'
    assert replay_rsp.parameters == {'robot_description': '<robot/>', 'use_sim_time': True}


def test_sim_node_publishes_prefixed_tf_under_a_namespace(runner):
    from tf2_msgs.msg import TFMessage

    from omni_sim.sim_node import SimNode
    got: list = []
    sim = runner.add(SimNode(context=runner.context, namespace='/robot3',
                             parameter_overrides=[Parameter('frame_prefix', value='robot3/')]))
    listener = runner.add(Node('tf_listener', context=runner.context))
    listener.create_subscription(TFMessage, '/tf', got.append, topics.TF_QOS)
    odoms: list = []
    listener.create_subscription(Odometry, '/robot3/odom', odoms.append, topics.reliable(100))
    assert runner.spin_until(lambda: len(got) >= 5 and odoms, 5.0)
    t = got[-1].transforms[0]
    assert (t.header.frame_id, t.child_frame_id) == ('robot3/odom', 'robot3/base_link')
    assert (odoms[-1].header.frame_id, odoms[-1].child_frame_id) == ('robot3/odom',
                                                                     'robot3/base_link')
    assert sim.tf_pub.published >= 5
