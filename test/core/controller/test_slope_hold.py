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
The controller on a slope it is not told of (issue 32, section 3).

The law sees what a robot measures (pitch from gravity, wheel speed, gyro rates), never the
grade.  The plant is the paper's model on an inclined plane, derived here on its own: the
kinetic energy of Kim & Kwon (2015) is unchanged on a plane at rest (its frame is inertial),
only the potential changes.  With the plane inclined by ``a`` and rising along the azimuth
``beta``, ``delta = psi - beta`` the heading against the ascent and ``theta`` the pitch from
the plane's normal, the heights are ``(x_c cos beta + y_c sin beta) sin a`` for the axle and
that plus ``l (sin theta cos delta sin a + cos theta cos a)`` for the body, so

    V = m g sin(a) (x_c cos beta + y_c sin beta) + m_B g l (sin theta cos delta sin a
        + cos theta cos a),

``m = m_B + 2 m_W``, and the generalized forces ``G = dV/dq`` of ``q = (x, theta, psi)``
(``dx_c = cos psi dx``, ``dy_c = sin psi dx``) replace the paper's ``G`` in
``M q'' + C q' + D q' + G = B tau``, with ``M, C, D, B`` of `twbmr_ros.core.physics.model.
matrices`.  At ``a = 0`` it is the paper's ``G = (0, -m_B l g sin theta, 0)``.  The motors
are realistic.yaml's (the maxon envelope at the wheel speed, then the 20 N m clip of the
law); the answer acts one physics step after its sample, as in lockstep.
"""

from dataclasses import replace
import math

import numpy as np
import pytest

from twbmr_ros.core.config_files import node_configs
from twbmr_ros.core.controller import supervisor
from twbmr_ros.core.controller.config import ControllerConfig
from twbmr_ros.core.controller.law import ControllerState, law
from twbmr_ros.core.controller.lqr import design_lqr
from twbmr_ros.core.physics import actuators
from twbmr_ros.core.physics.model import matrices, State
from twbmr_ros.core.physics.robot import RobotParams
from twbmr_ros.core.physics.terrain import Terrain
from twbmr_ros.core.simulator.closed_loop import _run_nodes
from twbmr_ros.core.simulator.scenario import Manoeuvre, simulate, simulator_config

PARAMS = RobotParams()
MOTOR = actuators.MotorConfig(enabled=True)
"""realistic.yaml's motors (motor_enabled: true with the default data-sheet figures)."""
CONFIG = ControllerConfig(odom_frame_integral=True)
SLOPE = 0.15
"""The issue's grade (rad)."""
PHYSICS_DT, SAMPLE_STEPS = 0.001, 5
PUSH = (10.0, 0.01)
"""The demo's (and the paper's Fig. 4) push: 10 N m on each wheel for 0.01 s."""


def slope_forces(state, slope, direction):
    """Return G = dV/dq (N, N m, N m) of the plane, see the module docstring."""
    m_b, g, l_ = PARAMS.body_mass, PARAMS.gravity, PARAMS.pendulum_length
    total = m_b + 2.0 * PARAMS.wheel_mass
    theta, delta = state[3], state[4] - direction
    sa, ca = math.sin(slope), math.cos(slope)
    return np.array([
        total * g * sa * math.cos(delta),
        m_b * g * l_ * (math.cos(theta) * math.cos(delta) * sa - math.sin(theta) * ca),
        -m_b * g * l_ * math.sin(theta) * math.sin(delta) * sa])


def derivative(state, torques, slope, direction):
    """Return the rates of ``(x_c, y_c, x, theta, psi, v, theta', psi')`` on the plane."""
    rates = state[5:]
    mass, coriolis, damping, _, inputs = matrices(PARAMS, state[2:5], rates)
    forces = slope_forces(state, slope, direction)
    rhs = inputs @ torques - (coriolis + damping) @ rates - forces
    v, psi = state[5], state[4]
    return np.concatenate([[v * math.cos(psi), v * math.sin(psi)], rates,
                           np.linalg.solve(mass, rhs)])


