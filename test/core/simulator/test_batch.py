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
The vectorised core against the single-robot code, to 1e-12.

The batch runs the single-robot functions on arrays (`ARRAY`, one column per robot) with the
constants and gains stacked by `twbmr_ros.core.simulator.batch`.  Dynamics: `second_derivatives`
and `rk4_step` on arrays against `Dynamics.accelerations` and `Dynamics.step` for robots of
all model variants at once; physics: `simulation.physics_step` on arrays against
`simulation.physics_step` of one robot (clipping, disturbance, fall); controller: `law` on
arrays against `law` of one robot (saturation and anti-windup, fall, invalid measurements);
closed loop: `batch.simulate_batch` against `scenario.simulate`.  Plus the marking of
impossible robots and the shape errors.
"""

from dataclasses import replace
import math

from helpers import batch_law, random_robots, random_states
import numpy as np
import pytest

from twbmr_ros.core.config_files import configs_from_parameters, node_parameters
from twbmr_ros.core.controller.config import ControllerConfig
from twbmr_ros.core.controller.law import ControllerState, law
from twbmr_ros.core.controller.lqr import design_lqr
from twbmr_ros.core.physics.model import (Dynamics, MODEL_VARIANTS, rk4_step,
                                          second_derivatives, State)
from twbmr_ros.core.physics.robot import RobotParams
from twbmr_ros.core.physics.terrain import Terrain
from twbmr_ros.core.simulator import batch
from twbmr_ros.core.simulator.engine import Engine
from twbmr_ros.core.simulator.scenario import (_run_manoeuvre, InvalidCommandError,
                                               InvalidDisturbanceError, InvalidDurationError,
                                               Manoeuvre, simulate, simulator_config)
from twbmr_ros.core.simulator.simulation import (physics_step, SimulationState, SimulatorConfig,
                                                 TimedInput)
from twbmr_ros.core.xp import ARRAY

TOLERANCE = 1e-12
DT = 1e-3


VARIANTS = [MODEL_VARIANTS[i % len(MODEL_VARIANTS)] for i in range(24)]
PITCH, YAW, VELOCITY, PITCH_RATE, YAW_RATE = (batch.STATE_ROWS.index(name) for name in (
    'pitch', 'yaw', 'velocity', 'pitch_rate', 'yaw_rate'))


def batch_rk4(co, states, torques, dt):
    """One RK4 step of N robots as `physics_step` takes it on arrays, shape (8, N)."""
    return ARRAY.pack(rk4_step(co, states, torques[0], torques[1], dt, ARRAY.sin, ARRAY.cos),
                      states)


def test_stack_and_unstack_states_round_trip():
    states = random_states(5, pitch_max=0.4)
    stacked = batch.stack_states(states)
    assert stacked.shape == (8, 5)
    assert batch.unstack_states(stacked) == tuple(states)


def test_batch_coefficients_are_the_per_robot_coefficients():
    robots = random_robots(len(VARIANTS))
    co = batch.batch_coefficients(robots, VARIANTS)
    for i, (robot, variant) in enumerate(zip(robots, VARIANTS)):
        single = Dynamics(robot, variant).co
        for name in single._fields:
            assert getattr(co, name)[i] == float(getattr(single, name)), name


def test_accelerations_equal_the_single_robot_model():
    robots, states = random_robots(len(VARIANTS)), random_states(len(VARIANTS), pitch_max=0.4)
    torques = np.random.default_rng(3).uniform(-10, 10, (2, len(robots)))
    co = batch.batch_coefficients(robots, VARIANTS)
    stacked = batch.stack_states(states)
    got = second_derivatives(co, ARRAY.sin(stacked[PITCH]), ARRAY.cos(stacked[PITCH]),
                             stacked[VELOCITY], stacked[PITCH_RATE], stacked[YAW_RATE],
                             torques[0], torques[1], ARRAY.sin(stacked[YAW]),
                             ARRAY.cos(stacked[YAW]))
    for i, (robot, variant, state) in enumerate(zip(robots, VARIANTS, states)):
        expected = Dynamics(robot, variant).accelerations(state, tuple(torques[:, i]))
        for axis in range(3):
            assert abs(got[axis][i] - expected[axis]) <= TOLERANCE * max(1.0, abs(expected[axis]))


def test_rk4_equals_dynamics_step_for_every_variant_over_1000_steps():
    robots, states = random_robots(len(VARIANTS)), random_states(len(VARIANTS), pitch_max=0.4)
    torques = np.random.default_rng(4).uniform(-5, 5, (2, len(robots)))
    co = batch.batch_coefficients(robots, VARIANTS)
    singles = [Dynamics(r, v) for r, v in zip(robots, VARIANTS)]
    stacked = batch.stack_states(states)
    worst = 0.0
    for _ in range(1000):
        stacked = batch_rk4(co, stacked, torques, DT)
        states = [d.step(s, tuple(torques[:, i]), DT)
                  for i, (d, s) in enumerate(zip(singles, states))]
        worst = max(worst, float(np.max(np.abs(stacked - batch.stack_states(states)))))
    assert worst <= TOLERANCE


def test_rk4_on_slopes_equals_dynamics_step_for_every_variant():
    # Each robot on its own inclined plane (one flat): the batch takes the ground per robot.
    robots, states = random_robots(len(VARIANTS)), random_states(len(VARIANTS), pitch_max=0.4)
    rng = np.random.default_rng(32)
    terrains = [Terrain(slope=0.0 if i == 0 else rng.uniform(0.0, 0.5),
                        slope_direction=rng.uniform(-4.0, 4.0)) for i in range(len(robots))]
    torques = rng.uniform(-5, 5, (2, len(robots)))
    co = batch.batch_coefficients(robots, VARIANTS, terrains)
    singles = [Dynamics(r, v, t) for r, v, t in zip(robots, VARIANTS, terrains)]
    flat = batch_rk4(batch.batch_coefficients(robots, VARIANTS), batch.stack_states(states),
                     torques, DT)
    stacked = batch.stack_states(states)
    worst = 0.0
    for step in range(500):
        stacked = batch_rk4(co, stacked, torques, DT)
        if step == 0:
            assert np.array_equal(stacked[:, 0], flat[:, 0])        # slope 0: the flat model
            assert all(not np.array_equal(stacked[:, i], flat[:, i])
                       for i in range(1, len(robots)))
        states = [d.step(s, tuple(torques[:, i]), DT)
                  for i, (d, s) in enumerate(zip(singles, states))]
        worst = max(worst, float(np.max(np.abs(stacked - batch.stack_states(states)))))
    assert worst <= TOLERANCE


def test_rk4_broadcasts_one_torque_pair_to_all_robots():
    robots = random_robots(3)
    co = batch.batch_coefficients(robots)
    stacked = batch.stack_states(random_states(3, pitch_max=0.4))
    assert np.array_equal(batch_rk4(co, stacked, (1.0, -2.0), DT),
                          batch_rk4(co, stacked, np.tile([[1.0], [-2.0]], (1, 3)), DT))
    # So does the physics step (the disturbance of a manoeuvre is one pair for all robots).
    limits = SimulatorConfig().step_limits
    sim = SimulationState(step=0, state=stacked, fallen=np.zeros(3, dtype=bool))
    one = physics_step(co, limits, sim, TimedInput((1.0, -2.0), 0), TimedInput((0.5, 0.5), 0),
                       ARRAY)
    each = physics_step(co, limits, sim, TimedInput((np.full(3, 1.0), np.full(3, -2.0)), 0),
                        TimedInput((np.full(3, 0.5), np.full(3, 0.5)), 0), ARRAY)
    assert np.array_equal(one.state, each.state)


def test_physics_step_on_arrays_equals_one_robot_with_clipping_disturbance_and_fall():
    robots = random_robots(6)
    states = random_states(6, pitch_max=0.4)
    states[5] = states[5]._replace(pitch=1.568, pitch_rate=5.0)    # falls in the first step
    commands = np.array([[30.0, -30.0, 5.0, 0.0, -3.0, 1.0],
                         [25.0, 2.0, -40.0, 0.0, 3.0, 1.0]])
    disturbance = (10.0, 10.0)
    co = batch.batch_coefficients(robots)
    limits = SimulatorConfig(max_wheel_torque=20.0).step_limits
    stacked = SimulationState(step=0, state=batch.stack_states(states),
                              fallen=np.zeros(6, dtype=bool))
    sims = [SimulationState(step=0, state=s) for s in states]
    configs = [SimulatorConfig(robot=r, max_wheel_torque=20.0) for r in robots]
    for _ in range(3):
        stacked = physics_step(co, limits, stacked, TimedInput((commands[0], commands[1]), 0),
                               TimedInput(disturbance, 0), ARRAY)
        sims = [physics_step(Dynamics(r).co, c.step_limits, sim,
                             TimedInput(tuple(commands[:, i]), 0), TimedInput(disturbance, 0))
                for i, (r, c, sim) in enumerate(zip(robots, configs, sims))]
        assert np.max(np.abs(stacked.state - batch.stack_states([sim.state for sim in sims]))) \
            <= TOLERANCE
        assert list(stacked.fallen) == [sim.fallen for sim in sims]
    fallen = stacked.fallen
    assert fallen[5] and not fallen[:5].any()
    assert stacked.state[PITCH, 5] == pytest.approx(0.5 * math.pi)
    assert stacked.state[YAW_RATE, 5] == 0.0


def _compare_controller(gains_list, config, states, measurements, targets, dt):
    new, torques, info = batch_law(gains_list, config, states, measurements, targets, dt)
    for i, (gains, state) in enumerate(zip(gains_list, states)):
        expected_state, expected_torques, expected_info = law(
            gains, config, state, measurements[i], targets[i], dt)
        for name in ControllerState._fields[:4] + ('integral_across',):
            assert abs(getattr(new, name)[i] - getattr(expected_state, name)) <= TOLERANCE, name
        assert new.fallen[i] == expected_state.fallen
        assert np.max(np.abs(torques[:, i] - expected_torques)) <= TOLERANCE
        assert info['fallen'][i] == expected_info['fallen']
        assert info['invalid_measurement'][i] == expected_info['invalid_measurement']
        assert tuple(info['saturated'][:, i]) == expected_info['saturated']
        assert np.max(np.abs(info['unclipped_torques'][:, i]
                             - expected_info['unclipped_torques'])) <= 1e-9
        assert info['pitch_reference'][i] == pytest.approx(expected_info['pitch_reference'],
                                                           abs=TOLERANCE)


@pytest.mark.parametrize('config', [ControllerConfig(),
                                    ControllerConfig(odom_frame_integral=True)])
def test_law_on_arrays_equals_one_robot_including_saturation_fall_and_nan(config):
    robots = random_robots(8)
    gains = [design_lqr(r, config) for r in robots]
    rng = np.random.default_rng(5)
    states = [ControllerState(v_ref=rng.uniform(-1, 1), w_ref=rng.uniform(-1, 1),
                              integral_v=rng.uniform(-0.2, 0.2),
                              integral_w=rng.uniform(-0.2, 0.2),
                              integral_across=rng.uniform(-0.2, 0.2)) for _ in robots]
    measurements = [(rng.uniform(-0.3, 0.3), rng.uniform(-2, 2), rng.uniform(-1, 1),
                     rng.uniform(-2, 2)) for _ in robots]
    measurements[1] = (0.6, 2.0, 3.0, -4.0)          # saturates both wheels
    measurements[2] = (-0.65, -2.5, -3.0, 3.0)       # saturates, other sign
    measurements[3] = (0.8, 0.0, 0.0, 0.0)           # fallen
    measurements[4] = (math.nan, 0.0, 0.0, 0.0)      # invalid
    targets = [(rng.uniform(-3, 3), rng.uniform(-5, 5)) for _ in robots]
    targets[5] = (math.inf, math.nan)
    for dt in (0.005, 0.0, 0.02):
        _compare_controller(gains, config, states, measurements, targets, dt)


MANOEUVRE = Manoeuvre(duration=3.0, commands=((0.0, 0.8, 0.5), (1.0, 0.0, math.pi),
                                              (2.2, 1.5, -1.0)),
                      disturbance_time=1.5, disturbance_torques=(10.0, 10.0))


def test_closed_loop_equals_the_single_robot_loop_for_every_variant():
    robots = random_robots(len(MODEL_VARIANTS), seed=7)
    result = batch.simulate_batch(robots, MANOEUVRE, list(MODEL_VARIANTS),
                                  record=batch.STATE_ROWS, record_every=1,
                                  window=(1.5, 3.0))
    for i, (robot, variant) in enumerate(zip(robots, MODEL_VARIANTS)):
        trace = simulate(robot, MANOEUVRE, variant)
        assert np.array_equal(result.t, trace.t)
        for j, name in enumerate(batch.STATE_ROWS):
            assert np.max(np.abs(result.records[name][:, i] - trace.states[:, j])) <= TOLERANCE
        assert not result.fallen[i] and not trace.fallen
        pitch = trace.column('pitch')[1500:3001]
        assert result.peak_deviation[i] == pytest.approx(np.max(np.abs(pitch[1:] - pitch[0])),
                                                         abs=TOLERANCE)
        assert result.rms_deviation[i] == pytest.approx(
            np.sqrt(np.mean((pitch[1:] - pitch[0]) ** 2)), abs=TOLERANCE)


def test_closed_loop_falls_like_the_single_robot_loop():
    # A 60 N m kick for 0.2 s throws the robot over; the controller latches 'fallen' and
    # the body ends on the ground.
    kick = Manoeuvre(duration=2.0, commands=((0.0, 0.0, 0.0),), disturbance_time=0.5,
                     disturbance_torques=(60.0, 60.0), disturbance_duration=0.2)
    robots = [RobotParams(), RobotParams(body_mass=80.0)]
    result = batch.simulate_batch(robots, kick, record=batch.STATE_ROWS, record_every=1)
    for i, robot in enumerate(robots):
        trace = simulate(robot, kick)
        assert trace.fallen and result.fallen[i]
        assert np.max(np.abs(result.records['pitch'][:, i] - trace.column('pitch'))) <= TOLERANCE
        assert abs(trace.column('pitch')[-1]) == pytest.approx(0.5 * math.pi)
        first = np.nonzero(np.abs(trace.column('pitch')) > ControllerConfig().fall_angle)[0][0]
        assert result.fall_time[i] <= trace.t[first] + 0.005 + 1e-9


def test_build_robots_marks_impossible_inertias_and_values():
    robots, reasons = batch.build_robots(
        {'I1': [1.0, 3.0, 1.0, 1.0], 'I3': [1.0, 0.5, 1.0, 1.0],
         'body_mass': [41.0, 41.0, -1.0, 41.0], 'I2': 1.4})
    assert robots[0] is not None and robots[0].body_inertia == (1.0, 1.4, 1.0)
    assert robots[1] is None and 'triangle inequality' in reasons[1]
    assert robots[2] is None and 'robot.body_mass' in reasons[2]
    assert robots[3] is not None and reasons[3] == ''
    with pytest.raises(batch.UnknownColumnError, match='wheel_count'):
        batch.build_robots({'wheel_count': [2]})
    with pytest.raises(batch.BatchShapeError, match='one length'):
        batch.build_robots({'I1': [1.0, 2.0], 'I3': [1.0, 2.0, 3.0]})


def test_design_each_shares_designs_that_differ_only_in_i1():
    robots = [RobotParams(body_inertia=(i1, 1.9, 2.0)) for i1 in (0.5, 0.8, 1.1)]
    designs, errors = batch.design_each(robots)
    assert errors == (None, None, None)
    assert designs[0] is designs[1] is designs[2]
    assert np.array_equal(designs[0].gain, design_lqr(robots[2]).gain)


def test_shape_errors_name_the_array():
    robots = random_robots(2)
    with pytest.raises(batch.BatchShapeError, match='states'):
        batch.simulate_batch(robots, MANOEUVRE, initial_states=np.zeros((8, 3)))
    with pytest.raises(InvalidDisturbanceError, match='disturbance_torques'):
        Manoeuvre(duration=1.0, disturbance_torques=(0.0, 0.0, 0.0))
    with pytest.raises(batch.BatchShapeError, match='gains'):
        batch.simulate_batch(robots, MANOEUVRE, gains=batch.design_gains(robots[:1]))
    with pytest.raises(batch.BatchShapeError, match='variant'):
        batch.batch_coefficients(random_robots(2), ['exact'])
    with pytest.raises(batch.BatchShapeError, match='at least one'):
        batch.batch_coefficients([])
    config = ControllerConfig()
    with pytest.raises(batch.MixedPeriodError, match='period'):
        batch.stack_gains([design_lqr(RobotParams(), config),
                           design_lqr(RobotParams(), config.replace(sample_period=0.01))])


def test_manoeuvre_validation_names_the_setting():
    with pytest.raises(InvalidDurationError, match='duration'):
        Manoeuvre(duration=0.0)
    with pytest.raises(InvalidCommandError, match='sorted'):
        Manoeuvre(duration=1.0, commands=((0.5, 0.0, 0.0), (0.1, 1.0, 0.0)))
    with pytest.raises(InvalidCommandError, match=r'commands\[0\]'):
        Manoeuvre(duration=1.0, commands=((0.0, 1.0),))
    with pytest.raises(InvalidDisturbanceError, match='disturbance_duration'):
        Manoeuvre(duration=1.0, disturbance_duration=-0.01)
    with pytest.raises(InvalidDisturbanceError, match='disturbance_time'):
        Manoeuvre(duration=1.0, disturbance_time=math.nan)


# ---- the nodes' loop on realistic sensors, N robots at once -----------------------------
def _realistic_points(points, overrides=None):
    """Return each point's simulator and controller alone, on config/realistic.yaml."""
    overrides = {} if overrides is None else overrides
    simulator = node_parameters('simulator', ['realistic.yaml'],
                                dict(overrides, lockstep=True))
    controller = node_parameters('controller', ['realistic.yaml'],
                                 dict(overrides, cmd_vel_stamped=True))
    engines, controllers = [], []
    for seed, values in points:
        engine, control = configs_from_parameters(dict(simulator, noise_seed=seed, **values),
                                                  dict(controller, **values))
        engines.append(engine)
        controllers.append(control[0])
    return engines, controllers


