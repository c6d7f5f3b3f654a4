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
The model on an inclined plane, checked against physics derived here independently.

* A symbolic Lagrangian (sympy) of the three bodies in the paper's six coordinates with its
  three nonholonomic constraints and multipliers, on a plane of any slope and direction:
  the accelerations it gives agree with the model's to 1e-12.
* Energy (kinetic + potential, the height on the plane) is conserved without torque and
  damping to RK4's order (the error falls 16-fold when the step halves).
* The static balance from a free-body analysis, in closed form for any heading: at that
  pitch with those wheel torques the model's accelerations are zero.
* The erroneous variants carry the same slope term; the settings refuse bad slopes.
"""

import functools
import math

import numpy as np
import pytest
import sympy as sp

from twbmr_ros.core.physics.model import Dynamics, is_tilted, MODEL_VARIANTS, rk4_step, State
from twbmr_ros.core.physics.robot import RobotParams
from twbmr_ros.core.physics.terrain import from_odom, normal, plane, Terrain
from twbmr_ros.core.settings import ParameterError
from twbmr_ros.core.simulator.batch import batch_coefficients
from twbmr_ros.core.simulator.engine import Engine
from twbmr_ros.core.simulator.simulation import (robot_configs, sensor_reading,
                                                 SimulationState,
                                                 simulator_config_from_mapping)
from twbmr_ros.core.xp import ARRAY

ROBOTS = (RobotParams(), RobotParams(body_mass=60.0, pendulum_length=0.5, wheel_mass=3.0,
                                     body_inertia=(3.0, 2.5, 1.5), axle_damping=0.7))


@functools.lru_cache(maxsize=None)
def lagrangian_model():
    """
    Derive the equations of motion symbolically; return numeric functions of them.

    The bodies' positions and orientations in the plane's frame {P}; gravity in {P}
    ``-g (sin a cos b, sin a sin b, cos a)``; the wheel frames Rz(psi) Ry(gamma), inertia
    diag(K, J, K); the body Rz(psi) Ry(theta) at l along its third axis, diag(I1, I2, I3).
    """
    names = ('m_b', 'm_w', 'l', 'r', 'd', 'i1', 'i2', 'i3', 'j', 'kw', 'c_a', 'g', 'alpha',
             'beta', 't_l', 't_r')
    m_b, m_w, l_, r, d, i1, i2, i3, j, kw, c_a, g, alpha, beta, t_l, t_r = sp.symbols(names)
    coords = sp.Matrix(sp.symbols('x_c y_c theta psi g_l g_r'))
    rates = sp.Matrix(sp.symbols('x_c_d y_c_d theta_d psi_d g_l_d g_r_d'))
    x_c, y_c, theta, psi, g_l, g_r = coords

    def rate(expression):
        """Return the time derivative along the motion: sum df/dq_i q_i'."""
        return sum((sp.diff(expression, q) * qd for q, qd in zip(coords, rates)),
                   sp.zeros(*expression.shape))

    def rot_z(a):
        return sp.Matrix([[sp.cos(a), -sp.sin(a), 0], [sp.sin(a), sp.cos(a), 0], [0, 0, 1]])

    def rot_y(a):
        return sp.Matrix([[sp.cos(a), 0, sp.sin(a)], [0, 1, 0], [-sp.sin(a), 0, sp.cos(a)]])

    def spin(rotation):
        """Angular velocity in the body's own frame: vee(R^T R')."""
        w = rotation.T * rate(rotation)
        return sp.Matrix([w[2, 1], w[0, 2], w[1, 0]])

    chassis = rot_z(psi)
    axle = sp.Matrix([x_c, y_c, r])
    lateral = chassis[:, 1]
    bodies = [  # (mass, position, rotation, inertia)
        (m_b, axle + l_ * (chassis * rot_y(theta))[:, 2], chassis * rot_y(theta),
         sp.diag(i1, i2, i3)),
        (m_w, axle + d / 2 * lateral, chassis * rot_y(g_l), sp.diag(kw, j, kw)),
        (m_w, axle - d / 2 * lateral, chassis * rot_y(g_r), sp.diag(kw, j, kw)),
    ]
    down = -g * sp.Matrix([sp.sin(alpha) * sp.cos(beta), sp.sin(alpha) * sp.sin(beta),
                           sp.cos(alpha)])
    kinetic = potential = 0
    for mass, position, rotation, inertia in bodies:
        velocity = rate(position)
        omega = spin(rotation)
        kinetic += (mass * velocity.dot(velocity) + (omega.T * inertia * omega)[0]) / 2
        potential += -mass * down.dot(position)
    # Generalized forces, eq. (19): motor torques between body and wheels, axle damping.
    f_l, f_r = t_l - c_a * (rates[4] - rates[2]), t_r - c_a * (rates[5] - rates[2])
    forces = sp.Matrix([0, 0, -(f_l + f_r), 0, f_l, f_r])
    # The constraints, eq. (4): rolling without slip, no side slip (A(q) q' = 0).
    constraints = sp.Matrix([
        rates[0] * sp.cos(psi) + rates[1] * sp.sin(psi) - d / 2 * rates[3] - r * rates[4],
        rates[0] * sp.cos(psi) + rates[1] * sp.sin(psi) + d / 2 * rates[3] - r * rates[5],
        rates[0] * sp.sin(psi) - rates[1] * sp.cos(psi)])
    a_matrix = constraints.jacobian(rates)
    # Lagrange: d/dt dL/dq' - dL/dq = Q + A^T lambda, d/dt dL/dq' = M q'' + (dp/dq) q'.
    lagrangian = sp.Matrix([kinetic - potential])
    momentum = lagrangian.jacobian(rates).T
    mass_matrix = momentum.jacobian(rates)
    rest = momentum.jacobian(coords) * rates - lagrangian.jacobian(coords).T - forces
    a_dot_q = rate(a_matrix) * rates

    def numeric(expression):
        return sp.lambdify((coords, rates, sp.symbols(names)), expression, 'numpy', cse=True)

    return (numeric(mass_matrix), numeric(rest), numeric(a_matrix), numeric(a_dot_q),
            numeric(sp.Matrix([kinetic])), numeric(sp.Matrix([potential])))


