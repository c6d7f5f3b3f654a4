# Copyright 2026 The twbmr_ros Authors
#
# Licensed under the Apache License, Version 2.0 (the "License");
# you may not use this file except in compliance with the License.
# You may obtain a copy of the License at
#
#     http://www.apache.org/licenses/LICENSE-2.0
#
# Unless required by applicable law or agreed to in writing, software
# distributed under the License is distributed on an "AS IS" BASIS,
# WITHOUT WARRANTIES OR CONDITIONS OF ANY KIND, either express or implied.
# See the License for the specific language governing permissions and
# limitations under the License.

"""package.xml declares what the code imports, so that rosdep installs it on a fresh machine."""

import ast
import os
import sys
import xml.etree.ElementTree as ET

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
# Python modules whose rosdep key is not the module's name.
ROSDEP_KEYS = {'numpy': 'python3-numpy', 'scipy': 'python3-scipy', 'yaml': 'python3-yaml',
               'matplotlib': 'python3-matplotlib', 'numba': 'python3-numba',
               'psutil': 'python3-psutil', 'tqdm': 'python3-tqdm', 'sympy': 'python3-sympy'}
# Imported only where present, with a clear message otherwise (documented in the README):
# rosbags has no rosdep key (pip install rosbags); gymnasium (twbmr_ros.gym, which the nodes
# never import) has no apt one on Ubuntu 24.04 (pip install gymnasium; see package.xml);
# distributed (sweep --workers/--scheduler only) has apt packages but no rosdep key we could
# confirm (see package.xml); mcap (a test's independent bag reader, which falls back to
# rosbags without it) has no rosdep key (pip install mcap; setup.py extra 'test'); viser and
# yourdfpy (the view page, twbmr_ros.view, which the nodes never import) and selenium (its
# browser tests) have no rosdep key (pip install twbmr_ros[view]; see package.xml).
OPTIONAL = {'rosbags', 'gymnasium', 'distributed', 'mcap', 'viser', 'yourdfpy', 'selenium'}


def imported_modules(directory):
    """Return the top-level modules imported anywhere under ``directory`` (absolute imports)."""
    modules = set()
    for folder, _, files in os.walk(directory):
        for name in files:
            if not name.endswith('.py'):
                continue
            with open(os.path.join(folder, name)) as handle:
                tree = ast.parse(handle.read())
            for node in ast.walk(tree):
                if isinstance(node, ast.Import):
                    modules.update(alias.name.split('.')[0] for alias in node.names)
                elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                    modules.add(node.module.split('.')[0])
    return modules


def dependencies(kind):
    """Return the keys of package.xml's ``kind`` tags (a ``depend`` is every kind)."""
    root = ET.parse(os.path.join(ROOT, 'package.xml')).getroot()
    return {element.text.strip() for tag in (kind, 'depend') for element in root.iter(tag)}


def test_every_import_of_the_package_is_an_exec_depend():
    third_party = {m for m in imported_modules(os.path.join(ROOT, 'twbmr_ros'))
                   if m not in sys.stdlib_module_names and m != 'twbmr_ros'}
    assert {'rclpy', 'numpy', 'tf2_msgs'} <= third_party      # the scan sees imports
    missing = {ROSDEP_KEYS.get(m, m) for m in third_party - OPTIONAL} - dependencies(
        'exec_depend')
    assert not missing, f'imported but not in package.xml: {sorted(missing)}'


def test_every_test_import_is_a_dependency():
    third_party = {m for m in imported_modules(os.path.join(ROOT, 'test'))
                   if m not in sys.stdlib_module_names}
    # twbmr_tables: the docs' tables (doc/_ext), which test_docs checks
    local = {'helpers', 'ros_harness', 'conftest', 'twbmr_ros', 'twbmr_tables'} | {
        name[:-3] for _, _, names in os.walk(os.path.join(ROOT, 'test')) for name in names
        if name.endswith('.py')}
    keys = {'pytest': 'python3-pytest', 'urdf_parser_py': 'urdfdom_py',
            'ament_copyright': 'ament_copyright', 'ament_flake8': 'ament_flake8',
            'ament_pep257': 'ament_pep257'}
    declared = dependencies('exec_depend') | dependencies('test_depend')
    missing = {keys.get(m, ROSDEP_KEYS.get(m, m)) for m in third_party - local - OPTIONAL}
    assert not missing - declared, f'imported by tests but not in package.xml: ' \
        f'{sorted(missing - declared)}'


def test_the_rviz_config_shows_the_simulator_s_frames_and_topics():
    import yaml
    from twbmr_ros.core.simulator.simulation import Frames
    with open(os.path.join(ROOT, 'config', 'twbmr.rviz')) as handle:
        config = yaml.safe_load(handle)['Visualization Manager']
    assert config['Global Options']['Fixed Frame'] == Frames().odom_frame
    displays = {}
    for display in config['Displays']:
        displays.setdefault(display['Class'], []).append(display)
    model, = displays['rviz_default_plugins/RobotModel']
    assert model['Description Source'] == 'Topic'
    assert model['Description Topic']['Value'] == '/robot_description'
    assert model['Description Topic']['Durability Policy'] == 'Transient Local'
    assert displays['rviz_default_plugins/TF'][0]['Enabled']
    topics = {d['Topic']['Value'] for d in displays['rviz_default_plugins/Odometry']}
    assert topics == {'/odom', '/wheel_odom'}
    with open(os.path.join(ROOT, 'setup.py')) as handle:
        assert 'config/*.rviz' in handle.read()
