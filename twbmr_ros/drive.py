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
``drive``: play a scripted sequence of (duration, v, w) cmd_vel steps, on simulation time.

Steps come from a YAML file (``--script FILE``, see config/demo_drive.yaml) or from the
command line (``--step DURATION V W`` repeated).  The node follows its ROS clock, simulation
time by default (``use_sim_time``; ``--wall-time`` to drive a real robot), so a scripted
experiment lasts the same simulated time at any real-time factor.  It waits for the clock and
for a cmd_vel subscriber, publishes the current step's command at ``--rate`` Hz, prints
progress, sends a final stop and exits 0.
"""

import argparse
import math
import sys

from geometry_msgs.msg import Twist, TwistStamped
import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, ReliabilityPolicy

RELIABLE = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)


class ScriptError(ValueError):
    """A drive script that cannot be played; the text says what is wrong."""


def parse_steps(raw_steps):
    """
    Validate a list of steps.

    Parameters
    ----------
    raw_steps : list
        Each item a mapping ``{duration: s, linear: m/s, angular: rad/s, label: str}``
        (``linear``/``angular`` default 0) or a sequence ``(duration, linear, angular)``.

    Returns
    -------
    tuple
        ``((duration, linear, angular, label), ...)`` with floats.

    Raises
    ------
    ScriptError
        Empty script, a non-finite number, a duration <= 0, or an unknown field.

    """
    if not raw_steps:
        raise ScriptError('the drive script has no steps')
    steps = []
    for index, raw in enumerate(raw_steps):
        where = f'step {index + 1}'
        if isinstance(raw, dict):
            unknown = set(raw) - {'duration', 'linear', 'angular', 'label'}
            if unknown:
                raise ScriptError(f'{where}: unknown field(s) {sorted(unknown)}; expected '
                                  'duration, linear, angular, label')
            if 'duration' not in raw:
                raise ScriptError(f'{where}: duration is missing')
            values = (raw['duration'], raw.get('linear', 0.0), raw.get('angular', 0.0))
            label = str(raw.get('label', where))
        else:
            values = tuple(raw)
            if len(values) != 3:
                raise ScriptError(f'{where}: expected (duration, linear, angular), got {raw!r}')
            label = where
        try:
            duration, linear, angular = (float(v) for v in values)
        except (TypeError, ValueError):
            raise ScriptError(f'{where}: duration, linear and angular must be numbers, '
                              f'got {values!r}') from None
        if not all(math.isfinite(v) for v in (duration, linear, angular)):
            raise ScriptError(f'{where}: values must be finite, got {values!r}')
        if duration <= 0.0:
            raise ScriptError(f'{where}: duration must be > 0 s, got {duration}')
        steps.append((duration, linear, angular, label))
    return tuple(steps)


def load_script(path):
    """Read the steps of a YAML drive script (a ``steps:`` list); see `parse_steps`."""
    import yaml
    try:
        with open(path) as handle:
            data = yaml.safe_load(handle)
    except OSError as err:
        raise ScriptError(f'cannot read drive script {path}: {err}') from None
    except yaml.YAMLError as err:
        raise ScriptError(f'drive script {path} is not valid YAML: {err}') from None
    if not isinstance(data, dict) or 'steps' not in data:
        raise ScriptError(f'drive script {path} must be a mapping with a "steps" list')
    return parse_steps(data['steps'])


def command_at(steps, elapsed):
    """
    Return the step in force ``elapsed`` seconds after the start, or None when done.

    Returns
    -------
    tuple or None
        ``(index, duration, linear, angular, label)``.

    """
    start = 0.0
    for index, (duration, linear, angular, label) in enumerate(steps):
        if elapsed < start + duration:
            return (index, duration, linear, angular, label)
        start += duration
    return None


class DriveNode(Node):
    """Publish the scripted commands on cmd_vel, following the node clock."""

    def __init__(self, steps, rate, stamped, sim_time, quiet=False):
        super().__init__('twbmr_drive', parameter_overrides=[
            Parameter('use_sim_time', value=sim_time)])
        self._steps = steps
        self._stamped = stamped
        self._quiet = quiet
        self._start_ns = None
        self._current = None
        self._stops_left = 5
        self.done = False
        msg_type = TwistStamped if stamped else Twist
        self._pub = self.create_publisher(msg_type, 'cmd_vel', RELIABLE)
        self.create_timer(1.0 / rate, self._tick)

    def _send(self, linear, angular, now):
        twist = Twist()
        twist.linear.x, twist.angular.z = linear, angular
        if self._stamped:
            msg = TwistStamped()
            msg.header.stamp = now.to_msg()
            msg.header.frame_id = 'base_link'
            msg.twist = twist
            twist = msg
        self._pub.publish(twist)

    def _tick(self):
        now = self.get_clock().now()
        if self._start_ns is None:
            if now.nanoseconds <= 0 or self._pub.get_subscription_count() == 0:
                return                      # no clock yet, or nobody listening yet
            self._start_ns = now.nanoseconds
            self.get_logger().info(f'starting a {len(self._steps)}-step drive script at '
                                   f't = {now.nanoseconds * 1e-9:.3f} s')
        elapsed = (now.nanoseconds - self._start_ns) * 1e-9
        step = command_at(self._steps, elapsed)
        if step is None:
            self._send(0.0, 0.0, now)
            self._stops_left -= 1
            if self._stops_left <= 0 and not self.done:
                self.done = True
                self.get_logger().info(f'drive script finished after {elapsed:.2f} s')
            return
        index, duration, linear, angular, label = step
        if index != self._current:
            self._current = index
            if not self._quiet:
                self.get_logger().info(
                    f'[{index + 1}/{len(self._steps)}] {label}: v = {linear:+.3f} m/s, '
                    f'w = {angular:+.3f} rad/s for {duration:g} s')
        self._send(linear, angular, now)


def build_parser():
    """Return the command-line parser."""
    parser = argparse.ArgumentParser(
        prog='drive', description='Play a scripted sequence of cmd_vel steps.')
    parser.add_argument('--script', help='YAML file with a "steps" list '
                        '(duration, linear, angular, label)')
    parser.add_argument('--step', nargs=3, action='append', type=float,
                        metavar=('DURATION', 'V', 'W'),
                        help='a step of DURATION s at V m/s and W rad/s (repeatable)')
    parser.add_argument('--rate', type=float, default=20.0,
                        help='publish rate of cmd_vel (Hz, default 20)')
    parser.add_argument('--stamped', action='store_true',
                        help='publish geometry_msgs/TwistStamped instead of Twist')
    parser.add_argument('--wall-time', action='store_true',
                        help='follow the wall clock instead of /clock (use_sim_time false)')
    parser.add_argument('--quiet', action='store_true', help='do not log each step')
    return parser


def main(args=None):
    """Parse the arguments, play the script, and exit 0 when it is done."""
    argv = sys.argv if args is None else args
    ros_args = rclpy.utilities.remove_ros_args(argv)[1:]
    options = build_parser().parse_args(ros_args)
    try:
        steps = ()
        if options.script:
            steps += load_script(options.script)
        if options.step:
            steps += parse_steps(options.step)
        if not steps:
            raise ScriptError('give --script FILE or at least one --step DURATION V W')
        if not (math.isfinite(options.rate) and options.rate > 0.0):
            raise ScriptError(f'--rate must be > 0 Hz, got {options.rate}')
    except ScriptError as err:
        print(f'drive: {err}', file=sys.stderr)
        return 2
    rclpy.init(args=argv)
    node = None
    try:
        node = DriveNode(steps, options.rate, options.stamped, not options.wall_time,
                         options.quiet)
        while rclpy.ok() and not node.done:
            rclpy.spin_once(node, timeout_sec=0.1)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