def constants(params: RobotParams, terrain: Terrain, torques=(0.0, 0.0)):
    """Return the symbols' values in `lagrangian_model`'s order."""
    i1, i2, i3 = params.body_inertia
    return (params.body_mass, params.wheel_mass, params.pendulum_length, params.wheel_radius,
            params.wheel_distance, i1, i2, i3, params.wheel_inertia_axle,
            params.wheel_inertia_vertical, params.axle_damping, params.gravity, terrain.slope,
            terrain.slope_direction, torques[0], torques[1])


def full_coordinates(params: RobotParams, state: State):
    """Return the six coordinates and rates of a reduced `State` (eqs. (5), (6))."""
    r, half_d = params.wheel_radius, 0.5 * params.wheel_distance
    q = (state.x_c, state.y_c, state.pitch, state.yaw, 0.3, -1.1)
    v, w = state.velocity, state.yaw_rate
    qd = (v * math.cos(state.yaw), v * math.sin(state.yaw), state.pitch_rate, w,
          (v - half_d * w) / r, (v + half_d * w) / r)
    return q, qd


def symbolic_accelerations(params: RobotParams, terrain: Terrain, state: State, torques):
    """Return ``(x'', theta'', psi'')`` of the symbolic model: the multipliers solved for."""
    mass, rest, a_matrix, a_dot_q, _, _ = lagrangian_model()
    q, qd = full_coordinates(params, state)
    values = constants(params, terrain, torques)
    m6 = np.array(mass(q, qd, values), dtype=float)
    h6 = np.array(rest(q, qd, values), dtype=float).ravel()
    a3 = np.array(a_matrix(q, qd, values), dtype=float)
    b3 = np.array(a_dot_q(q, qd, values), dtype=float).ravel()
    # M q'' + h = A^T lambda ; A q'' + A' q' = 0
    system = np.block([[m6, -a3.T], [a3, np.zeros((3, 3))]])
    solution = np.linalg.solve(system, np.concatenate([-h6, -b3]))
    qdd = solution[:6]
    yaw = state.yaw
    x_dd = qdd[0] * math.cos(yaw) + qdd[1] * math.sin(yaw)   # the lateral rate is zero
    return x_dd, qdd[2], qdd[3]


