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
Unit tests of the DC motor model against independent computations.

The torque-speed envelope is checked against a brute-force search over the drive's output
voltages, the lag against the continuous step response, the delay by shifting sequences,
and the relative wheel rates against the power balance of the model's input matrix.
"""

import math

from helpers import random_states
import numpy as np
import pytest

from twbmr_ros.core.physics.actuators import (check_motor_delay, drive, envelope,
                                              initial_motor_state, limit, MOTOR_SETTINGS,
                                              MotorConfig, relative_wheel_rates)
from twbmr_ros.core.physics.model import matrices, wheel_angles
from twbmr_ros.core.physics.robot import RobotParams
from twbmr_ros.core.settings import (build, InconsistentParametersError,
                                     OutOfRangeParameterError, ParameterError)
from twbmr_ros.core.xp import ARRAY, SCALAR

ON = MotorConfig(enabled=True)
DT = 0.001

# maxon RE 50 (370354) data sheet, GP 52 C 26:1, ESCON 70/10: typed in, not read back.
DATASHEET = {'torque_constant': 38.5e-3, 'resistance': 0.103, 'supply_voltage': 24.0,
             'gear_ratio': 26.0, 'efficiency': 0.83, 'current_limit': 30.0}


def _search_envelope(config, omega, count=200001):
    """
    Torque range over drive voltages u in [-V, V] whose current obeys |i| <= I_max.

    Where no voltage keeps the current within the limit, the one current nearest to it.
    """
    u = np.linspace(-config.supply_voltage, config.supply_voltage, count)
    current = (u - config.back_emf_constant * config.gear_ratio * omega) / config.resistance
    allowed = current[np.abs(current) <= config.current_limit]
    if allowed.size == 0:
        allowed = current[[np.argmin(np.abs(current))]]
    torque = config.efficiency * config.gear_ratio * config.torque_constant * allowed
    return torque.min(), torque.max()


# --- settings -------------------------------------------------------------------------------


def test_defaults_are_off_and_a_real_motor():
    config = MotorConfig()
    assert config.enabled is False
    for name, value in DATASHEET.items():
        assert getattr(config, name) == pytest.approx(value, rel=1e-12), name
    # Speed constant 248 rpm/V of the data sheet.
    assert 1.0 / config.back_emf_constant * 60.0 / (2.0 * math.pi) == pytest.approx(248.0,
                                                                                    rel=2e-3)
    assert config.time_constant == pytest.approx(0.072e-3 / 0.103, rel=0.01)
    assert config.delay_steps == 0
    # Able to drive the robot: > 20 N m at rest, no-load speed well above 2.5 m/s at r = 0.2.
    assert config.stall_torque > 20.0
    assert config.no_load_speed * 0.2 > 4.0


def test_settings_table():
    names = [spec.name for spec in MOTOR_SETTINGS]
    assert names == ['motor_enabled', 'motor_torque_constant', 'motor_back_emf_constant',
                     'motor_resistance', 'motor_gear_ratio', 'motor_efficiency',
                     'motor_supply_voltage', 'motor_current_limit', 'motor_time_constant',
                     'motor_delay_steps']
    for spec in MOTOR_SETTINGS:
        assert spec.per_robot, spec.name
        assert spec.description, spec.name
        if spec.name not in ('motor_enabled', 'motor_gear_ratio', 'motor_efficiency'):
            assert spec.unit, spec.name
    kinds = {spec.name: spec.kind for spec in MOTOR_SETTINGS}
    assert kinds['motor_enabled'] == 'bool' and kinds['motor_delay_steps'] == 'integer'


@pytest.mark.parametrize('field, value, name', [
    ('delay_steps', -1, 'motor_delay_steps'),
    ('time_constant', -1e-3, 'motor_time_constant'),
    ('resistance', 0.0, 'motor_resistance'),
    ('torque_constant', -0.01, 'motor_torque_constant'),
    ('efficiency', 0.0, 'motor_efficiency'),
    ('efficiency', 1.01, 'motor_efficiency'),
    ('current_limit', -5.0, 'motor_current_limit'),
    ('gear_ratio', 0.0, 'motor_gear_ratio'),
])
def test_bad_values_are_refused(field, value, name):
    with pytest.raises(OutOfRangeParameterError, match=name):
        MotorConfig(**{field: value})


def test_bad_types_and_prefixed_names():
    with pytest.raises(ParameterError, match='motor_delay_steps must be an integer'):
        MotorConfig(delay_steps=1.5)
    with pytest.raises(OutOfRangeParameterError, match='robot2.motor_delay_steps'):
        build(MotorConfig, {'robot2.motor_delay_steps': -3}, prefix='robot2.')
    assert build(MotorConfig, {'motor_enabled': True, 'motor_delay_steps': 4}) == MotorConfig(
        enabled=True, delay_steps=4)


def test_delay_longer_than_a_second_is_refused():
    check_motor_delay(MotorConfig(delay_steps=1000), 1000.0)
    with pytest.raises(InconsistentParametersError, match='motor_delay_steps'):
        check_motor_delay(MotorConfig(delay_steps=1001), 1000.0)


# --- envelope -------------------------------------------------------------------------------


@pytest.mark.parametrize('config', [ON, MotorConfig(resistance=2.0),
                                    MotorConfig(efficiency=0.5, current_limit=8.0)])
def test_stall_torque_at_zero_speed(config):
    current = min(config.current_limit, config.supply_voltage / config.resistance)
    stall = config.efficiency * config.gear_ratio * config.torque_constant * current
    low, high = envelope(config, 0.0)
    assert high == pytest.approx(stall, rel=1e-12)
    assert low == pytest.approx(-stall, rel=1e-12)
    assert config.stall_torque == pytest.approx(stall, rel=1e-12)


def test_stall_torque_limited_by_the_supply():
    # R = 2 ohm: V / R = 12 A < I_max = 30 A.
    config = MotorConfig(resistance=2.0)
    assert envelope(config, 0.0)[1] == pytest.approx(0.83 * 26.0 * 0.0385 * 12.0, rel=1e-12)


@pytest.mark.parametrize('config', [ON, MotorConfig(resistance=2.0, gear_ratio=12.0)])
def test_zero_torque_at_no_load_speed(config):
    no_load = config.supply_voltage / (config.back_emf_constant * config.gear_ratio)
    assert config.no_load_speed == pytest.approx(no_load, rel=1e-12)
    scale = config.stall_torque
    assert envelope(config, no_load)[1] == pytest.approx(0.0, abs=1e-12 * scale)
    assert envelope(config, -no_load)[0] == pytest.approx(0.0, abs=1e-12 * scale)
    # Beyond it the motor can only brake in the driving direction.
    assert envelope(config, 1.01 * no_load)[1] < 0.0
    assert envelope(config, -1.01 * no_load)[0] > 0.0


def test_linear_between_the_current_limit_and_no_load_speed():
    config = ON
    k = config.back_emf_constant * config.gear_ratio
    gain = config.efficiency * config.gear_ratio * config.torque_constant
    corner = (config.supply_voltage - config.resistance * config.current_limit) / k
    no_load = config.supply_voltage / k
    speeds = np.linspace(corner, no_load, 41)
    highs = np.array([envelope(config, w)[1] for w in speeds])
    # tau_max = eta G k_t (V - k_e G w) / R: a straight line through (w0, 0).
    slope, intercept = np.polyfit(speeds, highs, 1)
    assert slope == pytest.approx(-gain * k / config.resistance, rel=1e-9)
    assert intercept == pytest.approx(gain * config.supply_voltage / config.resistance,
                                      rel=1e-9)
    np.testing.assert_allclose(highs, slope * speeds + intercept, atol=1e-9)
    # Below the corner the drive's current limit holds the torque constant.
    for w in np.linspace(-corner, corner, 21):
        assert envelope(config, w)[1] == pytest.approx(gain * config.current_limit, rel=1e-12)


@pytest.mark.parametrize('config', [ON, MotorConfig(resistance=1.5, current_limit=10.0),
                                    MotorConfig(efficiency=0.6, gear_ratio=15.0)])
def test_envelope_equals_a_search_over_drive_voltages(config):
    # One and a half voltage steps of the search, in torque.
    step = (config.efficiency * config.gear_ratio * config.torque_constant
            * 3.0 * config.supply_voltage / 200000 / config.resistance)
    for w in np.linspace(-1.2 * config.no_load_speed, 1.2 * config.no_load_speed, 37):
        low, high = _search_envelope(config, w)
        got = envelope(config, w)
        assert got[0] == pytest.approx(low, abs=step), w
        assert got[1] == pytest.approx(high, abs=step), w
        assert got[0] <= got[1]


def test_envelope_is_symmetric():
    for w in np.linspace(-60.0, 60.0, 121):
        low, high = envelope(ON, w)
        assert envelope(ON, -w) == (-high, -low)


def test_efficiency_scales_the_torque():
    half = MotorConfig(efficiency=0.415)
    for w in (0.0, 5.0, 21.0, 23.0, -22.0):
        np.testing.assert_allclose(envelope(half, w), np.array(envelope(ON, w)) * 0.5,
                                   rtol=1e-12, atol=1e-12)


def test_limit_clips_to_the_envelope():
    w = 22.0
    low, high = envelope(ON, w)
    assert limit(ON, 0.3 * high, w) == (0.3 * high, False)
    assert limit(ON, high + 1.0, w) == (high, True)
    assert limit(ON, low - 1.0, w) == (low, True)
    assert limit(ON, low, w) == (low, False)


# --- drive ----------------------------------------------------------------------------------


def test_disabled_is_the_identity():
    config = MotorConfig(time_constant=0.05, delay_steps=3)
    state = initial_motor_state(config)
    command = (17.0, -19.5)
    new, applied, saturated = drive(config, state, command, (1e3, -1e3), DT)
    assert new is state and applied is command and saturated == (False, False)
    arrays = (np.array([1.0, -30.0]), np.array([0.0, 25.0]))
    new, applied, saturated = drive(config, state, arrays, arrays, DT, ARRAY)
    assert applied is arrays
    assert saturated[0].dtype == bool and not saturated[0].any() and not saturated[1].any()


def test_lag_step_response():
    tau = 0.01
    config = MotorConfig(enabled=True, time_constant=tau)
    state = initial_motor_state(config)
    for k in range(100):
        state, applied, saturated = drive(config, state, (1.0, -2.0), (0.0, 0.0), DT)
        t = (k + 1) * DT
        assert applied[0] == pytest.approx(1.0 - math.exp(-t / tau), rel=1e-12, abs=1e-15)
        assert applied[1] == pytest.approx(-2.0 * (1.0 - math.exp(-t / tau)), rel=1e-12)
        assert saturated == (False, False)


def test_without_lag_or_delay_the_command_is_limited_only():
    rng = np.random.default_rng(3)
    config = MotorConfig(enabled=True, time_constant=0.0)
    state = initial_motor_state(config)
    for _ in range(200):
        command = tuple(rng.uniform(-40.0, 40.0, 2))
        speed = tuple(rng.uniform(-30.0, 30.0, 2))
        state, applied, saturated = drive(config, state, command, speed, DT)
        for side in (0, 1):
            assert (applied[side], saturated[side]) == limit(config, command[side],
                                                             speed[side])


@pytest.mark.parametrize('steps', [1, 3, 7])
def test_delay_shifts_by_exactly_delay_steps(steps):
    rng = np.random.default_rng(steps)
    commands = [tuple(rng.uniform(-20.0, 20.0, 2)) for _ in range(60)]
    speeds = [tuple(rng.uniform(-10.0, 10.0, 2)) for _ in range(60)]

    def run(config):
        state, out = initial_motor_state(config), []
        for command, speed in zip(commands, speeds):
            state, applied, _ = drive(config, state, command, speed, DT)
            out.append(applied)
        return out

    for tau in (0.0, 0.004):
        undelayed = run(MotorConfig(enabled=True, time_constant=tau))
        delayed = run(MotorConfig(enabled=True, time_constant=tau, delay_steps=steps))
        assert delayed[:steps] == [(0.0, 0.0)] * steps
        assert delayed[steps:] == undelayed[:len(undelayed) - steps]


def test_arrays_give_what_floats_give():
    n, rng = 7, np.random.default_rng(11)
    for config in (MotorConfig(enabled=True, time_constant=0.003, delay_steps=2),
                   MotorConfig(enabled=True, time_constant=0.0), MotorConfig()):
        batch = initial_motor_state(config, ARRAY, np.zeros(n))
        singles = [initial_motor_state(config) for _ in range(n)]
        for _ in range(100):
            command = rng.uniform(-30.0, 30.0, (2, n))
            speed = rng.uniform(-35.0, 35.0, (2, n))
            batch, applied, saturated = drive(config, batch, (command[0], command[1]),
                                              (speed[0], speed[1]), DT, ARRAY)
            for i in range(n):
                singles[i], one, one_saturated = drive(
                    config, singles[i], (float(command[0, i]), float(command[1, i])),
                    (float(speed[0, i]), float(speed[1, i])), DT, SCALAR)
                assert (applied[0][i], applied[1][i]) == one
                assert (bool(saturated[0][i]), bool(saturated[1][i])) == one_saturated
        low, high = envelope(config, speed[0], ARRAY)
        for i in range(n):
            assert (low[i], high[i]) == envelope(config, float(speed[0, i]))


def test_relative_wheel_rates():
    params = RobotParams()
    for state in random_states(30, 7):
        _, rates = wheel_angles(params, state)
        rel = relative_wheel_rates(params, state)
        assert rel == (rates[0] - state.pitch_rate, rates[1] - state.pitch_rate)
        # The power the motors put in, tau . B^T q', is sum T_i omega_rel_i.
        *_, inputs = matrices(params, (state.x, state.pitch, state.yaw),
                              (state.velocity, state.pitch_rate, state.yaw_rate))
        torques = np.array([3.0, -7.0])
        power = torques @ inputs.T @ np.array([state.velocity, state.pitch_rate,
                                               state.yaw_rate])
        assert power == pytest.approx(torques @ np.array(rel), rel=1e-12, abs=1e-12)
