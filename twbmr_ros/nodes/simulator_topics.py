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
The simulator node's topics: each robot's publishers and subscriptions, and its /clock.

`RobotTopics` are one robot's sensor topics, its wheel_torques subscription (taken by the
node's wait set), its services and message encoders; `ClockOwner` publishes /clock while no
other node of the domain does (one simulation time per domain); `GraphWatch` finds another
publisher of a robot's topics (a second simulator) and of its wheel_torques (a second
controller, or one gone); `TopicPorts` are all of them as the ports of the simulator's run
(`twbmr_ros.core.simulator.run_loop.Ports`).  Wiring only:
what is published is the engine's (`twbmr_ros.core.simulator.engine`).
"""

from collections import Counter
import time

from nav_msgs.msg import Odometry
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Imu, JointState
from std_msgs.msg import Bool, Header, String
from std_srvs.srv import Trigger

from ..core.physics.description import robot_description
from ..core.physics.sensor_models import imu_covariances
from ..ros.conversions import (clock_bytes, description_msg, MessageError, paused_msg,
                               reset_event_msg, SensorEncoder, tf_message_type,
                               TransformEncoder, wheel_torques_sample)
from ..ros.fastpath import HotWait

NODE_NAME = 'twbmr_simulator'
SINGLE_ENTITY = 'twbmr'
"""The simulation standard's name of the one robot when ``robots`` names none."""
RELIABLE = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
# Sensors: reliable, and a history deep enough that a subscriber (a recorder) falling behind
# for a moment at several times real time loses nothing.
SENSOR_QOS = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
CLOCK_QOS = QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT)  # as TimeSource


class RobotTopics:
    """One robot's topics: publishers, its wheel_torques subscription, message encoders."""

    def __init__(self, node, index, name, config):
        self.name, self.index = name, index
        self.label = f'{name}/{NODE_NAME}' if name else node.get_fully_qualified_name()[1:]
        prefix = f'{name}/' if name else ''
        self.odom = node.create_publisher(Odometry, prefix + 'odom', SENSOR_QOS)
        self.imu = node.create_publisher(Imu, prefix + 'imu', SENSOR_QOS)
        self.joints = node.create_publisher(JointState, prefix + 'joint_states', SENSOR_QOS)
        self.wheel_odom = node.create_publisher(Odometry, prefix + 'wheel_odom', SENSOR_QOS)
        self.reset = node.create_publisher(Header, prefix + 'sim_reset', RELIABLE)
        self.paused = node.create_publisher(Bool, prefix + 'sim_paused', LATCHED)
        self.description = node.create_publisher(String, prefix + 'robot_description',
                                                 LATCHED)
        # What no other node should publish for this robot (robot_description is left out:
        # robot_state_publisher publishes it too).
        self.watched = (self.odom, self.imu, self.joints, self.wheel_odom, self.reset,
                        self.paused)
        self.torques = node.create_subscription(
            JointState, prefix + 'wheel_torques', lambda data: None, RELIABLE, raw=True,
            callback_group=node.hot_group)
        node.create_subscription(JointState, prefix + 'disturbance_torques',
                                 lambda data: node.on_disturbance(index, data), RELIABLE,
                                 raw=True)
        if name:
            node.create_service(Trigger, prefix + 'reset', lambda request, response:
                                node.on_reset(request, response, index))
        self.entity = name or SINGLE_ENTITY   # its name in the simulation standard's services
        self.saturation_mark = (0, 0)   # the engine's saturation counts at the last diagnostics
        self.configure(config)

    def configure(self, config):
        """Take a (new) configuration: the message templates and the URDF follow it."""
        self.config, frames = config, config.frames
        self.encoder = SensorEncoder(frames, imu_covariances(
            config.sensors.imu, config.physics_rate / config.steps_per_imu))
        self.description.publish(description_msg(robot_description(
            config.robot, frame_prefix=frames.frame_prefix, base_frame=frames.base_frame,
            imu_frame=frames.imu_frame, max_wheel_torque=config.max_wheel_torque)))

    def has_controller(self):
        return self.torques.get_publisher_count() > 0