def rk4(state, torques, slope, direction):
    """One RK4 step of `derivative`."""
    h = PHYSICS_DT
    k1 = derivative(state, torques, slope, direction)
    k2 = derivative(state + 0.5 * h * k1, torques, slope, direction)
    k3 = derivative(state + 0.5 * h * k2, torques, slope, direction)
    k4 = derivative(state + h * k3, torques, slope, direction)
    return state + h / 6.0 * (k1 + 2.0 * (k2 + k3) + k4)


def gravity_pitch(state, slope, direction):
    """Return the body's pitch from the vertical (rad), what the IMU's orientation gives."""
    theta, delta = state[3], state[4] - direction
    return math.asin(math.sin(theta) * math.cos(slope)
                     - math.cos(theta) * math.cos(delta) * math.sin(slope))


def upright(slope, heading=0.0, direction=0.0):
    """Return the state at rest with the body vertical (zero pitch from gravity)."""
    state = np.zeros(8)
    state[4] = heading
    state[3] = math.atan(math.tan(slope) * math.cos(heading - direction))
    assert abs(gravity_pitch(state, slope, direction)) < 1e-12
    return state


def run(slope, duration, commands=(), heading=0.0, direction=0.0, push_at=None,
        config=CONFIG):
    """
    Run the law against the plant; return rows (t, state..., T_L, T_R) at every sample.

    ``commands`` rows ``(t_from, v, w)``: from ``t_from`` the target is ``(v, w)``.
    """
    gains = design_lqr(PARAMS, config)
    state, ctrl = upright(slope, heading, direction), ControllerState()
    command, held, rows = (0.0, 0.0), (0.0, 0.0), []
    for n in range(int(round(duration / PHYSICS_DT))):
        t = n * PHYSICS_DT
        applied = held
        if n % SAMPLE_STEPS == 0:
            target = (0.0, 0.0)
            for t_from, v, w in commands:
                if t >= t_from - 1e-12:
                    target = (v, w)
            measurement = (gravity_pitch(state, slope, direction), state[5], state[6],
                           state[7])
            ctrl, command, _ = law(gains, config, ctrl, measurement, target,
                                   SAMPLE_STEPS * PHYSICS_DT)
            rows.append((t, *state, *command))
        held = command                      # in force from the next physics step
        rates = actuators.relative_wheel_rates(PARAMS, state)
        torques = np.array([actuators.limit(MOTOR, applied[i], rates[i])[0] for i in (0, 1)])
        if push_at is not None and push_at <= t < push_at + PUSH[1]:
            torques = torques + PUSH[0]
        state = rk4(state, torques, slope, direction)
    return np.array(rows)


def after(rows, t0):
    """Return the rows from ``t0`` (s) on."""
    return rows[rows[:, 0] >= t0 - 1e-9]


def test_the_plane_is_the_papers_floor_at_slope_zero():
    rng = np.random.default_rng(5)
    for _ in range(5):
        state = np.concatenate([rng.uniform(-1, 1, 5), rng.uniform(-1, 1, 3)])
        _, _, _, gravity, _ = matrices(PARAMS, state[2:5], state[5:])
        np.testing.assert_allclose(slope_forces(state, 0.0, rng.uniform(-3, 3)), gravity,
                                   rtol=0, atol=1e-12)


def test_the_static_balance_of_the_plant_is_the_free_body_one():
    # Free body at rest on the fall line: the ground holds the whole weight's component,
    # sum T = m g r sin(a), and the body's weight balances that torque about the axle,
    # m_B g l sin(phi) = sum T, phi the lean from the vertical.
    total = PARAMS.body_mass + 2.0 * PARAMS.wheel_mass
    torque_sum = total * PARAMS.gravity * PARAMS.wheel_radius * math.sin(SLOPE)
    lean = math.asin(torque_sum / (PARAMS.body_mass * PARAMS.gravity * PARAMS.pendulum_length))
    state = np.zeros(8)
    state[3] = SLOPE + lean
    rates = derivative(state, np.array([0.5 * torque_sum] * 2), SLOPE, 0.0)
    np.testing.assert_allclose(rates, 0.0, atol=1e-12)


