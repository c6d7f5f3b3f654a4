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
The parameter files read outside a node (`twbmr_ros.core.config_files`), as a user writes them.

A misspelled name is not applied: it is warned about once, with the closest known name, where
``sweep`` and ``gym`` read their ``params_files``; a file that is no parameter file is refused
naming it (the check the nodes make before rcl reads their ``--params-file``).
"""

import glob
import os
import warnings

import pytest

from twbmr_ros.core.config_files import (check_parameter_file, ConfigFileError, fits_kind,
                                         given_parameters, node_configs, read_parameters,
                                         ros_arguments, unknown_parameter_text, unknown_parameters,
                                         UnknownParameterWarning)

CONFIG = os.path.abspath(os.path.join(os.path.dirname(__file__), '..', '..', 'config'))

TYPOS = """\
# written by hand, for both nodes
/**:
  ros__parameters:
    max_sped: 3.0
    real_time_factr: 2.0
    robot:
      body_mas: 40.0
    lockstep: true
"""
"""Three misspelled names and a good one, in the nesting a user may write."""


def write(tmp_path, text, name='params.yaml'):
    path = tmp_path / name
    path.write_text(text)
    return str(path)


def test_a_misspelled_name_is_warned_about_once_with_the_closest_known_name(tmp_path):
    path = write(tmp_path, TYPOS)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter('default')            # as a user's Python shows warnings
        engine, _ = node_configs([path])            # the gym's and the sweep's reading
        node_configs([path])                        # (a second env of the same files)
    shown = [w for w in caught if issubclass(w.category, UnknownParameterWarning)]
    assert len(shown) == 3, [str(w.message) for w in shown]
    for typo, name, line in (('max_sped', 'max_speed', 4),
                             ('real_time_factr', 'real_time_factor', 5),
                             ('robot.body_mas', 'robot.body_mass', 7)):
        (warning,) = [w for w in shown if f'parameter {typo} ' in str(w.message)]
        assert f'did you mean {name}?' in str(warning.message), warning
        assert (warning.filename, warning.lineno) == (path, line)    # where to fix it
    assert engine.config.lockstep            # what is spelled right is applied
    assert engine.configs[0].robot.body_mass == 41.0


def test_the_gym_warns_about_its_params_files_as_gymnasium_make_is_called(tmp_path):
    gymnasium = pytest.importorskip('gymnasium')
    import twbmr_ros.gym  # noqa: F401 - registers the environment
    path = write(tmp_path, '/**:\n  ros__parameters:\n    robot:\n      body_mas: 30.0\n')
    with pytest.warns(UnknownParameterWarning, match='robot.body_mas .*robot.body_mass'):
        env = gymnasium.make('twbmr_ros/Balance-v0', params_files=[path])
    env.close()


def test_names_of_either_node_rclpy_and_named_robots_are_known():
    given = ['max_speed', 'lockstep', 'robot.body_mass', 'use_sim_time',
             'qos_overrides./tf.publisher.depth', 'r2.initial_state.y', 'estimator']
    assert unknown_parameters(given) == ()
    # The simulator knows a robot's own settings for the robots it simulates only.
    ((name, _),) = unknown_parameters(['r2.initial_state.y'], robots=['r1'])
    assert name == 'r2.initial_state.y'
    text = unknown_parameter_text(name, '', 'twbmr_simulator', ['r1'])
    assert 'r2 is not one of robots' in text
    # A node's own names only (a -p to that node): the other node's parameter is unknown.
    ((name, closest),) = unknown_parameters(['lockstep'], known=['max_speed'])
    text = unknown_parameter_text(name, closest, 'twbmr_controller')
    assert 'twbmr_controller has no such parameter' in text and 'other node' in text
    ((name, closest),) = unknown_parameters(['zzz_qqq'])
    assert closest == '' and 'Parameters section' in unknown_parameter_text(name, closest)


def test_the_shipped_files_hold_no_unknown_name():
    files = sorted(glob.glob(os.path.join(CONFIG, '*.yaml')))
    files = [path for path in files if 'ros__parameters' in open(path).read()]
    assert len(files) >= 5
    with warnings.catch_warnings():
        warnings.simplefilter('error', UnknownParameterWarning)
        for path in files:
            read_parameters(path)
            check_parameter_file(path)


@pytest.mark.parametrize('text, says', [
    (None, 'No such file or directory'),
    ('foo: [1\n', 'not valid YAML'),
    ('- max_speed: 1.0\n', 'not a ROS parameter file: it holds list'),
    ('just a string\n', 'not a ROS parameter file: it holds str'),
    ('', 'it holds nothing'),
    ('# all commented out\n#/**:\n', 'it holds nothing'),
    ('twbmr_controller:\n  max_speed: 1.0\n', 'has no ros__parameters section'),
])
def test_a_file_that_is_no_parameter_file_is_refused_naming_it(tmp_path, text, says):
    path = str(tmp_path / 'missing.yaml') if text is None else write(tmp_path, text)
    with pytest.raises(ConfigFileError, match=says) as error:
        check_parameter_file(path)
    assert path in str(error.value) and '\n' not in str(error.value)
    with pytest.raises(ConfigFileError, match=path):     # sweep's and gym's reading
        read_parameters(path)


def test_parameter_files_in_namespaces_are_parameter_files(tmp_path):
    check_parameter_file(write(tmp_path, 'robot1:\n  twbmr_controller:\n    ros__parameters:\n'
                                         '      max_speed: 1.0\n'))
    check_parameter_file(write(tmp_path, '/**/*:\n  ros__parameters:\n    max_speed: 1.0\n'))


