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
Tracking of speed and yaw-rate steps: jerk-limited reference and model-based feedforward.

Step responses run the one closed loop (`twbmr_ros.core.simulator.scenario.simulate`: physics at
1 kHz, the controller at 200 Hz, its answer applied one physics step later), the default law
side by side with the legacy one (no jerk limit, no acceleration feedforward: the law the
goldens hold).  A step is commanded from rest at 0 s and the command drops to zero at
`STOP` (what the controller sees when teleop stops publishing and the command times out).
"""

import math

from helpers import batch_law, random_robots
import numpy as np
import pytest
import scipy.optimize

from twbmr_ros.core.controller.commands import Profile, s_curve, shape_profile_of
from twbmr_ros.core.controller.config import ControllerConfig
from twbmr_ros.core.controller.law import ControllerState, law
from twbmr_ros.core.controller.lqr import design_lqr
from twbmr_ros.core.physics.model import Dynamics, State
from twbmr_ros.core.physics.robot import RobotParams
from twbmr_ros.core.simulator.scenario import STEP_BAND, step_response

CONFIG = ControllerConfig()
LEGACY = ControllerConfig(max_jerk=0.0, max_yaw_jerk=0.0, acceleration_feedforward=False)
PARAMS = RobotParams()
STOP = 7.0
"""Time (s) at which the command drops to zero."""
END = 13.0
"""End of each run (s)."""
BAND = STEP_BAND
"""Settling band: 2 % of the step."""
STEPS = [('speed', 0.5), ('speed', 1.0), ('speed', 2.0), ('yaw', 1.0), ('yaw', 3.0)]


def step_run(config, axis, size, params=PARAMS, stop=STOP, end=END):
    """Run a step of ``size`` (m/s or rad/s) from rest and the stop; return the metrics."""
    return step_response(config, axis, size, stop, end, params)


@pytest.fixture(scope='module')
def runs():
    """Run every step with the default law and the legacy law; return them by (axis, size)."""
    return {(axis, size): (step_run(CONFIG, axis, size), step_run(LEGACY, axis, size))
            for axis, size in STEPS}


# --------------------------------------------------------------------------------------------
# Step responses
# --------------------------------------------------------------------------------------------

@pytest.mark.parametrize('axis, size', STEPS)
def test_step_overshoots_at_most_5_percent_within_the_torque_limit(runs, axis, size):
    new, legacy = runs[axis, size]
    assert new['overshoot'] <= 0.05, new['overshoot']
    assert legacy['overshoot'] > 0.10            # what the user measured: the test can fail
    assert not new['fallen']
    assert new['torque'] <= CONFIG.max_wheel_torque
    assert abs(new['final']) < BAND * size       # stopped again
    assert new['pitch'] < 0.3


@pytest.mark.parametrize('axis, size', STEPS)
def test_no_reverse_after_a_stop(runs, axis, size):
    new, legacy = runs[axis, size]
    assert new['reverse'] <= 0.05, new['reverse']
    assert legacy['reverse'] > 0.1


@pytest.mark.parametrize('axis, size', STEPS)
def test_settling_is_not_slower_than_the_legacy_law(runs, axis, size):
    new, legacy = runs[axis, size]
    assert 0.0 < new['settling'] <= legacy['settling']
    assert 0.0 < new['stop_settling'] <= legacy['stop_settling']


@pytest.mark.parametrize('index', range(4))
def test_other_robots_meet_the_overshoot_goal(index):
    robot = random_robots(4, seed=0)[index]
    for axis, size in (('speed', 0.5), ('speed', 2.0), ('yaw', 1.0)):
        result = step_run(CONFIG, axis, size, robot, stop=6.0, end=8.0)
        assert result['overshoot'] <= 0.05, (robot, axis, size, result['overshoot'])
        assert result['reverse'] <= 0.05, (robot, axis, size, result['reverse'])
        assert not result['fallen'] and result['torque'] <= CONFIG.max_wheel_torque


def test_the_closed_loop_reference_keeps_the_acceleration_and_jerk_limits(runs):
    period = CONFIG.sample_period
    for (axis, _), (new, _) in runs.items():
        column = 0 if axis == 'speed' else 1
        limit, jerk = ((CONFIG.max_acceleration, CONFIG.max_jerk) if axis == 'speed' else
                       (CONFIG.max_yaw_acceleration, CONFIG.max_yaw_jerk))
        reference = new['trace'].reference[::5, column]        # one row per sample
        rate = np.diff(reference) / period
        assert np.max(np.abs(rate)) <= limit * (1.0 + 1e-9)
        assert np.max(np.abs(np.diff(rate))) / period <= jerk * (1.0 + 1e-6)


# --------------------------------------------------------------------------------------------
# The jerk-limited reference
# --------------------------------------------------------------------------------------------

def profile_run(config, targets, dt, approach_time=0.0):
    """Shape a sequence of targets; return the references, rates and jerks as arrays."""
    profile, rows = None, []
    for target in targets:
        profile = shape_profile_of(profile, target, dt, config, approach_time)
        rows.append(tuple(profile))
    return np.array(rows)


@pytest.mark.parametrize('config, approach_time', [
    (CONFIG, 0.0), (CONFIG, 0.41),
    (CONFIG.replace(max_acceleration=2.0, max_jerk=30.0, max_yaw_jerk=1.0), 0.3),
    (CONFIG.replace(max_speed=1.0, max_jerk=0.2), 1.0)])
def test_the_shaped_reference_never_exceeds_the_limits(config, approach_time):
    rng = np.random.default_rng(4)
    targets = []
    for _ in range(40):                        # random steps, reversals and holds
        target = (rng.uniform(-3.0, 3.0), rng.uniform(-5.0, 5.0))
        targets += [target] * int(rng.integers(1, 300))
    dt = config.sample_period
    rows = profile_run(config, targets, dt, approach_time)
    v, w, a, alpha, jerk, yaw_jerk = rows.T
    assert np.max(np.abs(v)) <= config.max_speed and np.max(np.abs(w)) <= config.max_yaw_rate
    assert np.max(np.abs(a)) <= config.max_acceleration * (1.0 + 1e-12)
    assert np.max(np.abs(alpha)) <= config.max_yaw_acceleration * (1.0 + 1e-12)
    assert np.max(np.abs(np.diff(a))) <= config.max_jerk * dt * (1.0 + 1e-9)
    assert np.max(np.abs(np.diff(alpha))) <= config.max_yaw_jerk * dt * (1.0 + 1e-9)
    assert np.max(np.abs(jerk)) <= config.max_jerk * (1.0 + 1e-9)
    np.testing.assert_allclose(np.diff(v), a[1:] * dt, atol=1e-12)   # v moves by a dt
    np.testing.assert_allclose(np.diff(a), jerk[1:] * dt, atol=1e-12)


@pytest.mark.parametrize('target', [0.01, 0.3, 1.0, -2.5])
@pytest.mark.parametrize('approach_time', [0.0, 0.41])
def test_the_s_curve_reaches_a_constant_target_without_passing_it(target, approach_time):
    rows = profile_run(CONFIG, [(target, -target)] * 3000, CONFIG.sample_period, approach_time)
    v, w = rows[:, 0], rows[:, 1]
    assert np.all(np.sign(target) * v <= abs(target))
    assert np.all(np.sign(target) * w <= abs(target))
    assert np.all(np.diff(np.sign(target) * v) >= 0.0)          # monotonic
    assert w[-1] == -target                                     # lands exactly
    if approach_time == 0.0:
        assert v[-1] == target and rows[-1, 2] == 0.0
    else:
        assert abs(v[-1] - target) < 1e-9 * max(1.0, abs(target))


def test_s_curve_ramps_the_acceleration_at_the_jerk_limit():
    value, rate, jerk = s_curve(0.0, 0.0, 1.0, 0.01, 0.6, 2.0)
    assert rate == pytest.approx(0.02) and value == pytest.approx(0.0002)
    assert jerk == pytest.approx(2.0)
    assert s_curve(0.3, 0.2, 1.0, 0.0, 0.6, 2.0) == (0.3, 0.2, 0.0)    # dt = 0: nothing moves


def test_without_jerk_limit_the_reference_is_the_ramp():
    rows = profile_run(LEGACY, [(1.0, 1.0)] * 10, 0.1)
    np.testing.assert_allclose(rows[:3, 0], [0.06, 0.12, 0.18])
    np.testing.assert_allclose(rows[:3, 2], [0.6, 0.6, 0.6])
    assert np.all(rows[:, 4] == 0.0) and np.all(rows[:, 5] == 0.0)


# --------------------------------------------------------------------------------------------
# The feedforward
# --------------------------------------------------------------------------------------------

def equilibrium_lean(params, a, alpha):
    """Lean and torques under which the nonlinear model accelerates at (a, alpha), at rest."""
    dynamics = Dynamics(params)

    def residual(unknowns):
        pitch, left, right = unknowns
        x_dd, th_dd, psi_dd = dynamics.accelerations(State(pitch=pitch), (left, right))
        return [x_dd - a, th_dd, psi_dd - alpha]

    return scipy.optimize.fsolve(residual, [0.0, 0.0, 0.0], xtol=1e-13)


@pytest.mark.parametrize('params', [PARAMS] + random_robots(3, seed=5))
def test_acceleration_feedforward_is_the_equilibrium_lean_of_constant_acceleration(params):
    gains = design_lqr(params, CONFIG)
    feedforward = np.array(gains.acceleration_feedforward)
    # Independent, from Appendix A at rest: lean and torques of a constant acceleration.
    m_b, l_, r = params.body_mass, params.pendulum_length, params.wheel_radius
    j, d, g = params.wheel_inertia_axle, params.wheel_distance, params.gravity
    a11 = m_b + 2.0 * params.wheel_mass + 2.0 * j / r ** 2
    a22 = params.body_inertia[1] + m_b * l_ ** 2
    a33 = (params.body_inertia[2] + 2.0 * params.wheel_inertia_vertical
           + (params.wheel_mass + j / r ** 2) * d ** 2 / 2.0)
    lean = (m_b * l_ + a11 * r) / (m_b * l_ * g)
    np.testing.assert_allclose(feedforward[:, 0], [lean, a11 * r / 2.0, a11 * r / 2.0],
                               rtol=1e-6)
    np.testing.assert_allclose(feedforward[:, 1], [0.0, -r * a33 / d, r * a33 / d],
                               rtol=1e-6, atol=1e-9)
    assert gains.speed_per_jerk == pytest.approx(-(a22 + m_b * l_ * r) / (m_b * l_ * g),
                                                 rel=1e-6)
    assert gains.nmp_time == pytest.approx(math.sqrt(-gains.speed_per_jerk))
    # The nonlinear model at that lean and torque: the commanded accelerations, no pitch
    # acceleration (to the linearisation error, which shrinks with the lean).
    dynamics = Dynamics(params)
    for a, alpha in ((0.01, 0.05), (0.3, 1.0), (0.6, 3.0)):
        pitch, left, right = feedforward @ np.array([a, alpha])
        x_dd, th_dd, psi_dd = dynamics.accelerations(State(pitch=pitch), (left, right))
        nonlinear = 2.0 * pitch ** 2 + 1e-6     # relative size of what the model misses
        assert x_dd == pytest.approx(a, rel=nonlinear)
        assert abs(th_dd) <= nonlinear * m_b * l_ * g * abs(pitch) / a22
        assert psi_dd == pytest.approx(alpha, rel=nonlinear)
        if a < 0.1:
            np.testing.assert_allclose([pitch, left, right],
                                       equilibrium_lean(params, a, alpha), rtol=1e-3)


def test_the_law_applies_the_feedforward_along_a_constant_acceleration():
    gains = design_lqr(PARAMS, CONFIG)
    ctrl = ControllerState(v_ref=0.5, a_ref=CONFIG.max_acceleration)
    a = CONFIG.max_acceleration
    v_ref = 0.5 + a * CONFIG.sample_period                 # still accelerating: no jerk
    feedforward = (np.array(gains.feedforward) @ [v_ref, 0.0]
                   + np.array(gains.acceleration_feedforward) @ [a, 0.0])
    on_reference = (feedforward[0], v_ref, 0.0, 0.0)
    new, torques, info = law(gains, CONFIG, ctrl, on_reference, (2.0, 0.0), CONFIG.sample_period)
    assert new.a_ref == a and new.v_ref == pytest.approx(v_ref)
    assert info['pitch_reference'] == pytest.approx(feedforward[0])
    assert info['pitch_reference'] == pytest.approx(0.27 * a, rel=0.01)
    np.testing.assert_allclose(torques, feedforward[1:], rtol=1e-9)
    assert new.integral_v == pytest.approx(0.0, abs=1e-15)
    # The legacy law only balances the friction: no lean, and it would wind up.
    _, legacy, info = law(gains, LEGACY, ctrl, on_reference, (2.0, 0.0), LEGACY.sample_period)
    assert info['pitch_reference'] == pytest.approx(0.0, abs=1e-12)
    assert not np.allclose(legacy, feedforward[1:], rtol=0.1)


def test_while_the_acceleration_ramps_the_law_leads_the_pitch_rate_and_backs_the_speed():
    gains = design_lqr(PARAMS, CONFIG)
    _, _, info = law(gains, CONFIG, ControllerState(), (0.0,) * 4, (1.0, 0.0),
                     CONFIG.sample_period)
    lean = gains.acceleration_feedforward[0][0]
    assert info['pitch_rate_reference'] == pytest.approx(lean * CONFIG.max_jerk)
    assert info['speed_reference'] == pytest.approx(
        info['reference'][0] + gains.speed_per_jerk * CONFIG.max_jerk)
    assert info['speed_reference'] < 0.0          # the non-minimum-phase start


# --------------------------------------------------------------------------------------------
# One robot and N robots
# --------------------------------------------------------------------------------------------

def test_the_batch_law_equals_the_single_robot_law_with_accelerating_references():
    robots = random_robots(6, seed=9)
    gains = [design_lqr(r, CONFIG) for r in robots]
    rng = np.random.default_rng(2)
    states = [ControllerState(v_ref=rng.uniform(-1, 1), w_ref=rng.uniform(-1, 1),
                              integral_v=rng.uniform(-0.1, 0.1),
                              integral_w=rng.uniform(-0.1, 0.1), a_ref=rng.uniform(-0.6, 0.6),
                              alpha_ref=rng.uniform(-3, 3)) for _ in robots]
    measurements = [tuple(rng.uniform(-0.2, 0.2, 4)) for _ in robots]
    measurements[2] = (0.9, 0.0, 0.0, 0.0)                      # fallen
    targets = [(rng.uniform(-3, 3), rng.uniform(-5, 5)) for _ in robots]
    new, torques, info = batch_law(gains, CONFIG, states, measurements, targets,
                                   CONFIG.sample_period)
    for i, (g, state) in enumerate(zip(gains, states)):
        expected, expected_torques, expected_info = law(g, CONFIG, state, measurements[i],
                                                        targets[i], CONFIG.sample_period)
        assert tuple(getattr(new, name)[i] for name in ControllerState._fields) == expected
        assert tuple(torques[:, i]) == expected_torques
        for key in ('pitch_reference', 'pitch_rate_reference', 'speed_reference'):
            assert info[key][i] == expected_info[key], key


def test_a_fall_resets_the_reference_accelerations():
    gains = design_lqr(PARAMS, CONFIG)
    state = ControllerState(v_ref=1.0, a_ref=0.5, alpha_ref=-2.0)
    new, torques, _ = law(gains, CONFIG, state, (0.9, 0.0, 0.0, 0.0), (1.0, 0.0),
                          CONFIG.sample_period)
    assert new == ControllerState(fallen=True) and torques == (0.0, 0.0)


def test_profile_fields():
    assert Profile._fields == ('v', 'w', 'a', 'alpha', 'jerk', 'yaw_jerk')
