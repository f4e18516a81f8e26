"""rotpend_ros.core never imports rclpy (it must run and be tested without ROS)."""
import ast
import subprocess
import sys

import pytest

from repo_paths import CORE, REPO


@pytest.mark.unit
def test_no_core_module_names_rclpy_or_ros_messages():
    offenders = []
    checked = 0
    for path in CORE.rglob('*.py'):
        checked += 1
        for node in ast.walk(ast.parse(path.read_text())):
            names = []
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.module:
                names = [node.module]
            offenders += [f'{path}: {n}' for n in names
                          if n.split('.')[0] in {'rclpy', 'std_msgs', 'sensor_msgs',
                                                 'diagnostic_msgs', 'rosgraph_msgs'}]
    assert offenders == []
    assert checked > 40  # the walk really found core's modules


@pytest.mark.process
def test_importing_every_core_module_loads_no_rclpy():
    modules = sorted('.'.join(p.relative_to(REPO).with_suffix('').parts)
                     for p in CORE.rglob('*.py'))
    code = ('import sys\n' + ''.join(f'import {m}\n' for m in modules)
            + "print(sorted(m for m in sys.modules if m.split('.')[0] == 'rclpy'))")
    out = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                         check=True, cwd=REPO)
    assert out.stdout.strip() == '[]', out.stdout


@pytest.mark.unit
def test_every_package_directory_is_installed_by_find_packages():
    """setup.py's find_packages only installs directories with an __init__.py: a module
    directory without one imports from the source tree but is missing after colcon build."""
    import pathlib
    root = pathlib.Path(__file__).resolve().parents[1] / 'rotpend_ros'
    missing = [str(d.relative_to(root.parent)) for d in [root, *root.rglob('*')]
               if d.is_dir() and d.name != '__pycache__' and any(d.glob('*.py'))
               and not (d / '__init__.py').exists()]
    assert missing == []