class ClockOwner:
    """
    The simulator's /clock: published only while no other node of the domain publishes it.

    Two simulation times would corrupt the time of every node: of two simulators, the one
    later by (namespace, name) yields for good, and says why.
    """

    def __init__(self, node, publish_clock):
        self.node = node
        self.yielded = False        # another simulator owns /clock (set once, kept)
        self.publisher = node.create_publisher(Clock, '/clock', CLOCK_QOS) \
            if publish_clock else None

    def others(self):
        """Return the other nodes that publish /clock in this domain, as 'namespace/name'."""
        node = self.node
        me = (node.get_namespace(), node.get_name())
        return sorted({(info.node_namespace, info.node_name)
                       for info in node.get_publishers_info_by_topic('/clock')} - {me})

    def check(self, publish_clock):
        """Timer: with two /clock publishers, the one later by (namespace, name) yields."""
        if self.yielded or not publish_clock:
            return
        node, others = self.node, self.others()
        if others and min(others) < (node.get_namespace(), node.get_name()):
            self.give_way(others)
        elif others:
            node.warn_throttled('clock', f'another node publishes /clock as well: '
                                f'{others}; it should stop (it is told why in its log)')

    def claim(self, publish_clock):
        """At the start: yield at once to another /clock already in the domain."""
        others = self.others()
        if publish_clock and others and not self.yielded:
            self.give_way(others)

    def give_way(self, others):
        """Stop publishing /clock for good: another simulator in the domain owns it."""
        self.yielded = True
        names = ', '.join(f'{ns.rstrip("/")}/{name}' for ns, name in others)
        self.node.get_logger().error(
            f'another node publishes /clock in this ROS domain ({names}); two simulation '
            'times would corrupt the time of every node: this simulator does not publish '
            '/clock.  To simulate several robots with one simulation time, run one '
            'simulator with the robots parameter (robots: [robot1, robot2]); else give this '
            'simulator its own ROS_DOMAIN_ID, or set publish_clock: false')

    def send(self, stamp_ns, publish_clock):
        """Publish /clock at ``stamp_ns`` if this simulator publishes it (physics thread)."""
        wanted = publish_clock and not self.yielded
        if wanted and self.publisher is None:
            self.publisher = self.node.create_publisher(Clock, '/clock', CLOCK_QOS)
        elif not wanted and self.publisher is not None:
            self.node.destroy_publisher(self.publisher)
            self.publisher = None
        if self.publisher is not None:
            self.publisher.publish(clock_bytes(stamp_ns))


UNNAMED = 'a node that discovery has not named yet'
"""What a publisher whose node DDS discovery has not yet given a name is called (rmw's
``_NODE_NAME_UNKNOWN_``: its endpoint was seen before its node)."""


def publisher_names(node, topic):
    """Return the nodes that publish ``topic`` ('namespace/name', one per publisher), sorted."""
    return sorted(UNNAMED if info.node_name == '_NODE_NAME_UNKNOWN_'
                  else f'{info.node_namespace.rstrip("/")}/{info.node_name}'
                  for info in node.get_publishers_info_by_topic(topic))