def energy(params: RobotParams, terrain: Terrain, state: State) -> float:
    """Return the kinetic plus potential (J) of the symbolic model at a state."""
    _, _, _, _, kinetic, potential = lagrangian_model()
    q, qd = full_coordinates(params, state)
    values = constants(params, terrain)
    return float(np.ravel(kinetic(q, qd, values))[0] + np.ravel(potential(q, qd, values))[0])


def random_state(rng) -> State:
    return State(x_c=rng.uniform(-3, 3), y_c=rng.uniform(-3, 3), x=rng.uniform(-1, 1),
                 pitch=rng.uniform(-1.2, 1.2), yaw=rng.uniform(-4, 4),
                 velocity=rng.uniform(-2, 2), pitch_rate=rng.uniform(-3, 3),
                 yaw_rate=rng.uniform(-3, 3))


def test_the_model_on_a_slope_is_the_symbolic_lagrangian():
    rng = np.random.default_rng(32)
    for params in ROBOTS:
        for _ in range(40):
            terrain = Terrain(slope=rng.uniform(0.0, 1.4), slope_direction=rng.uniform(-7, 7))
            state, torques = random_state(rng), tuple(rng.uniform(-15, 15, 2))
            expected = symbolic_accelerations(params, terrain, state, torques)
            got = Dynamics(params, 'exact', terrain).accelerations(state, torques)
            scale = max(1.0, max(abs(a) for a in expected))
            error = np.max(np.abs(np.subtract(got, expected)))
            assert error < 1e-12 * scale, (terrain, state)


def test_flat_ground_is_the_paper_model_bit_for_bit():
    # Slope 0 in any direction gives eq. (25)-(27) exactly (the golden tests hold it too).
    rng = np.random.default_rng(5)
    for params in ROBOTS:
        flat = Dynamics(params)
        for direction in (0.0, 1.0, -2.5):
            level = Dynamics(params, 'exact', Terrain(slope=0.0, slope_direction=direction))
            for _ in range(50):
                state, torques = random_state(rng), tuple(rng.uniform(-15, 15, 2))
                assert level.accelerations(state, torques) == flat.accelerations(state,
                                                                                 torques)
                assert level.step(state, torques, 1e-3) == flat.step(state, torques, 1e-3)


def test_the_flat_floor_leaves_the_slope_terms_out_which_changes_nothing():
    # The slope's terms are chosen once per robot (is_tilted): left out at slope 0, where
    # they are zero, so that leaving them out changes no result of any variant; a stack of
    # robots adds them where any robot stands on a slope, an engine as its constants say.
    rng = np.random.default_rng(9)
    for params in ROBOTS:
        for variant in MODEL_VARIANTS:
            flat = Dynamics(params, variant, Terrain(slope_direction=rng.uniform(-4, 4)))
            assert not flat.tilted and Dynamics(params, variant, Terrain(slope=1e-3)).tilted
            state, torques = random_state(rng), tuple(rng.uniform(-15, 15, 2))
            with_terms = state
            for _ in range(300):
                state = flat.step(state, torques, 1e-3)
                with_terms = State(*rk4_step(flat.co, with_terms, *torques, 1e-3, math.sin,
                                             math.cos, True))
            assert all(math.isfinite(value) for value in state) and state == with_terms
    grounds = [Terrain(), Terrain(slope=0.2, slope_direction=1.0)]
    assert not is_tilted(batch_coefficients(ROBOTS), ARRAY)
    assert is_tilted(batch_coefficients(ROBOTS, 'exact', grounds), ARRAY)
    for ground in grounds:
        config = simulator_config_from_mapping({'terrain.slope': ground.slope})
        assert Engine(config, [('robot', config)]).tilted == (ground.slope > 0.0,)


def test_energy_is_conserved_to_the_order_of_rk4():
    params = RobotParams(axle_damping=0.0)
    terrain = Terrain(slope=0.3, slope_direction=0.7)
    start = State(x_c=0.4, y_c=-0.2, pitch=0.2, yaw=1.9, velocity=0.8, pitch_rate=-0.5,
                  yaw_rate=1.3)
    dynamics = Dynamics(params, 'exact', terrain)
    e0 = energy(params, terrain, start)
    errors = []
    for dt in (0.02, 0.01):
        state = dynamics.integrate(start, (0.0, 0.0), dt, int(round(0.6 / dt)))
        # the travel x (wheel angles) is not in the energy; the wheel angles are ignorable
        errors.append(abs(energy(params, terrain, state) - e0))
    assert errors[1] < 1e-6 * abs(e0)
    assert 16.0 / 1.6 < errors[0] / errors[1] < 16.0 * 1.6    # fourth order: 2^4


