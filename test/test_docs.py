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

"""The README documents every parameter, executable and config file the package has."""

import os
import re

from twbmr_ros.core.control.supervisor import CONTROLLER_NODE_SETTINGS
from twbmr_ros.core.physics.simulation import SIMULATOR_SETTINGS

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def read(*parts):
    with open(os.path.join(ROOT, *parts)) as handle:
        return handle.read()


def test_every_parameter_is_in_the_readme_and_its_config_file():
    readme = read('README.md')
    for settings, config in ((SIMULATOR_SETTINGS, 'simulator.yaml'),
                             (CONTROLLER_NODE_SETTINGS, 'controller.yaml')):
        text = read('config', config) + read('config', 'robot.yaml')
        for setting in settings:
            assert f'`{setting.name}`' in readme, setting.name
            # A setting unset by default is there as a comment (YAML has no "unset", and an
            # empty list no type).
            comment = r'#\s*' if setting.default in (None, []) else ''
            assert re.search(rf'^\s+{comment}{re.escape(setting.name)}:', text, re.M), \
                (config, setting.name)


def test_every_executable_is_in_the_readme():
    readme = read('README.md')
    scripts = re.findall(r"'(\w+) = twbmr_ros\.", read('setup.py'))
    assert {'simulator', 'controller', 'drive'} <= set(scripts)
    for name in scripts:
        assert name in readme, name


OVERRIDE = '# override:'
"""Marks a value in a default config file that differs from its default, and says why."""


def test_the_default_config_files_show_the_defaults_or_a_marked_override():
    """
    robot.yaml, simulator.yaml and controller.yaml show each value the node would take anyway.

    A value there that is not its `Spec` default (or a ROS parameter of the node, such as
    use_sim_time) is a deliberate override, marked on its line with `OVERRIDE` and a reason.
    """
    from twbmr_ros.apps.params_file import read_parameters
    for settings, config in ((SIMULATOR_SETTINGS, 'simulator.yaml'),
                             (CONTROLLER_NODE_SETTINGS, 'controller.yaml'),
                             (SIMULATOR_SETTINGS, 'robot.yaml')):
        specs = {setting.name: setting for setting in settings}
        lines = read('config', config).splitlines()
        values = read_parameters(os.path.join(ROOT, 'config', config))
        assert values, config
        for name, value in values.items():
            line = next(line for line in lines if re.match(
                rf'^\s+({re.escape(name)}|{re.escape(name.split(".")[-1])}):', line))
            default = specs[name].default if name in specs else None
            if isinstance(default, tuple):
                default = list(default)
            same = name in specs and value == default and type(value) is type(default)
            assert same != (OVERRIDE in line), (
                f'{config}: {name}: {value!r} (default {default!r}) '
                + ('is marked as an override' if same else f'needs "{OVERRIDE} <why>"'))