def test_the_ros_arguments_of_a_command_line():
    argv = ['controller', '--params-file', 'not-ros.yaml', '--ros-args', '--params-file', 'a.yaml',
            '-p', 'max_speed:=1.0', '--param', 'twbmr_controller:lockstep:=true', '-r',
            '__ns:=/r1', '--', '-p', 'mine:=1', '--ros-args', '--params-file', 'b.yaml']
    assert ros_arguments(argv) == (('--params-file', 'a.yaml'), ('-p', 'max_speed:=1.0'),
                                   ('-p', 'twbmr_controller:lockstep:=true'),
                                   ('--params-file', 'b.yaml'))


def test_every_value_a_command_line_gives_a_node_in_order(tmp_path):
    # rcl merges these into one value per name and drops, without a word, a later value of
    # another type than an earlier one: -p max_speed:=fast after a file's max_speed: 2.5.
    shared = write(tmp_path, '/**:\n  ros__parameters:\n    max_speed: 2.5\n'
                             '    robot: {body_mass: 41.0}\n', 'shared.yaml')
    sections = write(tmp_path, 'twbmr_controller:\n  ros__parameters:\n    max_speed: 1.0\n'
                               'twbmr_simulator:\n  ros__parameters:\n    lockstep: true\n'
                               '/**/twbmr_controller:\n  ros__parameters:\n    law: "x"\n'
                               'r1:\n  twbmr_controller:\n    ros__parameters:\n'
                               '      fall_angle: 0.5\n', 'sections.yaml')
    argv = ['controller', '--ros-args', '--params-file', shared, '--params-file', sections,
            '-p', 'max_speed:=fast', '-p', 'twbmr_simulator:lockstep:=maybe',
            '-p', 'twbmr_controller:start_enabled:=false']
    assert given_parameters(argv, '/twbmr_controller') == (
        ('max_speed', 2.5, f'--params-file {shared}'),
        ('robot.body_mass', 41.0, f'--params-file {shared}'),
        ('max_speed', 1.0, f'--params-file {sections}'),
        ('law', 'x', f'--params-file {sections}'),
        ('max_speed', 'fast', '-p'), ('start_enabled', False, '-p'))
    in_r1 = given_parameters(argv, '/r1/twbmr_controller')
    assert ('fall_angle', 0.5, f'--params-file {sections}') in in_r1
    assert ('max_speed', 1.0, f'--params-file {sections}') not in in_r1


@pytest.mark.parametrize('value, kind, fits', [
    (2.5, 'double', True), (1, 'double', False), ('fast', 'double', False),
    ('1e3', 'double', True), ('yes', 'bool', False), (True, 'bool', True),
    (3, 'integer', True), (3.0, 'integer', False), ('3', 'string', True),
    ([1.0, 2.0], 'double_array', True), ([1, 2], 'double_array', False),
    ([], 'string_array', True), ('r1', 'string_array', False),
    (None, 'bool', False), (None, 'string', True),      # ~: rcl's string '~'
    ('y', 'bool', True), ('maybe', 'bool', False),
])
def test_a_value_from_yaml_fits_a_parameter_type_as_rcl_reads_it(value, kind, fits):
    assert fits_kind(value, kind) is fits


def test_the_sweep_warns_about_a_misspelled_robot_parameter_of_its_params_file(tmp_path):
    from twbmr_ros.apps import sweep
    path = write(tmp_path, '/**:\n  ros__parameters:\n    robot:\n      body_mas: 30.0\n')
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter('default')
        assert sweep.main(['--workers', '0', '--output', str(tmp_path / 'out'), '--axis', 'I1',
                           '0.6', '2.0', '2', '--fixed', 'I2=1.9', '--fixed', 'I3=2.0',
                           '--impulse-time', '0.2', '--duration', '0.4',
                           '--params-file', path]) == 0
    (warning,) = [w for w in caught if issubclass(w.category, UnknownParameterWarning)]
    assert 'robot.body_mas' in str(warning.message) and 'robot.body_mass' in str(warning.message)
    assert (warning.filename, warning.lineno) == (path, 4)
