"""The workspace as ROS tools see it: ament index, config files, colcon build."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import yaml
from ament_index_python.packages import get_package_share_directory
from helpers import params

from omni_ddpg_agent.agent_node import AgentNode
from omni_sim.reference_node import ReferenceNode
from omni_sim.sim_node import SimNode

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ('omni_sim', 'omni_ddpg_agent', 'omni_msgs_util')


@pytest.mark.parametrize('pkg', PACKAGES)
def test_packages_are_in_the_ament_index(pkg):
    share = Path(get_package_share_directory(pkg))
    assert (share / 'package.xml').is_file()


@pytest.mark.parametrize('node_cls, pkg, config', [
    (SimNode, 'omni_sim', 'sim.yaml'), (ReferenceNode, 'omni_sim', 'reference.yaml'),
    (AgentNode, 'omni_ddpg_agent', 'agent.yaml'),
])
def test_config_files_hold_every_parameter_with_the_node_defaults(ros_context, node_cls, pkg,
                                                                  config):
    path = Path(get_package_share_directory(pkg)) / 'config' / config
    node = node_cls(context=ros_context)
    values = yaml.safe_load(path.read_text())[node.get_name()]['ros__parameters']
    builtin = ('use_sim_time', 'start_type_description_service')
    declared = {name: p.value for name, p in node._parameters.items() if name not in builtin}
    assert set(values) == set(declared)
    for name, value in values.items():
        current = declared[name]
        if isinstance(current, (list, tuple)) or hasattr(current, 'tolist'):
            assert list(current) == list(value), name
        else:
            assert current == value, name
    node.destroy_node()
    # And the file loads as the node's parameters.
    node = node_cls(context=ros_context, parameter_overrides=params(**values))
    node.destroy_node()


def test_workspace_builds_with_colcon_and_runs_the_installed_executable(tmp_path):
    colcon = Path(sys.executable).with_name('colcon')
    ws = tmp_path / 'ws'
    shutil.copytree(ROOT / 'ros_ws' / 'src', ws / 'src',
                    ignore=shutil.ignore_patterns('__pycache__', '*.egg-info'))
    subprocess.run([str(colcon), 'build', '--symlink-install'], cwd=ws, check=True,
                   capture_output=True, timeout=300)
    for pkg in PACKAGES:
        assert (ws / 'install' / pkg / 'share' / 'ament_index' / 'resource_index' / 'packages'
                / pkg).is_file()
    exe = ws / 'install' / 'omni_sim' / 'lib' / 'omni_sim' / 'sim_node'
    assert os.access(exe, os.X_OK)  # where `ros2 run omni_sim sim_node` looks
    assert (ws / 'install' / 'omni_sim' / 'share' / 'omni_sim' / 'config' / 'sim.yaml').exists()
    script = (f'. {ws}/install/setup.bash && '
              f'export AMENT_PREFIX_PATH="$AMENT_PREFIX_PATH:{Path(sys.prefix)}" && '
              f'{exe} --ros-args -p rate_hz:=0.0')
    proc = subprocess.run(['bash', '-c', script], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2, proc.stderr
    assert "parameter 'rate_hz'" in proc.stderr