def _pitch_and_latch(engine, controllers, manoeuvre, count):
    """Return the pitch after every physics step and the fall latch at every sample."""
    pitch, latch = [], []
    _run_manoeuvre(engine, controllers, manoeuvre,
                   lambda record: latch.append(record.controllers[0].supervisor.fallen),
                   lambda state: pitch.append(np.array(state.robots[0].sim.state[3])))
    return np.array(pitch), np.array([np.broadcast_to(f, (count,)) for f in latch])


@pytest.mark.parametrize('overrides, torque', [
    ({}, 350.0),
    # The IMU (200 Hz) at twice the wheel sensors' rate: the wheel rates held between theirs.
    ({'publish_rate': 100.0}, 0.0),
    # The IMU's orientation and odom, without the estimator.
    ({'publish_orientation': True, 'estimator': 'direct'}, 0.0)])
def test_the_nodes_loop_of_n_robots_on_realistic_sensors_is_each_robot_s_loop(
        overrides, torque):
    # Every sensor and motor model on (noise, biases, lever arm, encoder counts, a delay,
    # the estimator, DC motors), robots of different parameters and noise seeds, and a push
    # that one robot does not survive: each robot of the batch goes through what the nodes'
    # loop of that robot alone gives it (_run_nodes, message for message).
    engines, controllers = _realistic_points([
        (3, {'robot.body_mass': 41.0}),
        (7, {'robot.body_mass': 30.0, 'robot.pendulum_length': 0.2}),
        (11, {'robot.body_mass': 50.0, 'robot.pendulum_length': 0.1,
              'robot.body_inertia': [1.0, 1.9, 1.5]})], overrides)
    manoeuvre = Manoeuvre(duration=1.5 if torque else 0.8, commands=((0.0, 0.3, math.pi),),
                          disturbance_time=0.5, disturbance_torques=(torque, torque))
    engine, batch_controllers = batch._nodes_batch(engines, controllers)
    ours, our_latch = _pitch_and_latch(engine, batch_controllers, manoeuvre, 3)
    fell = []
    for i, (alone, control) in enumerate(zip(engines, controllers)):
        pitch, latch = _pitch_and_latch(alone, [control], manoeuvre, 1)
        # numpy's sin and cos against libm's: to 1e-9 rad over the run (equal here).
        assert np.max(np.abs(ours[:, i] - pitch)) <= 1e-9, i
        assert np.array_equal(our_latch[:, i], latch[:, 0]), i
        fell.append(abs(pitch[-1]) == 0.5 * math.pi)
    if torque:
        assert any(fell) and not all(fell)
    else:
        assert not any(fell) and len(our_latch) == len(ours) // engine.steps_per_imu


