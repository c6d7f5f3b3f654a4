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
Unit tests of the sensor models against independent kinematics.

The orientation is checked against the rotation matrices of eq. (1) built here, the body
rates against R^T R' from finite differences of the rotation along a simulated trajectory,
and the specific force against the second difference of the centre-of-mass position of
eq. (2) along the same kind of trajectory.
"""

import math

from helpers import quaternion_matrix, random_states, rot_y, rot_z
import numpy as np
import pytest

from twbmr_ros.core.physics.ideal_sensors import (body_orientation, body_rates,
                                                  specific_force, yaw_orientation)
from twbmr_ros.core.physics.model import Dynamics, State
from twbmr_ros.core.physics.robot import RobotParams

DEFAULT = RobotParams()
OTHER = RobotParams(wheel_distance=0.45, pendulum_length=0.32, wheel_radius=0.11,
                    body_mass=17.0, wheel_mass=1.3, wheel_inertia_axle=0.009,
                    wheel_inertia_vertical=0.005, body_inertia=(0.9, 0.7, 0.4),
                    axle_damping=0.3, gravity=3.7)


def _body_rotation(state):
    return rot_z(state.yaw) @ rot_y(state.pitch)


def _com(params, state):
    """Eq. (2): p_B = (x_C + l s(theta) c(psi), y_C + l s(theta) s(psi), l c(theta))."""
    l_ = params.pendulum_length
    return np.array([state.x_c + l_ * math.sin(state.pitch) * math.cos(state.yaw),
                     state.y_c + l_ * math.sin(state.pitch) * math.sin(state.yaw),
                     l_ * math.cos(state.pitch)])


# --- orientation --------------------------------------------------------------------------


def test_orientation_is_rz_ry():
    for state in random_states(200, 1, pitch_max=1.4) + [State(),
                                                         State(pitch=math.pi / 2, yaw=-math.pi)]:
        q = body_orientation(state)
        assert math.fsum(c * c for c in q) == pytest.approx(1.0, abs=1e-14)
        np.testing.assert_allclose(quaternion_matrix(q), _body_rotation(state), atol=1e-14)


def test_orientation_identity_upright():
    assert body_orientation(State(x_c=3.0, y_c=-1.0, x=2.0)) == (0.0, 0.0, 0.0, 1.0)


def test_positive_pitch_leans_forward():
    # The body axis b3 points from the axle to the CoM (eq. (2)); pitch > 0 leans along +c1.
    for params in (DEFAULT, OTHER):
        for state in random_states(50, 2, pitch_max=1.4):
            axis = quaternion_matrix(body_orientation(state)) @ np.array([0.0, 0.0, 1.0])
            offset = _com(params, state) - np.array([state.x_c, state.y_c, 0.0])
            np.testing.assert_allclose(axis * params.pendulum_length, offset, atol=1e-14)
    forward = quaternion_matrix(body_orientation(State(pitch=0.3))) @ [0.0, 0.0, 1.0]
    assert forward[0] > 0.0


def test_yaw_orientation():
    for yaw in np.linspace(-4.0, 4.0, 17):
        np.testing.assert_allclose(quaternion_matrix(yaw_orientation(yaw)), rot_z(yaw),
                                   atol=1e-14)
    # REP 103: +yaw turns x towards y (counter-clockwise seen from above).
    turned = quaternion_matrix(yaw_orientation(0.5 * math.pi)) @ [1.0, 0.0, 0.0]
    np.testing.assert_allclose(turned, [0.0, 1.0, 0.0], atol=1e-15)


# --- angular velocity ---------------------------------------------------------------------


@pytest.mark.parametrize('params', [DEFAULT, OTHER])
def test_body_rates_equal_rotation_derivative(params):
    dyn = Dynamics(params)
    dt = 5e-5
    torques = [(1.0, -2.0), (0.0, 0.0), (5.0, 5.0), (-3.0, 1.0)]
    for start, tau in zip(random_states(4, 3, pitch_max=1.4), torques):
        traj = [start]
        for _ in range(4000):
            traj.append(dyn.step(traj[-1], tau, dt))
        for k in range(1, len(traj) - 1, 100):
            rot = _body_rotation(traj[k])
            rot_dot = (_body_rotation(traj[k + 1]) - _body_rotation(traj[k - 1])) / (2 * dt)
            omega = rot.T @ rot_dot                    # [w]x in {B}
            np.testing.assert_allclose(omega, -omega.T, atol=1e-6)
            w_fd = (omega[2, 1], omega[0, 2], omega[1, 0])
            np.testing.assert_allclose(body_rates(traj[k]), w_fd, atol=1e-6)


def test_body_rates_examples():
    assert body_rates(State(pitch_rate=0.7)) == (-0.0, 0.7, 0.0)
    # Pure yaw: in {B} the spin shows on b3 upright and on -b1 when lying forward.
    np.testing.assert_allclose(body_rates(State(yaw_rate=2.0)), (0.0, 0.0, 2.0))
    np.testing.assert_allclose(body_rates(State(pitch=0.5 * math.pi, yaw_rate=2.0)),
                               (-2.0, 0.0, 0.0), atol=1e-15)


# --- specific force -----------------------------------------------------------------------


@pytest.mark.parametrize('params', [DEFAULT, OTHER])
def test_specific_force_upright_at_rest(params):
    dyn = Dynamics(params)
    for state in (State(), State(x_c=1.0, y_c=2.0, x=3.0, yaw=1.2)):
        acc = dyn.accelerations(state, (0.0, 0.0))
        assert specific_force(params, state, acc) == (0.0, 0.0, params.gravity)


@pytest.mark.parametrize('params', [DEFAULT, OTHER])
def test_specific_force_equals_com_acceleration(params):
    # f = R^T (a_com + (0, 0, g)), a_com by a central second difference of eq. (2) along
    # trajectories integrated with RK4 at a small step (forwards and backwards in time).
    dyn = Dynamics(params)
    h = 1e-4
    rng = np.random.default_rng(4)
    gravity = np.array([0.0, 0.0, params.gravity])
    for state in random_states(40, 5, pitch_max=1.4):
        tau = tuple(rng.uniform(-10, 10, 2))
        before, after = dyn.step(state, tau, -h), dyn.step(state, tau, h)
        a_com = (_com(params, after) - 2 * _com(params, state) + _com(params, before)) / h ** 2
        expected = _body_rotation(state).T @ (a_com + gravity)
        measured = specific_force(params, state, dyn.accelerations(state, tau))
        np.testing.assert_allclose(measured, expected, atol=1e-5 * max(1.0, np.abs(a_com).max()))


def test_specific_force_tilted_at_rest():
    # Tilted and momentarily at rest (no centripetal terms): the axle accelerates by x'' along
    # c1 and the CoM adds l theta'' along b1, so in {B}
    # f = (x'' c(theta) + l theta'' - g s(theta), 0, x'' s(theta) + g c(theta)).
    for params in (DEFAULT, OTHER):
        dyn = Dynamics(params)
        for pitch, tau in ((0.3, (0.0, 0.0)), (-0.7, (2.0, 3.0)), (1.2, (-1.0, 4.0))):
            state = State(pitch=pitch, yaw=0.4)
            x_dd, th_dd, psi_dd = dyn.accelerations(state, tau)
            s, c, g, l_ = math.sin(pitch), math.cos(pitch), params.gravity, params.pendulum_length
            expected = (x_dd * c + l_ * th_dd - g * s, l_ * psi_dd * s, x_dd * s + g * c)
            np.testing.assert_allclose(specific_force(params, state, (x_dd, th_dd, psi_dd)),
                                       expected, rtol=1e-13, atol=1e-13)
