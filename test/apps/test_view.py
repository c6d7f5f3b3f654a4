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


def start_view(ros, *args):
    port = free_port()
    view = ros.start('view', param_files=[], extra_args=['--port', str(port), *args])
    probe = ros.probe('view_probe')
    assert probe.spin_until(lambda: f'http://127.0.0.1:{port}' in view.output() or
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
    end = time.monotonic() + timeout
    while True:
        pixels = browser.screenshot()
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
        # the camera followed (the page's follow toggle is on at first): the robot, 0.2 m and
        # more away from where it was first drawn, is still drawn where it was in the view
        # (it would have moved by about 0.2 m / 2.3 m of the camera's distance: 5 % or more)
        assert odom[max(odom)].pose.pose.position.x > 0.2
        moved, _, _, _ = robot_pixels(browser)
        rows, cols = blue.nonzero()
        rows_after, cols_after = moved.nonzero()
        shift = (cols_after.mean() - cols.mean(), rows_after.mean() - rows.mean())
        assert abs(shift[0]) < 0.025 * width and abs(shift[1]) < 0.025 * height, shift
        # nothing the page loaded came from elsewhere than this machine
        assert browser.requested_hosts() <= LOCAL, browser.requested_hosts()
    finally:
        browser.close()
    assert view.stop() == 0, view.output()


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
              description=True):
    """Write an mcap bag as ``record`` writes one: /clock and each robot's topics."""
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
