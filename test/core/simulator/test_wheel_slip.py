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
The one-robot engine on a slippery ground: the slipping equations, what the sensors see.

* mu finite but large: the run is the rolling one (mu = .inf) bit for bit;
* a hard stop on ice (mu 0.15) slips: the encoders count the wheels' own spin, so the wheel
  odometry leaves odom by r times the wheels' angle offset, the IMU reads the chassis'
  true acceleration (the truth's finite differences), and the run repeats bit for bit;
* slip and a lateral skid (a turn past the friction circle) are said in the diagnostics;
* the engine of N robots at once runs each robot's slipping loop, bit for bit;
* a wheel that would lift off (its normal force <= 0) is counted and said.
"""

import math

import numpy as np
import pytest

from twbmr_ros.core.config_files import node_configs
from twbmr_ros.core.simulator import batch
from twbmr_ros.core.simulator.closed_loop import _run_nodes
from twbmr_ros.core.simulator.engine import lifting_wheels, simulation_status

NS = 1_000_000_000


def drive(v, w, until_s, every_ns=NS // 10):
    """Stamped cmd_vel ``(stamp, v, w)`` from 0 to ``until_s`` (s)."""
    return [(stamp, v, w) for stamp in range(0, int(until_s * NS), every_ns)]


def test_a_large_finite_friction_is_the_rolling_run_bit_for_bit():
    runs = []
    for mu in (math.inf, 1000.0):
        engine, controllers = node_configs((), simulator={'lockstep': True,
                                                          'terrain.friction': mu})
        samples = []
        state, _ = _run_nodes(engine, controllers, 1500, drive(0.8, 0.6, 2.0),
                              observe=lambda step: samples.append(step.sample))
        runs.append((state.robots[0].sim.state, [(s.imu, s.wheels) for s in samples]))
        assert state.robots[0].slip == (0, 0, 0)
    assert runs[0][0] == runs[1][0]
    assert runs[0][1] == runs[1][1]         # every sample the sensors read, the truth too


def brake(mu, torque=-10.0, samples=60):
    """At 1 m/s a hard stop: both wheels braked with ``torque`` (N m), no controller."""
    engine, _ = node_configs((), simulator={'terrain.friction': mu,
                                            'initial_state.velocity': 1.0})
    state = engine.start()
    state = engine.take_torques(state, 0, (torque, torque), 0, 0)
    rows = []
    for _ in range(samples):
        state, sample = engine.sample(state)
        rows.append((state.robots[0].sim, sample.wheels[0], engine.acceleration(state, 0)))
        state = engine.integrate(state, engine.steps_per_imu)
    return engine, state, rows


def test_a_hard_stop_on_ice_slips_and_the_sensors_see_the_wheels_spin():
    engine, state, rows = brake(0.15)
    r = engine.configs[0].robot.wheel_radius
    slipped = [(sim, wheels) for sim, wheels, _ in rows if sim.wheels.modes != (0, 0)]
    assert len(slipped) > len(rows) // 2
    assert state.robots[0].slip[0] == 2             # both wheels began to slip, once each
    for sim, wheels in slipped[1:]:
        # the encoders count each wheel's rotation: the rolling angle plus its offset
        rolling = sim.state.x / r
        assert wheels.positions[0] == pytest.approx(rolling + sim.wheels.offsets[0], abs=1e-9)
        # and joint_states' velocities its spin: slower than the ground's, braked
        spin = sim.state.velocity / r + sim.wheels.offset_rates[1]
        assert wheels.velocities[1] == pytest.approx(spin, abs=1e-9)
        assert wheels.velocities[1] < sim.state.velocity / r
        # braked, the wheels turn less than the ground: the wheel odometry falls behind odom
        # by r times the mean offset (a straight line: the yaw stays 0)
        lag = r * 0.5 * (sim.wheels.offsets[0] + sim.wheels.offsets[1])
        assert lag < 0.0
        assert wheels.pose[0] - wheels.truth.position[0] == pytest.approx(lag, abs=1e-9)
    # the IMU's acceleration is the truth's: the central difference of the speed (to its
    # O(dt^2) error, dt = 5 ms: below 0.01 of accelerations of 1 to 2 m/s^2)
    dt = engine.steps_per_imu / engine.config.physics_rate
    for before, now, after in zip(rows, rows[1:], rows[2:]):
        if before[0].wheels.modes == now[0].wheels.modes == after[0].wheels.modes != (0, 0):
            difference = (after[0].state.velocity - before[0].state.velocity) / (2.0 * dt)
            assert now[2].forward == pytest.approx(difference, abs=0.01)
    # the same run again: the same bits (the events located the same way)
    assert brake(0.15)[1].robots[0].sim == state.robots[0].sim
    # on a grippy floor the same stop does not slip
    assert brake(1.0)[1].robots[0].slip == (0, 0, 0)


def test_slip_is_said_in_the_diagnostics():
    engine, state, _ = brake(0.15, samples=10)
    level, message, values, _ = simulation_status(
        engine.config, engine.configs[0], state, 0, 1.0, (0, 0), {}, True)
    assert level == 'warn' and message.startswith('wheel slip: both wheels slipping')
    assert values['wheel_slipping'] == 'both wheels' and values['wheel_slips'] == '2'
    assert values['lateral_skidding'] == 'false' and values['lateral_skids'] == '0'
    # on a ground without slip there are no slip values at all
    engine, state, _ = brake(math.inf, samples=2)
    assert 'wheel_slips' not in simulation_status(
        engine.config, engine.configs[0], state, 0, 1.0, (0, 0), {}, True)[2]


@pytest.mark.parametrize('yaw_rate, skids', [(2.0, True), (0.5, False)])
def test_a_turn_past_the_friction_circle_is_a_lateral_skid_said(yaw_rate, skids):
    # v psi' = 2 m/s^2 needs more side force than mu g = 1.47 m/s^2 gives; 0.5 does not
    engine, _ = node_configs((), simulator={'terrain.friction': 0.15,
                                            'initial_state.velocity': 1.0,
                                            'initial_state.yaw_rate': yaw_rate})
    state = engine.integrate(engine.start(), 1)
    assert state.robots[0].sim.skidding is skids
    assert state.robots[0].slip[1] == int(skids)
    level, message, values, _ = simulation_status(
        engine.config, engine.configs[0], state, 0, 1.0, (0, 0), {}, True)
    assert ('lateral skid' in message) is skids and values['lateral_skidding'] == \
        str(skids).lower()


@pytest.mark.parametrize('traction', [False, True], ids=['controller', 'traction_control'])
def test_the_nodes_loop_of_n_robots_on_ice_is_each_robot_s_loop_bit_for_bit(traction):
    # Robots of different masses braking hard on ice, with the sensors (encoders, IMU)
    # and the controller core of the nodes' loop, as N robots at once (the engine of
    # arrays) and each alone: the same states, wheels and samples, bit for bit; and so
    # with the controller's traction control (its estimator on a bare IMU and the encoders).
    masses = (30.0, 55.0)
    engines, controllers = [], []
    bare = {'publish_orientation': False} if traction else {}
    for mass in masses:
        engine, control = node_configs((), simulator={
            'lockstep': True, 'terrain.friction': 0.12, 'initial_state.velocity': 1.0,
            'robot.body_mass': mass, **bare},
            controller={'robot.body_mass': mass, 'traction_control': traction})
        engines.append(engine)
        controllers.append(control[0])
    together, (answers,) = _run_nodes(*batch._nodes_batch(engines, controllers), 250,
                                      drive(0.0, 0.0, 1.0))
    sim = together.robots[0].sim
    assert np.all(together.robots[0].slip[0] > 0)       # every robot's wheels slipped
    if traction:                                        # and every controller saw it
        assert np.all(answers.traction.slips > 0)
    for i, (engine, control) in enumerate(zip(engines, controllers)):
        alone, (answer,) = _run_nodes(engine, [control], 250, drive(0.0, 0.0, 1.0))
        one = alone.robots[0]
        if traction:
            assert tuple(float(t[i]) for t in answers.traction[:3]) == \
                tuple(float(t) for t in answer.traction[:3])
        assert tuple(sim.state[:, i]) == tuple(one.sim.state)
        assert all(side[i] == value for side, value in zip(sim.wheels.offsets,
                                                           one.sim.wheels.offsets))
        assert tuple(int(m[i]) for m in sim.wheels.modes) == one.sim.wheels.modes
        assert tuple(int(count[i]) for count in together.robots[0].slip) == one.slip
        imu = together.robots[0].reading[1]
        assert tuple(float(a[i]) for a in imu.linear_acceleration) == \
            tuple(one.reading[1].linear_acceleration)
        wheels = together.robots[0].reading[2]
        assert tuple(float(p[i]) for p in wheels.positions) == tuple(one.reading[2].positions)


@pytest.mark.parametrize('mu', [math.inf, 0.9])
def test_a_wheel_lifting_off_in_a_fast_turn_is_counted_and_said(mu):
    # Turning left at v psi' = 16 m/s^2 the load moves to the outer (right) wheel past all
    # of it (the centrifugal moment m v psi' h against the weight's m g d / 2, h ~ r + l =
    # 0.34 m, d / 2 = 0.295 m: from about 8.5 m/s^2): the inner wheel would lift; at
    # v psi' = 0.25 m/s^2 nothing lifts.
    engine, _ = node_configs((), simulator={'terrain.friction': mu,
                                            'initial_state.velocity': 4.0,
                                            'initial_state.yaw_rate': 4.0})
    state = engine.start()
    for _ in range(3):
        state, _ = engine.sample(state)
        state = engine.integrate(state, 1)
    assert state.robots[0].lift_off == (1, True)        # begun once, lifting at every sample
    assert lifting_wheels(engine.dynamics[0], state.robots[0].sim,
                          engine.slip_models[0]) == 'left wheel'
    level, message, values, _ = simulation_status(
        engine.config, engine.configs[0], state, 0, 1.0, (0, 0), {}, True)
    assert level == 'warn' and 'wheel lift-off' in message
    assert values['wheel_lift_offs'] == '1' and values['wheel_lifting'] == 'true'
    engine, _ = node_configs((), simulator={'terrain.friction': mu,
                                            'initial_state.velocity': 0.5,
                                            'initial_state.yaw_rate': 0.5})
    state, _ = engine.sample(engine.start())
    assert state.robots[0].lift_off == (0, False)
    assert simulation_status(engine.config, engine.configs[0], state, 0, 1.0, (0, 0), {},
                             True)[2]['wheel_lifting'] == 'false'
