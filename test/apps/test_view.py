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
``view`` in a real browser: the live page of a simulator and a controller, over real DDS.

The simulator runs in paced lockstep, so what the closed loop does (the robot drives off
under the page's command) holds whatever the load; every wait is on a condition.
"""

import math
import os
import re
import signal
import socket
import subprocess
import sys
import tempfile
import time

from browser import Browser, colour_mask, LOCAL, need_browser
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import Twist
from helpers import stamp_ns
import matplotlib.image
from nav_msgs.msg import Odometry
import pytest
from ros_harness import BEST_EFFORT, DEEP, LOCKSTEP_PACE, RELIABLE
from rosgraph_msgs.msg import Clock

NS = 1_000_000_000
LOCKSTEP = {'lockstep': True, 'real_time_factor': LOCKSTEP_PACE}
BODY_BLUE = (64, 115, 191)      # the URDF's twbmr_body material, lit
WHEEL_BLACK = (26, 26, 26)


def free_port() -> int:
    with socket.socket() as probe:
        probe.bind(('127.0.0.1', 0))
        return probe.getsockname()[1]


def start_view(ros, *args, params=None):
    port = free_port()
    view = ros.start('view', param_files=[], params=params,
                     extra_args=['--port', str(port), *args])
    probe = ros.probe('view_probe')
    assert probe.spin_until(lambda: f'view: http://127.0.0.1:{port}' in view.output() or
                            view.ended(), 60.0), view.output()
    assert not view.ended(), view.output()
    return view, f'http://127.0.0.1:{port}', probe


def status(text, robot='robot'):
    """Return the numbers of a robot's status line on the page."""
    match = re.search(rf'{robot}: (upright|FALLEN)\s+t = (\S+) s, x = (\S+) m, y = (\S+) m.*?'
                      r'v = (\S+) m/s \(command (\S+)\).*?pitch = (\S+) deg', text, re.S)
    assert match, text
    return {'state': match[1], 't': float(match[2]), 'x': float(match[3]),
            'y': float(match[4]), 'v': float(match[5]), 'command': float(match[6]),
            'pitch': float(match[7])}


def robot_pixels(browser, timeout=120.0):
    """Wait until the robot is drawn; return its body's and its wheels' pixels."""
    from selenium.common.exceptions import TimeoutException
    end = time.monotonic() + timeout
    while True:
        try:
            pixels = browser.screenshot()
        except TimeoutException:        # the renderer too busy to answer (a loaded machine)
            assert time.monotonic() < end, 'no screenshot of the page in time'
            continue
        height, width = pixels.shape[:2]
        scene = pixels[:, :int(0.6 * width)]
        blue, black = colour_mask(scene, BODY_BLUE, 60), colour_mask(scene, WHEEL_BLACK, 20)
        if blue.sum() > 200 and black.sum() > 200:
            return blue, black, height, width
        if time.monotonic() > end:
            path = os.path.join(tempfile.gettempdir(), 'twbmr_view_test.png')
            matplotlib.image.imsave(path, pixels)
            raise AssertionError(f'no robot drawn ({blue.sum()} blue, {black.sum()} black '
                                 f'pixels): see {path}')
        time.sleep(0.5)


def test_the_live_page_draws_the_robot_pauses_drives_and_plots_odom(ros):
    need_browser()
    ros.start('controller', params={'cmd_vel_timeout': 5.0})
    sim = ros.start('simulator', params=LOCKSTEP)
    view, url, probe = start_view(ros)
    odom, clock, commands = {}, [], []
    probe.subscribe(Odometry, 'odom', lambda m: odom.__setitem__(stamp_ns(m.header.stamp), m),
                    DEEP)
    probe.subscribe(Clock, '/clock', lambda m: clock.append(stamp_ns(m.clock)), BEST_EFFORT)
    probe.subscribe(Twist, 'cmd_vel', lambda m: commands.append(m.linear.x), DEEP)
    assert probe.spin_until(lambda: len(odom) > 10, 60.0), sim.output()
    browser = Browser()
    try:
        browser.load(url)
        browser.wait_text(lambda t: 'robot: upright' in t)
        # the robot is drawn: its body's blue and its wheels' black where it stands, in the
        # middle of the 3D view (the camera looks at the robot; the panel is on the right)
        blue, black, height, width = robot_pixels(browser)
        rows, cols = blue.nonzero()
        assert abs(rows.mean() - 0.5 * height) < 0.25 * height, rows.mean()
        assert abs(cols.mean() - 0.5 * width) < 0.2 * width, cols.mean()
        rows, cols = black.nonzero()
        assert abs(cols.mean() - 0.5 * width) < 0.2 * width, cols.mean()
        # pause: /clock stops; resume: it runs again
        browser.button('pause').click()
        browser.wait_text(lambda t: 'pause: ok' in t)
        probe.spin_for(0.5)
        stopped = clock[-1]
        probe.spin_for(1.0)
        assert clock[-1] == stopped
        browser.button('resume').click()
        assert probe.spin_until(lambda: clock[-1] > stopped, 30.0)
        # drive: the v slider moved up by the keyboard sends cmd_vel, the robot moves off
        from selenium.webdriver.common.by import By
        from selenium.webdriver.common.keys import Keys
        thumb = browser.driver.find_elements(By.CSS_SELECTOR, '[role="slider"]')[0]
        thumb.send_keys(*[Keys.ARROW_RIGHT] * 6)
        assert probe.spin_until(lambda: commands and commands[-1] == pytest.approx(0.3), 30.0)
        assert probe.spin_until(lambda: odom[max(odom)].pose.pose.position.x > 0.2, 60.0)
        # a plot's value is the odom of its stamp
        shown = status(browser.wait_text(lambda t: status(t)['x'] > 0.1))
        assert shown['command'] == pytest.approx(0.3)
        stamp = round(shown['t'] * 1000) * 1_000_000
        assert probe.spin_until(lambda: stamp in odom, 30.0), (stamp, max(odom))
        sample = odom[stamp]
        assert shown['x'] == pytest.approx(sample.pose.pose.position.x, abs=1e-3)
        assert shown['v'] == pytest.approx(sample.twist.twist.linear.x, abs=1e-3)
        browser.button('stop').click()
        assert probe.spin_until(lambda: commands[-1] == 0.0, 30.0)
        # nothing the page loaded came from elsewhere than this machine
        assert browser.requested_hosts() <= LOCAL, browser.requested_hosts()
    finally:
        browser.close()
    assert view.stop() == 0, view.output()


def test_two_robots_with_a_frame_prefix_each_driven_pushed_and_reset_on_its_own(ros):
    """
    A simulator of robots r1 and r2 (frame_prefix sim/), a controller in each namespace.

    The view runs in a namespace of its own with use_sim_time, as a user may start it; it
    finds and draws both robots, and each robot's controls act on that robot only: r1's
    slider drives r1, r2's push is a pulse on /r2/disturbance_torques (seen by a plain rclpy
    subscriber) that r2's pitch answers, r1's reset calls /r1/reset (the simulator says it on
    /r1/sim_reset) and puts r1 back at its start.
    """
    need_browser()
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Header
    robots = ('r1', 'r2')
    for robot in robots:
        ros.start('controller', params={'cmd_vel_timeout': 5.0},
                  extra_args=['--ros-args', '-r', f'__ns:=/{robot}'])
    start = {'r1.initial_state.x': 0.5, 'r2.initial_state.y': 0.8}     # apart on the page
    sim = ros.start('simulator', params=dict(LOCKSTEP, robots=list(robots),
                                             frame_prefix='sim/', **start))
    view, url, probe = start_view(ros, '--ros-args', '-r', '__ns:=/viewer',
                                  params={'use_sim_time': True})
    odom = {robot: {} for robot in robots}
    pitch = {robot: {} for robot in robots}
    commands = {robot: [] for robot in robots}
    pushes = {robot: [] for robot in robots}
    resets = {robot: [] for robot in robots}

    def pitch_of(store):
        return lambda msg: store.__setitem__(stamp_ns(msg.header.stamp), msg.position[
            list(msg.name).index('body_pitch_joint')])

    def by_stamp(store):
        return lambda msg: store.__setitem__(stamp_ns(msg.header.stamp), msg)

    def append(store, value):
        return lambda msg: store.append(value(msg))

    for robot in robots:
        probe.subscribe(Odometry, f'/{robot}/odom', by_stamp(odom[robot]), DEEP)
        probe.subscribe(JointState, f'/{robot}/joint_states', pitch_of(pitch[robot]), DEEP)
        probe.subscribe(Twist, f'/{robot}/cmd_vel',
                        append(commands[robot], lambda m: m.linear.x), DEEP)
        # With each pulse, the newest joint_states stamp received before it: the probe takes
        # every topic's messages in the order they were received, so this is when the
        # pulse left the view, in simulation time (while the browser clicks, the probe
        # does not spin and a loaded machine may drop the oldest samples it holds)
        probe.subscribe(JointState, f'/{robot}/disturbance_torques',
                        append(pushes[robot], lambda m, r=robot: (
                            tuple(m.effort), max(pitch[r], default=0))), DEEP)
        probe.subscribe(Header, f'/{robot}/sim_reset',
                        append(resets[robot], lambda m: stamp_ns(m.stamp)), DEEP)
    assert probe.spin_until(lambda: all(len(odom[r]) > 10 for r in robots), 60.0), \
        sim.output()
    assert all(odom[r][max(odom[r])].header.frame_id == f'sim/{r}/odom' for r in robots)
    browser = Browser()
    try:
        browser.load(url)
        browser.wait_text(lambda t: 'r1: upright' in t and 'r2: upright' in t)
        robot_pixels(browser)       # drawn from the URDFs, whose links carry sim/<robot>/
        assert 'found robot r1 (/r1/odom)' in view.output() and \
            'found robot r2 (/r2/odom)' in view.output(), view.output()
        # r2's push: a pulse on r2's disturbance_torques, then zero; r2's pitch answers it,
        # r1's (standing too, in the same simulation time) does not
        probe.spin_for(1.0)             # the probe takes what came while the browser waited
        browser.button('push', folder='r2').click()
        assert probe.spin_until(lambda: len(pushes['r2']) >= 2, 30.0), view.output()
        assert [e for e, _ in pushes['r2'][:2]] == [(10.0, 10.0), (0.0, 0.0)] and \
            pushes['r1'] == []
        pushed_at = pushes['r2'][0][1]
        window = 2 * NS
        assert probe.spin_until(lambda: all(max(pitch[r]) > pushed_at + window for r in robots),
                                60.0)
        browser.wait_text(lambda t: 'push: 10 N m on r2 for 0.2 s' in t)

        def swing(robot):
            values = [p for t, p in pitch[robot].items() if pushed_at < t <= pushed_at + window]
            assert values, (robot, pushed_at, sorted(pitch[robot])[::50])
            return max(values) - min(values)

        assert swing('r2') > 10 * swing('r1') and swing('r2') > 0.0, (swing('r2'),
                                                                      swing('r1'))
        # r1's slider drives r1 only
        from selenium.webdriver.common.by import By
        from selenium.webdriver.common.keys import Keys
        thumb = browser.folder('r1').find_elements(By.CSS_SELECTOR, '[role="slider"]')[0]
        thumb.send_keys(*[Keys.ARROW_RIGHT] * 6)
        assert probe.spin_until(lambda: commands['r1'] and commands['r1'][-1] ==
                                pytest.approx(0.3), 30.0), view.output()
        assert probe.spin_until(lambda: odom['r1'][max(odom['r1'])].pose.pose.position.x
                                > start['r1.initial_state.x'] + 0.2, 60.0)
        browser.button('stop', folder='r1').click()
        assert probe.spin_until(lambda: commands['r1'][-1] == 0.0, 30.0)
        assert commands['r2'] == []
        # r1's reset: the simulator's /r1/reset (its answer on the page, its reset event on
        # /r1/sim_reset); r1 is back at its start, r2 is not reset
        browser.button('reset', folder='r1').click()
        assert probe.spin_until(lambda: resets['r1'], 30.0), sim.output()
        reset_at = resets['r1'][0]
        assert probe.spin_until(lambda: reset_at in odom['r1'], 30.0)
        back = odom['r1'][reset_at].pose.pose.position
        assert (back.x, back.y) == (start['r1.initial_state.x'], 0.0)
        assert odom['r1'][max(t for t in odom['r1'] if t < reset_at)].pose.pose.position.x \
            > start['r1.initial_state.x'] + 0.2
        assert resets['r2'] == []
        browser.wait_text(lambda t: 'reset: ok' in t)
    finally:
        browser.close()
    assert view.stop() == 0, view.output()
    assert 'Traceback' not in view.output(), view.output()


def test_view_counts_what_it_cannot_draw_on_diagnostics_and_ends_at_sigterm(ros):
    """
    A stranger's node publishes a truncated odom and one with a NaN pose, then a good one.

    No browser: the view logs each problem (throttled, with a count), counts the messages
    it could not draw in its /diagnostics status, and SIGTERM ends it with 0.
    """
    pytest.importorskip('viser')
    view, _, probe = start_view(ros)
    statuses = []
    probe.subscribe(DiagnosticArray, '/diagnostics', lambda msg: statuses.extend(
        s for s in msg.status if s.hardware_id == 'twbmr_view'), DEEP)
    odom = probe.node.create_publisher(Odometry, 'odom', RELIABLE)
    # the view subscribes to /odom once it sees a publisher of it
    assert probe.wait_for_subscriber(odom, 30.0), view.output()

    def newest(key):
        """Return a value of the view's newest status (-1 before the first)."""
        values = {kv.key: kv.value for kv in statuses[-1].values} if statuses else {}
        return int(values.get(key, -1))

    truncated = 5
    for _ in range(truncated):
        odom.publish(b'\x00\x01\x00\x00\x01\x00')      # a CDR header, then too short
    assert probe.spin_until(lambda: newest('not_drawn /odom') >= 1, 30.0), (
        statuses[-1:], view.output())
    bad = Odometry()
    bad.pose.pose.position.x = math.nan
    bad.pose.pose.orientation.w = 1.0
    odom.publish(bad)
    assert probe.spin_until(lambda: 'not finite' in statuses[-1].message if statuses else
                            False, 30.0), (statuses[-1:], view.output())
    good = Odometry()
    good.pose.pose.orientation.w = 1.0
    odom.publish(good)
    assert probe.spin_until(lambda: newest('messages_drawn') >= 1, 30.0), statuses[-1]
    status = statuses[-1]
    values = {kv.key: int(kv.value) for kv in status.values}
    assert ord(status.level) == 1 and values['robots'] == 1, status       # WARN, one robot
    not_drawn = values['not_drawn /odom']
    assert 2 <= not_drawn <= truncated + 1 and values['messages_not_drawn'] == not_drawn
    # each problem logged at once, its repeats within the period suppressed and counted
    lines = [line for line in view.output().splitlines()
             if 'cannot draw a message of /odom' in line]
    assert any('not finite' in line for line in lines), view.output()
    assert 2 <= len(lines) <= not_drawn, lines
    if not_drawn > 2:
        assert probe.spin_until(lambda: newest('log_lines_suppressed') >= 1, 10.0), statuses[-1]
    assert view.stop(signal.SIGTERM) == 0, view.output()
    assert 'Traceback' not in view.output(), view.output()


def test_view_refuses_a_port_in_use_with_one_line():
    with socket.socket() as taken:
        taken.bind(('127.0.0.1', 0))
        taken.listen()
        port = taken.getsockname()[1]
        done = subprocess.run([sys.executable, '-m', 'twbmr_ros.apps.view', '--port',
                               str(port)], capture_output=True, text=True, timeout=60)
    assert done.returncode == 2, done.stderr
    assert done.stderr.strip().count('\n') == 0 and f'port {port}' in done.stderr


def pitch_at(t):
    """Return the pitch (rad) of the test bag's robots at time t (s): a known swing."""
    return 0.3 * math.sin(1.3 * t)


def write_bag(path, robots=('',), seconds=6.0, rate=100.0, with_odom=True,
              description=True, extra=()):
    """
    Write an mcap bag as ``record`` writes one: /clock and each robot's topics.

    ``extra``: more messages, ``(topic, type name, [(stamp ns, serialized bytes)])``.
    """
    from rclpy.serialization import serialize_message
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import get_typestore, Stores
    from sensor_msgs.msg import JointState
    from std_msgs.msg import String
    from twbmr_ros.core.physics.description import robot_description
    from twbmr_ros.core.physics.robot import RobotParams
    store = get_typestore(Stores.ROS2_JAZZY)
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        clock = writer.add_connection('/clock', 'rosgraph_msgs/msg/Clock', typestore=store)
        topics = {}
        for robot in robots:
            ns = f'/{robot}' if robot else ''
            topics[robot] = {leaf: writer.add_connection(f'{ns}/{leaf}', kind, typestore=store)
                             for leaf, kind in (('odom', 'nav_msgs/msg/Odometry'),
                                                ('joint_states', 'sensor_msgs/msg/JointState'),
                                                ('robot_description', 'std_msgs/msg/String'))
                             if (leaf != 'odom' or with_odom)
                             and (leaf != 'robot_description' or description)}
            if description:
                writer.write(topics[robot]['robot_description'], 0, serialize_message(
                    String(data=robot_description(RobotParams(), frame_prefix=ns[1:] + '/'
                                                  if robot else ''))))
        for k in range(int(seconds * rate)):
            stamp = k * NS // int(rate)
            t = stamp / NS
            msg = Clock()
            msg.clock.sec, msg.clock.nanosec = divmod(stamp, NS)
            writer.write(clock, stamp, serialize_message(msg))
            for index, robot in enumerate(robots):
                joints = JointState(name=['left_wheel_joint', 'right_wheel_joint',
                                          'body_pitch_joint'],
                                    position=[t, t, pitch_at(t)], effort=[1.0, -1.0, 0.0])
                joints.header.stamp = msg.clock
                writer.write(topics[robot]['joint_states'], stamp, serialize_message(joints))
                if with_odom:
                    odom = Odometry()
                    odom.header.stamp = msg.clock
                    odom.pose.pose.position.x = 0.2 * t + index
                    odom.pose.pose.orientation.w = 1.0
                    odom.twist.twist.linear.x = 0.2
                    writer.write(topics[robot]['odom'], stamp, serialize_message(odom))
        for topic, kind, messages in extra:
            connection = next((c for c in writer.connections
                               if (c.topic, c.msgtype) == (topic, kind)), None) or \
                writer.add_connection(topic, kind, typestore=store)
            for stamp, data in messages:
                writer.write(connection, stamp, data)


def run_view(*args):
    return subprocess.run([sys.executable, '-m', 'twbmr_ros.apps.view', '--port',
                           str(free_port()), *args], capture_output=True, text=True,
                          timeout=120, stdin=subprocess.DEVNULL)


def test_a_bag_that_cannot_be_played_exits_2_with_one_line(tmp_path):
    pytest.importorskip('viser')
    missing = run_view('--bag', str(tmp_path / 'nowhere'))
    no_odom = tmp_path / 'no_odom'
    write_bag(str(no_odom), seconds=0.5, with_odom=False)
    without = run_view('--bag', str(no_odom))
    corrupt = tmp_path / 'corrupt'
    corrupt.mkdir()
    (corrupt / 'metadata.yaml').write_text('rosbag2_bagfile_information: [not, a, bag')
    broken = run_view('--bag', str(corrupt))
    for done, words in ((missing, 'no bag at'), (without, 'has no odom'),
                        (broken, 'cannot read the bag')):
        assert done.returncode == 2, done.stderr
        assert words in done.stderr and done.stderr.strip().count('\n') == 0, done.stderr
        assert 'Traceback' not in done.stderr


def test_the_replay_scrubs_to_a_time_and_draws_the_bags_pitch(ros, tmp_path):
    need_browser()
    bag = str(tmp_path / 'bag')
    write_bag(bag, robots=('r1', 'r2'), description=False)
    view, url, probe = start_view(ros, '--bag', bag)
    browser = Browser()
    try:
        browser.load(url)
        browser.wait_text(lambda t: 'r1: upright' in t and 'r2: upright' in t)
        from selenium.webdriver.common.by import By
        from selenium.webdriver.common.keys import Keys
        fields = browser.driver.find_elements(By.CSS_SELECTOR, 'input:not([type="checkbox"])')
        scrub = [field for field in fields if field.is_displayed() and field.is_enabled()][0]
        scrub.send_keys(Keys.CONTROL, 'a')
        scrub.send_keys('4.23', Keys.ENTER)
        text = browser.wait_text(lambda t: status(t, 'r1')['t'] == pytest.approx(4.23))
        for robot, index in (('r1', 0), ('r2', 1)):
            shown = status(text, robot)
            assert shown['pitch'] == pytest.approx(math.degrees(pitch_at(4.23)), abs=0.01)
            assert shown['x'] == pytest.approx(0.2 * 4.23 + index, abs=1e-3)
        # the robots are drawn from the URDF of the default parameters (no robot_description)
        robot_pixels(browser)
        assert browser.requested_hosts() <= LOCAL, browser.requested_hosts()
    finally:
        browser.close()
    assert view.stop() == 0, view.output()


def malformed_messages():
    """Return a bag's ``extra`` of what the page cannot draw, and each topic's count."""
    from rclpy.serialization import serialize_message
    from std_msgs.msg import String
    nan_odom = Odometry()
    nan_odom.pose.pose.position.x = math.inf
    nan_odom.pose.pose.orientation.w = 1.0
    truncated = b'\x00\x01\x00\x00\x01\x00'          # a CDR header, then too short
    from sensor_msgs.msg import JointState
    nan_pitch = JointState(name=['body_pitch_joint'], position=[math.nan])
    return ((
        # bytes that do not deserialize and a pose that is not finite, on the robot's odom
        ('/odom', 'nav_msgs/msg/Odometry', [(NS // 2 + k, truncated) for k in range(3)]
         + [(NS, serialize_message(nan_odom))]),
        # a message of another type on a topic the page draws
        ('/cmd_vel', 'std_msgs/msg/String', [(2 * NS, serialize_message(String(data='go')))]),
        # a robot_description that does not deserialize, a pitch that is not finite
        ('/robot_description', 'std_msgs/msg/String', [(3 * NS, truncated)]),
        ('/joint_states', 'sensor_msgs/msg/JointState',
         [(3 * NS + 1, serialize_message(nan_pitch))]),
    ), {'/odom': 4, '/cmd_vel': 1, '/robot_description': 1, '/joint_states': 1})


def test_a_bags_malformed_messages_are_skipped_counted_and_said_once_per_topic(tmp_path):
    """Read in-process: the rest of the bag plays to its end as if they were not there."""
    pytest.importorskip('rosbags')
    from twbmr_ros.view.replay import Player, read_recording, skipped_lines
    extra, counts = malformed_messages()
    write_bag(str(tmp_path / 'bad'), seconds=4.0, extra=extra)
    write_bag(str(tmp_path / 'good'), seconds=4.0)
    bad, good = read_recording(str(tmp_path / 'bad')), read_recording(str(tmp_path / 'good'))
    assert {topic: count for topic, (count, _) in bad.skipped.items()} == counts
    assert good.skipped == {}
    assert sorted(zip(bad.times, bad.messages)) == sorted(zip(good.times, good.messages))
    lines = skipped_lines(bad)
    assert len(lines) == len(counts)
    for topic, words in (('/odom', 'ends early'), ('/cmd_vel', 'std_msgs/msg/String'),
                         ('/robot_description', 'robot_description'),
                         ('/joint_states', 'not finite')):
        line, = [line for line in lines if f' of {topic} ' in line]
        assert words in line and f'skipped {counts[topic]} message' in line, line
    # played through the malformed ones' times: the pose is the bag's last good odom
    player = Player(bad)
    player.playing = True
    player.advance(10.0)
    robot = player.state.robots['']
    assert player.position == pytest.approx(bad.duration)
    assert robot.pose[0] == pytest.approx(0.2 * bad.duration, abs=0.01)
    assert robot.pitch == pytest.approx(pitch_at(bad.duration), abs=0.01)


def test_view_plays_a_bag_with_malformed_messages_and_says_each_topic_once(ros, tmp_path):
    pytest.importorskip('viser')
    extra, counts = malformed_messages()
    bag = str(tmp_path / 'bad')
    write_bag(bag, seconds=1.5, extra=extra)
    view, _, probe = start_view(ros, '--bag', bag)
    statuses = []
    probe.subscribe(DiagnosticArray, '/diagnostics', lambda msg: statuses.extend(
        s for s in msg.status if s.hardware_id == 'twbmr_view'), DEEP)
    assert probe.spin_until(lambda: statuses, 30.0), view.output()
    values = {kv.key: kv.value for kv in statuses[-1].values}
    assert ord(statuses[-1].level) == 1, statuses[-1]           # WARN
    assert {key[len('not_drawn '):]: int(value) for key, value in values.items()
            if key.startswith('not_drawn ')} == counts, values
    assert int(values['messages_not_drawn']) == sum(counts.values()), values
    assert view.stop() == 0, view.output()
    output = view.output()
    assert 'Traceback' not in output, output
    for topic, count in counts.items():
        lines = [line for line in output.splitlines() if f'message{"s" if count > 1 else ""}'
                 f' of {topic} that the page cannot draw' in line]
        assert len(lines) == 1 and f'skipped {count} ' in lines[0], output


def test_view_plays_a_bag_file_and_a_one_odom_bag_and_refuses_an_empty_one(ros, tmp_path):
    pytest.importorskip('viser')
    from rosbags.rosbag2 import StoragePlugin, Writer
    bag = tmp_path / 'bag'
    write_bag(str(bag), seconds=0.5)
    one = tmp_path / 'one'
    write_bag(str(one), seconds=0.01)       # one sample: one /clock, joint_states and odom
    empty = tmp_path / 'empty'
    with Writer(str(empty), version=9, storage_plugin=StoragePlugin.MCAP):
        pass
    text = tmp_path / 'notes.txt'
    text.write_text('not a bag')
    for played in (next(bag.glob('*.mcap')), bag / 'metadata.yaml', one):
        view, _, _ = start_view(ros, '--bag', str(played))
        assert view.stop() == 0, view.output()
        assert 'robots: robot' in view.output() and 'Traceback' not in view.output()
    for refused, words in ((empty, 'has no odom'), (text, 'cannot read the bag')):
        done = run_view('--bag', str(refused))
        assert done.returncode == 2, done.stderr
        assert words in done.stderr and done.stderr.strip().count('\n') == 0, done.stderr


def test_view_refuses_a_bad_port_or_host_with_one_line():
    for args, words in ((['--port', '70000'], '70000 is not a port number'),
                        (['--port', 'abc'], "'abc' is not a port number"),
                        (['--host', '192.0.2.1'], 'cannot serve on 192.0.2.1')):
        done = subprocess.run([sys.executable, '-m', 'twbmr_ros.apps.view', *args],
                              capture_output=True, text=True, timeout=60)
        assert done.returncode == 2, done.stderr
        assert words in done.stderr and done.stderr.strip().count('\n') == 0, done.stderr


def test_view_says_a_typo_in_its_parameter_file_live_and_in_a_replay(ros, tmp_path):
    """
    A replay's bag has its robot_description: the file is read all the same, its typo said.

    Live, the view has no parameters of its own: a name of its file that no node has is
    said, with the closest, and listed in its status on /diagnostics.
    """
    pytest.importorskip('viser')
    bag = str(tmp_path / 'bag')
    write_bag(bag, seconds=0.5)
    params = tmp_path / 'typo.yaml'
    params.write_text('twbmr_simulator:\n  ros__parameters:\n    robot:\n'
                      '      body_mas: 41.0\n')
    view, _, _ = start_view(ros, '--bag', bag, '--ros-args', '--params-file', str(params))
    assert view.stop() == 0, view.output()
    assert 'body_mas' in view.output() and 'body_mass' in view.output(), view.output()
    mine = tmp_path / 'view.yaml'
    mine.write_text('twbmr_view:\n  ros__parameters:\n    use_sim_tme: true\n')
    view, _, probe = start_view(ros, '--ros-args', '--params-file', str(mine))
    statuses = []
    probe.subscribe(DiagnosticArray, '/diagnostics', lambda msg: statuses.extend(
        s for s in msg.status if s.hardware_id == 'twbmr_view'), DEEP)
    assert probe.spin_until(lambda: statuses, 30.0), view.output()
    assert {kv.key: kv.value for kv in statuses[-1].values}['unknown_parameters'] == \
        'use_sim_tme', statuses[-1]
    assert view.stop() == 0, view.output()
    assert 'unknown parameter use_sim_tme' in view.output() and 'use_sim_time?' in \
        view.output(), view.output()


def test_reset_finds_the_reset_of_a_simulator_in_a_namespace_and_says_a_missing_one(ros):
    """
    The one robot of a simulator started in a namespace (/solo: its odom is /solo/odom).

    Its reset is that simulator's ~/reset (/solo/twbmr_simulator/reset: there is no
    /solo/reset); a robot without a reset service is said on the page.  The page's reset
    button calls `ViewNode.reset`, run here in the test's process, as viser runs it.
    """
    pytest.importorskip('viser')
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from std_msgs.msg import Header
    from twbmr_ros.view.live import ViewNode
    sim = ros.start('simulator', params={'startup_timeout': 0.0},
                    extra_args=['--ros-args', '-r', '__ns:=/solo'])
    probe = ros.probe()
    resets = []
    probe.subscribe(Header, '/solo/sim_reset', lambda m: resets.append(stamp_ns(m.stamp)),
                    DEEP)
    rclpy.init(domain_id=ros.domain_id)
    view = ViewNode('127.0.0.1', free_port())
    executor = SingleThreadedExecutor()
    executor.add_node(view)

    def spin_until(predicate, timeout=30.0):
        end = time.monotonic() + timeout
        while not predicate() and time.monotonic() < end:
            executor.spin_once(timeout_sec=0.05)
            probe.spin_once(0.05)
        return predicate()

    try:
        assert spin_until(lambda: 'solo' in view.state.robots), sim.output()
        assert spin_until(lambda: probe.node.count_publishers('/solo/sim_reset') > 0)
        view.reset('solo')
        assert spin_until(lambda: resets and view.page.notice.content.startswith('reset: ok')), \
            (view.page.notice.content, sim.output())
        view.reset('nobody')
        assert view.page.notice.content.startswith('reset: no reset service of nobody'), \
            view.page.notice.content
    finally:
        view.stop()
        executor.shutdown()
        view.destroy_node()
        rclpy.shutdown()
