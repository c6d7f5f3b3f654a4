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
from rclpy.clock import Clock, ClockType
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, ReliabilityPolicy

from ..core.drive_script import (command_at, load_script, parse_steps, ScriptError,
                                 stamped_script, STOPS)
from ..ros.conversions import cmd_vel_msg
from ..ros.node_main import run_node

RELIABLE = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
AHEAD = QoSProfile(depth=10_000, reliability=ReliabilityPolicy.RELIABLE)
"""Sent ahead of time, the whole script may be in flight at once: keep all of it."""
ACK_WAIT = 10.0
"""Seconds to wait at the end for the subscribers to acknowledge every command."""
WAITING_NOTE = 5.0
"""Seconds of wall time the start may wait before the node says what it waits for."""


class DriveNode(Node):
    """Publish the scripted commands on cmd_vel, following the node clock."""

    def __init__(self, steps, rate, stamped, sim_time, quiet=False, start_at=None,
                 lookahead=0.0, subscribers=1):
        super().__init__('twbmr_drive', parameter_overrides=[
            Parameter('use_sim_time', value=sim_time)])
        self._steps = steps
        self._stamped = stamped
        self._quiet = quiet
        self._start_ns = None
        self._current = None
        self._stops_left = STOPS
        self._start_at = start_at
        self._subscribers = subscribers
        self._lookahead_ns = int(round(lookahead * 1e9))
        self._period_ns = int(round(1e9 / rate))
        self._ahead = None              # the commands not yet sent (lookahead mode)
        self.done = False
        msg_type = TwistStamped if stamped else Twist
        self._pub = self.create_publisher(msg_type, 'cmd_vel',
                                          AHEAD if lookahead > 0.0 else RELIABLE)
        # Sent ahead of time, the commands need no simulation clock that runs (a paused
        # simulation, or one waiting for its controller): tick on the wall clock then.
        ahead = Clock(clock_type=ClockType.STEADY_TIME) if lookahead > 0.0 else None
        self.create_timer(1.0 / rate, self._tick, clock=ahead)
        self._note = self.create_timer(WAITING_NOTE, self._say_waiting,
                                       clock=Clock(clock_type=ClockType.STEADY_TIME))

    def _send(self, linear, angular, stamp_ns):
        self._pub.publish(cmd_vel_msg(linear, angular, stamp_ns if self._stamped else None))

    def _tick(self):
        now_ns = self.get_clock().now().nanoseconds
        if self._start_ns is None:
            if self._waiting_for(now_ns):
                return                      # no clock yet, or not everyone listening yet
            if self._start_at is not None:
                self._start_ns = int(round(self._start_at * 1e9))
                if now_ns > self._start_ns:
                    self.get_logger().warning(
                        f'the clock ({now_ns * 1e-9:.3f} s) is already past --start-at '
                        f'{self._start_at} s: the script starts late')
            else:
                self._start_ns = now_ns
            self.get_logger().info(f'a {len(self._steps)}-step drive script starts at '
                                   f't = {self._start_ns * 1e-9:.3f} s')
        if self._lookahead_ns > 0:
            # Stamped commands sent ahead of their time, on a fixed grid of stamps: the
            # controller applies each from its stamp, whenever it arrived.
            if self._ahead is None:
                self._ahead = list(stamped_script(self._steps, self._start_ns,
                                                  self._period_ns))
            while self._ahead and self._ahead[0][0] <= now_ns + self._lookahead_ns:
                self._publish(*self._ahead.pop(0))
        elif now_ns >= self._start_ns:
            step = command_at(self._steps, (now_ns - self._start_ns) * 1e-9)
            self._publish(now_ns, *((None, 0.0, 0.0) if step is None
                                    else (step[0], step[2], step[3])))

    def _waiting_for(self, now_ns: int) -> list:
        """Return what the start still waits for: the first /clock, subscribers ([]: none)."""
        what = []
        if now_ns <= 0 and self._start_at is None:
            what.append('the first /clock (use_sim_time: is a simulator running?)')
        listening = self._pub.get_subscription_count()
        if listening < self._subscribers:
            what.append(f'{self._subscribers} subscribers of cmd_vel (--subscribers; '
                        f'{listening} so far)')
        return what

    def _say_waiting(self):
        """Wall-clock timer, once: say what the start waits for, if it still waits."""
        self._note.cancel()
        what = [] if self._start_ns is not None else self._waiting_for(
            self.get_clock().now().nanoseconds)
        if what:
            self.get_logger().info(f'waiting for {" and ".join(what)}')

    def _publish(self, stamp_ns, index, linear, angular):
        """Send one command of the script (``index`` None: a stop after its end)."""
        self._send(linear, angular, stamp_ns)
        if index is None:
            self._stops_left -= 1
            if self._stops_left <= 0 and not self.done:
                if not self._pub.wait_for_all_acked(Duration(seconds=ACK_WAIT)):
                    self.get_logger().warning('not every command was acknowledged by the '
                                              f'subscribers within {ACK_WAIT:g} s')
                self.done = True
                self.get_logger().info('drive script finished after '
                                       f'{(stamp_ns - self._start_ns) * 1e-9:.2f} s')
        elif index != self._current:
            self._current = index
            duration, _, _, label = self._steps[index]
            if not self._quiet:
                self.get_logger().info(
                    f'[{index + 1}/{len(self._steps)}] {label}: v = {linear:+.3f} m/s, '
                    f'w = {angular:+.3f} rad/s for {duration:g} s')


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
    parser.add_argument('--start-at', type=float, default=None, metavar='T',
                        help='start the script at clock time T (s) instead of as soon as the '
                        'clock runs and cmd_vel has its subscribers (for reproducible runs)')
    parser.add_argument('--subscribers', type=int, default=1, metavar='N',
                        help='start once cmd_vel has N subscribers, e.g. 2 for a controller '
                        'and a recorder that must record the whole script (default 1)')
    parser.add_argument('--lookahead', type=float, default=0.0, metavar='S',
                        help='with --stamped: send each command S seconds before its stamp, '
                        'on a fixed grid of stamps (deterministic with a controller that '
                        'applies stamped commands from their stamp); 0 = send on time')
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
        if not (math.isfinite(options.lookahead) and options.lookahead >= 0.0):
            raise ScriptError(f'--lookahead must be >= 0 s, got {options.lookahead}')
        if options.subscribers < 1:
            raise ScriptError(f'--subscribers must be >= 1, got {options.subscribers}')
        if options.lookahead > 0.0 and not options.stamped:
            raise ScriptError('--lookahead needs --stamped (a Twist has no stamp)')
    except ScriptError as err:
        print(f'drive: {err}', file=sys.stderr)
        return 2
    return run_node(lambda: DriveNode(steps, options.rate, options.stamped,
                                      not options.wall_time, options.quiet, options.start_at,
                                      options.lookahead, options.subscribers),
                    'twbmr_drive', argv, until=lambda node: node.done)


if __name__ == '__main__':
    sys.exit(main())