@pytest.fixture(scope='module')
def standing():
    return run(SLOPE, 23.0)


def test_stands_on_the_slope_settles_within_3_s_and_drifts_less_than_2_cm(standing):
    rows = after(standing, 3.0)
    travel = rows[:, 3]
    assert np.all(np.abs(rows[:, 6]) < 0.02 * 0.5)      # at rest (within 2 % of 0.5 m/s)
    assert np.ptp(travel) < 0.02
    assert np.ptp(rows[:, 1]) < 0.02 and np.ptp(rows[:, 2]) < 0.02
    # It holds the grade it was not told of: at the end the static balance of the free body.
    total = PARAMS.body_mass + 2.0 * PARAMS.wheel_mass
    torque_sum = total * PARAMS.gravity * PARAMS.wheel_radius * math.sin(SLOPE)
    assert sum(standing[-1, 9:11]) == pytest.approx(torque_sum, rel=1e-3)
    lean = math.asin(torque_sum / (PARAMS.body_mass * PARAMS.gravity * PARAMS.pendulum_length))
    assert gravity_pitch(standing[-1, 1:9], SLOPE, 0.0) == pytest.approx(lean, rel=1e-3)


def test_the_in_process_loop_on_the_simulator_s_slope_is_the_plant_s_and_stands(standing):
    # The package's own loop (scenario.simulate: the simulator's model on terrain.slope, its
    # motor model, the controller measuring the pitch from the vertical as the node's IMU
    # gives it) runs as the plant above: the same law on the same physics, written twice.
    # Measuring the pitch from the plane's normal instead would start it 0.15 rad apart.
    manoeuvre = Manoeuvre(duration=23.0, initial_state=State(*upright(SLOPE)))
    sim_config = replace(simulator_config(PARAMS, manoeuvre), terrain=Terrain(slope=SLOPE),
                         motor=MOTOR)
    trace = simulate(PARAMS, manoeuvre, config=CONFIG, sim_config=sim_config)
    assert not trace.fallen
    at_samples = trace.states[np.round(standing[:, 0] / PHYSICS_DT).astype(int)]
    np.testing.assert_allclose(at_samples, standing[:, 1:9], rtol=0, atol=1e-3)
    rows = trace.states[trace.t >= 3.0]
    assert np.ptp(rows[:, 2]) < 0.02 and np.all(np.abs(rows[:, 5]) < 0.01)


def test_the_grade_lean_is_the_lean_per_travel_integral_standing_on_a_grade():
    # At rest on a grade the law's memory and the lean are in the ratio grade_lean: run the
    # law to its steady state against the static balance of the free body, for any grade.
    gains = design_lqr(PARAMS, CONFIG)
    stiffness = PARAMS.body_mass * PARAMS.gravity * PARAMS.pendulum_length
    for integral in (-0.3, 0.1):
        # Lean at which the torques the law gives at rest are held by the body's weight.
        k = gains.gain
        lean = -(k[0, 4] + k[1, 4]) * integral / (stiffness + k[0, 0] + k[1, 0])
        ctrl = ControllerState(integral_v=integral)
        _, torques, _ = law(gains, CONFIG, ctrl, (lean, 0.0, 0.0, 0.0), (0.0, 0.0),
                            CONFIG.sample_period)
        assert sum(torques) == pytest.approx(stiffness * lean, rel=1e-9)
        assert lean == pytest.approx(gains.grade_lean * integral, rel=1e-12)


