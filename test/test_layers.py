"""The package's layers point one way (read with ast, nothing executed): core is pure, nodes/
is the thin top that nothing imports, tools/ (a user's command-line tools) starts no test rig.
"""
import pytest

from repo_paths import REPO
from test_core_imports import import_graph

pytestmark = pytest.mark.unit

GRAPH = import_graph(REPO / 'rotpend_ros', REPO)


def _importers(target: str, among: str = 'rotpend_ros') -> list[str]:
    return sorted(f'{m} -> {t}' for m, targets in GRAPH.items() if m.startswith(among)
                  for t in targets if t == target or t.startswith(target + '.'))


def test_the_walk_sees_every_layer():
    packages = {m.split('.')[1] for m in GRAPH if m.count('.') >= 1}
    assert {'core', 'ros', 'nodes', 'tools', 'testing', 'benchmarks', 'campaigns',
            'envs'} <= packages
    assert _importers('rotpend_ros.ros', 'rotpend_ros.nodes'), 'the nodes use the ROS layer'


def test_nothing_outside_nodes_imports_nodes():
    outside = [line for line in _importers('rotpend_ros.nodes')
               if not line.startswith('rotpend_ros.nodes')]
    assert outside == []


def test_tools_import_no_harness_benchmark_or_campaign():
    bad = [line for layer in ('rotpend_ros.testing', 'rotpend_ros.benchmarks',
                              'rotpend_ros.campaigns')
           for line in _importers(layer, 'rotpend_ros.tools')]
    assert bad == []


def test_the_ros_layer_and_the_environments_import_no_harness():
    bad = [line for among in ('rotpend_ros.ros', 'rotpend_ros.envs', 'rotpend_ros.core')
           for layer in ('rotpend_ros.testing', 'rotpend_ros.benchmarks',
                         'rotpend_ros.campaigns', 'rotpend_ros.tools')
           for line in _importers(layer, among)]
    assert bad == []


def test_core_imports_nothing_of_the_package_outside_core():
    bad = [f'{m} -> {t}' for m, targets in GRAPH.items() if m.startswith('rotpend_ros.core')
           for t in targets if t.startswith('rotpend_ros.') and not t.startswith(
               'rotpend_ros.core')]
    assert bad == []
