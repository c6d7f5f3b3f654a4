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
The slipping equations, checked against the rolling model and free-body closed forms.

* Both wheels rolling: the seven equations give the paper's accelerations (every variant)
  and the contact forces of the Newton-Euler analysis.
* The body held, a wheel spun up on ice by a known torque: J phi'' = T - c phi' - r mu_k N,
  N the robot's weight share.
* Pitch held, wheels locked, sliding: the deceleration mu_k g whatever the pitch, so the
  stopping distance v^2 / (2 mu_k g).
* One wheel slipping: its traction is mu_k N_i, the rolling one's what it needs.
* Power: with either wheel slipping, the rate of change of the mechanical energy (from the
  bodies' velocities, test/core/physics/energy.py) is the motors' power minus the axle
  damping minus the friction's work rate mu_k N |slip velocity|, to 1e-7 relative.
* `slip_step` over runs: mu large is the rolling model bit for bit; the braking run stops at
  v^2 / (2 mu_k g) (the stick event located by bisection) and the spun-up wheel follows the
  exponential of its closed form, both to 1e-9; the energy lost on ice is the friction work
  plus the damping to RK4's order.
"""

import math

from energy import kinetic_energy, potential_energy
from helpers import random_state
import numpy as np
import pytest
from test_slope import ROBOTS

from twbmr_ros.core.physics.contact import contact_forces
from twbmr_ros.core.physics.model import Dynamics, MODEL_VARIANTS, State
from twbmr_ros.core.physics.slip import (Friction, ROLLING, slip_accelerations, slip_step,
                                         slip_velocities, SlipModel, spin_rates, Wheels)
from twbmr_ros.core.physics.terrain import plane, Terrain


def rolling_rates(params, state):
    half_d, r = 0.5 * params.wheel_distance, params.wheel_radius
    return ((state.velocity - half_d * state.yaw_rate) / r,
            (state.velocity + half_d * state.yaw_rate) / r)


@pytest.mark.parametrize('params', ROBOTS)
@pytest.mark.parametrize('variant', MODEL_VARIANTS)
def test_both_wheels_rolling_are_the_paper_model(params, variant):
    rng = np.random.default_rng(21)
    for _ in range(50):
        terrain = Terrain(slope=rng.uniform(0.0, 0.5), slope_direction=rng.uniform(-4, 4))
        state, torques = random_state(rng), tuple(rng.uniform(-15, 15, 2))
        dyn = Dynamics(params, variant, terrain)
        expected = dyn.accelerations(state, torques)
        got = slip_accelerations(params, dyn.co, dyn.plane, state, rolling_rates(params, state),
                                 (ROLLING, ROLLING), torques, 0.3)
        np.testing.assert_allclose((got.x_dd, got.pitch_dd, got.yaw_dd), expected,
                                   rtol=1e-10, atol=1e-10)
        if variant == 'exact':
            forces = contact_forces(params, plane(terrain), state, expected, torques)
            np.testing.assert_allclose(
                got.normal + got.traction,
                (forces.normal_left, forces.normal_right, forces.traction_left,
                 forces.traction_right), rtol=1e-10, atol=1e-9)


@pytest.mark.parametrize('params', ROBOTS)
@pytest.mark.parametrize('slope', [0.0, 0.2])
def test_a_wheel_spun_up_on_ice_with_the_body_held(params, slope):
    # heading up the fall line: no side slope, each wheel carries half the weight's normal
    # component; the wheel spins forward, its contact point slides back, friction acts forward
    terrain = Terrain(slope=slope)
    dyn = Dynamics(params, 'exact', terrain)
    mu_k, torque, spin = 0.05, 4.0, 3.0
    state = State(pitch=0.1)
    got = slip_accelerations(params, dyn.co, dyn.plane, state, (spin, 0.0), (1, ROLLING),
                             (torque, 0.0), mu_k, held=('x', 'pitch', 'yaw'))
    m = params.body_mass + 2.0 * params.wheel_mass
    normal = 0.5 * m * params.gravity * math.cos(slope)
    expected = (torque - params.axle_damping * spin
                - params.wheel_radius * mu_k * normal) / params.wheel_inertia_axle
    assert got.spin_dd[0] == pytest.approx(expected, rel=1e-9, abs=1e-9)
    assert got.normal[0] == pytest.approx(normal, rel=1e-12)
    assert got.traction[0] == pytest.approx(mu_k * normal, rel=1e-12)
    assert (got.x_dd, got.pitch_dd, got.yaw_dd) == (0.0, 0.0, 0.0)


@pytest.mark.parametrize('params', ROBOTS)
@pytest.mark.parametrize('pitch', [0.0, 0.3, -0.4])
def test_braking_with_locked_wheels_decelerates_at_mu_k_g(params, pitch):
    mu_k, speed = 0.15, 2.0
    dyn = Dynamics(params)
    state = State(pitch=pitch, velocity=speed)
    got = slip_accelerations(params, dyn.co, dyn.plane, state, (0.0, 0.0), (-1, -1),
                             (0.0, 0.0), mu_k, held=('pitch', 'yaw', 'wheels'))
    deceleration = mu_k * params.gravity
    assert got.x_dd == pytest.approx(-deceleration, rel=1e-12)
    # constant deceleration: the stopping distance
    distance = speed ** 2 / (2.0 * -got.x_dd)
    assert distance == pytest.approx(speed ** 2 / (2.0 * mu_k * params.gravity), rel=1e-12)


def test_one_slipping_wheel_gets_mu_k_n_the_other_what_it_needs():
    params = ROBOTS[0]
    rng = np.random.default_rng(4)
    dyn = Dynamics(params, 'exact', Terrain(slope=0.1, slope_direction=0.5))
    for _ in range(30):
        state, torques = random_state(rng), tuple(rng.uniform(-15, 15, 2))
        rates = np.add(rolling_rates(params, state), (rng.uniform(1, 3), 0.0))
        got = slip_accelerations(params, dyn.co, dyn.plane, state, tuple(rates), (-1, ROLLING),
                                 torques, 0.2)
        assert got.traction[0] == pytest.approx(-0.2 * got.normal[0], rel=1e-12, abs=1e-12)
        # the rolling wheel keeps rolling
        assert params.wheel_radius * got.spin_dd[1] == pytest.approx(
            got.x_dd + 0.5 * params.wheel_distance * got.yaw_dd, rel=1e-10, abs=1e-10)
        # its spin obeys its own equation
        j, r = params.wheel_inertia_axle, params.wheel_radius
        assert j * got.spin_dd[0] == pytest.approx(
            torques[0] - params.axle_damping * (rates[0] - state.pitch_rate)
            - r * got.traction[0], rel=1e-10, abs=1e-9)


def slip_energy(params, state, spin_rates):
    """Return T + V with the wheels spinning at ``spin_rates`` (J), flat ground."""
    rolling = rolling_rates(params, state)
    extra = 0.5 * params.wheel_inertia_axle * sum(
        spin * spin - roll * roll for spin, roll in zip(spin_rates, rolling))
    return kinetic_energy(params, state) + extra + potential_energy(params, state)


@pytest.mark.parametrize('params', ROBOTS)
@pytest.mark.parametrize('modes', [(1, ROLLING), (ROLLING, -1), (1, -1), (-1, -1)])
def test_the_energy_lost_is_the_friction_work_plus_the_damping(params, modes):
    rng = np.random.default_rng(17)
    dyn = Dynamics(params)
    mu_k, r, half_d = 0.25, params.wheel_radius, 0.5 * params.wheel_distance
    tested = 0
    while tested < 20:
        state, torques = random_state(rng), tuple(rng.uniform(-15, 15, 2))
        rolling = rolling_rates(params, state)
        # a slipping wheel spins so that its friction has the sign of its mode
        rates = tuple(roll if mode == ROLLING else roll + mode * rng.uniform(0.5, 3.0) / r
                      for roll, mode in zip(rolling, modes))
        got = slip_accelerations(params, dyn.co, dyn.plane, state, rates, modes, torques, mu_k)
        if min(got.normal) <= 0.0:
            continue            # a wheel would lift off: outside the model (no contact)
        tested += 1
        # d(T + V)/dt along the motion, by central differences of the energy
        h = 1e-6
        rates_dd = np.array(got.spin_dd)

        def energy_at(t):
            moved = state._replace(pitch=state.pitch + t * state.pitch_rate,
                                   velocity=state.velocity + t * got.x_dd,
                                   pitch_rate=state.pitch_rate + t * got.pitch_dd,
                                   yaw_rate=state.yaw_rate + t * got.yaw_dd)
            return slip_energy(params, moved, tuple(np.add(rates, t * rates_dd)))

        rate = (energy_at(h) - energy_at(-h)) / (2.0 * h)
        relative = np.subtract(rates, state.pitch_rate)
        motors = float(np.dot(torques, relative))
        damping = params.axle_damping * float(np.dot(relative, relative))
        contact_speed = (state.velocity - half_d * state.yaw_rate - r * rates[0],
                         state.velocity + half_d * state.yaw_rate - r * rates[1])
        friction = float(np.dot(got.traction, contact_speed))     # <= 0: work lost
        assert friction <= 0.0
        scale = abs(motors) + damping + abs(friction) + 1.0
        assert rate == pytest.approx(motors - damping + friction, abs=1e-7 * scale)


@pytest.mark.parametrize('friction', [math.inf, 1e6])
def test_a_large_mu_steps_as_the_rolling_model_bit_for_bit(friction):
    params = ROBOTS[1]
    dyn = Dynamics(params, 'exact', Terrain(slope=0.1, slope_direction=1.0))
    model = SlipModel(params, dyn.co, dyn.plane, Friction(friction, friction))
    rng = np.random.default_rng(2)
    state = rolling = State(pitch=0.05, velocity=1.0, yaw_rate=0.5)
    wheels = Wheels()
    for _ in range(200):
        torques = tuple(rng.uniform(-5, 5, 2))
        out = slip_step(model, state, wheels, torques, 1e-3)
        rolling = dyn.step(rolling, torques, 1e-3)
        state, wheels = out.state, out.wheels
        assert out.events == 0 and tuple(state) == tuple(rolling)
    assert wheels == Wheels()


@pytest.mark.parametrize('params', ROBOTS)
def test_braking_with_locked_wheels_stops_after_v2_over_2_mu_k_g(params):
    mu, mu_k, speed = 0.2, 0.15, 2.0
    dyn = Dynamics(params)
    model = SlipModel(params, dyn.co, dyn.plane, Friction(mu, mu_k, ('pitch', 'yaw', 'wheels')))
    state = State(pitch=0.1, velocity=speed)
    # the wheels locked to the body: spin 0, the rolling one v / r
    wheels = Wheels(offset_rates=(-speed / params.wheel_radius,) * 2, modes=(-1, -1))
    stop = speed / (mu_k * params.gravity)
    events = 0
    for _ in range(int(stop / 1e-3) + 20):
        out = slip_step(model, state, wheels, (0.0, 0.0), 1e-3)
        state, wheels, events = out.state, out.wheels, events + out.events
    assert wheels.modes == (ROLLING, ROLLING) and events == 2   # both stuck at the stop
    assert abs(state.velocity) < 1e-9
    assert state.x == pytest.approx(speed ** 2 / (2.0 * mu_k * params.gravity), rel=1e-9)


@pytest.mark.parametrize('params', ROBOTS)
def test_a_wheel_spun_up_on_ice_follows_its_closed_form(params):
    # body held: J phi'' = T - c phi' - r mu_k N, an exponential approach to its final rate
    mu_k, torque, dt = 0.03, 3.0, 1e-3
    dyn = Dynamics(params)
    model = SlipModel(params, dyn.co, dyn.plane, Friction(mu_k, mu_k, ('x', 'pitch', 'yaw')))
    j, c_a, r = params.wheel_inertia_axle, params.axle_damping, params.wheel_radius
    normal = 0.5 * (params.body_mass + 2.0 * params.wheel_mass) * params.gravity
    final = (torque - r * mu_k * normal) / c_a
    start = 0.5
    state, wheels = State(), Wheels(offset_rates=(start, 0.0), modes=(1, ROLLING))
    for _ in range(1000):
        out = slip_step(model, state, wheels, (torque, 0.0), dt)
        state, wheels = out.state, out.wheels
        assert out.events == 0
    expected = final + (start - final) * math.exp(-c_a * 1.0 / j)
    assert spin_rates(model, state, wheels)[0] == pytest.approx(expected, rel=1e-9)


def energy_error_on_ice(params, dt, duration=0.2):
    """Return E(end) - E(0) - the work of the motors, dampers and friction (J) on ice."""
    dyn = Dynamics(params)
    model = SlipModel(params, dyn.co, dyn.plane, Friction(0.02, 0.02))
    torques = (6.0, 5.0)
    state, wheels = State(), Wheels(modes=(1, 1))      # slipping from the start

    def power(state, wheels):
        rates = spin_rates(model, state, wheels)
        got = slip_accelerations(params, dyn.co, dyn.plane, state, rates, wheels.modes,
                                 torques, 0.02)
        relative = np.subtract(rates, state.pitch_rate)
        return (float(np.dot(torques, relative))
                - params.axle_damping * float(np.dot(relative, relative))
                + float(np.dot(got.traction, slip_velocities(model, state, wheels))))

    steps = int(round(duration / dt))
    powers = [power(state, wheels)]
    energy0 = slip_energy(params, state, spin_rates(model, state, wheels))
    for _ in range(steps):
        out = slip_step(model, state, wheels, torques, dt)
        assert out.events == 0
        state, wheels = out.state, out.wheels
        powers.append(power(state, wheels))
    work = dt / 3.0 * (powers[0] + powers[-1] + 4.0 * sum(powers[1:-1:2])
                       + 2.0 * sum(powers[2:-1:2]))                     # Simpson
    assert wheels.modes == (1, 1)
    change = slip_energy(params, state, spin_rates(model, state, wheels)) - energy0
    return change - work, work


@pytest.mark.parametrize('params', ROBOTS)
def test_on_ice_the_energy_lost_is_the_friction_work_and_damping_to_rk4_order(params):
    coarse, _ = energy_error_on_ice(params, 0.005)
    fine, work = energy_error_on_ice(params, 0.0025)
    assert abs(fine) < 1e-5 * abs(work) and abs(coarse / fine) > 12.0, (coarse, fine, work)