@pytest.mark.parametrize('speed', [0.5, -0.5])
def test_drives_up_and_down_the_fall_line_within_5_percent(speed):
    rows = after(run(SLOPE, 11.0, commands=((2.0, speed, 0.0),)), 8.0)
    np.testing.assert_allclose(rows[:, 6], speed, rtol=0.05)
    assert np.all(np.abs(rows[:, 5] - rows[0, 5]) < 1e-6)   # straight up or down


def excursion(config, yaw_rate=1.0):
    """Turn on the spot from 3 s to 9 s; return the farthest (m) from where it stood at 3 s."""
    rows = run(SLOPE, 10.0, commands=((3.0, 0.0, yaw_rate), (9.0, 0.0, 0.0)), config=config)
    turning = after(rows, 3.0)
    assert turning[-1, 5] - turning[0, 5] > 0.8 * 6.0 * yaw_rate       # it turned
    assert np.max(np.abs(rows[:, 9:11])) < config.max_wheel_torque
    return np.max(np.hypot(*(turning[:, 1:3] - turning[0, 1:3]).T))


@pytest.mark.parametrize('yaw_rate', [1.0, math.pi])
def test_turns_on_the_spot_on_the_slope(yaw_rate):
    # The grade along the heading swings through +-0.15 rad once a turn; the integral on the
    # ground turns with the heading and the lean it stands for with it, so the robot stays
    # near its place (the demo's spin is pi rad/s).
    assert excursion(CONFIG, yaw_rate) < 0.25


def test_the_integral_along_the_heading_alone_rolls_away_when_turning():
    # What odom_frame_integral fixes: the scalar integral learns the grade of one heading.
    held, scalar = excursion(CONFIG), excursion(CONFIG.replace(odom_frame_integral=False))
    assert scalar > 5.0 * held


def test_recovers_from_the_push_on_the_slope(standing):
    rows = run(SLOPE, 9.0, push_at=4.0)
    end = after(rows, 7.0)
    before = after(standing, 3.9)[0]
    assert np.max(np.abs(rows[:, 4] - SLOPE)) < CONFIG.fall_angle
    assert np.all(np.abs(end[:, 6]) < 0.01)
    assert abs(end[-1, 3] - before[3]) < 0.02                # back where it stood


def nodes_run(seconds, commands=()):
    """Run the two nodes' loop on the simulator's slope; return rows (t, x_c, y_c, x, v)."""
    engine, configs = node_configs(
        simulator={'lockstep': True, 'terrain.slope': SLOPE, 'initial_state.pitch': SLOPE},
        controller={'odom_frame_integral': True})
    rows = []

    def observe_step(state):
        s = state.robots[0].sim.state
        rows.append((state.step * engine.config.physics_period, s.x_c, s.y_c, s.x,
                     s.velocity))
        assert not state.robots[0].sim.fallen

    _run_nodes(engine, configs, int(round(seconds / engine.config.physics_period)), commands,
               observe_step=observe_step)
    return np.array(rows)


def test_the_nodes_loop_stands_and_turns_on_the_simulators_slope():
    # The simulator's own slope (terrain.slope), the controller node's core, started upright
    # at rest facing up the fall line; then a spin on the spot at the demo's pi rad/s.
    ns = 1_000_000_000
    rows = nodes_run(16.0, [(0, 0.0, 0.0)] + [(int(t * ns), 0.0, math.pi)
                                              for t in np.arange(10.0, 14.0, 0.1)])
    standing = rows[(rows[:, 0] >= 3.0) & (rows[:, 0] < 10.0)]
    assert np.all(np.abs(standing[:, 4]) < 0.01)
    assert np.ptp(standing[:, 3]) < 0.02
    # The simulator's IMU gives the pitch from the vertical, as the plant above: the same bound.
    place = standing[-1, 1:3]
    assert np.max(np.hypot(*(rows[rows[:, 0] >= 10.0, 1:3] - place).T)) < 0.25