class GraphWatch:
    """
    Who else publishes the robots' topics, and who publishes their wheel_torques.

    Two simulations of one robot corrupt each other (their samples interleave, the time
    jumps back), and two controllers of one robot drive it by turns: `check` says each once,
    as an ERROR, and when it ends; `problem` is what ``/diagnostics`` reports of it.  A
    controller whose wheel_torques publisher disappears is said too.
    """

    def __init__(self, node, robots):
        self.node, self.robots = node, robots
        self.others = [{} for _ in robots]      # per robot: {topic: other publishers}
        self.controllers = [() for _ in robots]  # per robot: its wheel_torques publishers

    def _others(self, robot):
        """Return ``{topic: names}`` of the nodes other than this one that publish them."""
        me, found = self.node.get_fully_qualified_name(), {}
        for publisher in robot.watched:
            names = publisher_names(self.node, publisher.topic_name)
            if me in names:
                names.remove(me)            # ours; a twin of the same name stays in
            if names:
                found[publisher.topic_name] = tuple(names)
        return found

    def check(self, starting):
        """
        Look at the graph and say what changed (timer).

        Return the line to end with if ``starting`` and another node publishes a robot's
        topics, else None.
        """
        logger = self.node.get_logger()
        for index, robot in enumerate(self.robots):
            name = robot.name or 'the robot'
            others = self._others(robot)
            if others and starting:
                return (f'another node publishes the topics of {name} in this ROS domain '
                        f'({describe(others)}): two simulations of one robot would corrupt '
                        'each other; not starting.  Stop the other one, or run this one in '
                        'its own namespace (-r __ns:=/name) or ROS_DOMAIN_ID')
            if names_of(others) - names_of(self.others[index]):     # someone new
                logger.error(
                    f'{name}: another node publishes its topics besides this simulator '
                    f'({describe(others)}): two simulations of one robot corrupt each other '
                    '(their samples interleave, the time jumps back, the robot falls).  Stop '
                    'the other one, or run each in its own namespace (-r __ns:=/name) or '
                    'ROS_DOMAIN_ID (said once; in /diagnostics while it lasts)')
            elif self.others[index] and not others:
                logger.info(f'{name}: no other node publishes its topics any more')
            self.others[index] = others
            self._check_controllers(index, name, tuple(publisher_names(
                self.node, robot.torques.topic_name)))
        return None

    def _check_controllers(self, index, name, controllers):
        """Say a second wheel_torques publisher of a robot, and one that is gone."""
        logger, before = self.node.get_logger(), self.controllers[index]
        self.controllers[index] = controllers
        gone = sorted((Counter(before) - Counter(controllers)).elements())
        if len(controllers) > 1 and Counter(controllers) - Counter(before):
            logger.error(
                f'{name}: {len(controllers)} nodes publish its wheel_torques '
                f'({", ".join(controllers)}): the simulator applies whichever command came '
                'last (in lockstep the newest answer), so no controller drives the robot as '
                'it means to.  Stop all but one: one controller per robot, in its namespace '
                '(said once; in /diagnostics while it lasts)')
        elif gone:
            logger.warning(
                f'{name}: {", ".join(gone)} no longer publishes its wheel_torques (the node '
                'ended, or DDS dropped one that was killed, about 20 s after it died); '
                + (f'{", ".join(controllers)} still does' if controllers else
                   'the robot has no controller now: its command goes to zero after '
                   'torque_timeout, and lockstep no longer waits for it'))

    def problem(self, index):
        """Return what /diagnostics reports of robot ``index``'s conflicts ('' if none)."""
        problems = []
        if self.others[index]:
            problems.append(f'another node publishes its topics ({describe(self.others[index])})')
        if len(self.controllers[index]) > 1:
            problems.append(f'{len(self.controllers[index])} nodes publish its wheel_torques '
                            f'({", ".join(self.controllers[index])})')
        return '; '.join(problems)


def names_of(others):
    """Return the set of nodes in ``{topic: names}``."""
    return {name for found in others.values() for name in found}


def describe(others):
    """Return ``{topic: names}`` as text: the nodes, and the topics they publish."""
    return f'{", ".join(sorted(names_of(others)))} on {", ".join(sorted(others))}'


