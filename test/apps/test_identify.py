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
``identify`` end to end: the installed executable on bags written as ``record`` writes them.

The bags hold what the simulator publishes (`twbmr_ros.studies.simulated_bag`: joint_states,
imu, odom, wheel_odom), from the in-process loop of the two nodes with realistic.yaml, for a
robot that differs from robot.yaml; the tool is given robot.yaml.  The imu's orientation is
the robot's attitude filter's (the controller's estimator), as a real robot records it.
"""

import json
import os
import subprocess
import sys

import numpy as np
import pytest

from ros_harness import executable

sys.path.insert(0, os.path.join(os.path.dirname(os.path.dirname(__file__)), 'core'))

from test_identification import drawn_robot, true_combinations  # noqa: E402

from twbmr_ros.core import identification as ident  # noqa: E402
from twbmr_ros.core.config_files import config_path, load_robot  # noqa: E402
from twbmr_ros.core.drive_script import load_script  # noqa: E402
from twbmr_ros.studies.simulated_bag import (robot_overrides, TOPICS,  # noqa: E402
                                             write_simulated_bag)


def write_bag(path, truth, seconds, topics=tuple(TOPICS), files=('realistic.yaml',)):
    """Simulate ``truth`` driving the excitation and write the topics to an mcap bag."""
    fell = write_simulated_bag(path, ident.excitation_steps(seconds), seconds, files,
                               robot_overrides(truth), topics)
    assert not fell
    return path


@pytest.fixture(scope='module')
def bag(tmp_path_factory):
    truth = drawn_robot(3402)
    return truth, write_bag(tmp_path_factory.mktemp('identify') / 'bag', truth, 40.0)


def identify(*args, cwd):
    return subprocess.run([executable('identify'), *args], cwd=cwd, capture_output=True,
                          text=True, timeout=300)


def test_identify_writes_a_loadable_fit_a_report_and_a_plot_from_a_bag(bag, tmp_path):
    truth, path = bag
    done = identify('--bag', str(path), '--params-file', config_path('robot.yaml'),
                    '--output', 'fitted.yaml', '--report', 'report.json', '--plot',
                    'held_out.png', cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    report = json.loads((tmp_path / 'report.json').read_text())
    combos = {entry['name']: entry for entry in report['combinations']}
    expected = true_combinations(truth)
    determined = [name for name in expected if combos[name]['identifiable']]
    assert {'a11', 'mbl', 'a22', 'a33'} <= set(determined)
    for name in determined:
        error = abs(combos[name]['estimate'] - expected[name])
        assert error <= 0.03 * expected[name] and error <= 3 * combos[name]['standard_error']
    for name, entry in combos.items():
        if not entry['identifiable']:
            assert entry['estimate'] is None and entry['standard_error'] is None
    fitted = load_robot(str(tmp_path / 'fitted.yaml'))      # as the nodes read it
    parameters = {entry['name']: entry for entry in report['parameters']}
    assert parameters['robot.body_mass']['identifiable']
    assert np.isclose(fitted.body_mass, parameters['robot.body_mass']['estimate'])
    assert abs(fitted.body_mass - truth.body_mass) <= 0.03 * truth.body_mass
    assert fitted.wheel_radius == truth.wheel_radius
    validation = report['validation']
    assert validation['pitch_rms_fitted_rad'] < validation['pitch_rms_prior_rad']
    assert (tmp_path / 'held_out.png').read_bytes()[:4] == b'\x89PNG'
    assert 'pitch from the orientation of imu' in done.stdout        # not the URDF's joint
    assert 'robot.body_mass' in done.stdout and '+-' in done.stdout
    assert 'correlations' in done.stdout


def test_a_bag_without_the_topics_or_too_short_exits_2_and_writes_nothing(tmp_path):
    truth = drawn_robot(1)
    no_joints = write_bag(tmp_path / 'imu_only', truth, 5.0, topics=('/imu', '/odom'),
                          files=())
    done = identify('--bag', str(no_joints), '--output', 'fitted.yaml', cwd=tmp_path)
    assert done.returncode == 2
    assert 'joint_states' in done.stderr and 'Traceback' not in done.stderr
    short = write_bag(tmp_path / 'short', truth, 5.0, files=())
    done = identify('--bag', str(short), '--output', 'fitted.yaml', cwd=tmp_path)
    assert done.returncode == 2 and 'at least' in done.stderr, done.stderr
    assert not (tmp_path / 'fitted.yaml').exists()


def test_a_parameter_the_bag_cannot_see_is_named_and_a_typo_in_the_params_file(bag, tmp_path):
    _, path = bag
    done = identify('--bag', str(path), '--free', 'robot.body_mass', 'robot.wheel_mass',
                    '--output', 'fitted.yaml', cwd=tmp_path)
    assert done.returncode == 2 and 'robot.wheel_mass' in done.stderr, done.stderr
    assert not (tmp_path / 'fitted.yaml').exists()
    typo = tmp_path / 'robot.yaml'
    typo.write_text('/**:\n  ros__parameters:\n    robot.body_mas: 40.0\n')
    done = identify('--bag', str(path), '--params-file', str(typo), '--output',
                    'fitted.yaml', cwd=tmp_path)
    assert done.returncode == 2 and 'robot.body_mass' in done.stderr, done.stderr
    assert 'Traceback' not in done.stderr and not (tmp_path / 'fitted.yaml').exists()


def test_the_excitation_script_is_a_drive_script(tmp_path):
    done = identify('--excitation', 'excite.yaml', '--duration', '20', '--max-speed', '0.5',
                    cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    steps = load_script(str(tmp_path / 'excite.yaml'))
    assert abs(sum(step[0] for step in steps) - 20.0) < 0.2
    assert max(abs(step[1]) for step in steps) <= 0.5
    done = identify('--excitation', 'bad.yaml', '--max-speed', '-1', cwd=tmp_path)
    assert done.returncode == 2 and 'max_speed' in done.stderr
    slow = tmp_path / 'slow.yaml'
    slow.write_text('/**:\n  ros__parameters:\n    max_yaw_rate: 1.0\n')
    done = identify('--excitation', 'bad.yaml', '--params-file', str(slow), cwd=tmp_path)
    assert done.returncode == 2 and 'max_yaw_rate 1' in done.stderr, done.stderr
    assert not (tmp_path / 'bad.yaml').exists()


def copy_bag(source, target, prefix=''):
    """Copy a bag as ``ros2 bag record -s sqlite3`` writes one, each topic under ``prefix``."""
    from rosbags.highlevel import AnyReader
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import get_typestore, Stores
    store = get_typestore(Stores.ROS2_JAZZY)
    writer = Writer(str(target), version=8, storage_plugin=StoragePlugin.SQLITE3)
    writer.open()
    with AnyReader([source], default_typestore=store) as reader:
        connections = {c.topic: writer.add_connection(prefix + c.topic, c.msgtype,
                                                      typestore=store)
                       for c in reader.connections}
        for connection, stamp_ns, raw in reader.messages():
            writer.write(connections[connection.topic], stamp_ns, raw)
    writer.close()
    return target


def test_sqlite3_bags_a_namespace_and_two_bags_fitted_together(bag, tmp_path):
    truth, path = bag
    spaced = copy_bag(path, tmp_path / 'robot1', '/robot1')
    done = identify('--bag', str(spaced), '--output', 'fitted.yaml', cwd=tmp_path)
    assert done.returncode == 2 and 'joint_states' in done.stderr and '/robot1/' in done.stderr
    done = identify('--bag', str(spaced), '--joint-states', '/robot1/joint_states', '--output',
                    'fitted.yaml', cwd=tmp_path)
    assert done.returncode == 2 and 'there is no imu' in done.stderr, done.stderr
    done = identify('--bag', str(spaced), '--joint-states', '/robot1/joint_states', '--imu',
                    '/robot1/imu', '--output', 'fitted.yaml', '--report', 'one.json',
                    cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    plain = copy_bag(path, tmp_path / 'plain')
    done = identify('--bag', str(path), '--bag', str(plain), '--output', 'fitted.yaml',
                    '--report', 'two.json', cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    one = json.loads((tmp_path / 'one.json').read_text())
    two = json.loads((tmp_path / 'two.json').read_text())
    assert two['samples'] == 2 * one['samples']
    for report in (one, two):
        mass = {e['name']: e for e in report['parameters']}['robot.body_mass']
        assert abs(mass['estimate'] - truth.body_mass) <= 3 * mass['standard_error']


def test_sigterm_while_it_fits_ends_it_cleanly_and_writes_nothing(bag, tmp_path):
    import signal
    _, path = bag
    process = subprocess.Popen([executable('identify'), '--bag', str(path), '--output',
                                'fitted.yaml'], cwd=tmp_path, stdout=subprocess.PIPE,
                               stderr=subprocess.PIPE, text=True)
    try:
        assert process.stdout.readline().startswith('identify: reading')
        process.send_signal(signal.SIGTERM)
        out, err = process.communicate(timeout=120)
    finally:
        if process.poll() is None:
            process.kill()
            process.wait()
    assert process.returncode == 0, err
    assert 'Traceback' not in err and 'interrupted' in err
    assert not (tmp_path / 'fitted.yaml').exists()


def test_a_robot_without_a_pitch_joint_or_wheel_rates_uses_the_imu_and_odom(tmp_path):
    """joint_states as a plain wheel driver publishes it: two wheels, positions and efforts."""
    from rosbags.highlevel import AnyReader
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import get_typestore, Stores
    truth = drawn_robot(77)
    simulated = write_bag(tmp_path / 'simulated', truth, 20.0, files=())   # exact sensors
    store = get_typestore(Stores.ROS2_JAZZY)
    plain = tmp_path / 'plain'
    writer = Writer(str(plain), version=9, storage_plugin=StoragePlugin.MCAP)
    writer.open()
    with AnyReader([simulated], default_typestore=store) as reader:
        connections = {c.topic: writer.add_connection(c.topic, c.msgtype, typestore=store)
                       for c in reader.connections}
        for connection, stamp_ns, raw in reader.messages():
            if connection.topic == '/joint_states':
                msg = store.deserialize_cdr(raw, connection.msgtype)
                msg.name = msg.name[:2]
                msg.position = msg.position[:2]
                msg.velocity = msg.velocity[:0]
                msg.effort = msg.effort[:2]
                raw = store.serialize_cdr(msg, connection.msgtype)
            writer.write(connections[connection.topic], stamp_ns, raw)
    writer.close()
    done = identify('--bag', str(plain), '--output', 'fitted.yaml', '--report', 'report.json',
                    cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    assert 'pitch from the orientation of imu' in done.stdout
    assert 'wheel rates from the twist of odom' in done.stdout
    report = json.loads((tmp_path / 'report.json').read_text())
    combos = {entry['name']: entry for entry in report['combinations']}
    expected = true_combinations(truth)
    for name in ('a11', 'mbl', 'a22'):
        assert combos[name]['identifiable']
        assert abs(combos[name]['estimate'] - expected[name]) <= 0.01 * expected[name]
    done = identify('--bag', str(plain), '--imu', 'no_imu', '--output', 'fitted.yaml',
                    cwd=tmp_path)
    assert done.returncode == 2 and 'the pitch is needed' in done.stderr
    done = identify('--bag', str(plain), '--pitch', 'joint', '--output', 'joint.yaml',
                    cwd=tmp_path)
    assert done.returncode == 2 and 'body_pitch_joint' in done.stderr, done.stderr
    assert 'Traceback' not in done.stderr and not (tmp_path / 'joint.yaml').exists()