def test_a_batch_of_the_nodes_loop_refuses_robots_that_differ_in_their_settings():
    engines, controllers = _realistic_points([(1, {}), (2, {'robot.body_mass': 30.0})])
    other, _ = _realistic_points([(3, {})], {'sensor_delay': 2})
    with pytest.raises(batch.BatchShapeError, match='simulator 1'):
        batch._nodes_batch([engines[0], other[0]], controllers)
    _, slower = _realistic_points([(3, {})], {'sensor_timeout': 0.2})
    with pytest.raises(batch.BatchShapeError, match='controller 1'):
        batch._nodes_batch(engines, [controllers[0], slower[0]])


# ---- wheels that slip: a finite terrain.friction ----------------------------------------
HARD_STOP = Manoeuvre(duration=0.7, commands=((0.0, 0.0, 0.4),),
                      initial_state=State(0.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.3),
                      disturbance_time=0.4, disturbance_torques=(8.0, -4.0),
                      disturbance_duration=0.05)
"""From 1 m/s turning to a stop, and a push: the wheels slip on ice, grip on a dry floor."""


ICY_GROUNDS = (Terrain(friction=0.15, kinetic_friction=0.12),
               Terrain(friction=0.35, kinetic_friction=0.3, slope=0.1, slope_direction=1.0),
               Terrain(friction=0.8, slope=0.05, slope_direction=-2.0), Terrain(),
               Terrain(friction=0.5, slope=0.12, slope_direction=2.5))