# --------------------------------------------------------------------------------------------
# With realistic.yaml's sensors, estimator and motors (issue 32's targets)
# --------------------------------------------------------------------------------------------
# The two nodes' loop in lockstep on config/realistic.yaml (noise, biases, the IMU off the
# centre of mass, encoder counts, delays, the pitch from the estimator, the maxon motors)
# and config/slope.yaml's controller settings (odom_frame_integral, estimator_side_slope),
# on the 0.15 rad: the same targets as above.  One settled start is shared: the
# robot stands 3 s, then each run goes on from there.

NS = 1_000_000_000
SETTLED = 3.0
"""The issue's settling time (s): the runs below go on from the robot standing this long."""


def realistic_nodes(**controller):
    """Return the engine and the controllers of realistic.yaml + slope.yaml on `SLOPE`."""
    return node_configs(['realistic.yaml', 'slope.yaml'],
                        simulator={'lockstep': True, 'terrain.slope': SLOPE,
                                   'initial_state.pitch': SLOPE},
                        controller=controller)


def go_on(nodes, start, seconds, commands=(), push=False):
    """
    Run ``nodes`` from ``start`` (engine state, controllers, rows) for ``seconds`` more.

    ``commands``: stamped cmd_vel ``(t [s], v, w)`` given to the controllers first (a drive
    script's, sent ahead); ``push``: the demo's push at the start.  Return the new start:
    rows ``(t, x_c, y_c, x, v, psi, theta, fallen, T_L, T_R)`` at every physics step.
    """
    engine, configs = nodes
    state, controllers, rows = start
    period = engine.config.physics_period
    controllers = list(controllers)
    for t, v, w in commands:
        controllers = [supervisor.receive_command(config, controller, int(round(t * NS)), v,
                                                  w, 0)[0]
                       for config, controller in zip(configs, controllers)]
    if push:
        state = engine.take_disturbance(state, 0, (PUSH[0], PUSH[0]), state.step)
    new = []

    def observe_step(engine_state):
        sim = engine_state.robots[0].sim
        s = sim.state
        new.append((engine_state.step * period, s.x_c, s.y_c, s.x, s.velocity, s.yaw,
                    s.pitch, float(sim.fallen), *sim.applied))

    state, controllers = _run_nodes(engine, configs, int(round(seconds / period)), (),
                                    state=state, controllers=controllers,
                                    observe_step=observe_step)
    return state, controllers, rows + new


def rows_of(run):
    """Return the rows of a run as an array."""
    return np.array(run[2])


@pytest.fixture(scope='module')
def realistic():
    nodes = realistic_nodes()
    engine, configs = nodes
    controllers = tuple(supervisor.initial_controller(config) for config in configs)
    return nodes, go_on(nodes, (engine.start(), controllers, []), SETTLED)


def every(t_from, t_to, v, w):
    """Return a drive script's stamped commands: ``(v, w)`` every 0.1 s from t_from to t_to."""
    return [(t, v, w) for t in np.arange(t_from, t_to, 0.1)] + [(t_to, 0.0, 0.0)]


@pytest.fixture(scope='module')
def realistic_standing(realistic):
    nodes, settled = realistic
    return rows_of(go_on(nodes, settled, 20.0))


def test_realistic_stands_settles_within_3_s_and_drifts_less_than_2_cm(realistic_standing):
    rows = realistic_standing
    assert not np.any(rows[:, 7])
    assert rows[-1, 0] >= SETTLED + 20.0 - 1e-9
    settled = after(rows, SETTLED)
    assert np.all(np.abs(settled[:, 4]) < 0.02 * 0.5)     # at rest (within 2 % of 0.5 m/s)
    assert np.ptp(settled[:, 3]) < 0.02                   # 20 s on its place
    assert np.ptp(settled[:, 1]) < 0.02 and np.ptp(settled[:, 2]) < 0.02
    # It holds the grade it was not told of: the free body's static balance over the last
    # second, the motors giving the ground's whole pull down the slope.
    total = PARAMS.body_mass + 2.0 * PARAMS.wheel_mass
    torque_sum = total * PARAMS.gravity * PARAMS.wheel_radius * math.sin(SLOPE)
    last = after(rows, rows[-1, 0] - 1.0)
    assert np.mean(last[:, 8] + last[:, 9]) == pytest.approx(torque_sum, rel=0.01)