class TopicPorts:
    """
    The simulator's topics, /clock and log as the ports of its run (`Ports`).

    Parameters
    ----------
    node : SimulatorNode
        The node (its logger, its ``warn_throttled``, ``stamp`` and current configuration).
    robots : list of RobotTopics
        Each robot's topics.
    config : SimulatorConfig
        The configuration at the start (``publish_tf``).
    throttle : LogThrottle
        The node's memory of the problems it logged.

    """

    def __init__(self, node, robots, config, throttle):
        self.node, self.robots, self._throttle = node, robots, throttle
        self.hot = HotWait(node, [robot.torques for robot in robots])
        self.clock_owner = ClockOwner(node, config.publish_clock)
        self._tf_pub = None
        tf_message = tf_message_type()      # None: no tf2_msgs, the simulator runs without /tf
        if config.publish_tf and tf_message is not None:
            self._tf_pub = node.create_publisher(tf_message, '/tf', SENSOR_QOS)
            self._tf_encoder = TransformEncoder(tf_message, [r.config.frames for r in robots])
        elif config.publish_tf:
            node.get_logger().warning('/tf is off: tf2_msgs is not installed here (install '
                                      'ros-jazzy-tf2-msgs); the simulator runs on without it')

    def wait(self, timeout):
        """Wait up to ``timeout`` s for wheel_torques; return the robots that have some."""
        return self.hot.wait(timeout)

    def wake(self):
        """End a `wait` under way at once."""
        self.hot.wake()

    def torques(self, index):
        """Return robot ``index``'s torque commands received (bad ones warned and dropped)."""
        commands = []
        while True:
            taken = self.hot.take_timed(index)
            if taken is None:
                return commands
            try:
                stamp_ns, torques = wheel_torques_sample(taken[0])
            except MessageError as err:
                self.node.warn_throttled('torques', f'dropped a wheel_torques message: '
                                         f'{err}; the last good command stays in force')
                continue
            commands.append((taken[1], torques, stamp_ns))

    def controlled(self, index):
        """Return whether a controller publishes robot ``index``'s wheel_torques."""
        return self.robots[index].has_controller()

    def publish(self, sample, again=False):
        """Publish a sample: odom, joint_states, wheel_odom (full), imu, and /tf (full)."""
        for robot, imu, wheels in zip(self.robots, sample.imu, sample.wheels):
            if sample.full or again:
                stamp = self.node.stamp(wheels.step)
                robot.odom.publish(robot.encoder.odom(wheels.truth, stamp))
                robot.joints.publish(robot.encoder.joint_states_measured(wheels, stamp))
                robot.wheel_odom.publish(robot.encoder.wheel_odom(wheels, stamp))
            robot.imu.publish(robot.encoder.imu_measured(imu, self.node.stamp(imu.step)))
        if sample.full and not again and self._tf_pub is not None:
            self._tf_pub.publish(self._tf_encoder.transforms(
                [w.truth for w in sample.wheels], self.node.stamp(sample.wheels[0].step)))

    def clock(self, step):
        """Publish /clock at ``step`` (if this simulator owns it)."""
        self.clock_owner.send(self.node.stamp(step), self.node.config.publish_clock)

    def claim_clock(self):
        """Take /clock at the start, or leave it to another simulator already there."""
        self.clock_owner.claim(self.node.config.publish_clock)

    def paused(self, paused):
        """Publish on every sim_paused topic, latched, whether the simulation is paused."""
        for robot in self.robots:
            robot.paused.publish(paused_msg(paused))

    def started_afresh(self, index, step):
        """Publish robot ``index``'s reset event (sim_reset) stamped ``step``."""
        robot = self.robots[index]
        robot.reset.publish(reset_event_msg(self.node.stamp(step), robot.config.frames.odom))

    def reconfigured(self, configs):
        """Take the robots' new configurations: message templates and URDFs."""
        for robot, (_, config) in zip(self.robots, configs):
            robot.configure(config)

    def log(self, level, text, key=None):
        """Log ``text`` at ``level``, through the throttle (``key``: its kind, `LogThrottle`)."""
        self._throttle.log(level, key, text, time.monotonic())
