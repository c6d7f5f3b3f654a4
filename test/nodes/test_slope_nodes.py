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
Two robots on two grounds over DDS, and a slope set while one drives (issue 32).

The installed simulator with two robots, ``r2`` on a ramp (``r2.terrain.slope``) and ``r1``
on the flat floor, each balanced by its own controller node in its namespace, in lockstep;
the drive script drives ``r2`` up the ramp.  Paused while it drives, ``r2.terrain.slope`` is
set steeper with a plain ``set_parameters`` call and the simulation resumed: the new plane
holds from the next publish period, the robot keeps its place on the plane (odom's pose is
that place on the new plane), and it goes on balancing.
"""

import math

from nav_msgs.msg import Odometry
from ros_harness import DEEP, LOCKSTEP_PACE
from std_srvs.srv import SetBool

NS = 1_000_000_000
SIMULATOR = 'twbmr_simulator'
ROBOTS = ('r2', 'r1')
"""The drive script drives the first: r2, on the ramp."""
SLOPE, STEEPER = 0.1, 0.15
SCRIPT = ('--stamped', '--lookahead', '12', '--start-at', '3.0', '--quiet',
          '--step', '8.0', '0.3', '0.0')
"""Stand 3 s, then up the ramp at 0.3 m/s (r2's controller, sent ahead)."""


def stamp(msg):
    return msg.header.stamp.sec * NS + msg.header.stamp.nanosec


def keep(store):
    """Return a callback that keeps each message in ``store`` by its stamp."""
    return lambda msg: store.__setitem__(stamp(msg), msg)


def place_on_plane(msg, slope):
    """Return odom's pose as the point of a plane rising along +x by ``slope`` (m): x_P, z - h."""
    p = msg.pose.pose.position
    along = p.x / math.cos(slope)
    return along, p.z - math.sin(slope) * along


def test_two_grounds_stand_and_a_slope_set_while_driving_holds_from_the_next_period(ros):
    probe = ros.probe()
    odom = {robot: {} for robot in ROBOTS}
    for robot in ROBOTS:
        probe.subscribe(Odometry, f'{robot}/odom', keep(odom[robot]), DEEP)
    sim = ros.start('simulator', params={
        'lockstep': True, 'real_time_factor': LOCKSTEP_PACE, 'start_paused': True,
        'robots': list(ROBOTS), 'r2.terrain.slope': SLOPE, 'r2.initial_state.pitch': SLOPE})
    assert probe.spin_until(lambda: all(0 in store for store in odom.values()), 30.0), \
        sim.output()
    controllers = [ros.start('controller', params={'cmd_vel_stamped': True,
                                                   'odom_frame_integral': True},
                             extra_args=['--ros-args', '-r', f'__ns:=/{robot}'])
                   for robot in ROBOTS]
    drive = ros.start('drive', param_files=[],
                      extra_args=list(SCRIPT) + ['--ros-args', '-r', f'__ns:=/{ROBOTS[0]}'])
    assert drive.wait_exit(60.0) == 0, drive.output()
    assert probe.spin_until(lambda: 'answered the first sample' in sim.output(), 30.0), \
        sim.output() + ''.join(c.output() for c in controllers)
    assert probe.wait_for_publishers(), sim.output()
    pause = probe.node.create_client(SetBool, f'/{SIMULATOR}/pause')
    response = probe.call(pause, SetBool.Request(data=False))
    assert response is not None and response.success, response

    # Driving up the ramp at 6 s: pause, set the steeper ramp, resume.
    assert probe.spin_until(lambda: max(odom['r2']) >= 6 * NS, 120.0), sim.output()
    response = probe.call(pause, SetBool.Request(data=True))
    assert response is not None and response.success, response
    # What was published before the pause arrives: the newest sample until it stays the same.
    paused_at = None
    for _ in range(30):
        if paused_at == max(odom['r2']):
            break
        paused_at = max(odom['r2'])
        probe.spin_for(1.0)
    else:
        raise AssertionError(f'odom goes on after the pause: {sim.output()}')
    (result,) = probe.set_parameters(SIMULATOR, {'r2.terrain.slope': STEEPER})
    assert result.successful, result.reason
    response = probe.call(pause, SetBool.Request(data=False))
    assert response is not None and response.success, response
    end = paused_at + 4 * NS
    assert probe.spin_until(lambda: all(max(store) >= end for store in odom.values()), 120.0), \
        sim.output()
    for process in [sim] + controllers:
        process.interrupt()
    for process in [sim] + controllers:
        assert process.wait_exit(30.0) == 0, process.output()
        assert 'Traceback' not in process.output(), process.output()

    r1, r2 = odom['r1'], odom['r2']
    # Both stand on their own ground: r1 on the floor (z = 0), r2 on the ramp at its height.
    for store, slope in ((r1, 0.0), (r2, SLOPE)):
        standing = [store[s] for s in sorted(store) if 2.5 * NS <= s <= 3 * NS]
        assert all(abs(m.twist.twist.linear.x) < 0.01 for m in standing)
        assert all(abs(place_on_plane(m, slope)[1]) < 1e-9 for m in standing)
    assert all(abs(r1[s].pose.pose.position.z) < 1e-12 for s in r1)
    # r2 drives up its ramp, at its height, up to the pause; from the next publish period on
    # the steeper ramp holds: odom is its place on that plane ...
    period = min(b - a for a, b in zip(sorted(r2), sorted(r2)[1:]))
    before = [s for s in sorted(r2) if 3 * NS < s <= paused_at]
    after = [s for s in sorted(r2) if s > paused_at]
    assert r2[before[-1]].twist.twist.linear.x > 0.2
    assert all(abs(place_on_plane(r2[s], SLOPE)[1]) < 1e-9 for s in before)
    assert after[0] == paused_at + period
    assert all(abs(place_on_plane(r2[s], STEEPER)[1]) < 1e-9 for s in after)
    # ... the place it had on the old one, moved on by one period of driving ...
    old = place_on_plane(r2[paused_at], SLOPE)[0]
    new = place_on_plane(r2[after[0]], STEEPER)[0]
    speed = r2[paused_at].twist.twist.linear.x
    assert abs(new - old - speed * period / NS) < 0.1 * speed * period / NS
    # ... and it goes on balancing up the steeper ramp.
    assert all(abs(r2[s].twist.twist.linear.x - 0.3) < 0.1 for s in after[-200:])