@pytest.mark.parametrize('speed', [0.5, -0.5])
def test_realistic_drives_up_and_down_the_fall_line_within_5_percent(realistic, speed):
    nodes, settled = realistic
    rows = rows_of(go_on(nodes, settled, 8.0, every(SETTLED, 11.0, speed, 0.0)))
    assert not np.any(rows[:, 7])
    # The reference ramps at max_acceleration (0.6 m/s^2: under a second to 0.5 m/s); from
    # 3 s after the command on it tracks, straight up or down the fall line.
    tracking = rows[(rows[:, 0] >= SETTLED + 3.0) & (rows[:, 0] < 11.0)]
    np.testing.assert_allclose(tracking[:, 4], speed, rtol=0.05)
    assert np.ptp(tracking[:, 5]) < 0.01


def realistic_turn(realistic, yaw_rate, **controller):
    """Turn on the spot for 6 s from `SETTLED`; return (turned [rad], farthest [m], rows)."""
    nodes, settled = realistic
    if controller:
        nodes = realistic_nodes(**controller)
        engine, configs = nodes
        controllers = tuple(supervisor.initial_controller(config) for config in configs)
        settled = go_on(nodes, (engine.start(), controllers, []), SETTLED)
    end = SETTLED + 6.0
    rows = rows_of(go_on(nodes, settled, 7.0, every(SETTLED, end, 0.0, yaw_rate)))
    assert not np.any(rows[:, 7])
    turning = after(rows, SETTLED)
    place = turning[0, 1:3]
    return (turning[-1, 5] - turning[0, 5], np.max(np.hypot(*(turning[:, 1:3] - place).T)),
            rows)


@pytest.fixture(scope='module')
def realistic_turn_1(realistic):
    return realistic_turn(realistic, 1.0)


def test_realistic_turns_on_the_spot_on_the_slope(realistic, realistic_turn_1):
    # At 1 rad/s as the exact sensors above, within the same distance of its place; the
    # demo's spin at pi rad/s within the robot's own track width.
    turned, farthest, _ = realistic_turn_1
    assert turned > 0.8 * 6.0 and farthest < 0.25
    turned, farthest, rows = realistic_turn(realistic, math.pi)
    assert turned > 0.8 * 6.0 * math.pi and farthest < PARAMS.wheel_distance
    assert np.max(np.abs(rows[:, 8:10])) < CONFIG.max_wheel_torque


def test_realistic_the_level_ground_pitch_rolls_away_when_turning_on_the_slope(
        realistic, realistic_turn_1):
    # What estimator_side_slope fixes: the filter of level ground takes the pitch rate of
    # the gyro's y axis alone, learns the grade's change as a gyro bias, and the robot
    # leans on a wrong pitch while it turns.
    _, held, _ = realistic_turn_1
    _, level, _ = realistic_turn(realistic, 1.0, estimator_side_slope=False)
    assert level > 5.0 * held


def test_realistic_recovers_from_the_push_on_the_slope(realistic):
    nodes, settled = realistic
    rows = rows_of(go_on(nodes, settled, 6.0, push=True))
    assert not np.any(rows[:, 7])
    assert np.max(np.abs(after(rows, SETTLED)[:, 6] - SLOPE)) < CONFIG.fall_angle
    end = after(rows, SETTLED + 3.0)
    assert np.all(np.abs(end[:, 4]) < 0.01)
    assert abs(end[-1, 3] - after(rows, SETTLED)[0, 3]) < 0.02     # back where it stood
