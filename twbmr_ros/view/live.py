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
The live page's node: every robot of the running simulation, found by its topics.

A robot is a namespace with an ``odom`` of type nav_msgs/msg/Odometry (``/odom`` the one
unnamed robot, ``/r1/odom`` robot ``r1``), as ``record`` and the simulator name them.  Its
odom, joint_states, cmd_vel and robot_description are subscribed to serialized, best
effort with a short history, in a callback group no executor takes from: a wall-clock timer
of `FRAME_RATE` takes what arrived and draws the page, so that a free-running simulation
publishing thousands of messages per second costs the view no more than a paced one (it
keeps the newest of each burst).  /clock gives the simulation time and the measured
real-time factor.  A message it cannot draw (malformed, or with a pose that is not finite)
is logged (throttled, with a count) and counted, per topic, in its status on /diagnostics
(`DIAGNOSTIC_PERIOD`).  The controls publish cmd_vel (at `COMMAND_RATE` while a slider is off
zero, then zero) and disturbance_torques, and call the simulator's ``~/pause``,
``~/step`` and ``reset`` services: the ones a user calls with ``ros2 service call``.
"""

import time

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import Twist, TwistStamped
from nav_msgs.msg import Odometry
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import JointState
from std_msgs.msg import String
from std_srvs.srv import SetBool, Trigger

from .feed import feed, FEEDS, page_status, robot_of, STAMPED_CMD_VEL
from .page import Page, robot_label
from ..core.config_files import unknown_parameter_text, unknown_parameters
from ..core.view_state import ViewState
from ..ros.conversions import cmd_vel_msg, diagnostics_msg, MessageError
from ..ros.fastpath import NeverExecute
from ..ros.node_main import LogThrottle

__all__ = ['COMMAND_RATE', 'DIAGNOSTIC_PERIOD', 'FRAME_RATE', 'HARDWARE_ID', 'PUSH_DURATION',
           'ViewNode']

FRAME_RATE = 25.0
"""Frames per second of wall time the page is drawn at."""
COMMAND_RATE = 20.0
"""cmd_vel messages per second while a drive slider is held off zero."""
PUSH_DURATION = 0.2
"""s (on the node's clock: simulation time with use_sim_time) of a push's torque pulse."""
DIAGNOSTIC_PERIOD = 1.0
"""s of wall time between two statuses of the view on /diagnostics."""
HARDWARE_ID = 'twbmr_view'
"""The ``hardware_id`` of the view's status on /diagnostics."""
DISCOVERY_PERIOD = 0.5
"""s of wall time between two looks for new robots."""
SERVICE_WAIT = 2.0
"""s of wall time a control waits for its service to be served (a client made at the click)."""
STOPS = 3
"""Zero commands sent when a drive is released (one lost does not leave the robot driving)."""
TYPES = {'nav_msgs/msg/Odometry': Odometry, 'sensor_msgs/msg/JointState': JointState,
         'std_msgs/msg/String': String, 'geometry_msgs/msg/Twist': Twist,
         STAMPED_CMD_VEL: TwistStamped}
LATEST = QoSProfile(depth=20, reliability=ReliabilityPolicy.BEST_EFFORT)
LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
RELIABLE = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)


