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
Declaring, reading and validating a node's ROS parameters from the core's `Spec` table.

Each node lists its parameters as core `Spec` objects (name, default, unit, rule,
description, read-only flag; `twbmr_ros.core.settings`).  `ParameterTable` declares them all
with descriptors (the rule's numeric bounds as a ``FloatingPointRange``/``IntegerRange``, so
tools that read ranges get them), reads the values, and validates a proposed run-time change
as a whole with the node's ``build`` function (which raises a core `ParameterError` naming
the parameter and the rule).  The configuration is built once per accepted change.

What a node was given and does not apply is said: a value of the wrong type at start is a
`StartupParameterError` naming the parameter, the value and the type it takes; a parameter
that no node of the package has is warned about once, with the closest known name, and kept
in the node's ``/diagnostics`` (`report_unknown`, `diagnostic`); ``use_sim_time`` is refused
at run time (`USE_SIM_TIME_FIXED`).
"""

import math
import sys
import time
from typing import Callable, Sequence

from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor,
                                ParameterType, SetParametersResult)
from rclpy.exceptions import (InvalidParameterTypeException, InvalidParameterValueException,
                              ParameterException, ParameterUninitializedException)
from rclpy.parameter import Parameter

from .node_main import LogThrottle
from ..core.config_files import (ConfigFileError, fits_kind, given_parameters, package_parameters,
                                 ROS_PARAMETERS, unknown_parameter_text, unknown_parameters)
from ..core.settings import ParameterError, Spec

_TYPES = {'bool': ParameterType.PARAMETER_BOOL, 'integer': ParameterType.PARAMETER_INTEGER,
          'double': ParameterType.PARAMETER_DOUBLE, 'string': ParameterType.PARAMETER_STRING,
          'double_array': ParameterType.PARAMETER_DOUBLE_ARRAY,
          'string_array': ParameterType.PARAMETER_STRING_ARRAY}
_KINDS = {'bool': 'true or false', 'integer': 'an integer (write 3, not 3.0)',
          'double': 'a floating-point number (write 1.0, not 1)',
          'string': 'a string',
          'double_array': 'a list of floating-point numbers (write [1.0, 2.0], not [1, 2])',
          'string_array': 'a list of strings'}
_GIVEN = {Parameter.Type.BOOL: 'a bool', Parameter.Type.INTEGER: 'an integer',
          Parameter.Type.DOUBLE: 'a floating-point number', Parameter.Type.STRING: 'a string',
          Parameter.Type.BYTE_ARRAY: 'a list of bytes',
          Parameter.Type.BOOL_ARRAY: 'a list of bools',
          Parameter.Type.INTEGER_ARRAY: 'a list of integers',
          Parameter.Type.DOUBLE_ARRAY: 'a list of floating-point numbers',
          Parameter.Type.STRING_ARRAY: 'a list of strings'}
USE_SIM_TIME_FIXED = (
    'use_sim_time cannot change at run time: the node chose its clock at start (its timers, '
    'the stamps it compares and its /clock subscription are made for it then); restart the '
    'node with -p use_sim_time:=true or false')
"""The reason a run-time change of ``use_sim_time`` is refused."""


def _bound(value: float) -> float:
    """Return a descriptor bound: infinite bounds become the largest finite double."""
    return math.copysign(sys.float_info.max, value) if math.isinf(value) else float(value)


def descriptor(spec: Spec) -> ParameterDescriptor:
    """Return the ParameterDescriptor of a spec: description with unit and rule, range."""
    text = spec.description
    if spec.unit:
        text += f' [{spec.unit}]'
    if spec.rule.text:
        text += f'; {spec.rule.text}'
    if spec.read_only:
        text += '; read-only at run time'
    desc = ParameterDescriptor(description=text, read_only=spec.read_only,
                               type=_TYPES[spec.kind])
    if spec.rule.text:
        desc.additional_constraints = spec.rule.text
    if spec.rule.low is not None or spec.rule.high is not None:
        low = -math.inf if spec.rule.low is None else spec.rule.low
        high = math.inf if spec.rule.high is None else spec.rule.high
        if spec.kind in ('double', 'double_array'):
            desc.floating_point_range = [FloatingPointRange(
                from_value=_bound(low), to_value=_bound(high), step=0.0)]
        elif spec.kind == 'integer':
            desc.integer_range = [IntegerRange(
                from_value=int(max(low, -2 ** 63)), to_value=int(min(high, 2 ** 63 - 1)),
                step=0)]
    return desc


class StartupParameterError(ParameterError):
    """A parameter given at start-up has the wrong type or value."""


class ParameterTable:
    """
    The parameters a node owns, declared from specs and validated together.

    What the command line (``sys.argv``) gives each parameter is checked against the
    parameter's type (`given_parameters`).

    Parameters
    ----------
    node : rclpy.node.Node
        The node to declare on.
    specs : sequence of Spec
        Every parameter the node owns.
    build : callable
        ``build(values: dict) -> config``; raises `ParameterError` for invalid values.
    apply : callable
        ``apply(config)``, called after an accepted run-time change.

    """

    def __init__(self, node, specs: Sequence[Spec], build: Callable, apply: Callable):
        self._node = node
        self._specs = {spec.name: spec for spec in specs}
        self._build = build
        self._apply = apply
        self._candidate = None      # (proposed values, config) validated by _on_set
        self.unknown = ()           # (name, warning) of `report_unknown`
        self._throttle = LogThrottle(node.get_logger())  # refusals of use_sim_time
        self._given = {}            # name: [(value, source)] of the command line
        try:
            for name, value, source in given_parameters(sys.argv,
                                                        node.get_fully_qualified_name()):
                self._given.setdefault(name, []).append((value, source))
        except ConfigFileError as err:
            raise StartupParameterError(str(err)) from None
        for name in ROS_PARAMETERS:         # rclpy's own, declared by then, of type bool
            self._check_given(name, 'bool')
        for spec in specs:
            self.declare(spec)
        self.config = build(self.values())
        node.add_on_set_parameters_callback(self._on_set)
        node.add_post_set_parameters_callback(self._post_set)

    def declare(self, spec: Spec):
        """Declare one parameter; a wrong type or value raises `StartupParameterError`."""
        # An empty list (or None) has no type of its own: declare the type, the value stays
        # unset.
        default = spec.default if spec.default not in ([], None) else Parameter.Type(
            _TYPES[spec.kind])
        try:
            self._node.declare_parameter(spec.name, default, descriptor(spec))
        except InvalidParameterTypeException:
            # Declare it without a type to read what was given, and say both.
            given = self._node.declare_parameter(
                spec.name, None, ParameterDescriptor(dynamic_typing=True))
            raise StartupParameterError(
                f'{spec.name} must be {_KINDS[spec.kind]}, got {_text(given.value)} '
                f'({_type_text(given.value)})') from None
        except InvalidParameterValueException as err:
            # Outside the descriptor's range: declare without the range to read the value,
            # and let the spec say what is wrong with it (e.g. "must be finite").
            plain = descriptor(spec)
            plain.floating_point_range, plain.integer_range = [], []
            value = self._node.declare_parameter(spec.name, default, plain).value
            try:
                spec.check(_plain(value))
            except ParameterError as reason:
                raise StartupParameterError(str(reason)) from None
            raise StartupParameterError(f'parameter {spec.name}: {err}') from None
        except ParameterException as err:
            raise StartupParameterError(f'parameter {spec.name}: {err}') from None
        self._check_given(spec.name, spec.kind)
        self._specs[spec.name] = spec

    def _check_given(self, name: str, kind: str):
        # rcl keeps one value per name: of two of different types it drops one in silence
        # (``-p max_speed:=fast`` with a file's max_speed: 2.5), so each is checked here.
        for value, source in self._given.get(name, ()):
            if not fits_kind(value, kind):
                raise StartupParameterError(
                    f'{name} must be {_KINDS[kind]}, got {_text(value)} ({_type_text(value)}) '
                    f'from {source}')

    def values(self) -> dict:
        """Return the current values of the owned parameters, by name (unset: default)."""
        values = {}
        for name, spec in self._specs.items():
            try:
                values[name] = _plain(self._node.get_parameter(name).value)
            except ParameterUninitializedException:
                values[name] = spec.default         # an empty list given as no value
        return values

    def rebuild(self):
        """Build the configuration again from the current values (after `declare`)."""
        self.config = self._build(self.values())
        return self.config

    def report_unknown(self, robots=None):
        """
        Warn once about each parameter given to the node that it does not have (not applied).

        Call once every parameter is declared.  A name in a ``--params-file`` may be another
        node's of the package (a ``/**`` file for both nodes); one given by ``-p`` must be
        the node's own.  ``robots``: the simulator's (see `unknown_parameters`).  The
        warnings are kept for `diagnostic`.
        """
        node, owner = self._node, self._node.get_name()
        # rclpy keeps the parameters given to the node (its files and -p) in this attribute
        # only: it has no public accessor for them.
        given = [key for key in node._parameter_overrides if not node.has_parameter(key)]
        by_hand = {key for key, values in self._given.items()
                   if any(source == '-p' for _, source in values)}
        declared = set(node.list_parameters([], 0).names)
        found = []
        for key in given:
            typed = key in by_hand          # given by -p: to this node, not to the others
            for unknown, closest in unknown_parameters(
                    [key], declared if typed else declared | package_parameters(),
                    (robots or ()) if typed else robots):
                found.append((unknown, unknown_parameter_text(
                    unknown, closest, owner if typed else '', robots)))
        for _, note in found:
            node.get_logger().warning(note)
        self.unknown = tuple(found)

    def diagnostic(self):
        """Return ``(level, message, values)`` of the parameters' diagnostic status."""
        names = [name for name, _ in self.unknown]
        if not names:
            return 'ok', 'every parameter given is applied', {'unknown_parameters': '0'}
        return ('warn', f'ignored {len(names)} unknown parameter{"s" * (len(names) > 1)}: '
                + ', '.join(names), {'unknown_parameters': str(len(names)),
                                     'unknown_parameter_names': ' '.join(names)})

    def _on_set(self, parameters):
        proposed = self.values()
        owned = False
        for param in parameters:
            if param.name == 'use_sim_time':
                self._throttle.log('warning', 'use_sim_time',
                                   f'refused a set_parameters call: {USE_SIM_TIME_FIXED}',
                                   time.monotonic())
                return SetParametersResult(successful=False, reason=USE_SIM_TIME_FIXED)
            if param.name not in self._specs:
                continue            # not ours (another table's): not our call
            owned = True
            if param.type_ == Parameter.Type.NOT_SET:
                return SetParametersResult(successful=False,
                                           reason=f'{param.name} cannot be undeclared')
            proposed[param.name] = _plain(param.value)
        if not owned:
            return SetParametersResult(successful=True)
        try:
            config = self._build(proposed)
        except ParameterError as err:
            return SetParametersResult(successful=False, reason=str(err))
        self._candidate = (proposed, config)
        return SetParametersResult(successful=True)

    def _post_set(self, parameters):
        if not any(p.name in self._specs for p in parameters):
            return
        values = self.values()
        if self._candidate is not None and self._candidate[0] == values:
            config = self._candidate[1]       # built and validated by _on_set
        else:
            config = self._build(values)
        self._candidate = None
        self.config = config
        self._apply(config)


def _type_text(value) -> str:
    """Return the ROS type of a parameter value in words ('a string')."""
    if value is None:
        return 'a string'                   # YAML's ~ or null, as rcl reads it
    try:
        return _GIVEN.get(Parameter.Type.from_parameter_value(value), 'untyped')
    except TypeError:
        return 'a list of mixed types'


def _text(value) -> str:
    """Return a parameter value as written in a file or after -p (strings quoted)."""
    if value is None:
        return '~'
    if isinstance(value, bool):
        return str(value).lower()
    if isinstance(value, (list, tuple)) or hasattr(value, 'tolist'):
        return '[' + ', '.join(_text(v) for v in list(value)) + ']'
    return repr(value) if isinstance(value, str) else str(value)


def _plain(value):
    """Parameter values as plain Python values (arrays of doubles become lists)."""
    if isinstance(value, (list, tuple)) or hasattr(value, 'tolist'):
        return [float(v) if isinstance(v, float) else v for v in list(value)]
    return value
