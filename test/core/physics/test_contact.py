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
The wheels' contact forces and the friction settings, checked against free-body physics.

* At rest on a slope, any heading: the normal forces carry the weight's normal component and
  the side slope's load transfer (the whole robot's centre of mass at its height), the
  traction the weight's pull down the fall line and the yaw moment of the pitched body.
* In a steady turn: the lateral force is the parts' centripetal forces, the load transfer
  is the centrifugal moment at the centres of mass plus the wheels' gyroscopic couple.
* For random states, slopes, headings and torques the contact forces, put in the Newton-Euler
  equations of the whole robot along the heading and about the normal, give back the
  accelerations of the Lagrangian model (two independent derivations) to 1e-9 relative.
* The same on arrays; the friction settings refuse mu <= 0, NaN and mu_k > mu by name.
"""

import math

from helpers import random_state
import numpy as np
import pytest
from scipy.optimize import brentq
from test_slope import ROBOTS, static_balance

from twbmr_ros.core.physics.contact import contact_forces, traction_demand
from twbmr_ros.core.physics.model import Dynamics, State
from twbmr_ros.core.physics.terrain import FLAT, plane, stack_planes, Terrain
from twbmr_ros.core.settings import ParameterError
from twbmr_ros.core.simulator.batch import batch_coefficients, batch_slips
from twbmr_ros.core.simulator.simulation import robot_configs, simulator_config_from_mapping
from twbmr_ros.core.xp import ARRAY


def forces_at(params, terrain, state, torques):
    """Return the contact forces of the model's accelerations at ``state``."""
    accelerations = Dynamics(params, 'exact', terrain).accelerations(state, torques)
    return contact_forces(params, plane(terrain), state, accelerations, torques)


def total_mass(params):
    return params.body_mass + 2.0 * params.wheel_mass


@pytest.mark.parametrize('params', ROBOTS)
def test_at_rest_on_a_slope_the_forces_are_the_free_body_ones(params):
    rng = np.random.default_rng(3)
    m, g, d = total_mass(params), params.gravity, params.wheel_distance
    r, l_, m_b = params.wheel_radius, params.pendulum_length, params.body_mass
    for _ in range(40):
        terrain = Terrain(slope=rng.uniform(0.0, 0.4), slope_direction=rng.uniform(-4, 4))
        yaw = rng.uniform(-4, 4)
        pitch, torques = static_balance(params, terrain, yaw)
        forces = forces_at(params, terrain, State(pitch=pitch, yaw=yaw), torques)
        a, phi = terrain.slope, yaw - terrain.slope_direction
        # The whole robot's centre of mass: height above the ground, forward offset.
        height = (m_b * (r + l_ * math.cos(pitch)) + 2.0 * params.wheel_mass * r) / m
        downhill_left = g * math.sin(a) * math.sin(phi)     # gravity along c2
        expected = {
            'sum of N': m * g * math.cos(a),
            # moments about the heading axis through the contact midpoint
            'N_L - N_R': 2.0 * m * height * downhill_left / d,
            'sum of F': m * g * math.sin(a) * math.cos(phi),
            # moments about the normal: the body's weight at its forward offset
            'F_L - F_R': 2.0 * m_b * l_ * math.sin(pitch) * downhill_left / d,
            'lateral': -m * downhill_left,
        }
        got = {
            'sum of N': forces.normal_left + forces.normal_right,
            'N_L - N_R': forces.normal_left - forces.normal_right,
            'sum of F': forces.traction_left + forces.traction_right,
            'F_L - F_R': forces.traction_left - forces.traction_right,
            'lateral': forces.lateral,
        }
        for name, value in expected.items():
            assert got[name] == pytest.approx(value, rel=1e-9, abs=1e-9), (name, terrain, yaw)


def steady_turn(params, speed, yaw_rate):
    """
    Return the pitch and torques of a steady turn on the flat floor (from the model).

    At constant v, psi' and theta the pitch equation with the forward one's torque sum
    leaves one equation in theta, solved by bisection; the yaw equation gives T_R - T_L.
    """
    dyn = Dynamics(params)
    co = dyn.co

    def torques(pitch):
        s = math.sin(pitch)
        total = params.wheel_radius * (co.d11 * speed - co.mbl * s * yaw_rate ** 2)
        difference = (co.d33 * yaw_rate + co.c31 * yaw_rate * s * speed) / co.half_d_over_r
        return 0.5 * (total - difference), 0.5 * (total + difference)

    def pitch_acceleration(pitch):
        state = State(pitch=pitch, velocity=speed, yaw_rate=yaw_rate)
        return dyn.accelerations(state, torques(pitch))[1]

    pitch = brentq(pitch_acceleration, -1.2, 1.2, xtol=1e-15)
    return pitch, torques(pitch)


