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
The supervisor (`twbmr_ros.core.controller.supervisor`) without ROS.

Time steps, the fall latch, enable, stale sensors, the command schedule, repeated samples,
resets and restarts, for one robot and for arrays of robots.
"""

import math

import numpy as np
import pytest

from twbmr_ros.core.controller import supervisor as sv
from twbmr_ros.core.controller.config import ControllerConfig
from twbmr_ros.core.controller.law import ControllerState, law
from twbmr_ros.core.controller.lqr import design_lqr
from twbmr_ros.core.physics.robot import RobotParams
from twbmr_ros.core.simulator.batch import stack_gains
from twbmr_ros.core.xp import ARRAY

CONFIG = ControllerConfig()
GAINS = design_lqr(RobotParams(), CONFIG)
PERIOD_NS = 5_000_000
LEAN = (0.05, 0.0, 0.0, 0.0)


def answer(state, stamp_ns, measurement=LEAN, **kwargs):
    return sv.supervise(GAINS, CONFIG, state, stamp_ns, measurement, **kwargs)


def test_the_law_runs_with_the_sample_time_step_and_the_command_in_force():
    state = sv.add_command(sv.initial_state(), 0, 1.0, 0.5)
    memory = ControllerState()
    for k in range(4):
        state, torques, decision = answer(state, k * PERIOD_NS)
        dt = CONFIG.sample_period      # the first sample uses the design period, then 5 ms stamps
        memory, expected, _ = law(GAINS, CONFIG, memory, LEAN, (1.0, 0.5), dt)
        assert torques == expected and state.law == memory
        assert decision.events == () and decision.info is not None


def test_time_step_is_the_stamp_difference_limited_to_four_periods():
    assert sv.sample_dt(0.005, None, 10) == 0.005
    assert sv.sample_dt(0.005, 0, 7_000_000) == pytest.approx(0.007)
    assert sv.sample_dt(0.005, 0, 1_000_000_000) == 0.02
    assert sv.sample_dt(0.005, 10, 5) == 0.0


@pytest.mark.parametrize('previous_ns', [None, 0, 4_999_999, 10**18, -10**18])
def test_the_law_gets_a_finite_time_step_of_zero_to_four_periods(previous_ns):
    # The law takes dt as it comes (finite and >= 0): from any stamps, sample_dt gives one.
    for stamp_ns in (0, 1, 5_000_000, 10**18, -10**18):
        dt = sv.sample_dt(0.005, previous_ns, stamp_ns)
        assert math.isfinite(dt) and 0.0 <= dt <= 4 * 0.005


def test_a_command_goes_stale_after_the_timeout():
    state = sv.add_command(sv.initial_state(), 0, 1.0, 0.0)
    state, _, _ = answer(state, 0)
    assert state.law.v_ref > 0.0
    late = int((CONFIG.cmd_vel_timeout + 0.1) * 1e9)
    before = state.law.v_ref
    state, _, decision = answer(state, late)
    assert decision.info['reference'][0] < before     # the target is 0: it ramps down


def test_the_fall_latch_holds_until_enabled():
    state, torques, decision = answer(sv.initial_state(), 0, (0.8, 0.0, 0.0, 0.0))
    assert state.fallen and torques == (0.0, 0.0) and decision.events == ('fell',)
    state, torques, decision = answer(state, PERIOD_NS)          # upright again: still off
    assert state.fallen and torques == (0.0, 0.0) and decision.events == ()
    refused, ok, message = sv.enable(state._replace(last_pitch=0.9), True, CONFIG)
    assert not ok and 'fall_angle' in message and refused.fallen
    state, ok, _ = sv.enable(state, True, CONFIG)
    assert ok and not state.fallen
    state, torques, _ = answer(state, 2 * PERIOD_NS)
    assert torques[0] > 0.0


def test_disabled_motors_give_zero_torque_and_no_memory():
    state, ok, _ = sv.enable(sv.add_command(sv.initial_state(), 0, 1.0, 0.0), False, CONFIG)
    assert ok and not state.enabled
    state, torques, decision = answer(state, 0)
    assert torques == (0.0, 0.0) and state.law == ControllerState() and decision.info is None
    assert sv.initial_state(enabled=False).enabled is False


def test_stale_sensors_start_the_law_afresh_and_no_odom_gives_zero_torque():
    state = sv.add_command(sv.initial_state(), 0, 1.0, 0.0)
    state, _, _ = answer(state, 0)
    state = sv.mark_stale(state)
    assert state.stale
    same, torques, decision = answer(state, PERIOD_NS, sensors_ok=False)
    assert torques == (0.0, 0.0) and decision.events == ('no_odom',) and same.stale
    assert same.last_stamp_ns == 0 and same.last_pitch == LEAN[0]
    state, torques, decision = answer(state, PERIOD_NS)
    assert decision.events == ('sensors_back',) and not state.stale
    assert state.law.integral_v == pytest.approx(0.0, abs=1e-3)


def test_a_repeated_sample_gets_the_same_answer():
    state = sv.add_command(sv.initial_state(), 0, 1.0, 0.0)
    first, torques, _ = answer(state, 0)
    again, repeated, decision = answer(first, 0)
    assert repeated == torques and again is first and decision.events == ('repeat',)


def test_time_going_backwards_is_a_fresh_start():
    state = sv.add_command(sv.initial_state(), 0, 1.0, 0.0)
    for k in range(50):
        state, _, _ = answer(state, k * PERIOD_NS, (0.8, 0.0, 0.0, 0.0) if k == 10 else LEAN)
    assert state.fallen
    state, torques, decision = answer(state, 0)
    assert decision.events[0] == 'time_backwards'
    assert not state.fallen and state.commands == () and state.law.v_ref == 0.0
    _, fresh, _ = answer(sv.initial_state(), 0)
    assert torques == fresh


def test_a_reset_restarts_from_its_stamp_and_keeps_later_commands():
    state = sv.add_command(sv.initial_state(), 0, 1.0, 0.0)
    for k in range(40):
        state, _, _ = answer(state, k * PERIOD_NS)
    assert state.law.v_ref > 0.01        # the jerk-limited reference starts gently
    state = sv.note_reset(state, 40 * PERIOD_NS)
    state = sv.add_command(state, 41 * PERIOD_NS, 0.0, 1.0)     # sent after the reset
    state, torques, decision = answer(state, 40 * PERIOD_NS)
    assert decision.events == ('reset',) and state.restart_at is None
    assert state.law.v_ref == 0.0 and state.commands == ((41 * PERIOD_NS, 0.0, 1.0),)
    _, fresh, _ = answer(sv.initial_state(), 40 * PERIOD_NS)
    assert torques == fresh
    state, _, _ = answer(state, 41 * PERIOD_NS)
    assert state.law.w_ref > 0.0


def test_a_late_reset_event_restarts_at_the_next_sample():
    state = sv.add_command(sv.initial_state(), 0, 1.0, 0.0)
    for k in range(10):
        state, _, _ = answer(state, k * PERIOD_NS)
    state = sv.note_reset(state, 8 * PERIOD_NS)         # arrived after samples 8 and 9
    state, _, decision = answer(state, 10 * PERIOD_NS)
    assert decision.events == ('reset',) and state.law.v_ref == 0.0


DRIVING = (0.01, 1.0, 0.0, 0.3)
"""A robot driving at 1 m/s and turning at 0.3 rad/s."""


def test_a_restart_starts_the_law_from_the_measured_speed_and_yaw_rate():
    # Time back to 0 or a reset while driving: the references start where the robot is, as
    # for a robot that never stopped; the integrals and reference accelerations at zero.
    moving = (0.0, 1.0, 0.0, 0.3)
    state = sv.add_command(sv.initial_state(), 0, 1.0, 0.3)
    for k in range(1, 401):
        state, _, _ = answer(state, k * PERIOD_NS, moving)
    for restarted in (sv.note_reset(state, 401 * PERIOD_NS), state):
        stamp = 401 * PERIOD_NS if restarted is not state else 0
        after, _, decision = answer(restarted, stamp, DRIVING)
        assert decision.events[-1] in ('reset', 'time_backwards'), decision
        start = sv.sample_dt(CONFIG.sample_period, None, stamp)
        expected, _, _ = law(GAINS, CONFIG, ControllerState(v_ref=1.0, w_ref=0.3), DRIVING,
                             (0.0, 0.0), start)
        assert after.law == expected
    # Beyond the limits, the references start at the limits; a robot at rest starts at rest.
    fast = (0.0, 5.0 * CONFIG.max_speed, 0.0, -5.0 * CONFIG.max_yaw_rate)
    after, _, _ = answer(state, 0, fast)
    assert abs(after.law.v_ref) <= CONFIG.max_speed and after.law.v_ref > 0.9 * CONFIG.max_speed
    assert -after.law.w_ref > 0.9 * CONFIG.max_yaw_rate
    after, _, _ = answer(state, 0, LEAN)
    assert after.law.v_ref == 0.0 and after.law.w_ref == 0.0


def test_a_restart_at_a_sample_without_odom_is_said_and_the_law_starts_at_the_next():
    # A new simulator under a running controller: its first imu may come before its first
    # odom (the old simulator's is too old): zero torque, and the restart is still said.
    state = sv.add_command(sv.initial_state(), 0, 1.0, 0.0)
    for k in range(1, 41):
        state, _, _ = answer(state, k * PERIOD_NS, (0.0, 1.0, 0.0, 0.0))
    first, torques, decision = answer(state, 0, DRIVING, sensors_ok=False)
    assert torques == (0.0, 0.0) and decision.events == ('time_backwards', 'no_odom')
    second, _, decision = answer(first, PERIOD_NS, DRIVING)
    assert decision.events == () and second.law.v_ref == pytest.approx(1.0, abs=0.01)


def test_the_estimator_s_first_sample_gets_zero_torque_and_the_law_starts_at_the_next():
    state = sv.add_command(sv.initial_state(), 0, 1.0, 0.0)
    for k in range(1, 41):
        state, _, _ = answer(state, k * PERIOD_NS, (0.0, 1.0, 0.0, 0.0))
    state = sv.note_reset(state, 41 * PERIOD_NS)
    first, torques, decision = answer(state, 41 * PERIOD_NS, DRIVING, starting=True)
    assert torques == (0.0, 0.0) and decision.events == ('reset', 'starting')
    assert first.last_stamp_ns is None and decision.info is None
    second, _, decision = answer(first, 42 * PERIOD_NS, DRIVING)
    assert decision.events == () and second.law.v_ref == pytest.approx(1.0, abs=0.01)


def test_a_fall_is_latched_only_where_the_check_pitch_says_so_too():
    state = sv.initial_state()
    # The estimate beyond fall_angle, the gyro's pitch upright: zero torque (the law cuts
    # it at that sample) but no latch; the next upright sample is balanced again.
    after, torques, decision = answer(state, 0, (0.8, 0.0, 0.0, 0.0), fall_check=0.01)
    assert not after.fallen and torques == (0.0, 0.0) and 'fell' not in decision.events
    after, torques, _ = answer(after, PERIOD_NS, LEAN, fall_check=0.05)
    assert torques != (0.0, 0.0)
    # Both beyond: fallen, latched.
    after, _, decision = answer(after, 2 * PERIOD_NS, (-0.8, 0.0, 0.0, 0.0), fall_check=-0.75)
    assert after.fallen and decision.events == ('fell',)
    # For N robots, robot by robot.
    gains = stack_gains([GAINS, GAINS])
    pitch = np.array([0.8, 0.8])
    batch, _, _ = sv.supervise(gains, CONFIG, sv.initial_state(), 0,
                               (pitch, np.zeros(2), np.zeros(2), np.zeros(2)), xp=ARRAY,
                               fall_check=np.array([0.0, 0.9]))
    assert list(batch.fallen) == [False, True]


def test_restart_keeps_the_configured_start():
    state = sv.initial_state(enabled=False)
    state, _, _ = sv.enable(state, True, CONFIG)
    assert sv.restart(state).enabled is False


def test_arrays_latch_each_robot_on_its_own():
    gains = stack_gains([GAINS, GAINS, GAINS])
    state = sv.add_command(sv.initial_state(), 0, 1.0, 0.0)
    pitch = np.array([0.05, 0.8, math.nan])
    measurement = (pitch, np.zeros(3), np.zeros(3), np.zeros(3))
    state, torques, decision = sv.supervise(gains, CONFIG, state, 0, measurement, xp=ARRAY)
    assert list(state.fallen) == [False, True, False] and decision.events == ('fell',)
    assert torques[0][1] == 0.0 and torques[0][2] == 0.0 and torques[0][0] > 0.0
    _, single, _ = answer(sv.add_command(sv.initial_state(), 0, 1.0, 0.0), 0)
    assert torques[0][0] == single[0] and torques[1][0] == single[1]
