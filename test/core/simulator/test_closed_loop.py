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
On a slope every in-process loop measures the pitch as the controller node reads its imu.

The node's IMU gives the orientation of the body in gravity-aligned ``odom``, and the
controller reads the pitch of it: the pitch from the vertical.  The model's state carries
the pitch from the plane's normal.  Facing ``psi`` on a plane inclined by ``a`` that rises
along ``beta``, the vertical seen in the chassis frame is ``(sin a cos(psi - beta),
-sin a sin(psi - beta), cos a)``; turned into the body frame by the pitch ``theta`` about
the axle, its forward component vanishes at ``theta = atan2(sin a cos(psi - beta), cos a)``,
so the pitch from the vertical is ``theta - atan2(sin a cos(psi - beta), cos a)``.
"""

from dataclasses import replace
import math

from helpers import random_states
import numpy as np
import pytest

from twbmr_ros.core.config_files import node_configs
from twbmr_ros.core.controller import supervisor as node
from twbmr_ros.core.physics.robot import RobotParams
from twbmr_ros.core.physics.terrain import plane, stack_planes, Terrain
from twbmr_ros.core.simulator import batch
from twbmr_ros.core.simulator.closed_loop import exact_measurement, imu_measurement, received
from twbmr_ros.core.simulator.scenario import Manoeuvre, simulate, simulator_config
from twbmr_ros.core.xp import ARRAY, SCALAR


def pitch_from_vertical(state, slope, direction):
    """Return the pitch from the vertical (rad), see the module docstring."""
    lean = math.atan2(math.sin(slope) * math.cos(state[4] - direction), math.cos(slope))
    return state[3] - lean


def random_grounds(count, seed):
    """Return ``count`` terrains: random slopes and ascent directions, the first flat."""
    rng = np.random.default_rng(seed)
    return [Terrain(slope=0.0 if i == 0 else rng.uniform(0.0, 1.4),
                    slope_direction=rng.uniform(-4.0, 4.0)) for i in range(count)]


def test_on_a_slope_the_loops_measure_what_the_controller_node_reads_of_its_imu():
    states = random_states(8, seed=3, pitch_max=1.2)
    for state, terrain in zip(states, random_grounds(len(states), seed=4)):
        # The simulator's engine with ideal sensors, started at the state, and the
        # controller's core decoding its imu and odom as the node does.
        engine, (controller,) = node_configs(simulator={
            'lockstep': True, 'terrain.slope': terrain.slope,
            'terrain.slope_direction': terrain.slope_direction,
            'initial_state.pitch': state.pitch, 'initial_state.yaw': state.yaw,
            'initial_state.velocity': state.velocity,
            'initial_state.pitch_rate': state.pitch_rate,
            'initial_state.yaw_rate': state.yaw_rate})
        begun = engine.begin_period(engine.start())
        started = begun.robots[0].sim.state
        begun, sample = engine.sample(begun)
        odometry, wheels, imu = received(engine, sample, 0)
        ctrl = node.initial_controller(controller)
        ctrl, _ = node.receive_odometry(controller, ctrl, odometry)
        _, values, paired = node.measure(controller, ctrl, imu)
        assert paired
        ground = plane(terrain)
        expected = pitch_from_vertical(started, terrain.slope, terrain.slope_direction)
        for measure in (exact_measurement, imu_measurement):
            measured = measure(started, ground, SCALAR)
            np.testing.assert_allclose(measured, values, rtol=0, atol=1e-12)
            assert measured[0] == pytest.approx(expected, abs=1e-12)
            assert measured[1:] == tuple(started[5:])
    # The flat floor: the state's pitch itself, bit for bit (the golden runs).
    assert exact_measurement(states[0], plane(Terrain()), SCALAR) == tuple(
        states[0][i] for i in (3, 5, 6, 7))


def test_the_measurement_of_n_robots_is_each_robot_s_bit_for_bit():
    count = 9
    terrains = random_grounds(count, seed=6)
    terrains[4] = Terrain(slope_direction=1.0)                 # flat among slopes
    states = np.array([tuple(s) for s in random_states(count, seed=5)]).T.copy()
    ground = stack_planes([plane(t) for t in terrains])
    for measure in (exact_measurement, imu_measurement):
        together = measure(states, ground, ARRAY)
        for i, terrain in enumerate(terrains):
            alone = measure(tuple(states[:, i]), plane(terrain), SCALAR)
            assert tuple(float(row[i]) for row in together) == alone
    flat = exact_measurement(states, ground, ARRAY)[0][[0, 4]]
    assert flat.tolist() == states[3, [0, 4]].tolist()


def test_the_batch_on_slopes_is_the_single_robot_loop_and_measures_from_the_vertical():
    # Three robots, flat, up the fall line and across it, started perpendicular to the plane
    # at rest: the controller reads the lean back of the slope at once and holds on.
    terrains = [Terrain(), Terrain(slope=0.1), Terrain(slope=0.1, slope_direction=1.2)]
    manoeuvre = Manoeuvre(duration=1.0, commands=((0.0, 0.0, 0.0),))
    robot = RobotParams()
    result = batch.simulate_batch([robot] * 3, manoeuvre, record=batch.STATE_ROWS,
                                  record_every=1, terrain=terrains)
    for i, terrain in enumerate(terrains):
        sim_config = replace(simulator_config(robot, manoeuvre), terrain=terrain)
        trace = simulate(robot, manoeuvre, sim_config=sim_config)
        for j, name in enumerate(batch.STATE_ROWS):
            assert np.array_equal(result.records[name][:, i], trace.states[:, j])
        # The first answer (in force from the second physics step) is to the lean back from
        # the vertical: the wheels drive back under the body, where the flat loop, reading
        # the pitch from the plane's normal, would give nothing.
        if i:
            assert pitch_from_vertical(trace.states[0], terrain.slope,
                                       terrain.slope_direction) < 0.0
            assert np.sum(trace.motor[2]) < 0.0
        else:
            assert np.array_equal(trace.motor[2], [0.0, 0.0])
