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
``make demo`` as a user runs it (`twbmr_ros.apps.demo`), and the bag it writes.

The demo runs as a process in the user's ROS_DOMAIN_ID, beside a ``ros2`` that is ros2cli
without rosbag2 (a stand-in on PATH that answers ``ros2 bag`` as ros2cli does then); a plain
rclpy node of the user's sees the robot, and the bag is read back with the ``mcap`` package
(an mcap reader independent of rosbags) and with rosbags.
"""

import os
import stat
import sys

from nav_msgs.msg import Odometry
import pytest
from ros_harness import BEST_EFFORT
from twbmr_ros.apps import demo
from twbmr_ros.ros.cdr import first_stamp_ns
from twbmr_ros.ros.conversions import twist_command
import yaml

ROS2CLI_USAGE = ('usage: ros2 [-h] [--use-python-default-buffering] Call `ros2 <command> -h` '
                 'for more detailed usage. ...')
ROS2CLI_VERBS = ('action', 'component', 'daemon', 'doctor', 'interface', 'launch', 'lifecycle',
                 'multicast', 'node', 'param', 'pkg', 'run', 'security', 'service', 'topic',
                 'wtf')
ROS2CLI_WITHOUT_ROSBAG2 = '\n'.join([
    '#!/bin/sh',
    '# ros2cli alone: its own verbs, no `bag` (that is ros2bag, of rosbag2): argparse exits 2',
    'case "$1" in',
    '  bag)',
    f"    echo '{ROS2CLI_USAGE}' >&2",
    '    echo "ros2: error: argument Call \\`ros2 <command> -h\\` for more detailed usage.: '
    + "invalid choice: 'bag' (choose from " + ', '.join(f"'{v}'" for v in ROS2CLI_VERBS)
    + ')" >&2',
    '    exit 2;;',
    'esac',
    'exit 0', ''])
ROS2BAG_WITHOUT_MCAP = '\n'.join([
    '#!/bin/sh',
    '# ros2 bag whose recording fails at once (no mcap storage plugin)',
    'case "$*" in',
    '  *--help*) echo "usage: ros2 bag record [-h] ..."; exit 0;;',
    '  "bag record"*) echo "[ERROR] [rosbag2_storage]: Could not load/open plugin with '
    "storage id 'mcap'\" >&2; exit 1;;",
    'esac',
    'exit 0', ''])
SCRIPT = '\n'.join([
    'steps:',
    '  - {label: settle, duration: 0.5, linear: 0.0, angular: 0.0}',
    '  - {label: forward, duration: 0.5, linear: 0.5, angular: 0.0}', ''])
SETTLE = 0.5                    # s: the script's first step
PERIOD_NS = 5_000_000           # the simulator's publish period (200 Hz)
DRIVE_RATE = 20.0               # Hz: drive's default --rate


def stand_in_ros2(folder, text):
    """Write ``text`` as an executable ``ros2`` in ``folder``; return the folder."""
    os.makedirs(folder, exist_ok=True)
    path = os.path.join(folder, 'ros2')
    with open(path, 'w') as handle:
        handle.write(text)
    os.chmod(path, os.stat(path).st_mode | stat.S_IXUSR)
    return str(folder)


def demo_command(tmp_path):
    script = tmp_path / 'script.yaml'
    script.write_text(SCRIPT)
    return [sys.executable, '-m', 'twbmr_ros.apps.demo', '--output', str(tmp_path / 'out'),
            '--script', str(script)]


def test_ros2_without_rosbag2_is_not_taken_for_ros2_bag(tmp_path):
    bare = stand_in_ros2(tmp_path / 'ros2cli', ROS2CLI_WITHOUT_ROSBAG2)
    works, why = demo.ros2_bag({'PATH': bare + os.pathsep + os.environ['PATH']})
    assert not works and "invalid choice: 'bag'" in why and 'exited 2' in why, why
    with_bag = stand_in_ros2(tmp_path / 'rosbag2', ROS2BAG_WITHOUT_MCAP)
    assert demo.ros2_bag({'PATH': with_bag + os.pathsep + os.environ['PATH']}) == (True, '')
    assert demo.ros2_bag({'PATH': str(tmp_path / 'nothing')}) == (False, 'no ros2 on PATH')


def test_the_users_domain_is_kept_and_a_free_one_chosen_only_without(ros):
    env, line = demo.demo_environment({'ROS_DOMAIN_ID': '17',
                                       'ROS_AUTOMATIC_DISCOVERY_RANGE': 'SUBNET'})
    assert env['ROS_DOMAIN_ID'] == '17' and env['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'SUBNET'
    assert line.startswith('ROS_DOMAIN_ID=17 (yours'), line
    # A domain with a participant on this machine is in use, and never chosen.
    ros.probe()
    assert demo.domain_in_use(ros.domain_id)
    env, line = demo.demo_environment({'PATH': '/bin'})
    chosen = int(env['ROS_DOMAIN_ID'])
    assert chosen in demo.DOMAIN_IDS and chosen != ros.domain_id
    assert env['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'LOCALHOST'
    assert line.startswith(f'ROS_DOMAIN_ID={chosen} (none set') and 'export' in line, line


@pytest.mark.parametrize('value', ['abc', '300', '-1'])
def test_a_bad_ros_domain_id_is_refused_with_exit_2(value, tmp_path, capsys, monkeypatch):
    monkeypatch.setenv('ROS_DOMAIN_ID', value)
    assert demo.main(['--output', str(tmp_path / 'out')]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and f"ROS_DOMAIN_ID='{value}' is not a ROS domain id" in err[0], err
    assert not (tmp_path / 'out').exists()


def test_a_recorder_that_fails_at_once_stops_the_demo_at_once(ros, tmp_path, monkeypatch):
    folder = stand_in_ros2(tmp_path / 'bin', ROS2BAG_WITHOUT_MCAP)
    monkeypatch.setenv('PATH', folder + os.pathsep + os.environ['PATH'])
    run = ros.start('demo', command=demo_command(tmp_path))
    assert run.wait_exit(120.0) == 1, run.output()
    out = run.output()
    assert 'recording with ros2 bag' in out, out
    assert ('demo: FAILED: before the drive started: record exited 1 ([ERROR] '
            "[rosbag2_storage]: Could not load/open plugin with storage id 'mcap')") in out, out
    assert 'drive script starts' not in out and 'Traceback' not in out, out


def qos_names(profiles):
    """Return the 'reliability durability' of QoS profiles as a bag's metadata has them."""
    return {f'{profile["reliability"]} {profile["durability"]}' for profile in profiles}