def static_balance(params: RobotParams, terrain: Terrain, yaw: float):
    """
    Return the pitch and wheel torques that hold the robot still (a free-body analysis).

    Gravity in the chassis frame of heading phi = psi - beta is ``g_C = g (-sin a cos phi,
    sin a sin phi, -cos a)``.  Whole robot: the ground's forward force balances the weight
    along the heading, ``F = (m_B + 2 m_W) g sin a cos phi``.  Wheels at rest: each motor's
    torque is its contact force times r, ``T_L + T_R = r F``.  Body at rest: the moment of its
    weight about the axle (``(l b3 x m_B g_C) . c2``, ``b3 = (sin theta, 0, cos theta)``)
    equals the motors' ``T_L + T_R``:
    ``m_B l g (cos a sin theta - sin a cos phi cos theta) = r F``, so with
    ``rho = sqrt(cos^2 a + sin^2 a cos^2 phi)``, ``delta = atan2(sin a cos phi, cos a)``,
    ``theta = delta + asin(r F / (m_B l g rho))``.  About the normal through the axle
    centre the weight's moment ``(l b3 x m_B g_C) . c3 = m_B l g sin a sin phi sin theta``
    is held by the wheels' forward forces at +-d/2: ``(d/2) (F_R - F_L)`` with
    ``F = T / r``, so ``T_R - T_L = -(2 r / d) m_B l g sin a sin phi sin theta``.
    """
    m_b, m_w, l_, r, d, g = (params.body_mass, params.wheel_mass, params.pendulum_length,
                             params.wheel_radius, params.wheel_distance, params.gravity)
    a, phi = terrain.slope, yaw - terrain.slope_direction
    force = (m_b + 2 * m_w) * g * math.sin(a) * math.cos(phi)
    rho = math.hypot(math.cos(a), math.sin(a) * math.cos(phi))
    pitch = (math.atan2(math.sin(a) * math.cos(phi), math.cos(a))
             + math.asin(r * force / (m_b * l_ * g * rho)))
    total = r * force
    difference = -(2 * r / d) * m_b * l_ * g * math.sin(a) * math.sin(phi) * math.sin(pitch)
    return pitch, ((total - difference) / 2, (total + difference) / 2)


@pytest.mark.parametrize('params', ROBOTS)
def test_static_balance_holds_the_robot_still_for_any_heading(params):
    rng = np.random.default_rng(8)
    for _ in range(60):
        terrain = Terrain(slope=rng.uniform(0.0, 0.5), slope_direction=rng.uniform(-4, 4))
        yaw = rng.uniform(-4, 4)
        pitch, torques = static_balance(params, terrain, yaw)
        state = State(x_c=rng.uniform(-2, 2), y_c=rng.uniform(-2, 2), pitch=pitch, yaw=yaw)
        for variant in MODEL_VARIANTS:
            accelerations = Dynamics(params, variant, terrain).accelerations(state, torques)
            assert max(abs(a) for a in accelerations) < 1e-12, (terrain, yaw, variant)


def test_the_erroneous_variants_carry_the_same_slope_term():
    # G enters linearly: the slope changes every variant's accelerations by -M^-1 (G - G0),
    # and M is the exact one in each, so by the same amount.
    rng = np.random.default_rng(11)
    params = ROBOTS[1]
    for _ in range(30):
        terrain = Terrain(slope=rng.uniform(0.0, 1.0), slope_direction=rng.uniform(-4, 4))
        state, torques = random_state(rng), tuple(rng.uniform(-10, 10, 2))
        exact = (np.subtract(Dynamics(params, 'exact', terrain).accelerations(state, torques),
                             Dynamics(params, 'exact').accelerations(state, torques)))
        for variant in MODEL_VARIANTS[1:]:
            shift = np.subtract(Dynamics(params, variant, terrain).accelerations(state, torques),
                                Dynamics(params, variant).accelerations(state, torques))
            np.testing.assert_allclose(shift, exact, rtol=1e-9, atol=1e-12)
            assert np.any(np.abs(shift) > 1e-3)


