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
The installed nodes configured as a stranger does it: by hand, with typos, with wrong types.

A value of the wrong type or a parameter file that is no parameter file ends the node at
start with exit status 2 and one line saying what was wrong; a misspelled name is warned about
once, with the closest known name, and counted in ``/diagnostics``; ``use_sim_time`` set at
run time (``ros2 param set``, here a plain rclpy client) is refused with the reason.
"""

import math

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState

SIMULATOR, CONTROLLER = 'twbmr_simulator', 'twbmr_controller'
RELIABLE = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)


def hand_written(tmp_path, name, text):
    path = tmp_path / name
    path.write_text(text)
    return str(path)


def one_line_exit_2(process, *texts):
    """Check that the process ended with status 2, one line holding every one of ``texts``."""
    status = process.wait_exit(60.0)     # (all start at once on a loaded machine)
    output = process.output()
    lines = output.strip().splitlines()
    assert status == 2, (' '.join(process.command), status, output)
    assert len(lines) == 1 and all(text in lines[0] for text in texts), (texts, output)


def test_wrong_types_and_bad_parameter_files_end_the_node_at_start_in_one_line(ros, tmp_path):
    lockstep_yes = hand_written(tmp_path, 'lockstep.yaml',
                                '/**:\n  ros__parameters:\n    lockstep: "yes"\n')
    malformed = hand_written(tmp_path, 'malformed.yaml',
                             '/**:\n  ros__parameters:\n    max_speed: [1.0\n')
    a_list = hand_written(tmp_path, 'list.yaml', '- max_speed: 1.0\n')
    mixed = hand_written(tmp_path, 'mixed.yaml',    # YAML, but not for rcl
                         '/**:\n  ros__parameters:\n    robots: [r1, 2]\n')
    missing = str(tmp_path / 'no_such.yaml')
    controller_files = ['robot.yaml', 'controller.yaml']
    cases = [  # (process, texts its line must hold), all started at once
        (ros.start('controller', params={'max_speed': 'fast'}),     # after controller.yaml
         ('max_speed', "'fast'", 'a floating-point number')),
        (ros.start('controller', param_files=[], params={'max_speed': 'fast'}),
         ('max_speed', "'fast'", 'a floating-point number')),
        (ros.start('controller', params={'start_enabled': 'maybe'}),
         ('start_enabled', "'maybe'", 'true or false')),
        (ros.start('controller', params={'use_sim_time': 'maybe'}),     # after its true
         ('use_sim_time', "'maybe'", 'true or false')),
        (ros.start('simulator', param_files=[], params={'use_sim_time': 'maybe'}),
         ('use_sim_time', "'maybe'", 'true or false')),
        (ros.start('simulator', param_files=['robot.yaml', 'simulator.yaml', lockstep_yes]),
         ('lockstep', "'yes'", 'true or false')),
        (ros.start('controller', param_files=controller_files + [missing]),
         (missing, 'No such file')),
        (ros.start('controller', param_files=controller_files + [malformed]),
         (malformed, 'not valid YAML', 'line 3')),
        (ros.start('simulator', param_files=[a_list]), (a_list, 'not a ROS parameter file')),
        (ros.start('simulator', param_files=[mixed]), (mixed, 'Sequence should be of same')),
    ]
    for process, texts in cases:
        one_line_exit_2(process, *texts)


def latest_status(diagnostics, name):
    for array in reversed(diagnostics):
        for status in array.status:
            if status.name == name:
                return status, {kv.key: kv.value for kv in status.values}
    return None, {}


def test_misspelled_parameters_are_warned_about_once_and_counted_in_diagnostics(ros, tmp_path):
    # A file for both nodes, written by hand; a -p to the wrong node.
    typos = hand_written(tmp_path, 'mine.yaml', (
        '/**:\n  ros__parameters:\n    max_sped: 1.5\n    real_time_factr: 2.0\n'
        '    robot:\n      body_mas: 40.0\n    startup_timeout: 0.0\n'))
    sim = ros.start('simulator', param_files=['robot.yaml', 'simulator.yaml', typos])
    ctl = ros.start('controller', param_files=['robot.yaml', 'controller.yaml', typos],
                    params={'lockstep': True})
    probe = ros.probe()
    diagnostics = probe.collect(DiagnosticArray, '/diagnostics')
    names = {node: f'{node}: parameters' for node in (SIMULATOR, CONTROLLER)}
    assert probe.spin_until(lambda: all(latest_status(diagnostics, name)[0] is not None
                                        for name in names.values()), 30.0), \
        sim.output() + ctl.output()
    expected = {SIMULATOR: ['max_sped', 'real_time_factr', 'robot.body_mas'],
                CONTROLLER: ['max_sped', 'real_time_factr', 'robot.body_mas', 'lockstep']}
    for process, node in ((sim, SIMULATOR), (ctl, CONTROLLER)):
        status, values = latest_status(diagnostics, names[node])
        assert status.level == DiagnosticStatus.WARN, status
        assert sorted(values['unknown_parameter_names'].split()) == sorted(expected[node])
        output = process.output()
        for typo, closest in (('max_sped', 'max_speed'), ('real_time_factr', 'real_time_factor'),
                              ('robot.body_mas', 'robot.body_mass')):
            lines = [line for line in output.splitlines() if f'parameter {typo} ' in line]
            assert len(lines) == 1 and f'did you mean {closest}?' in lines[0], output
    (line,) = [line for line in ctl.output().splitlines() if 'parameter lockstep ' in line]
    assert f'{CONTROLLER} has no such parameter' in line and 'other node' in line


def test_use_sim_time_is_refused_at_run_time_with_the_reason(ros):
    # ``ros2 param set /twbmr_controller use_sim_time false`` on a balancing controller, and
    # ``true`` on the simulator: each is refused, and the controller goes on answering.
    sim = ros.start('simulator')
    ctl = ros.start('controller')
    probe = ros.probe()
    torques = probe.collect(JointState, 'wheel_torques', RELIABLE)
    assert probe.spin_until(lambda: len(torques) > 10, 30.0), sim.output() + ctl.output()
    for node, value in ((CONTROLLER, False), (SIMULATOR, True)):
        (result,) = probe.set_parameters(node, {'use_sim_time': value})
        assert not result.successful, node
        assert 'use_sim_time cannot change at run time' in result.reason, result.reason
        assert probe.get_parameters(node, ['use_sim_time']) == {'use_sim_time': not value}
    count = len(torques)
    assert probe.spin_until(lambda: len(torques) > count + 10, 30.0), ctl.output()
    for process in (sim, ctl):
        assert process.output().count('refused a set_parameters call: use_sim_time') == 1
        assert 'no imu for' not in process.output()


def test_a_slope_out_of_range_is_refused_at_start_and_at_run_time(ros):
    # ``--ros-args -p terrain.slope:=2.0`` ends the simulator in one line; on a running one
    # ``ros2 param set ... terrain.slope -0.1`` (and NaN, and pi/2) is refused with the reason,
    # nothing applied, and a slope in range is taken.
    one_line_exit_2(ros.start('simulator', params={'terrain.slope': 2.0}), 'terrain.slope',
                    '2.0', '< pi/2')
    sim = ros.start('simulator')
    probe = ros.probe()
    for value in (-0.1, float('nan'), 0.5 * math.pi):
        (result,) = probe.set_parameters(SIMULATOR, {'terrain.slope': value})
        assert not result.successful, value
        # (rclpy's range check of the descriptor answers -0.1, the setting's rule the others)
        assert 'terrain.slope' in result.reason, result.reason
        assert probe.get_parameters(SIMULATOR, ['terrain.slope']) == {'terrain.slope': 0.0}
    (result,) = probe.set_parameters(SIMULATOR, {'terrain.slope': 0.1})
    assert result.successful, result.reason
    assert probe.get_parameters(SIMULATOR, ['terrain.slope']) == {'terrain.slope': 0.1}
    assert not sim.ended(), sim.output()


def test_traction_control_without_the_encoders_ends_the_controller_at_start_in_one_line(ros):
    one_line_exit_2(ros.start('controller', params={'traction_control': True,
                                                    'estimator': 'direct'}),
                    'traction_control', 'estimator is direct', 'estimator: filter')
