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
Unit tests of the dynamics: physics checked against independent physics.

The central check rebuilds the equations of motion from scratch: the kinetic energy of the
three bodies in the six coordinates of eq. (16), taken from the positions of eq. (2) and the
rotation matrices of eq. (1) (velocities by complex-step differentiation, so nothing is
copied from eqs. (7)-(9) or Appendix A), then the constrained Lagrange equations projected
on the nonholonomic constraints of eq. (4).  Energy balances, integrator order, symmetry and
equilibria follow.
"""

import cmath
import math

from energy import dissipated_power, motor_power, total_energy
from helpers import random_state
import numpy as np
import pytest

from twbmr_ros.core.physics.model import (accelerations, Coefficients, coefficients, Dynamics,
                                          matrices, second_derivatives, State, step, wheel_angles)
from twbmr_ros.core.physics.robot import RobotParams

DEFAULT = RobotParams()
OTHER = RobotParams(wheel_distance=0.45, pendulum_length=0.32, wheel_radius=0.11,
                    body_mass=17.0, wheel_mass=1.3, wheel_inertia_axle=0.009,
                    wheel_inertia_vertical=0.005, body_inertia=(0.9, 0.7, 0.4),
                    axle_damping=0.3, gravity=9.81)
PARAM_SETS = [DEFAULT, OTHER]


def _rel_err(a, b):
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    return np.max(np.abs(a - b)) / max(np.max(np.abs(b)), 1.0)


# --- closed form vs the matrices of Appendix A --------------------------------------------


def _solve_matrices(params, state, torques):
    q = (state.x, state.pitch, state.yaw)
    qd = np.array([state.velocity, state.pitch_rate, state.yaw_rate])
    m, c, d, g, b = matrices(params, q, qd)
    return np.linalg.solve(m, b @ np.asarray(torques, dtype=float) - c @ qd - d @ qd - g)


@pytest.mark.parametrize('params', PARAM_SETS)
def test_closed_form_equals_matrix_solve(params):
    rng = np.random.default_rng(1)
    dyn = Dynamics(params)
    for _ in range(200):
        state = random_state(rng)
        torques = tuple(rng.uniform(-20, 20, 2))
        expected = _solve_matrices(params, state, torques)
        assert _rel_err(dyn.accelerations(state, torques), expected) < 1e-12
        assert _rel_err(accelerations(params, state, torques), expected) < 1e-12


def test_array_path_equals_float_path():
    rng = np.random.default_rng(2)
    n = 500
    th = rng.uniform(-1.5, 1.5, n)
    v, p, w = rng.uniform(-2, 2, n), rng.uniform(-3, 3, n), rng.uniform(-4, 4, n)
    tl, tr = rng.uniform(-20, 20, n), rng.uniform(-20, 20, n)
    s, c = np.sin(th), np.cos(th)
    yaw = rng.uniform(-4, 4, n)
    sy, cy = np.sin(yaw), np.cos(yaw)
    for params in PARAM_SETS:
        co = coefficients(params)
        batch = second_derivatives(co, s, c, v, p, w, tl, tr, sy, cy)
        assert all(np.shape(a) == (n,) for a in batch)
        for i in range(n):
            single = second_derivatives(co, float(s[i]), float(c[i]), float(v[i]),
                                        float(p[i]), float(w[i]), float(tl[i]), float(tr[i]),
                                        float(sy[i]), float(cy[i]))
            for k in range(3):
                assert batch[k][i] == pytest.approx(single[k], rel=1e-15, abs=1e-15)


def test_array_path_with_one_robot_per_element():
    # Coefficients may themselves be arrays: many different robots at once.
    rng = np.random.default_rng(3)
    robots = [DEFAULT, OTHER, DEFAULT.replace(body_mass=60.0, pendulum_length=0.5)]
    co_batch = Coefficients(*[np.array([getattr(coefficients(r), f) for r in robots])
                              for f in Coefficients._fields])
    states = [random_state(rng) for _ in robots]
    torques = [tuple(rng.uniform(-10, 10, 2)) for _ in robots]
    th = np.array([st.pitch for st in states])
    yaw = np.array([st.yaw for st in states])
    batch = second_derivatives(
        co_batch, np.sin(th), np.cos(th), np.array([st.velocity for st in states]),
        np.array([st.pitch_rate for st in states]), np.array([st.yaw_rate for st in states]),
        np.array([t[0] for t in torques]), np.array([t[1] for t in torques]),
        np.sin(yaw), np.cos(yaw))
    for i, robot in enumerate(robots):
        expected = _solve_matrices(robot, states[i], torques[i])
        assert _rel_err([batch[k][i] for k in range(3)], expected) < 1e-12


def test_matrices_structure():
    rng = np.random.default_rng(4)
    for params in PARAM_SETS:
        for _ in range(20):
            state = random_state(rng)
            m, _, d, _, b = matrices(params, (state.x, state.pitch, state.yaw),
                                     (state.velocity, state.pitch_rate, state.yaw_rate))
            assert np.array_equal(m, m.T) and np.array_equal(d, d.T)
            assert np.all(np.linalg.eigvalsh(m) > 0)
            assert np.all(np.linalg.eigvalsh(d) >= -1e-15)
            assert b.shape == (3, 2)


# --- an independent derivation: constrained Lagrange equations in the six coordinates ------


def _rot_z(a, lib=cmath):
    c, s = lib.cos(a), lib.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def _rot_y(a, lib=cmath):
    c, s = lib.cos(a), lib.sin(a)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def _poses(params, q6):
    """Centres of mass (eq. (2)) and orientations (eq. (1)) of (L, R, B) for q6 of eq. (16)."""
    x_c, y_c, th, psi, g_l, g_r = q6
    l_, hd = params.pendulum_length, 0.5 * params.wheel_distance
    p_b = np.array([x_c + l_ * cmath.sin(th) * cmath.cos(psi),
                    y_c + l_ * cmath.sin(th) * cmath.sin(psi), l_ * cmath.cos(th)])
    p_l = np.array([x_c - hd * cmath.sin(psi), y_c + hd * cmath.cos(psi), 0.0])
    p_r = np.array([x_c + hd * cmath.sin(psi), y_c - hd * cmath.cos(psi), 0.0])
    r_c = _rot_z(psi)
    return ((p_l, r_c @ _rot_y(g_l)), (p_r, r_c @ _rot_y(g_r)), (p_b, r_c @ _rot_y(th)))


def _velocity_jacobians(params, q6):
    """
    Jacobians of each body's CoM velocity in {N} and its angular velocity in its own frame.

    Derivatives by complex step (exact to rounding): d f / d q_k = Im f(q + i h e_k) / h.
    """
    h = 1e-30
    base = _poses(params, np.asarray(q6, dtype=complex))
    jac_v = [np.zeros((3, 6)) for _ in range(3)]
    jac_w = [np.zeros((3, 6)) for _ in range(3)]
    for k in range(6):
        q = np.asarray(q6, dtype=complex)
        q[k] += 1j * h
        for body, ((p, rot), (p0, rot0)) in enumerate(zip(_poses(params, q), base)):
            jac_v[body][:, k] = np.imag(p) / h
            skew = np.real(rot0).T @ (np.imag(rot) / h)      # R^T dR/dq_k = [e_k]x
            jac_w[body][:, k] = (skew[2, 1], skew[0, 2], skew[1, 0])
    return jac_v, jac_w


def _kinetic_energy_6(params, q6, q6_dot):
    """T = T_trans + T_rot of eqs. (10)-(12) in the coordinates (16)."""
    jac_v, jac_w = _velocity_jacobians(params, q6)
    m_w, m_b = params.wheel_mass, params.body_mass
    masses = (m_w, m_w, m_b)
    wheel = np.array([params.wheel_inertia_vertical, params.wheel_inertia_axle,
                      params.wheel_inertia_vertical])
    inertias = (wheel, wheel, np.array(params.body_inertia))
    energy = 0.0
    for jv, jw, m, inertia in zip(jac_v, jac_w, masses, inertias):
        v, w = jv @ q6_dot, jw @ q6_dot
        energy += 0.5 * m * (v @ v) + 0.5 * (inertia * w) @ w
    return energy


def _potential_energy_6(params, q6):
    (_, _), (_, _), (p_b, _) = _poses(params, np.asarray(q6, dtype=complex))
    return params.body_mass * params.gravity * float(np.real(p_b[2]))


def _mass_matrix_6(params, q6):
    """Mass matrix of T6 by polarisation (T6 is a quadratic form in q6')."""
    eye = np.eye(6)
    t_diag = [_kinetic_energy_6(params, q6, eye[i]) for i in range(6)]
    mass = np.zeros((6, 6))
    for i in range(6):
        mass[i, i] = 2.0 * t_diag[i]
        for j in range(i + 1, 6):
            mass[i, j] = mass[j, i] = (_kinetic_energy_6(params, q6, eye[i] + eye[j])
                                       - t_diag[i] - t_diag[j])
    return mass


def _constraint_basis(params, psi):
    """q6' = S(psi) u with u = (x', theta', psi'): eqs. (4)-(6)."""
    r, d = params.wheel_radius, params.wheel_distance
    return np.array([[math.cos(psi), 0, 0], [math.sin(psi), 0, 0], [0, 1, 0], [0, 0, 1],
                     [1 / r, 0, -d / (2 * r)], [1 / r, 0, d / (2 * r)]])


def _constraint_basis_dpsi(psi):
    out = np.zeros((6, 3))
    out[0, 0], out[1, 0] = -math.sin(psi), math.cos(psi)
    return out


def _generalised_forces_6(params, q6_dot, torques):
    """Eq. (19)."""
    c_a = params.axle_damping
    q5 = torques[0] - c_a * (q6_dot[4] - q6_dot[2])
    q6 = torques[1] - c_a * (q6_dot[5] - q6_dot[2])
    return np.array([0.0, 0.0, -(q5 + q6), 0.0, q5, q6])


def _q6_of(state):
    # x_C, y_C, theta, psi from the state; the wheel angles (arbitrary here) enter neither T6
    # nor V.
    return np.array([state.x_c, state.y_c, state.pitch, state.yaw, 0.3, -1.1])


def _independent_model(params, state, torques):
    """Projected Lagrange equations: returns (S^T M6 S, u') in the coordinates (x, theta, psi)."""
    h = 1e-5
    q6 = _q6_of(state)
    u = np.array([state.velocity, state.pitch_rate, state.yaw_rate])
    s_mat = _constraint_basis(params, state.yaw)
    s_dot = _constraint_basis_dpsi(state.yaw) * state.yaw_rate
    q6_dot = s_mat @ u
    m6 = _mass_matrix_6(params, q6)
    dm6 = []
    dv = np.zeros(6)
    for k in range(6):
        e = np.zeros(6)
        e[k] = h
        dm6.append((_mass_matrix_6(params, q6 + e) - _mass_matrix_6(params, q6 - e)) / (2 * h))
        dv[k] = (_potential_energy_6(params, q6 + e)
                 - _potential_energy_6(params, q6 - e)) / (2 * h)
    m6_dot = sum(dm6[k] * q6_dot[k] for k in range(6))
    h6 = m6_dot @ q6_dot - 0.5 * np.array([q6_dot @ dm6[k] @ q6_dot for k in range(6)])
    q_force = _generalised_forces_6(params, q6_dot, torques)
    m3 = s_mat.T @ m6 @ s_mat
    rhs = s_mat.T @ (q_force - m6 @ s_dot @ u - h6 - dv)
    return m3, np.linalg.solve(m3, rhs)


def _naive_model(params, state, torques):
    """Unconstrained Euler-Lagrange in (x, theta, psi) with T3 = T6(S u): the wrong way."""
    h = 1e-5
    u = np.array([state.velocity, state.pitch_rate, state.yaw_rate])

    def m3_at(q3):
        q6 = np.array([0.0, 0.0, q3[1], q3[2], 0.0, 0.0])
        s_mat = _constraint_basis(params, q3[2])
        return s_mat.T @ _mass_matrix_6(params, q6) @ s_mat

    def v3_at(q3):
        return _potential_energy_6(params, [0.0, 0.0, q3[1], q3[2], 0.0, 0.0])

    q3 = np.array([state.x, state.pitch, state.yaw])
    m3 = m3_at(q3)
    dm3, dv3 = [], np.zeros(3)
    for k in range(3):
        e = np.zeros(3)
        e[k] = h
        dm3.append((m3_at(q3 + e) - m3_at(q3 - e)) / (2 * h))
        dv3[k] = (v3_at(q3 + e) - v3_at(q3 - e)) / (2 * h)
    m3_dot = sum(dm3[k] * u[k] for k in range(3))
    h3 = m3_dot @ u - 0.5 * np.array([u @ dm3[k] @ u for k in range(3)])
    s_mat = _constraint_basis(params, state.yaw)
    q_force = s_mat.T @ _generalised_forces_6(params, s_mat @ u, torques)
    return np.linalg.solve(m3, q_force - h3 - dv3)


def _test_states(seed, n):
    rng = np.random.default_rng(seed)
    states = [State(x_c=0.4, y_c=-0.2, x=1.0, pitch=0.35, yaw=0.7, velocity=1.2,
                    pitch_rate=-0.8, yaw_rate=1.5)]
    states += [random_state(rng) for _ in range(n - 1)]
    torques = [(3.0, -1.5)] + [tuple(rng.uniform(-15, 15, 2)) for _ in range(n - 1)]
    return states, torques


def test_kinetic_energy_6_agrees_with_velocity_form():
    # Sanity of the independent T6: the same number as core.energy (eqs. (7)-(13)).
    states, _ = _test_states(10, 5)
    for params in PARAM_SETS:
        for state in states:
            s_mat = _constraint_basis(params, state.yaw)
            u = np.array([state.velocity, state.pitch_rate, state.yaw_rate])
            t6 = _kinetic_energy_6(params, _q6_of(state), s_mat @ u)
            v6 = _potential_energy_6(params, _q6_of(state))
            assert t6 + v6 == pytest.approx(total_energy(params, state), rel=1e-12)


@pytest.mark.parametrize('params', PARAM_SETS)
def test_mass_matrix_equals_projected_lagrangian(params):
    states, _ = _test_states(11, 6)
    for state in states:
        s_mat = _constraint_basis(params, state.yaw)
        m3 = s_mat.T @ _mass_matrix_6(params, _q6_of(state)) @ s_mat
        m_app, *_ = matrices(params, (state.x, state.pitch, state.yaw),
                             (state.velocity, state.pitch_rate, state.yaw_rate))
        assert _rel_err(m_app, m3) < 1e-12


@pytest.mark.parametrize('params', PARAM_SETS)
def test_accelerations_equal_constrained_lagrange(params):
    dyn = Dynamics(params)
    states, torques = _test_states(12, 6)
    for state, tau in zip(states, torques):
        _, expected = _independent_model(params, state, tau)
        assert _rel_err(dyn.accelerations(state, tau), expected) < 1e-8, state


@pytest.mark.parametrize('variant', ['no_yaw_coriolis', 'inertia_neglected',
                                     'fixed_frame_pitch_rate'])
def test_independent_check_rejects_erroneous_models(variant):
    # The check has teeth: each published error is caught at a state that excites it.
    state = State(pitch=0.4, yaw=0.3, velocity=1.5, pitch_rate=0.9, yaw_rate=2.0)
    tau = (2.0, 1.0)
    _, expected = _independent_model(DEFAULT, state, tau)
    assert _rel_err(Dynamics(DEFAULT, 'exact').accelerations(state, tau), expected) < 1e-8
    assert _rel_err(Dynamics(DEFAULT, variant).accelerations(state, tau), expected) > 1e-3


def test_no_yaw_coriolis_term_is_m_b_l_xdot_psidot_sin():
    # The missing term of 'no_yaw_coriolis' is exactly c31 x' = m_B l psi' sin(theta) x'.
    params = DEFAULT
    state = State(pitch=0.4, velocity=1.5, pitch_rate=0.9, yaw_rate=2.0)
    tau = (2.0, 1.0)
    m3, expected = _independent_model(params, state, tau)
    wrong = np.array(Dynamics(params, 'no_yaw_coriolis').accelerations(state, tau))
    missing = m3 @ (expected - wrong)
    term = (params.body_mass * params.pendulum_length * state.yaw_rate
            * math.sin(state.pitch) * state.velocity)
    np.testing.assert_allclose(missing, [0.0, 0.0, -term], atol=1e-6 * abs(term))


def test_naive_lagrange_misses_constraint_terms():
    # Treating (x, theta, psi) as holonomic coordinates of T3 = T(S u) loses the terms the
    # nonholonomic constraint brings: m_B l psi'^2 s(theta) in the x equation and
    # m_B l x' psi' s(theta) in the yaw equation.  The model must contain them.
    params = DEFAULT
    dyn = Dynamics(params)
    states = [State(pitch=0.35, yaw=0.7, velocity=1.2, pitch_rate=-0.8, yaw_rate=1.5),
              State(x=2.0, pitch=-0.9, yaw=-2.0, velocity=-0.6, pitch_rate=2.0, yaw_rate=3.0),
              State(pitch=1.2, yaw=4.0, velocity=1.9, pitch_rate=0.1, yaw_rate=-2.5)]
    torques = [(3.0, -1.5), (0.0, 0.0), (-8.0, 6.0)]
    for state, tau in zip(states, torques):
        m3, constrained = _independent_model(params, state, tau)
        naive = _naive_model(params, state, tau)
        exact = np.array(dyn.accelerations(state, tau))
        mbl_s = params.body_mass * params.pendulum_length * math.sin(state.pitch)
        missing = np.array([mbl_s * state.yaw_rate ** 2, 0.0,
                            -mbl_s * state.velocity * state.yaw_rate])
        assert np.max(np.abs(missing)) > 0.1
        np.testing.assert_allclose(m3 @ (exact - naive), missing,
                                   atol=1e-6 * np.max(np.abs(missing)))
        assert _rel_err(exact, constrained) < 1e-6
        assert _rel_err(exact, naive) > 1e-3


# --- energy -------------------------------------------------------------------------------


def _simpson(values, dt):
    values = np.asarray(values)
    assert len(values) % 2 == 1
    return dt / 3.0 * (values[0] + values[-1] + 4.0 * values[1:-1:2].sum()
                       + 2.0 * values[2:-1:2].sum())


SPINNING = State(x_c=0.1, y_c=-0.3, pitch=0.3, yaw=0.2, velocity=0.8, pitch_rate=-0.5,
                 yaw_rate=15.0)


def test_energy_conserved_without_damping():
    params = DEFAULT.replace(axle_damping=0.0)
    dyn = Dynamics(params)
    state, dt = SPINNING, 1e-3
    e0 = total_energy(params, state)
    worst = 0.0
    for _ in range(10000):
        state = dyn.step(state, (0.0, 0.0), dt)
        assert abs(state.pitch) < 0.5 * math.pi           # spinning keeps it up
        worst = max(worst, abs(total_energy(params, state) - e0))
    assert worst < 1e-9 * abs(e0)
    assert abs(state.x) > 1.0 and abs(state.yaw) > 100.0  # it did move


def test_energy_not_conserved_by_no_yaw_coriolis():
    # Teeth: the model missing c31 does work it should not.
    params = DEFAULT.replace(axle_damping=0.0)
    dyn = Dynamics(params, 'no_yaw_coriolis')
    state = SPINNING
    e0 = total_energy(params, state)
    for _ in range(1000):
        state = dyn.step(state, (0.0, 0.0), 1e-3)
    assert abs(total_energy(params, state) - e0) > 1e-4 * abs(e0)


def _energy_balance(params, state, torque_schedule, dt, hold):
    """Return (E_end - E_0, integral of motor power, integral of dissipated power)."""
    dyn = Dynamics(params)
    e0 = total_energy(params, state)
    w_motor = w_diss = 0.0
    for tau in torque_schedule:
        motor, diss = [motor_power(params, state, tau)], [dissipated_power(params, state)]
        for _ in range(hold):
            state = dyn.step(state, tau, dt)
            motor.append(motor_power(params, state, tau))
            diss.append(dissipated_power(params, state))
        w_motor += _simpson(motor, dt)
        w_diss += _simpson(diss, dt)
    return total_energy(params, state) - e0, w_motor, w_diss, state


@pytest.mark.parametrize('damping', [0.05, 0.8])
def test_damped_energy_loss_equals_dissipation(damping):
    params = DEFAULT.replace(axle_damping=damping)
    d_e, w_motor, w_diss, _ = _energy_balance(params, SPINNING, [(0.0, 0.0)], 1e-3, 4000)
    assert w_motor == 0.0
    assert w_diss > 0.0 and d_e < 0.0
    assert abs(d_e + w_diss) < 1e-7 * w_diss


def test_damped_energy_decreases_monotonically():
    params = DEFAULT.replace(axle_damping=0.5)
    dyn = Dynamics(params)
    state = SPINNING
    energy = total_energy(params, state)
    for _ in range(2000):
        state = dyn.step(state, (0.0, 0.0), 1e-3)
        new = total_energy(params, state)
        assert new < energy
        energy = new


@pytest.mark.parametrize('params, state', [
    (DEFAULT, SPINNING),
    (OTHER, State(pitch=0.1, velocity=0.5, pitch_rate=-0.2, yaw_rate=1.0)),
])
def test_energy_balance_with_torques(params, state):
    # Piecewise-constant torques (zero-order hold, as the simulator applies them).
    rng = np.random.default_rng(5)
    schedule = [tuple(rng.uniform(-4, 4, 2)) for _ in range(40)]   # 40 x 50 ms, held
    d_e, w_motor, w_diss, _ = _energy_balance(params, state, schedule, 1e-3, 50)
    assert abs(w_motor) > 1.0
    assert abs(d_e - (w_motor - w_diss)) < 1e-7 * (abs(w_motor) + w_diss)


# --- integrator accuracy ------------------------------------------------------------------


ENERGETIC = State(pitch=0.3, yaw=0.1, velocity=1.0, pitch_rate=-1.0, yaw_rate=3.0)
ENERGETIC_TORQUES = (5.0, -3.0)


def _max_state_error(a, b):
    return max(abs(u - v) for u, v in zip(a, b))


def test_rk4_order_four():
    dyn = Dynamics(DEFAULT)
    ref = dyn.integrate(ENERGETIC, ENERGETIC_TORQUES, 1e-3 / 64, 64000)
    errors = [_max_state_error(dyn.integrate(ENERGETIC, ENERGETIC_TORQUES, dt, round(1 / dt)),
                               ref) for dt in (4e-3, 2e-3, 1e-3)]
    orders = [math.log2(errors[i] / errors[i + 1]) for i in range(2)]
    assert errors[-1] > 1e-12                              # far above rounding
    for order in orders:
        assert 3.7 < order < 4.3, (errors, orders)


def test_default_rate_fidelity():
    # physics_rate 1000 Hz against a 16x finer integration, over the first second.
    dyn = Dynamics(DEFAULT)
    coarse = fine = State(pitch=0.1, velocity=0.5, yaw_rate=1.0)
    torques = (2.5, 1.5)
    worst = 0.0
    for _ in range(1000):
        coarse = dyn.step(coarse, torques, 1e-3)
        fine = dyn.integrate(fine, torques, 1e-3 / 16, 16)
        assert abs(fine.pitch) < 0.5 * math.pi            # still above the floor
        worst = max(worst, _max_state_error(coarse, fine))
    assert worst < 1e-6
    assert abs(fine.pitch - 0.1) > 0.5                   # the motion was not trivial


# --- symmetry and equilibria --------------------------------------------------------------


def test_straight_motion_stays_straight():
    dyn = Dynamics(DEFAULT)
    state = State(x_c=1.0, y_c=0.0, pitch=0.2, velocity=0.7, pitch_rate=-0.3)
    for i in range(2000):
        tau = (3.0 * math.sin(0.01 * i),) * 2
        state = dyn.step(state, tau, 1e-3)
        assert state.yaw == 0.0 and state.yaw_rate == 0.0 and state.y_c == 0.0
    assert state.x_c != 1.0


def test_straight_motion_at_a_heading():
    # Equal torques, psi' = 0: the heading stays psi0 and the path is a straight line.
    dyn = Dynamics(DEFAULT)
    psi0 = 0.6
    state = State(yaw=psi0, pitch=0.2, velocity=0.7)
    for _ in range(1000):
        state = dyn.step(state, (1.0, 1.0), 1e-3)
    assert state.yaw == psi0 and state.yaw_rate == 0.0
    assert state.y_c == pytest.approx(state.x_c * math.tan(psi0), rel=1e-12)
    assert math.hypot(state.x_c, state.y_c) == pytest.approx(abs(state.x), rel=1e-12)


def _mirror(state):
    return State(state.x_c, -state.y_c, state.x, state.pitch, -state.yaw, state.velocity,
                 state.pitch_rate, -state.yaw_rate)


def test_mirror_symmetry():
    dyn = Dynamics(OTHER)
    state = State(x_c=0.3, y_c=0.4, x=0.2, pitch=0.25, yaw=0.5, velocity=0.9,
                  pitch_rate=-0.4, yaw_rate=1.7)
    mirrored = _mirror(state)
    tau = (3.0, -1.0)
    for _ in range(1000):
        state = dyn.step(state, tau, 1e-3)
        mirrored = dyn.step(mirrored, tau[::-1], 1e-3)
    assert abs(state.yaw) > 0.1
    expected = _mirror(state)
    for field, a, b in zip(State._fields, mirrored, expected):
        assert a == pytest.approx(b, rel=1e-12, abs=1e-12), field
    for field in ('x', 'pitch', 'velocity', 'pitch_rate', 'x_c'):
        assert getattr(mirrored, field) == pytest.approx(getattr(state, field),
                                                         rel=1e-12, abs=1e-12), field


def test_upright_equilibrium_is_exact():
    dyn = Dynamics(DEFAULT)
    state = State()
    assert dyn.accelerations(state, (0.0, 0.0)) == (0.0, 0.0, 0.0)
    for _ in range(1000):
        state = dyn.step(state, (0.0, 0.0), 1e-3)
    assert state == State()


@pytest.mark.parametrize('params', PARAM_SETS)
@pytest.mark.parametrize('speed', [0.5, -1.3, 2.0])
def test_uniform_velocity_needs_no_lean(params, speed):
    # Sec. 3.4: with the damping acting equally on wheels and body (eq. (19)), cruising at
    # speed v upright needs T_L = T_R = c_alpha v / r and no pitch.
    torque = params.axle_damping * speed / params.wheel_radius
    state = State(velocity=speed)
    acc = Dynamics(params).accelerations(state, (torque, torque))
    assert np.max(np.abs(acc)) < 1e-12
    _, independent = _independent_model(params, state, (torque, torque))
    assert np.max(np.abs(independent)) < 1e-6
    end = Dynamics(params).integrate(state, (torque, torque), 1e-3, 2000)
    assert abs(end.pitch) < 1e-9 and end.velocity == pytest.approx(speed, rel=1e-9)
    assert end.x == pytest.approx(2.0 * speed, rel=1e-9)


# --- passivity ----------------------------------------------------------------------------


def test_coriolis_quadratic_form_is_passive():
    # q'^T (M'/2 - C) q' = 0 for any admissible C: C does no work.
    rng = np.random.default_rng(6)
    h = 1e-6
    for params in PARAM_SETS:
        for _ in range(50):
            st = random_state(rng)
            q = np.array([st.x, st.pitch, st.yaw])
            qd = np.array([st.velocity, st.pitch_rate, st.yaw_rate])
            m_plus = matrices(params, q + h * qd, qd)[0]
            m_minus = matrices(params, q - h * qd, qd)[0]
            m_dot = (m_plus - m_minus) / (2 * h)
            coriolis = matrices(params, q, qd)[1]
            scale = abs(qd @ coriolis @ qd) + 0.5 * abs(qd @ m_dot @ qd) + 1.0
            assert abs(qd @ (0.5 * m_dot - coriolis) @ qd) < 1e-8 * scale
            # Teeth: dropping c31 (Case 6) breaks it where x' psi' sin(theta) != 0.
            broken = coriolis.copy()
            broken[2, 0] = 0.0
            lost = params.body_mass * params.pendulum_length * qd[0] * qd[2] ** 2 * math.sin(q[1])
            if abs(lost) > 1e-3:
                assert abs(qd @ (0.5 * m_dot - broken) @ qd) > 0.5 * abs(lost)


# --- purity -------------------------------------------------------------------------------


def test_dynamics_is_pure():
    dyn = Dynamics(DEFAULT)
    state = State(1.0, 2.0, 3.0, 0.2, 0.4, 0.5, -0.6, 0.7)
    copy = State(*state)
    torques = [1.5, -2.5]
    acc1 = dyn.accelerations(state, torques)
    new = dyn.step(state, torques, 1e-3)
    dyn.derivative(state, torques)
    dyn.integrate(state, torques, 1e-3, 3)
    step(DEFAULT, state, torques, 1e-3)
    assert state == copy and torques == [1.5, -2.5]
    assert dyn.accelerations(state, torques) == acc1
    assert dyn.step(state, torques, 1e-3) == new
    assert isinstance(new, State) and new != state


def test_array_inputs_not_modified():
    co = coefficients(DEFAULT)
    arrays = [np.linspace(-1, 1, 7) + k for k in range(7)]
    copies = [a.copy() for a in arrays]
    second_derivatives(co, np.sin(arrays[0]), np.cos(arrays[0]), *arrays[1:6],
                       np.sin(arrays[6]), np.cos(arrays[6]))
    for a, b in zip(arrays, copies):
        assert np.array_equal(a, b)


def test_step_zero_dt_is_identity():
    dyn = Dynamics(OTHER)
    state = State(1.0, 2.0, 3.0, 0.2, 0.4, 0.5, -0.6, 0.7)
    assert dyn.step(state, (4.0, -3.0), 0.0) == state
    assert dyn.integrate(state, (4.0, -3.0), 1e-3, 0) == state


def test_derivative_is_the_state_rate():
    dyn = Dynamics(DEFAULT)
    state = State(1.0, 2.0, 3.0, 0.2, 0.4, 0.5, -0.6, 0.7)
    rate = dyn.derivative(state, (1.0, 2.0))
    h = 1e-6
    fd = [(a - b) / (2 * h) for a, b in zip(dyn.step(state, (1.0, 2.0), h),
                                            dyn.step(state, (1.0, 2.0), -h))]
    np.testing.assert_allclose(rate, fd, rtol=1e-7, atol=1e-7)
    assert rate.x_c == pytest.approx(0.5 * math.cos(0.4))
    assert rate.y_c == pytest.approx(0.5 * math.sin(0.4))


def test_unknown_variant_refused():
    with pytest.raises(ValueError, match='model must be one of'):
        Dynamics(DEFAULT, 'newtonian')


# --- wheel angles -------------------------------------------------------------------------


def test_wheel_angles_follow_rolling_constraint():
    # Eq. (3): r gamma_i' = x_i' c(psi) + y_i' s(psi) with the wheel centres of eq. (2);
    # the wheel-centre velocities come from central differences of the trajectory.
    # Spinning keeps the body up (no floor in the model) while the wheels roll differently.
    params = DEFAULT
    dyn = Dynamics(params)
    dt, n = 2.5e-5, 40000
    state = State(x_c=0.5, y_c=-0.2, x=0.0, yaw=0.0, pitch=0.1, velocity=0.4, yaw_rate=12.0)
    traj = [state]
    for i in range(n):
        tau = (1.0 + math.sin(4.0 * i * dt), -0.5)
        traj.append(dyn.step(traj[-1], tau, dt))
    hd, r = 0.5 * params.wheel_distance, params.wheel_radius
    centres = np.array([[(st.x_c - hd * math.sin(st.yaw), st.y_c + hd * math.cos(st.yaw)),
                         (st.x_c + hd * math.sin(st.yaw), st.y_c - hd * math.cos(st.yaw))]
                        for st in traj])
    vel = (centres[2:] - centres[:-2]) / (2 * dt)
    psi = np.array([st.yaw for st in traj[1:-1]])
    rates = (vel[:, :, 0] * np.cos(psi)[:, None] + vel[:, :, 1] * np.sin(psi)[:, None]) / r
    model_rates = np.array([wheel_angles(params, st)[1] for st in traj[1:-1]])
    np.testing.assert_allclose(model_rates, rates, atol=1e-6)
    # Angles: integral of the rates (Simpson over the interior samples).
    angles = np.array([wheel_angles(params, st)[0] for st in traj[1:-1]])
    integrated = np.array([_simpson(rates[:, k], dt) for k in range(2)])
    np.testing.assert_allclose(angles[-1] - angles[0], integrated, atol=1e-6)
    assert np.min(np.abs(angles[-1] - angles[0])) > 1.0
    start = wheel_angles(params, State())[0]
    assert start == (0.0, 0.0)