@pytest.mark.parametrize('name', ['terrain.slope', 'r2.terrain.slope'])
@pytest.mark.parametrize('value', [-0.01, 0.5 * math.pi, 2.0, float('nan'), float('inf')])
def test_a_slope_outside_its_range_is_refused_with_its_name(name, value):
    values = {'robots': ['r1', 'r2']} if name.startswith('r2.') else {}
    values[name] = value
    with pytest.raises(ParameterError, match=name.replace('.', r'\.')):
        robot_configs(simulator_config_from_mapping(values), values)


def test_a_slope_in_range_is_taken():
    config = simulator_config_from_mapping({'terrain.slope': 0.15,
                                            'terrain.slope_direction': -1.0})
    assert config.terrain == Terrain(slope=0.15, slope_direction=-1.0)


def rotate(quaternion, vector):
    """Return ``vector`` turned by the unit ``quaternion`` (x, y, z, w)."""
    x, y, z, w = quaternion
    matrix = np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])
    return matrix @ np.asarray(vector, dtype=float)


@pytest.mark.parametrize('params', ROBOTS)
def test_the_imu_at_rest_on_a_slope_reads_the_grade(params):
    # Held still at the free-body balance, the accelerometer reads -g: in odom, straight up;
    # in base_link (on the plane) tilted from its z by the slope, towards the ascent.
    rng = np.random.default_rng(21)
    g = params.gravity
    for _ in range(20):
        terrain = Terrain(slope=rng.uniform(0.02, 0.5), slope_direction=rng.uniform(-4, 4))
        ground = plane(terrain)
        yaw = rng.uniform(-4, 4)
        pitch, torques = static_balance(params, terrain, yaw)
        state = State(pitch=pitch, yaw=yaw)
        dynamics = Dynamics(params, 'exact', terrain)
        reading = sensor_reading(dynamics, SimulationState(step=0, state=state,
                                                           applied=torques))
        force = reading.linear_acceleration
        np.testing.assert_allclose(rotate(reading.orientation, force), (0.0, 0.0, g),
                                   atol=1e-12 * g)
        in_base = rotate(reading.orientation, force)        # odom
        in_base = np.linalg.solve(                            # odom -> base_link
            np.column_stack([rotate(reading.yaw_orientation, e) for e in np.eye(3)]), in_base)
        assert math.acos(in_base[2] / g) == pytest.approx(terrain.slope, abs=1e-12)
        heading = yaw - terrain.slope_direction
        assert in_base[0] == pytest.approx(g * math.sin(terrain.slope) * math.cos(heading),
                                           abs=1e-12)
        # base_link's z is the plane's normal; the axle centre's height is on the plane
        np.testing.assert_allclose(rotate(reading.yaw_orientation, (0, 0, 1)), normal(ground),
                                   atol=1e-15)
        assert reading.height == 0.0                         # at the origin


def test_the_pose_in_odom_is_on_the_plane():
    rng = np.random.default_rng(4)
    for _ in range(20):
        terrain = Terrain(slope=rng.uniform(0.0, 1.2), slope_direction=rng.uniform(-4, 4))
        ground = plane(terrain)
        state = random_state(rng)
        reading = sensor_reading(Dynamics(ROBOTS[0], 'exact', terrain),
                                 SimulationState(step=0, state=state))
        point = np.array(reading.position + (reading.height,))
        # on the plane through the origin: normal . p = 0; the distance kept
        assert abs(np.dot(normal(ground), point)) < 1e-12
        assert np.linalg.norm(point) == pytest.approx(math.hypot(state.x_c, state.y_c),
                                                      rel=1e-12)
        # the height rises along the ascent: z = sin(alpha) * (distance along the fall line)
        along = point[0] * math.cos(terrain.slope_direction) + point[1] * math.sin(
            terrain.slope_direction)
        assert point[2] == pytest.approx(along * math.tan(terrain.slope), abs=1e-12)
        # and from odom's x, y back onto the plane
        np.testing.assert_allclose(from_odom(ground, point[0], point[1]),
                                   (state.x_c, state.y_c, point[2]), atol=1e-12)
        # base_link's forward axis lies in the plane, along the chassis heading
        forward = rotate(reading.yaw_orientation, (1, 0, 0))
        assert abs(np.dot(forward, normal(ground))) < 1e-12
