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

"""The nodes' log throttle (`twbmr_ros.ros.node_main.LogThrottle`), in-process."""

import os
import subprocess
import sys

from twbmr_ros.ros.node_main import LogThrottle, similar, WARN_PERIOD


class Lines:
    """A logger as rclpy's has it (info, warning, error), that keeps the lines."""

    def __init__(self):
        self.lines = []

    def info(self, text):
        self.lines.append(('info', text))

    def warning(self, text):
        self.lines.append(('warning', text))

    def error(self, text):
        self.lines.append(('error', text))


def test_lines_that_differ_only_in_their_numbers_are_one_problem():
    assert similar('r2 fell at t = 3.205 s (pitch -1.571 rad)') == \
        similar('r2 fell at t = 17.000 s (pitch +1.2e-3 rad)')
    assert similar('r1 fell at t = 3.205 s') != similar('r2 fell at t = 3.205 s')
    assert similar('failed: <Foo object at 0x7f3ad2>') == similar('failed: <Foo object at 0x55e1>')
    assert similar('ignored a cmd_vel: linear.x is nan') != \
        similar('ignored a cmd_vel: angular.z is inf')


def test_a_flood_is_one_line_per_period_each_saying_how_many_were_suppressed():
    logger = Lines()
    throttle = LogThrottle(logger)
    # A sample every 1/256 s for 5 s of wall time: the time went backwards at each, and
    # the pitch of each is beyond fall_angle (the controller's two floods of the issue).
    for k in range(1280):
        now = 100.0 + k / 256
        throttle.log('info', 'time_backwards', 'simulation time went backwards (a new '
                     'simulation): starting afresh', now)
        throttle.log('error', 'fell', f'fallen: |pitch| = {1.0 + k * 1e-3:.3f} rad > '
                     'fall_angle 0.5 rad', now)
    backwards = [text for level, text in logger.lines if 'backwards' in text]
    fell = [(level, text) for level, text in logger.lines if 'fallen' in text]
    # At 0, 2 and 4 s: the first at once, each later one with the count since the one before.
    assert len(backwards) == len(fell) == 3, logger.lines
    assert backwards[0] == 'simulation time went backwards (a new simulation): starting afresh'
    assert backwards[1].endswith('(511 similar lines suppressed in the last 2.0 s)')
    assert fell[1] == ('error', 'fallen: |pitch| = 1.512 rad > fall_angle 0.5 rad (511 similar '
                       'lines suppressed in the last 2.0 s)')
    assert throttle.suppressed == 2 * (1280 - 3)
    # The flood stops: once its period is over, the newest suppressed line is said with the
    # count of the rest; nothing before (the period not over), nothing more after.
    last = 100.0 + 1279 / 256
    throttle.flush(104.0 + WARN_PERIOD - 0.01)
    assert len(logger.lines) == 6
    throttle.flush(last + WARN_PERIOD)
    assert logger.lines[6:] == [
        ('info', 'simulation time went backwards (a new simulation): starting afresh (the '
         'newest of 255 similar lines suppressed in the last 3.0 s)'),
        ('error', 'fallen: |pitch| = 2.279 rad > fall_angle 0.5 rad (the newest of 255 similar '
         'lines suppressed in the last 3.0 s)')]
    throttle.flush(last + 10.0)
    assert len(logger.lines) == 8


def test_another_problem_of_the_same_kind_and_another_robot_are_said_at_once():
    logger = Lines()
    throttle = LogThrottle(logger)
    throttle.log('warning', 'torques', 'dropped a wheel_torques message: effort[0] is nan', 1.0)
    throttle.log('warning', 'torques', 'dropped a wheel_torques message: effort[0] is nan', 1.1)
    throttle.log('warning', 'torques', 'dropped a wheel_torques message: 3 efforts', 1.2)
    throttle.log('error', None, 'r1 fell at t = 1.000 s', 1.3)
    throttle.log('error', None, 'r2 fell at t = 1.000 s', 1.3)
    throttle.log('info', 'enable', 'disabled: zero torque', 1.4)
    throttle.log('info', 'enable', 'enabled: balancing', 1.5)
    assert [text for _, text in logger.lines] == [
        'dropped a wheel_torques message: effort[0] is nan',
        'dropped a wheel_torques message: 3 efforts', 'r1 fell at t = 1.000 s',
        'r2 fell at t = 1.000 s', 'disabled: zero torque', 'enabled: balancing']
    assert throttle.suppressed == 1


def test_many_problems_at_once_are_each_said_and_none_is_lost_from_the_count():
    logger = Lines()
    throttle = LogThrottle(logger, keep=8)
    for k in range(20):            # 20 kinds at once: more than it remembers
        throttle.log('warning', f'kind{k}', 'a problem', 0.0)
    throttle.log('warning', 'kind19', 'a problem', 0.5)
    assert len(logger.lines) == 20 and throttle.suppressed == 1
    throttle.flush(0.0 + WARN_PERIOD)
    assert logger.lines[-1] == ('warning', 'a problem (the newest of 1 similar line '
                                f'suppressed in the last {WARN_PERIOD:.1f} s)')


def test_rclpys_throttle_is_not_the_same_so_the_nodes_keep_their_own():
    # rclpy's throttle_duration_sec, in a process of its own (its lines go to the C stderr):
    # one line per call site and period, so the second robot's fall is never said, and no
    # count of what was suppressed.
    code = ('import rclpy.logging\n'
            'log = rclpy.logging.get_logger("probe")\n'
            'for k in range(3):\n'
            '    for robot in ("r1", "r2"):\n'
            '        log.warning(f"{robot} fell at {k}", throttle_duration_sec=60.0)\n')
    env = dict(os.environ, RCUTILS_LOGGING_BUFFERED_STREAM='0')
    run = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                         env=env, timeout=120)
    assert run.returncode == 0, run.stderr
    said = [line for line in run.stderr.splitlines() if '[probe]' in line]
    assert len(said) == 1 and said[0].endswith('r1 fell at 0'), run.stderr
    # The nodes' throttle: each robot's fall at once, then the count of the others.
    logger = Lines()
    throttle = LogThrottle(logger)
    for k in range(3):
        for robot in ('r1', 'r2'):
            throttle.log('warning', 'fell', f'{robot} fell at {k}', 100.0 + 0.1 * k)
    throttle.flush(100.0 + WARN_PERIOD + 1.0)
    assert [text for _, text in logger.lines[:2]] == ['r1 fell at 0', 'r2 fell at 0']
    assert [text.split(' (')[0] for _, text in logger.lines[2:]] == ['r1 fell at 2',
                                                                     'r2 fell at 2']
    assert all('the newest of 2 similar lines suppressed' in text for _, text in logger.lines[2:])
