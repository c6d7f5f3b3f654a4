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
Lockstep closed loop as fast as possible: speed-up over real time and determinism.

Runs simulator (``lockstep: true``, ``real_time_factor: 0.0``), controller
(``cmd_vel_stamped: true``) and ``drive --stamped --lookahead`` as separate processes for
``--duration`` seconds of simulation time (default 60), twice, and prints the wall time of
each run, the speed-up over real time, and whether the two runs published bit-identical odom.
Run with the install tree sourced: ``python3 benchmarks/bench_lockstep.py``.
"""

import argparse
import os
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(os.path.dirname(HERE), 'test'))

from nav_msgs.msg import Odometry  # noqa: E402
from ros_harness import DEEP, next_domain_id, Probe, RosProcess  # noqa: E402


def run(duration):
    """One lockstep run; return ({stamp ns: odom values}, wall seconds)."""
    domain = next_domain_id()
    sim = RosProcess('simulator', domain, params={'lockstep': True, 'real_time_factor': 0.0})
    probe = Probe(domain, 'bench')
    received = []
    subscription = probe.node.create_subscription(Odometry, 'odom', received.append, DEEP)
    processes = [sim]
    try:
        if not probe.spin_until(lambda: subscription.get_publisher_count() > 0, 30.0):
            raise RuntimeError('no simulator: ' + sim.output())
        steps = []
        for _ in range(int(duration // 12) + 1):      # forward, turn, spin, stop
            steps += ['--step', '3', '1.0', '0.0', '--step', '3', '0.5', '0.5',
                      '--step', '3', '0.0', '3.14159', '--step', '3', '0.0', '0.0']
        drive = RosProcess('drive', domain, param_files=[], extra_args=[
            '--stamped', '--lookahead', '0.4', '--start-at', '2.0', '--quiet'] + steps)
        processes.append(drive)
        probe.spin_until(lambda: probe.node.count_publishers('cmd_vel') > 0, 30.0)
        processes.append(RosProcess('controller', domain, params={'cmd_vel_stamped': True}))
        if not probe.spin_until(lambda: bool(received), 30.0):
            raise RuntimeError('no odom: ' + sim.output())
        started = time.monotonic()
        limit = int(duration * 1e9)
        done = probe.spin_until(lambda: received[-1].header.stamp.sec >= duration, 600.0)
        wall = time.monotonic() - started
        if not done:
            raise RuntimeError('the run did not finish')
    finally:
        for process in processes:
            process.kill()
        probe.close()
    states = {}
    for msg in received:
        stamp = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
        if stamp <= limit:
            p, q, t = msg.pose.pose.position, msg.pose.pose.orientation, msg.twist.twist
            states[stamp] = (p.x, p.y, q.z, q.w, t.linear.x, t.angular.z)
    return states, wall


def main():
    """Print the figures."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument('--duration', type=float, default=60.0,
                        help='simulation seconds per run (default 60)')
    options = parser.parse_args()
    first, wall_first = run(options.duration)
    second, wall_second = run(options.duration)
    common = sorted(set(first) & set(second))
    differ = sum(1 for t in common if first[t] != second[t])
    print(f'lockstep closed loop, {options.duration:g} s of simulation time per run')
    for name, wall in (('run 1', wall_first), ('run 2', wall_second)):
        print(f'  {name}: {wall:6.2f} s wall, {options.duration / wall:5.2f}x real time')
    print(f'  odom samples compared: {len(common)} (received {len(first)} and {len(second)})')
    print(f'  samples that differ between the runs: {differ}'
          + ('  -> bit-identical' if common and not differ else ''))
    final = first[common[-1]] if common else None
    print(f'  final pose x {final[0]:+.6f} m, y {final[1]:+.6f} m' if final else '')
    return 0 if common and not differ else 1


if __name__ == '__main__':
    sys.exit(main())