class ViewNode(Node):
    """The ``view`` node: feeds a `ViewState` from the graph and draws it on a `Page`."""

    def __init__(self, host: str, port: int):
        super().__init__('twbmr_view')
        self.state = ViewState()
        self.log = LogThrottle(self.get_logger())
        self._group = NeverExecute()
        self._feeds = []            # (topic, type name, subscription)
        self._seen = set()
        self._commands = {}                 # robot -> zero commands left to send
        self._outputs = {}               # (robot, leaf) -> publisher
        self._callers = {}                  # service name -> client
        self._drawn = 0                     # messages given to the state
        self._rejected = {}                 # topic -> messages it could not draw
        self._last_rejected = ''
        self._subscribe('/clock', 'rosgraph_msgs/msg/Clock', ClockMsg,
                        QoSProfile(depth=20, reliability=ReliabilityPolicy.BEST_EFFORT))
        self.page = Page(host, port, actions=self)
        wall = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(1.0 / FRAME_RATE, self._frame, clock=wall)
        self.create_timer(1.0 / COMMAND_RATE, self._send_commands, clock=wall)
        self.create_timer(DISCOVERY_PERIOD, self._discover, clock=wall)
        self._diagnostics = self.create_publisher(DiagnosticArray, '/diagnostics', RELIABLE)
        self.create_timer(DIAGNOSTIC_PERIOD, self._publish_diagnostics, clock=wall)
        # the view has no parameters of its own: a name given to it that no node of the
        # package has (a typo in its file) is said once and listed in its status
        # (rclpy keeps the parameters given to the node in this attribute only)
        self._unknown = unknown_parameters(key for key in self._parameter_overrides
                                           if not self.has_parameter(key))
        for name, closest in self._unknown:
            self.get_logger().warning(unknown_parameter_text(name, closest))
        self._discover()

    # ---- the graph and the messages --------------------------------------------------------
    def _subscribe(self, topic, type_name, msg_type, qos):
        subscription = self.create_subscription(msg_type, topic, lambda data: None, qos,
                                                raw=True, callback_group=self._group)
        self._feeds.append((topic, type_name, subscription))
        self._seen.add(topic)

    def _discover(self):
        """Subscribe to the topics of robots that appeared (a timer)."""
        for topic, types in self.get_topic_names_and_types():
            if topic in self._seen or robot_of(topic) is None:
                continue
            leaf = robot_of(topic)[1]
            wanted = FEEDS[leaf]
            type_name = next((t for t in types if t == wanted or (
                leaf == 'cmd_vel' and t == STAMPED_CMD_VEL)), None)
            if type_name is None:
                continue
            if leaf == 'robot_description':
                qos = LATCHED
            else:
                qos = LATEST
            self._subscribe(topic, type_name, TYPES[type_name], qos)
            if leaf == 'odom':
                self.get_logger().info(f'found robot {robot_label(robot_of(topic)[0])} '
                                       f'({topic})')

    def _take(self):
        """Feed the state with everything that arrived."""
        wall = time.monotonic()
        for topic, type_name, subscription in self._feeds:
            handle = subscription.handle
            while True:
                with handle:
                    taken = handle.take_message(subscription.msg_type, True)
                if taken is None:
                    break
                try:
                    feed(self.state, topic, type_name, taken[0], wall)
                except MessageError as err:
                    self._rejected[topic] = self._rejected.get(topic, 0) + 1
                    self._last_rejected = f'cannot draw a message of {topic}: {err}'
                    self.log.log('warning', topic, self._last_rejected + ' (it is skipped; '
                                 'fix its publisher)', wall)
                else:
                    self._drawn += 1

    def _frame(self):
        """Take the new messages and draw the page (a wall-clock timer)."""
        self._take()
        now = time.monotonic()
        self.log.flush(now)
        self.page.draw(self.state, now)

    def _publish_diagnostics(self):
        """Publish the view's status: the messages drawn and those it could not draw."""
        level, message, values = page_status(
            self._drawn, self._rejected, f'the newest: {self._last_rejected}',
            len(self.state.robots), self.log.suppressed)
        if self._unknown:
            values['unknown_parameters'] = ', '.join(name for name, _ in self._unknown)
        self._diagnostics.publish(diagnostics_msg(self.get_clock().now().nanoseconds, [(
            f'{self.get_fully_qualified_name()[1:]}: page', HARDWARE_ID, level, message,
            values)]))

    # ---- the controls (called from viser's threads) ----------------------------------------
    def _publisher(self, robot, leaf):
        key = (robot, leaf)
        if key not in self._outputs:
            topic = f'/{robot}/{leaf}' if robot else f'/{leaf}'
            if leaf == 'cmd_vel':
                stamped = any(info.topic_type == STAMPED_CMD_VEL for info
                              in self.get_subscriptions_info_by_topic(topic))
                msg_type = TwistStamped if stamped else Twist
            else:
                msg_type = JointState
            self._outputs[key] = (self.create_publisher(msg_type, topic, RELIABLE),
                                  msg_type is TwistStamped)
        return self._outputs[key]

    def _send_commands(self):
        """
        Publish the drive sliders' commands (a wall-clock timer at `COMMAND_RATE`).

        A robot's command is sent while a slider is off zero, then `STOPS` zeros.  The
        sliders are read here, not in their callbacks, which viser runs in a pool of threads,
        in any order.
        """
        stamp = self.get_clock().now().nanoseconds
        for robot, (v, w) in self.page.commands().items():
            if v != 0.0 or w != 0.0:
                self._commands[robot] = STOPS
            elif self._commands.get(robot, 0) > 0:
                self._commands[robot] -= 1
            else:
                continue
            publisher, stamped = self._publisher(robot, 'cmd_vel')
            publisher.publish(cmd_vel_msg(v, w, stamp if stamped else None))

    def push(self, robot, torque):
        """Put ``torque`` (N m) on both wheels for `PUSH_DURATION` on the node's clock."""
        publisher, _ = self._publisher(robot, 'disturbance_torques')
        publisher.publish(JointState(effort=[torque, torque]))
        self.page.say(f'push: {torque:g} N m on {robot_label(robot)} for {PUSH_DURATION:g} s')
        timer = None

        def end():
            publisher.publish(JointState(effort=[0.0, 0.0]))
            timer.cancel()
            self.destroy_timer(timer)

        timer = self.create_timer(PUSH_DURATION, end)

    def _simulators(self, services) -> list:
        """Return the node names of the simulators (their ``~/pause`` and ``~/step``)."""
        return [name[:-len('/pause')] for name, types in sorted(services.items())
                if name.endswith('/pause') and 'std_srvs/srv/SetBool' in types
                and 'std_srvs/srv/Trigger' in services.get(name[:-len('pause')] + 'step', ())]

    def _service(self, what, robot=None):
        """
        Return the service of a control (None: no simulator has it).

        ``pause`` and ``step``: the simulator's.  ``reset`` of a robot: ``/<robot>/reset``
        (a robot of the simulator's ``robots``), else the ``~/reset`` of the simulator in
        the robot's namespace (the one robot of a simulator, in the root or in a namespace).
        """
        services = dict(self.get_service_names_and_types())
        simulators = self._simulators(services)
        if robot is None:
            return f'{simulators[0]}/{what}' if simulators else None
        own = f'/{robot}/reset'
        if robot and 'std_srvs/srv/Trigger' in services.get(own, ()):
            return own
        namespace = f'/{robot}' if robot else ''
        return next((f'{simulator}/reset' for simulator in simulators
                     if simulator.rpartition('/')[0] == namespace), None)

    def _call(self, what, kind, request, robot=None):
        service = self._service(what, robot)
        if service is None:
            self.page.say(f'{what}: no simulator found (no ~/pause and ~/step services)'
                          if robot is None else f'{what}: no reset service of '
                          f'{robot_label(robot)} (' + (f'no /{robot}/reset, and ' if robot else '')
                          + 'no simulator in its namespace)')
            return
        if service not in self._callers:
            self._callers[service] = self.create_client(kind, service)
        client = self._callers[service]
        if not client.wait_for_service(timeout_sec=SERVICE_WAIT):
            self.page.say(f'{what}: {service} did not answer within {SERVICE_WAIT:g} s '
                          '(is the simulator still there?)')
            return
        future = client.call_async(request)

        def done(future):
            try:
                answer = future.result()
            except Exception as err:    # noqa: B902 - the call failed: say it
                self.page.say(f'{what}: {service} failed: {err}')
                return
            text = f'{what}: {"ok" if answer.success else "refused"}' + (
                f' ({answer.message})' if answer.message else '')
            self.page.say(text)
            if what == 'pause' and answer.success:
                self.state.paused = request.data
            if not answer.success:
                self.get_logger().warning(f'{service}: {text}')

        future.add_done_callback(done)

    def pause(self, paused):
        """Call the simulator's ``~/pause`` (true pauses, false resumes)."""
        self._call('pause', SetBool, SetBool.Request(data=paused))

    def step(self):
        """Call the simulator's ``~/step``."""
        self._call('step', Trigger, Trigger.Request())

    def reset(self, robot):
        """Call the robot's reset: ``/<robot>/reset``, or its simulator's ``~/reset``."""
        self._call('reset', Trigger, Trigger.Request(), robot)

    def stop(self):
        """Stop serving the page (at the node's stop)."""
        self.page.stop()
