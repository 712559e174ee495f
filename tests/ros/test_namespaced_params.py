"""The shipped parameter files apply under a namespace: rcl matches a section key against
the node's fully qualified name, so a bare ``sim_node:`` reaches only ``/sim_node``; the
shipped files key their sections ``/**/NAME``. Each file, with one value changed, is
loaded by rcl (``--params-file``) into its node started under ``/robot1`` and at the root,
and the value must arrive in both."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml
from ament_index_python.packages import get_package_share_directory

from omni_ddpg_agent.ros.agent_node import AgentNode
from omni_sim.reference_node import ReferenceNode
from omni_sim.sim_node import SimNode

CASES = [(SimNode, 'omni_sim', 'sim.yaml', 'cmd_timeout', 0.35),
         (ReferenceNode, 'omni_sim', 'reference.yaml', 'circle_radius', 0.75),
         (AgentNode, 'omni_ddpg_agent', 'agent.yaml', 'stale_timeout', 0.45)]


@pytest.mark.parametrize('namespace', ['robot1', '', 'fleet/robot2'])
@pytest.mark.parametrize('node_cls, pkg, name, key, value', CASES,
                         ids=[c[2] for c in CASES])
def test_a_shipped_parameter_file_applies_under_any_namespace(
        ros_context, tmp_path, namespace, node_cls, pkg, name, key, value):
    shipped = Path(get_package_share_directory(pkg)) / 'config' / name
    data = yaml.safe_load(shipped.read_text())
    (section,) = data  # one section per file
    assert section.startswith('/**/'), section
    assert data[section]['ros__parameters'][key] != value
    data[section]['ros__parameters'][key] = value
    edited = tmp_path / name
    edited.write_text(yaml.safe_dump(data))
    node = node_cls(context=ros_context, namespace=namespace,
                    cli_args=['--ros-args', '--params-file', str(edited)])
    try:
        assert node.get_fully_qualified_name() == \
            f"/{namespace + '/' if namespace else ''}{section[4:]}"
        assert node.get_parameter(key).value == value
    finally:
        node.destroy_node()


def test_a_typo_in_a_nodes_own_section_is_refused_under_a_namespace(ros_context, tmp_path):
    """``/**/sim_node`` is sim_node's own section (not one shared by every node, whose
    unknown keys each node ignores): a misspelt key in it is refused."""
    bad = tmp_path / 'bad.yaml'
    bad.write_text('/**/sim_node:\n  ros__parameters:\n    cmd_timout: 0.3\n')
    with pytest.raises(Exception, match='cmd_timout'):
        SimNode(context=ros_context, namespace='robot1',
                cli_args=['--ros-args', '--params-file', str(bad)])