@pytest.mark.parametrize('params', ROBOTS)
@pytest.mark.parametrize('speed, yaw_rate', [(1.0, 0.8), (2.0, -1.5), (-0.7, 2.0)])
def test_in_a_steady_turn_the_load_moves_to_the_outer_wheel(params, speed, yaw_rate):
    pitch, torques = steady_turn(params, speed, yaw_rate)
    state = State(pitch=pitch, velocity=speed, yaw_rate=yaw_rate)
    accelerations = Dynamics(params).accelerations(state, torques)
    assert max(abs(a) for a in accelerations) < 1e-9          # steady indeed
    forces = contact_forces(params, FLAT, state, accelerations, torques)
    m_b, m_w, r = params.body_mass, params.wheel_mass, params.wheel_radius
    l_, d, j = params.pendulum_length, params.wheel_distance, params.wheel_inertia_axle
    # Each part runs on a circle about the turn's centre: centripetal v psi' to the left.
    centripetal = speed * yaw_rate
    assert forces.lateral == pytest.approx(total_mass(params) * centripetal, rel=1e-9)
    assert forces.normal_left + forces.normal_right == pytest.approx(
        total_mass(params) * params.gravity, rel=1e-12)
    # The centrifugal forces at the heights of the centres of mass, and the gyroscopic
    # couple of two wheels spinning at v / r turned at psi': both lean on the outer wheel.
    moment = ((m_b * (r + l_ * math.cos(pitch)) + 2.0 * m_w * r) * centripetal
              + 2.0 * j * (speed / r) * yaw_rate)
    assert forces.normal_right - forces.normal_left == pytest.approx(2.0 * moment / d,
                                                                     rel=1e-9)
    outer = forces.normal_right if yaw_rate * speed > 0 else forces.normal_left
    assert outer > 0.5 * total_mass(params) * params.gravity


def newton_euler_residuals(params, terrain, state, accelerations, forces):
    """
    Return the whole robot's Newton-Euler equations along c1 and about c3, minus their sides.

    Written here from the bodies' accelerations in the turning chassis frame and their
    angular momenta, independently of the Lagrangian model.
    """
    m_b, m_w = params.body_mass, params.wheel_mass
    l_, d = params.pendulum_length, params.wheel_distance
    i1, _, i3 = params.body_inertia
    kw, g = params.wheel_inertia_vertical, params.gravity
    th, psi, v, p, w = state.pitch, state.yaw, state.velocity, state.pitch_rate, state.yaw_rate
    x_dd, th_dd, psi_dd = accelerations
    s, c = math.sin(th), math.cos(th)
    a, phi = terrain.slope, psi - terrain.slope_direction
    g1 = -g * math.sin(a) * math.cos(phi)
    g2 = g * math.sin(a) * math.sin(phi)
    a_body1 = x_dd + l_ * (c * th_dd - s * p * p) - w * w * l_ * s
    a_body2 = v * w + 2.0 * w * p * l_ * c + psi_dd * l_ * s
    along = (forces.traction_left + forces.traction_right + total_mass(params) * g1
             - m_b * a_body1 - 2.0 * m_w * x_dd)
    # about the normal at the axle's foot: traction at +-d/2, the body's weight at l sin th
    applied = (-0.5 * d * (forces.traction_left - forces.traction_right)
               + m_b * l_ * s * g2)
    inertial = (m_b * l_ * s * a_body2 - 0.5 * d * m_w * (-d * psi_dd)
                + 2.0 * (i1 - i3) * s * c * p * w + (i1 * s * s + i3 * c * c) * psi_dd
                + 2.0 * kw * psi_dd)
    return along, applied - inertial


@pytest.mark.parametrize('params', ROBOTS)
def test_the_forces_in_newton_euler_give_the_lagrangian_accelerations(params):
    rng = np.random.default_rng(5)
    for _ in range(200):
        terrain = Terrain(slope=rng.uniform(0.0, 0.6), slope_direction=rng.uniform(-4, 4))
        state, torques = random_state(rng), tuple(rng.uniform(-15, 15, 2))
        accelerations = Dynamics(params, 'exact', terrain).accelerations(state, torques)
        forces = contact_forces(params, plane(terrain), state, accelerations, torques)
        scale = total_mass(params) * params.gravity
        along, about_normal = newton_euler_residuals(params, terrain, state, accelerations,
                                                     forces)
        assert abs(along) < 1e-9 * scale and abs(about_normal) < 1e-9 * scale, (
            along, about_normal)


