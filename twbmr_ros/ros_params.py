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

"""
Declaring, reading and validating a node's ROS parameters from one table of specs.

Each node lists its parameters as core `Setting` specs (name, default, unit, rule,
description, read-only flag).  `ParameterTable` declares them all with descriptors, reads the
values, and validates proposed run-time changes as a whole with the node's own ``build``
function (which raises a core `ParameterError` naming the parameter and the rule).
"""

from typing import Callable, Sequence

from rcl_interfaces.msg import FloatingPointRange, ParameterDescriptor, SetParametersResult
from rclpy.exceptions import (InvalidParameterTypeException, InvalidParameterValueException,
                              ParameterException)
from rclpy.parameter import Parameter

from .core.params import ParameterError, Setting


def descriptor(spec: Setting) -> ParameterDescriptor:
    """Return the ParameterDescriptor of a setting: description with unit and rule, range."""
    text = spec.description
    if spec.unit:
        text += f' [{spec.unit}]'
    if spec.rule:
        text += f'; {spec.rule}'
    if spec.read_only:
        text += '; read-only at run time'
    desc = ParameterDescriptor(description=text, read_only=spec.read_only)
    if spec.rule:
        desc.additional_constraints = spec.rule
    if spec.float_range is not None:
        desc.floating_point_range = [FloatingPointRange(
            from_value=float(spec.float_range[0]), to_value=float(spec.float_range[1]),
            step=0.0)]
    return desc


class StartupParameterError(ParameterError):
    """A parameter given at start-up has the wrong type or value."""


class ParameterTable:
    """
    The parameters a node owns, declared from specs and validated together.

    Parameters
    ----------
    node : rclpy.node.Node
        The node to declare on.
    specs : sequence of Setting
        Every parameter the node owns.
    build : callable
        ``build(values: dict) -> config``; raises `ParameterError` for invalid values.
    apply : callable
        ``apply(config)``, called after an accepted run-time change.

    """

    def __init__(self, node, specs: Sequence[Setting], build: Callable,
                 apply: Callable):
        self._node = node
        self._specs = {spec.name: spec for spec in specs}
        self._build = build
        self._apply = apply
        for spec in specs:
            try:
                node.declare_parameter(spec.name, spec.default, descriptor(spec))
            except InvalidParameterTypeException as err:
                kind = type(spec.default).__name__
                if isinstance(spec.default, float):
                    kind = 'a floating-point number (write 1.0, not 1)'
                elif isinstance(spec.default, list):
                    kind = 'a list of floating-point numbers (write [1.0, 2.0], not [1, 2])'
                raise StartupParameterError(
                    f'parameter {spec.name} must be {kind}: {err}') from None
            except (InvalidParameterValueException, ParameterException) as err:
                raise StartupParameterError(f'parameter {spec.name}: {err}') from None
        self.config = build(self.values())
        node.add_on_set_parameters_callback(self._on_set)
        node.add_post_set_parameters_callback(self._post_set)

    def values(self) -> dict:
        """Return the current values of the owned parameters, by name."""
        return {name: _plain(self._node.get_parameter(name).value) for name in self._specs}

    def _on_set(self, parameters):
        proposed = self.values()
        owned = False
        for param in parameters:
            if param.name not in self._specs:
                continue            # not ours (use_sim_time, another table): not our call
            owned = True
            if param.type_ == Parameter.Type.NOT_SET:
                return SetParametersResult(successful=False,
                                           reason=f'{param.name} cannot be undeclared')
            proposed[param.name] = _plain(param.value)
        if not owned:
            return SetParametersResult(successful=True)
        try:
            self._build(proposed)
        except ParameterError as err:
            return SetParametersResult(successful=False, reason=str(err))
        return SetParametersResult(successful=True)

    def _post_set(self, parameters):
        if any(p.name in self._specs for p in parameters):
            self.config = self._build(self.values())
            self._apply(self.config)


def _plain(value):
    """Parameter values as plain Python values (arrays of doubles become lists)."""
    if isinstance(value, (list, tuple)) or hasattr(value, 'tolist'):
        return [float(v) if isinstance(v, float) else v for v in list(value)]
    return value
