"""omni-sysid on real bags: the simulated excitation written with the project's bag writer
(the messages sim_node publishes, at the log times they would arrive), fitted by
``omni-sysid BAG``; its files, the plant file it writes, and its errors."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from rclpy.serialization import serialize_message

from omni_ddpg_agent.cli import sysid as cli
from omni_msgs_util import bag
from omni_msgs_util import conversions as conv
from omni_sim.realistic.effects import draw_plant, read_plant_file
from omni_sim.sysid.excitation import excitation
from omni_sim.sysid.simulate import simulate

NS = 1_000_000_000
JOINTS = ['wheel_1_joint', 'wheel_2_joint', 'wheel_3_joint']


def write_bag(path: Path, data, skip: tuple[str, ...] = (), namespace: str = '') -> Path:
    """A bag of ``data`` (`SysidData`) as sim_node and a commanding node publish it: per
    tick /odom, /imu and /joint_states at the tick's stamp, the /wheel_cmd answering it just
    after, each /pose_fix 60 ms after it was true; topics in ``skip`` left out."""
    w = bag.BagWriter(path)
    types = {'/joint_states': 'sensor_msgs/msg/JointState', '/odom': 'nav_msgs/msg/Odometry',
             '/imu': 'sensor_msgs/msg/Imu', '/wheel_cmd': 'std_msgs/msg/Float64MultiArray',
             '/pose_fix': 'geometry_msgs/msg/PoseWithCovarianceStamped'}
    for name, type_name in types.items():
        if name not in skip:
            w.add_topic(namespace + name, type_name)
    rows = []
    for i, t in enumerate(data.t):
        ns = int(round(t * NS))
        rows.append((ns, '/odom', conv.odometry(ns, [0.0] * 6)))
        rows.append((ns + 1, '/imu', conv.imu(ns, data.gyro[i], 1e-6, [0.0, 0.0], 1e-6)))
        rows.append((ns + 2, '/joint_states', conv.joint_state(
            ns, JOINTS, data.wheel_angle[i], [0.0] * 3, data.effort[i])))
    for t, c in zip(data.cmd_t, data.cmd):
        rows.append((int(round(t * NS)) + 1000, '/wheel_cmd', conv.wheel_command(c)))
    for t, p in zip(data.fix_t, data.fix_pose):
        ns = int(round(t * NS))
        rows.append((ns + 60_000_000, '/pose_fix', conv.pose_with_covariance(ns, p, [1e-4] * 3)))
    for log, name, msg in sorted(rows, key=lambda r: r[0]):
        if name not in skip:
            w.write(namespace + name, bytes(serialize_message(msg)), log)
    w.close()
    return path


@pytest.fixture(scope='module')
def record():
    plant = draw_plant(900003, 'plausible')
    sim = simulate(plant, excitation(900003, 'voltage', params=plant.nominal))
    return plant, sim.data


def test_omni_sysid_fits_a_bag_and_writes_a_plant_file_that_loads(tmp_path, record, capsys):
    plant, data = record
    path = write_bag(tmp_path / 'excitation.mcap', data)
    out = tmp_path / 'fit'
    assert cli.main([str(path), '--out', str(out), '--base', 'plausible']) == 0
    assert sorted(p.name for p in out.iterdir()) == ['plant.yaml', 'residuals.png',
                                                      'sysid.json']
    report = json.loads((out / 'sysid.json').read_text())
    assert report['latency_periods'] == plant.realism.latency
    for name, true in zip(('a1', 'a2', 'a3', 'b1', 'b2'), plant.robot.coefficients()):
        assert report['estimates'][name]['value'] == pytest.approx(true, rel=0.05), name
    pe = report['prediction_error_1s']
    assert pe['identified']['position_rms_m'] < pe['nominal']['position_rms_m']
    text = (out / 'plant.yaml').read_text()
    assert text.startswith(f'# omni-sysid fit of {path}')
    fitted = read_plant_file(out / 'plant.yaml')
    assert fitted.base == 'plausible' and fitted.realism.latency == plant.realism.latency
    assert fitted.robot.b1 == pytest.approx(plant.robot.b1, rel=0.05)
    assert (out / 'residuals.png').read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'
    printed = capsys.readouterr().out
    assert 'a2' in printed and 'latency' in printed and '1 s open-loop' in printed


def test_a_namespaced_bag_reads_back_what_was_written(tmp_path, record):
    """The reader's arrays are the record's: stamps, angles, efforts, the commands at the
    stamps of the odometry they answer, the fixes at the stamps they were true, the gyro."""
    _, data = record
    path = write_bag(tmp_path / 'ns.mcap', data, namespace='/robot1')
    got = cli.read_sysid_bag(path, '/robot1')
    for name in ('t', 'cmd_t', 'fix_t', 'imu_t'):
        assert np.allclose(getattr(got, name), getattr(data, name), atol=1e-9), name
    for name in ('wheel_angle', 'effort', 'cmd', 'fix_pose', 'gyro'):
        assert np.allclose(getattr(got, name), getattr(data, name), atol=1e-12), name
    with pytest.raises(cli.SysidError, match='no messages on /joint_states'):
        cli.read_sysid_bag(path)  # without the namespace: none of the topics


def test_a_bag_without_joint_states_is_refused_naming_it(tmp_path, record, capsys):
    _, data = record
    path = write_bag(tmp_path / 'nojoints.mcap', data, skip=('/joint_states',))
    out = tmp_path / 'fit'
    assert cli.main([str(path), '--out', str(out)]) == 2
    err = capsys.readouterr().err
    assert '/joint_states' in err and 'no messages on' in err
    assert not out.exists()


def test_missing_bag_and_bad_arguments_exit_2(tmp_path, capsys):
    assert cli.main([str(tmp_path / 'nothing.mcap'), '--out', str(tmp_path / 'o')]) == 2
    assert 'no such file' in capsys.readouterr().err
    assert not (tmp_path / 'o').exists()
    with pytest.raises(SystemExit) as e:
        cli.main([str(tmp_path), '--base', 'heavy'])
    assert e.value.code == 2


def test_a_bag_without_excitation_is_refused_naming_what_is_missing(tmp_path, record, capsys):
    _, data = record
    still = type(data)(**{**data.__dict__, 'cmd': np.zeros_like(data.cmd),
                          'effort': np.zeros_like(data.effort)})
    path = write_bag(tmp_path / 'still.mcap', still)
    out = tmp_path / 'fit'
    assert cli.main([str(path), '--out', str(out)]) == 2
    assert 'hardly change' in capsys.readouterr().err
    assert not out.exists()


@pytest.mark.slow
def test_omni_sysid_record_runs_the_excitation_through_the_nodes(tmp_path):
    """``omni-sysid record``: sim_node in lockstep, the excitation node and the recorder;
    the bag it writes is fitted (a short excitation: the latency exact, b1 within 5 %)."""
    out = tmp_path / 'bag.mcap'
    assert cli.main(['record', '--plant-seed', '900002', '--plant-base', 'plausible',
                     '--duration', '40', '--out', str(out)]) == 0
    counts = {t['name']: t['count'] for t in bag.bag_summary(out)['topics']}
    for name in ('/joint_states', '/wheel_cmd', '/odom', '/pose_fix', '/imu'):
        assert counts.get(name, 0) > 0, (name, counts)
    assert counts['/wheel_cmd'] >= 2000
    assert cli.main([str(out), '--out', str(tmp_path / 'fit'), '--base', 'plausible']) == 0
    report = json.loads((tmp_path / 'fit' / 'sysid.json').read_text())
    plant = draw_plant(900002, 'plausible')
    assert report['latency_periods'] == plant.realism.latency
    assert report['estimates']['b1']['value'] == pytest.approx(plant.robot.b1, rel=0.05)
    assert cli.main(['record', '--out', str(out)]) == 2  # it exists: nothing overwritten


@pytest.mark.slow  # two fits, about 10 s
def test_a_ros2_bag_record_folder_gives_the_same_fit(tmp_path, record):
    # the same messages in the folder form `ros2 bag record` writes (metadata.yaml and an
    # MCAP file, by the rosbags package's independent writer): the same estimates
    from rosbags.rosbag2 import Writer
    from rosbags.rosbag2.writer import StoragePlugin
    from rosbags.typesys import Stores, get_typestore

    _, data = record
    ours = write_bag(tmp_path / 'excitation.mcap', data)
    folder = tmp_path / 'rosbag2_excitation'
    store = get_typestore(Stores.ROS2_JAZZY)
    msgs = list(bag.read_messages(ours))
    with Writer(folder, version=9, storage_plugin=StoragePlugin.MCAP) as w:
        conns = {}
        for m in msgs:
            if m.topic not in conns:
                conns[m.topic] = w.add_connection(m.topic, m.type, typestore=store)
            w.write(conns[m.topic], m.log_time_ns, m.data)
    assert (folder / 'metadata.yaml').is_file()
    fits = []
    for src, out in ((ours, tmp_path / 'a'), (folder, tmp_path / 'b')):
        assert cli.main([str(src), '--out', str(out), '--base', 'plausible']) == 0
        fits.append(json.loads((out / 'sysid.json').read_text()))
    assert fits[0]['latency_periods'] == fits[1]['latency_periods']
    for name, est in fits[0]['estimates'].items():
        assert fits[1]['estimates'][name]['value'] == pytest.approx(est['value'], rel=1e-9,
                                                                    abs=1e-12), name


@pytest.mark.slow  # about 14 s; make test keeps the fit and the plant file that loads
def test_a_bag_to_a_fine_tuned_policy_is_one_command_chain(tmp_path, record):
    """The path a user takes with a robot (docs/sysid.md, "From a bag to a fine-tuned
    policy"): omni-sysid fits the bag, omni-train --init-actor fine-tunes an actor on the
    plant file it wrote (the actor's own settings, the plant replaced), and omni-eval runs
    the result on that plant."""
    from train_helpers import tiny

    from omni_ddpg_agent.actors.torch_actor import ActorPolicy
    from omni_ddpg_agent.cli import evaluate as eval_cli
    from omni_ddpg_agent.cli import train as train_cli
    from omni_ddpg_agent.training.trainer import Trainer

    _, data = record
    bag_path = write_bag(tmp_path / 'excitation.mcap', data)
    assert cli.main([str(bag_path), '--out', str(tmp_path / 'fit'), '--base', 'plausible']) == 0
    plant_file = tmp_path / 'fit' / 'plant.yaml'
    # the actor a user starts from: trained elsewhere (here a tiny one, on a plant family)
    Trainer(tiny(task='random', plant_family='plausible', residual='pid', residual_scale=0.05,
                 envs=2, steps=400, learning_starts=200, eval_every=400, episode_length=2.0),
            tmp_path / 'start').run()
    start = tmp_path / 'start' / 'actor.pt'
    assert train_cli.main(['--init-actor', str(start), '--plant-file', str(plant_file),
                           '--steps', '400', '--actor-warmup', '50', '--eval-every', '200',
                           '--out', str(tmp_path / 'tuned')]) == 0
    settings = json.loads((tmp_path / 'tuned' / 'settings.json').read_text())
    assert settings['plant_file'] == str(plant_file) and not settings.get('plant_family')
    assert settings['residual'] == 'pid' and settings['hidden'] == [16, 16]  # the actor's own
    tuned = ActorPolicy(tmp_path / 'tuned' / 'actor.pt')
    assert tuned.obs_size == ActorPolicy(start).obs_size
    assert eval_cli.main(['--policy', str(tmp_path / 'tuned' / 'actor.pt'), '--task', 'circle',
                          '--plant', 'realistic', '--plant-file', str(plant_file),
                          '--json']) == 0