def test_arrays_give_each_robot_its_own_forces():
    rng = np.random.default_rng(9)
    params = ROBOTS[0]
    terrains = [Terrain(slope=rng.uniform(0, 0.5), slope_direction=rng.uniform(-3, 3))
                for _ in range(5)]
    states = [random_state(rng) for _ in terrains]
    torques = rng.uniform(-10, 10, (5, 2))
    accelerations = [Dynamics(params, 'exact', t).accelerations(s, tau)
                     for t, s, tau in zip(terrains, states, torques)]
    one_by_one = [contact_forces(params, plane(t), s, acc, tau)
                  for t, s, acc, tau in zip(terrains, states, accelerations, torques)]
    together = contact_forces(params, stack_planes([plane(t) for t in terrains]),
                              np.array(states).T, np.array(accelerations).T, torques.T, ARRAY)
    np.testing.assert_allclose(np.array(together), np.array(one_by_one).T, rtol=1e-14,
                               atol=1e-12)
    demand = traction_demand(together, ARRAY)
    np.testing.assert_allclose(demand[0], np.abs(together.traction_left)
                               / together.normal_left, rtol=1e-15)


def test_a_wheel_without_load_has_an_infinite_demand():
    params = ROBOTS[0]
    # a hard turn: the inner wheel lifts off
    state = State(velocity=4.0, yaw_rate=8.0)
    forces = forces_at(params, Terrain(), state, (0.0, 0.0))
    assert forces.normal_left < 0.0 < forces.normal_right
    left, right = traction_demand(forces)
    assert left == math.inf and math.isfinite(right)


# ---- the settings ---------------------------------------------------------------------------
def test_friction_defaults_to_no_slip_and_kinetic_to_static():
    terrain = Terrain()
    assert terrain.friction == math.inf and not terrain.slips
    assert Terrain(friction=0.6).kinetic == 0.6
    assert Terrain(friction=0.6, kinetic_friction=0.4).kinetic == 0.4
    assert Terrain(kinetic_friction=0.4).kinetic == 0.4
    # YAML's .inf (what a parameter file gives) and 'inf' as a number are taken
    config = simulator_config_from_mapping({'terrain.friction': float('inf'),
                                            'terrain.kinetic_friction': 0.5})
    assert config.terrain == Terrain(kinetic_friction=0.5)


@pytest.mark.parametrize('name', ['terrain.friction', 'r2.terrain.friction',
                                  'terrain.kinetic_friction'])
@pytest.mark.parametrize('value', [0.0, -0.3, float('nan'), float('-inf'), 'high'])
def test_a_friction_coefficient_out_of_range_is_refused_with_its_name(name, value):
    values = {'robots': ['r1', 'r2']} if name.startswith('r2.') else {}
    values[name] = value
    with pytest.raises(ParameterError, match=name.replace('.', r'\.')) as error:
        robot_configs(simulator_config_from_mapping(values), values)
    assert '\n' not in str(error.value)


def test_kinetic_friction_above_static_is_refused():
    values = {'terrain.friction': 0.3, 'terrain.kinetic_friction': 0.5}
    with pytest.raises(ParameterError, match='kinetic_friction .* must not exceed'):
        simulator_config_from_mapping(values)
    with pytest.raises(ParameterError, match='kinetic_friction'):
        Terrain(friction=0.3, kinetic_friction=0.5)


def test_every_engine_takes_a_finite_friction_with_the_rolling_model_s_constants():
    # The simulator's own settings (one robot per name) and the batch (each robot its
    # ground) take a finite mu: the model's constants are the rolling ones, and the robots
    # whose ground may slip get a slip model (the slipping equations), the others none.
    assert simulator_config_from_mapping({'terrain.friction': 0.8}).terrain.slips
    values = {'robots': ['r1', 'r2'], 'r2.terrain.friction': 0.8}
    configs = robot_configs(simulator_config_from_mapping(values), values)
    assert [c.terrain.slips for _, c in configs] == [False, True]
    icy = Terrain(slope=0.1, friction=0.15)
    assert Dynamics(ROBOTS[0], 'exact', icy).co == Dynamics(ROBOTS[0], 'exact',
                                                            Terrain(slope=0.1)).co
    stacked = batch_coefficients([ROBOTS[0], ROBOTS[1]], 'exact', [Terrain(), icy])
    assert [field[1] for field in stacked] == list(Dynamics(ROBOTS[1], 'exact', icy).co)
    models = batch_slips([ROBOTS[0], ROBOTS[1]], 'exact', [Terrain(), icy])
    assert models[0] is None and models[1].friction.static == 0.15
    # mu = inf with any mu_k is the rolling model, bit for bit
    assert Dynamics(ROBOTS[1], 'exact', Terrain(slope=0.1, kinetic_friction=0.2)).co == \
        Dynamics(ROBOTS[1], 'exact', Terrain(slope=0.1)).co
