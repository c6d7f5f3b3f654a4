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

"""One name per setting (core/settings.py): a configuration field is named as its parameter."""

from dataclasses import fields

import pytest

from twbmr_ros.core.controller.supervisor import ControllerNodeConfig
from twbmr_ros.core.settings import specs
from twbmr_ros.core.simulator.simulation import SimulatorConfig


def groups(cls):
    """Yield every configuration class under ``cls`` (itself first), nested ones included."""
    yield cls
    for f in fields(cls):
        if 'nested' in f.metadata:
            yield from groups(f.metadata['class'])


@pytest.mark.parametrize('node', [ControllerNodeConfig, SimulatorConfig])
def test_each_field_is_its_parameter_s_name_after_one_prefix_per_group(node):
    # The field is the ROS parameter's name, or the name without the one prefix its group
    # gives all its parameters (robot.wheel_radius: RobotParams.wheel_radius), so a setting
    # is found by its parameter's name through every layer.
    checked = 0
    for group in set(groups(node)):
        own = [spec for spec in specs(group) if spec.field in
               {f.name for f in fields(group) if 'spec' in f.metadata}]
        prefixes = {spec.name[:-len(spec.field)] for spec in own if spec.name != spec.field}
        assert all(spec.name.endswith(spec.field) for spec in own), (
            group.__name__, [(spec.field, spec.name) for spec in own
                             if not spec.name.endswith(spec.field)])
        assert len(prefixes) <= 1, (group.__name__, prefixes)
        checked += len(own)
    assert checked == len(specs(node))