"""Ice, a wet floor on a slope, a dry one, rolling wheels (.inf), a dry floor on a slope."""


def test_the_batch_on_slippery_grounds_is_each_robot_s_slipping_loop_bit_for_bit():
    # Robots of every variant, each on its own ground (mu, mu_k, a slope): each robot's run
    # in the batch is the one robot's (simulate on its ground, the slipping equations and
    # their stick-slip events), bit for bit, the robots that slip and the ones that grip.
    count = len(ICY_GROUNDS)
    robots, grounds = random_robots(count, seed=11), ICY_GROUNDS
    variants = [MODEL_VARIANTS[i % len(MODEL_VARIANTS)] for i in range(count)]
    result = batch.simulate_batch(robots, HARD_STOP, variants, terrain=grounds,
                                  record=batch.STATE_ROWS, record_every=1)
    slipped = result.slip_time > 0.0
    assert slipped.any() and not slipped.all()
    assert not np.any(slipped[[math.isinf(g.friction) for g in grounds]])
    for i, (robot, variant, ground) in enumerate(zip(robots, variants, grounds)):
        config = replace(simulator_config(robot, HARD_STOP, variant), terrain=ground)
        trace = simulate(robot, HARD_STOP, variant, sim_config=config)
        for j, name in enumerate(batch.STATE_ROWS):
            assert np.array_equal(result.records[name][:, i], trace.states[:, j]), (i, name)
        assert bool(result.fallen[i]) == trace.fallen


def test_a_large_finite_friction_is_the_rolling_batch_bit_for_bit():
    robots = random_robots(4, seed=1)
    runs = [batch.simulate_batch(robots, HARD_STOP, terrain=Terrain(friction=mu),
                                 record=batch.STATE_ROWS, record_every=1)
            for mu in (math.inf, 1e3)]
    for name in batch.STATE_ROWS:
        assert np.array_equal(runs[0].records[name], runs[1].records[name])
    assert not runs[1].slip_time.any()


def test_an_engine_of_stacked_constants_on_ice_needs_the_slip_models():
    config = SimulatorConfig(terrain=Terrain(friction=0.15))
    co = batch.batch_coefficients([RobotParams()] * 2, terrain=Terrain(friction=0.15))
    with pytest.raises(ValueError, match=r'finite terrain\.friction.*give slips'):
        Engine(config, [('', config)], xp=ARRAY, coefficients=[co])
