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
``record``: write topics to a rosbag2 directory (mcap) the way ``ros2 bag record`` does.

Where ros2bag is not installed (PyPI-only ROS), this records with rclpy raw subscriptions
(the serialized CDR bytes, which is what ``ros2 bag record`` stores) and writes them with the
``rosbags`` library.  Receive timestamps follow simulation time by default (as ``ros2 bag
record --use-sim-time``), so ``ros2 bag play --clock`` replays it meaningfully.

By default it records every topic that has a publisher (``ros2 bag record -a``: hidden topics
such as the actions' ``_action/`` ones excluded), ``--topics`` only those.  As ``ros2 bag
record`` it subscribes to a topic with the QoS its publishers offer (best effort if one of
them is best effort, transient local if all of them are, so that a latched ``/tf_static`` or
``robot_description`` published before is recorded too) and writes their offered QoS
profiles into the bag (``offered_qos_profiles`` of the metadata and of the mcap channel),
which ``ros2 bag play`` needs to offer ``/clock`` best effort and the latched topics
transient local again.

One thread records: it takes the serialized messages straight from a wait set
(`twbmr_ros.ros.fastpath.HotWait`) instead of executor callbacks, which cost about 0.1 ms
each where the free-running simulator publishes tens of thousands of messages per second.
Each batch it takes is written in the order the middleware received the messages, each
stamped with the simulation time of the newest ``/clock`` received before it (what rclpy's
time source would have said at that moment), or with its reception time on the system clock
(``--wall-time``).  The same thread looks for the requested topics every 0.2 s until all of
them are recorded (for every topic: as long as it runs); the executor in the main thread only
serves parameters.
"""

import argparse
import importlib
import os
import sys
import threading
import time

import rclpy
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rclpy.topic_or_service_is_hidden import topic_or_service_is_hidden
from rosgraph_msgs.msg import Clock

from ..ros.cdr import first_stamp_ns
from ..ros.fastpath import HotWait, NeverExecute
from ..ros.node_main import run_node, STOPPING

CLOCK_TOPIC = '/clock'
CLOCK_TYPE = 'rosgraph_msgs/msg/Clock'
CLOCK_QOS = QoSProfile(depth=1000, reliability=ReliabilityPolicy.BEST_EFFORT)
"""The recorder's /clock subscription, its time source: best effort like /clock itself,
deep enough to keep every message of a burst."""
DISCOVERY_PERIOD = 0.2   # s of wall time between two looks for new topics
IDLE_WAIT = 0.1          # s of wall time: the longest wait, so that a stop is seen soon
GATHER = 0.002           # s of wall time: at most one wake-up per this; messages gather


def message_class(type_name):
    """Return the Python class of a ROS type name such as ``nav_msgs/msg/Odometry``."""
    package, kind, name = type_name.split('/')
    return getattr(importlib.import_module(f'{package}.{kind}'), name)


def offered_qos(publishers) -> list:
    """
    Return the QoS profiles that publishers offer, as rosbags writes them into a bag.

    Parameters
    ----------
    publishers : sequence of rclpy.topic_endpoint_info.TopicEndpointInfo
        ``get_publishers_info_by_topic`` of a topic.

    Returns
    -------
    list of rosbags.interfaces.Qos
        One per publisher, as ``ros2 bag record`` takes them from the graph (history and
        depth are not part of what the graph says: ``unknown`` and 0, as there).

    """
    from rosbags.interfaces import (Qos, QosDurability, QosHistory, QosLiveliness,
                                    QosReliability, QosTime)

    def time(duration):
        return QosTime(*divmod(duration.nanoseconds, 1_000_000_000))

    return [Qos(QosHistory[qos.history.name], qos.depth, QosReliability[qos.reliability.name],
                QosDurability[qos.durability.name], time(qos.deadline), time(qos.lifespan),
                QosLiveliness[qos.liveliness.name], time(qos.liveliness_lease_duration),
                qos.avoid_ros_namespace_conventions)
            for qos in (info.qos_profile for info in publishers)]


def subscription_qos(publishers) -> QoSProfile:
    """
    Return the QoS of a recording subscription that matches every publisher of a topic.

    Reliable if all publishers are (best effort takes both), transient local if all are (it
    receives the message a latched publisher published before), as ``ros2 bag record``
    adapts its subscriptions; deep enough to keep every message of a burst.
    """
    profiles = [info.qos_profile for info in publishers]
    reliable = all(q.reliability == ReliabilityPolicy.RELIABLE for q in profiles)
    latched = bool(profiles) and all(q.durability == DurabilityPolicy.TRANSIENT_LOCAL
                                     for q in profiles)
    return QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE if reliable
                      else ReliabilityPolicy.BEST_EFFORT,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL if latched
                      else DurabilityPolicy.VOLATILE)


class BagRecorder(Node):
    """
    Subscribe raw to topics as they appear and write every message to an mcap bag.

    ``topics`` None: every topic that is not hidden, as ``ros2 bag record -a``.
    """

    def __init__(self, output, topics=None, sim_time=True, duration=0.0):
        super().__init__('twbmr_record')
        from rosbags.rosbag2 import StoragePlugin, Writer
        from rosbags.typesys import get_typestore, Stores
        if os.path.exists(output):
            raise FileExistsError(f'{output} exists; ros2 bag record refuses that too')
        self._typestore = get_typestore(Stores.ROS2_JAZZY)
        self._writer = Writer(output, version=9, storage_plugin=StoragePlugin.MCAP)
        self._writer.open()
        self._topics = None if topics is None else set(topics)
        self._output = output
        self._sim_time = sim_time
        self._end = time.monotonic() + duration if duration > 0 else None
        self._group = NeverExecute()
        self._subscriptions_hot = []     # in the order of the wait set's indices
        self._sinks = []                 # per subscription: [connection or None, is /clock]
        self._counts = []                # per subscription: messages written
        self._connections = {}           # topic -> connection (None: cannot be recorded)
        self._now_ns = 0                 # simulation time: the newest /clock (0 before it)
        self._clock_waiting = []         # (time, data) of /clock before its publisher is known
        self._stop = threading.Event()
        self._hot_lock = threading.Lock()   # guards replacing self._hot against wake()
        if sim_time:
            self._subscribe(Clock, CLOCK_TOPIC, CLOCK_QOS, None, is_clock=True)
        self._discover()
        self._hot = HotWait(self, self._subscriptions_hot)
        self._thread = threading.Thread(target=self._run, name='record', daemon=True)

    @property
    def counts(self) -> dict:
        """Return the number of messages written, by topic."""
        counts = {}
        for (connection, _), count in zip(self._sinks, self._counts):
            if connection is not None:
                counts[connection.topic] = count
        return counts

    # ---- the recording thread --------------------------------------------------------------
    def _subscribe(self, msg_type, topic, qos, connection, is_clock=False):
        self._subscriptions_hot.append(self.create_subscription(
            msg_type, topic, lambda data: None, qos, raw=True, callback_group=self._group))
        self._sinks.append([connection, is_clock])
        self._counts.append(0)

    def _complete(self) -> bool:
        return self._topics is not None and self._topics.issubset(self._connections)

    def _wanted(self, topic) -> bool:
        if self._topics is None:
            return not topic_or_service_is_hidden(topic)
        return topic in self._topics

    def _discover(self) -> bool:
        """Subscribe to the requested topics that have a publisher now; True if any was new."""
        added = False
        for topic, types in self.get_topic_names_and_types():
            if not self._wanted(topic) or topic in self._connections or not types:
                continue
            type_name = types[0]
            try:
                msg_type = message_class(type_name) if type_name in self._typestore.types \
                    else None
            except (ImportError, AttributeError):
                msg_type = None
            if msg_type is None:
                self.get_logger().warning(
                    f'cannot record {topic}: unknown type {type_name} (not in the Jazzy type '
                    'store of rosbags, or its Python module not installed)')
                self._connections[topic] = None
                continue
            publishers = self.get_publishers_info_by_topic(topic)
            if not publishers:
                continue        # known only from subscribers (our own /clock one): wait
            if topic == CLOCK_TOPIC and self._sim_time:
                self._record_clock(publishers)  # the time source records it as well
                continue
            connection = self._writer.add_connection(
                topic, type_name, typestore=self._typestore,
                offered_qos_profiles=offered_qos(publishers))
            self._connections[topic] = connection
            self._subscribe(msg_type, topic, subscription_qos(publishers), connection)
            added = True
        return added

    def _run(self):
        try:
            discover_at = time.monotonic() + DISCOVERY_PERIOD
            woke = 0.0
            while not self._stop.is_set():
                now = time.monotonic()
                if now < woke + GATHER:
                    time.sleep(woke + GATHER - now)      # let the next messages gather
                complete = self._complete()
                if not complete and time.monotonic() >= discover_at:
                    if self._discover():
                        with self._hot_lock:
                            self._hot.close()
                            self._hot = HotWait(self, self._subscriptions_hot)
                    discover_at = time.monotonic() + DISCOVERY_PERIOD
                wait = IDLE_WAIT if complete else max(0.0, min(
                    IDLE_WAIT, discover_at - time.monotonic()))
                if self._hot.wait(wait):
                    woke = time.monotonic()
                    self._drain()
            self._drain()           # what arrived before the stop
        except Exception as err:    # noqa: B902 - the context may go away under us at exit
            if not self._stop.is_set() and not STOPPING.is_set() and self.context.ok():
                self.get_logger().fatal(f'recording stopped: {err!r}')
                raise

    def _drain(self):
        """Take every waiting message and write them in the order they were received."""
        take = self._hot.take_info
        batch = []
        for index in range(len(self._sinks)):
            while True:
                taken = take(index)
                if taken is None:
                    break
                batch.append((taken[1]['received_timestamp'], index, taken[0]))
        if not batch:
            return
        batch.sort(key=_received)
        write, sinks, counts = self._writer.write, self._sinks, self._counts
        sim_time, now_ns = self._sim_time, self._now_ns
        for received, index, data in batch:
            connection, is_clock = sinks[index]
            if is_clock:
                now_ns = first_stamp_ns(data)
                if connection is None and self._wanted(CLOCK_TOPIC):
                    connection = self._record_clock(
                        self.get_publishers_info_by_topic(CLOCK_TOPIC))
                    if connection is None:
                        self._clock_waiting.append((now_ns if sim_time else received, data))
                        continue
            if connection is not None:
                write(connection, now_ns if sim_time else received, data)
                counts[index] += 1
        self._now_ns = now_ns

    def _record_clock(self, publishers):
        """
        Record /clock (the time source's subscription) from now on; return its connection.

        Called at its first message, or when the graph shows its publisher, whichever comes
        first; None while the graph does not show the publisher (whose offered QoS the bag
        needs): the messages received until then wait in ``_clock_waiting`` and are written
        with it.

        The time source's subscription takes /clock from the start, and a message is proof
        of a publisher that the graph may not show yet: waiting for the graph (the next look
        for topics, `DISCOVERY_PERIOD`) before taking them lost the first /clock messages
        from the bag while the other topics were recorded already.
        """
        if not publishers:
            return None
        connection = self._writer.add_connection(
            CLOCK_TOPIC, CLOCK_TYPE, typestore=self._typestore,
            offered_qos_profiles=offered_qos(publishers))
        self._connections[CLOCK_TOPIC] = self._sinks[0][0] = connection
        for stamp, data in self._clock_waiting:
            self._writer.write(connection, stamp, data)
        self._counts[0] += len(self._clock_waiting)
        self._clock_waiting = []
        return connection

    # ---- the main thread -------------------------------------------------------------------
    def start(self):
        """Start the recording thread."""
        self._thread.start()

    def expired(self) -> bool:
        """Return True once the recording duration (wall time) is over."""
        return self._end is not None and time.monotonic() >= self._end

    def stop(self):
        """Stop the recording thread, finish the bag (writes metadata.yaml), say what it holds."""
        self._stop.set()
        with self._hot_lock:
            self._hot.wake()
        if self._thread.is_alive():
            self._thread.join(timeout=10.0)
        self._hot.close()
        self._writer.close()
        counts = ', '.join(f'{t} {n}' for t, n in sorted(self.counts.items()))
        print(f'record: wrote {self._output}: {counts}', flush=True)


def _received(item):
    return item[0]


def main(args=None):
    """Record until the duration is over or SIGINT/SIGTERM; exit 0."""
    argv = sys.argv if args is None else args
    parser = argparse.ArgumentParser(prog='record', description=__doc__.splitlines()[1])
    parser.add_argument('--output', '-o', required=True, help='bag directory to create')
    parser.add_argument('--topics', nargs='+', metavar='TOPIC',
                        help='record only these (default: every topic that has a publisher '
                        'and is not hidden, as ros2 bag record -a)')
    parser.add_argument('--duration', type=float, default=0.0,
                        help='stop after this many wall seconds (0: until interrupted)')
    parser.add_argument('--wall-time', action='store_true',
                        help='stamp messages with their reception time on the system clock '
                             'instead of /clock')
    options = parser.parse_args(rclpy.utilities.remove_ros_args(argv)[1:])
    if os.path.exists(options.output):
        print(f'record: {options.output} exists; ros2 bag record refuses that too',
              file=sys.stderr)
        return 1
    return run_node(lambda: BagRecorder(options.output, options.topics,
                                        not options.wall_time, options.duration),
                    'twbmr_record', argv, until=BagRecorder.expired)


if __name__ == '__main__':
    sys.exit(main())