def read_bag(folder):
    """
    Return a bag's QoS by topic and its messages ``(topic, log time, data)`` in time order.

    With the ``mcap`` package where it is installed (the QoS of the mcap channels), else
    with rosbags (the QoS of metadata.yaml).
    """
    try:
        from mcap.reader import make_reader
    except ImportError:
        from rosbags.rosbag2 import Reader
        with Reader(folder) as bag:
            qos = {c.topic: {f'{q.reliability.name.lower()} {q.durability.name.lower()}'
                             for q in c.ext.offered_qos_profiles} for c in bag.connections}
            return qos, [(c.topic, t, raw) for c, t, raw in bag.messages()]
    with open(os.path.join(folder, 'demo_bag.mcap'), 'rb') as handle:
        reader = make_reader(handle)
        qos = {c.topic: qos_names(yaml.safe_load(c.metadata['offered_qos_profiles']))
               for c in reader.get_summary().channels.values()}
        return qos, [(c.topic, m.log_time, m.data)
                     for _, c, m in reader.iter_messages(log_time_order=True)]


def test_the_demo_in_the_users_domain_records_every_topic_from_the_first_sample(
        ros, tmp_path, monkeypatch):
    folder = stand_in_ros2(tmp_path / 'bin', ROS2CLI_WITHOUT_ROSBAG2)
    monkeypatch.setenv('PATH', folder + os.pathsep + os.environ['PATH'])
    # The user's ROS_DOMAIN_ID (the harness sets it), and the user's own node in it: a plain
    # rclpy node as RViz would be, which must see the robot.
    run = ros.start('demo', command=demo_command(tmp_path))
    probe = ros.probe('users_rviz')
    odom = probe.collect(Odometry, '/odom', BEST_EFFORT)
    published = {}

    def seen_publishing():
        for topic, _ in probe.node.get_topic_names_and_types():
            nodes = {i.node_name for i in probe.node.get_publishers_info_by_topic(topic)}
            if nodes & set(demo.NODES) and '/_' not in topic:
                published[topic] = nodes
        return bool(odom) and '/cmd_vel' in published
    assert probe.spin_until(seen_publishing, 90.0), run.output()
    assert run.wait_exit(120.0) == 0, run.output()
    out = run.output()
    assert f'demo: ROS_DOMAIN_ID={ros.domain_id} (yours, from the environment)' in out, out
    assert 'recording with record (ros2 bag record --help exited 2: ros2: error: ' in out, out
    assert "invalid choice: 'bag'" in out and 'Traceback' not in out, out
    # The bag, read with the mcap package: every topic the nodes publish, each with the QoS
    # profiles its publishers offer, from the first sample on.
    folder = str(tmp_path / 'out' / 'demo_bag')
    qos, messages = read_bag(folder)
    stamps, log_times, commands = {}, {}, []
    for topic, log_time, data in messages:
        log_times.setdefault(topic, []).append(log_time)
        if topic == '/cmd_vel':
            commands.append(twist_command(data, stamped=False)[1])
        elif topic in ('/clock', '/odom', '/imu', '/joint_states', '/wheel_odom',
                       '/wheel_torques'):
            stamps.setdefault(topic, []).append(first_stamp_ns(data))
    expected = set(published) | {'/clock', '/odom', '/imu', '/joint_states', '/wheel_odom',
                                 '/tf', '/wheel_torques', '/cmd_vel', '/diagnostics',
                                 '/robot_description', '/sim_paused'}
    assert expected <= set(qos), expected - set(qos)
    assert log_times['/robot_description'], 'the latched description, published before'
    assert qos['/clock'] == {'best_effort volatile'}, qos
    assert qos['/robot_description'] == qos['/sim_paused'] == {'reliable transient_local'}
    assert qos['/odom'] == qos['/wheel_torques'] == qos['/cmd_vel'] == {'reliable volatile'}
    # metadata.yaml has them too, as ros2 bag record writes them (version 9: a list)
    with open(os.path.join(folder, 'metadata.yaml')) as handle:
        metadata = yaml.safe_load(handle)['rosbag2_bagfile_information']
    assert {t['topic_metadata']['name']: qos_names(t['topic_metadata']['offered_qos_profiles'])
            for t in metadata['topics_with_message_count']} == qos
    for topic in ('/clock', '/odom', '/imu', '/joint_states', '/wheel_odom'):
        series = sorted(set(stamps[topic]))
        # (the recorder keeps up, as in test_lockstep_and_bags: 2 % allowed)
        assert series[0] == 0 and len(series) >= 0.98 * (series[-1] / PERIOD_NS + 1), \
            (topic, series[:3], len(series))
    assert 0 in stamps['/wheel_torques'], stamps['/wheel_torques'][:5]   # the first answer
    # (/tf once per sample: not with the sample published again while the simulator waits)
    assert log_times['/tf'][0] == 0 and \
        len(log_times['/tf']) >= 0.98 * len(set(stamps['/odom'])), log_times['/tf'][:10]
    # The whole script: the settle step's commands (at 20 Hz) before the first forward.
    settle = commands.index(0.5)
    assert not any(commands[:settle]) and settle >= 0.5 * SETTLE * DRIVE_RATE, commands[:30]
