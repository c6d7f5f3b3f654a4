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
Traction control (``traction_control``), in the two nodes' own loop in one process, lockstep.

The start of the demo drive (settle, then 1 m/s) with config/realistic.yaml's sensors (the
estimator on the gyro, the accelerometer and the encoders, which count the wheels):

* where nothing slips, on is off bit for bit (it detects nothing and changes nothing);
* on ice where the controller without it falls, with it the robot stays upright;
* the slip it detects is the simulator's true slip: each slip found within 50 ms of its
  start, no detection without one, the slip speed it reads within the detection threshold
  of the truth;
* it needs the encoders: with the direct estimator it is refused; its diagnostics.
"""

import math

import pytest

from twbmr_ros.core.config_files import config_path, node_configs
from twbmr_ros.core.controller.estimation import CALM_TIME, slip_threshold
from twbmr_ros.core.controller.supervisor import (build_controller, ControllerNodeConfig,
                                                  status_values)
from twbmr_ros.core.controller.traction import (LEAST_SHARE, ONSET_SHARE, RECOVERY_RATE,
                                                SPIN_BACKOFF, torque_limit, TractionState)
from twbmr_ros.core.drive_script import load_script, stamped_script
from twbmr_ros.core.settings import build, ParameterError
from twbmr_ros.core.simulator.closed_loop import _run_nodes

DURATION = 5.0
"""s of the demo drive: the settle and the start at 1 m/s, where the wheels slip first."""
ICE = 0.09
"""mu at which the demo drive's start slips (its friction demand peaks at 0.122)."""


def run(friction, traction_control, seconds=DURATION):
    """Run the demo drive's start; return per sample what the test compares, and the end."""
    steps = load_script(config_path('demo_drive.yaml'))
    commands = [(stamp, v, w) for stamp, _, v, w in stamped_script(steps, 0, 100_000_000)]
    engine, controllers = node_configs(
        ['realistic.yaml'], simulator={'lockstep': True, 'terrain.friction': friction},
        controller={'cmd_vel_stamped': True, 'traction_control': traction_control})
    r = engine.configs[0].robot.wheel_radius
    rows = []

    def observe(step):
        sim, controller = step.engine.robots[0].sim, step.controllers[0]
        wheels = sim.wheels
        true_slip = (0.0, 0.0) if wheels is None else tuple(r * w for w in wheels.offset_rates)
        estimator = controller.estimator
        rows.append({'step': step.sample.step, 'answers': step.answers[0],
                     'state': sim.state, 'slipping': wheels is not None and any(wheels.modes),
                     'true_slip': true_slip,
                     'detected': estimator is not None and bool(estimator.slipping),
                     'estimated_slip': (0.0, 0.0) if estimator is None else
                     estimator.wheel_slip,
                     'fallen': controller.supervisor.fallen,
                     'limit': None if controller.traction is None else
                     controller.traction.limit})

    state, ends = _run_nodes(engine, controllers, int(seconds * 1000), commands,
                             observe=observe)
    return rows, state, ends[0], controllers[0]


def fell(rows, control):
    return any(row['fallen'] or abs(row['state'].pitch) > control.control.fall_angle
               for row in rows)


def episodes(flags):
    """Return the (first, end) sample indices of each run of true flags."""
    found, start = [], None
    for index, flag in enumerate(flags):
        if flag and start is None:
            start = index
        elif not flag and start is not None:
            found.append((start, index))
            start = None
    return found + ([(start, len(flags))] if start is not None else [])


def test_where_nothing_slips_on_is_off_bit_for_bit():
    off_rows, off_state, off_end, _ = run(math.inf, False)
    on_rows, on_state, on_end, _ = run(math.inf, True)
    assert off_end.traction is None and on_end.traction is not None
    assert not any(row['detected'] for row in on_rows)
    assert on_end.traction.slips == 0 and on_end.traction.slip_samples == 0
    assert [row['answers'] for row in on_rows] == [row['answers'] for row in off_rows]
    assert on_state.robots[0].sim == off_state.robots[0].sim


@pytest.fixture(scope='module')
def on_ice():
    return run(ICE, False), run(ICE, True)


def test_on_ice_traction_control_stays_upright_where_the_controller_without_falls(on_ice):
    (off_rows, _, _, control), (on_rows, _, on_end, _) = on_ice
    assert any(row['slipping'] for row in off_rows)
    assert fell(off_rows, control)                  # the encoders' spin fooled it
    assert any(row['slipping'] for row in on_rows)
    assert not fell(on_rows, control)
    assert on_end.traction.slips >= 1
    # The wheels were limited while they slipped, and let go once they gripped.
    limits = [row['limit'] for row in on_rows]
    assert min(limits) < control.control.max_wheel_torque
    assert limits[-1] == math.inf


def test_the_slip_detected_is_the_true_slip(on_ice):
    _, (rows, _, _, control) = on_ice
    period = control.control.sample_period
    threshold = slip_threshold(control.estimation.noise, period, control.robot)
    true = episodes([row['slipping'] for row in rows])
    found = episodes([row['detected'] for row in rows])
    assert found
    lasting = [(first, end) for first, end in true if end - first >= 5]     # >= 25 ms
    assert lasting
    late = round(0.05 / period)
    calm = round(CALM_TIME / period) + 2
    for first, end in lasting:
        # found within 50 ms of its start
        assert any(first <= start <= first + late for start, _ in found), (first, found)
    for start, stop in found:
        # each detection is a true slip's, and it ends within CALM_TIME of the slip's end
        slip = [(first, end) for first, end in true if first <= start < end + calm]
        assert slip, (start, true)
        assert stop <= slip[-1][1] + calm + late
    both = [row for row in rows if row['slipping'] and row['detected']]
    assert both
    for row in both:
        for estimated, truth in zip(row['estimated_slip'], row['true_slip']):
            assert abs(estimated - truth) < threshold


def test_traction_control_needs_the_encoders_and_says_why():
    with pytest.raises(ParameterError, match='traction_control.*estimator is direct'):
        build_controller(build(ControllerNodeConfig, {'traction_control': True,
                                                      'estimator': 'direct'}))
    assert build_controller(build(ControllerNodeConfig, {'traction_control': True,
                                                         'estimator': 'filter'}))


def test_its_state_is_in_the_diagnostics(on_ice):
    (_, _, off_end, _), (rows, _, on_end, _) = on_ice
    compute = (10, 1e-3, 1e-4, 2e-3)
    assert status_values(off_end, compute)['traction'] == 'off'
    values = status_values(on_end, compute)
    assert values['traction'] in ('gripping', 'slipping')
    assert int(values['traction_slips']) == on_end.traction.slips >= 1
    assert int(values['traction_slip_samples']) == sum(row['detected'] for row in rows)
    slipping = on_end._replace(traction=on_end.traction._replace(slipping=True, limit=4.5))
    assert status_values(slipping, compute)['traction'] == 'slipping'
    assert status_values(slipping, compute)['traction_torque_limit'] == '4.50'


def test_the_torque_limit_follows_what_the_ground_gave():
    top, dt = 20.0, 0.005
    state = torque_limit(TractionState(), False, (0.0, 0.0), (3.0, 2.0), top, dt)
    assert state.limit == math.inf and state.slips == 0
    # onset: a share of the largest torque the wheels had when the ground let go
    state = torque_limit(state, True, (0.2, 0.1), (6.0, -8.0), top, dt)
    assert state.limit == pytest.approx(ONSET_SHARE * 8.0) and state.slips == 1
    # the wheel spins away: backs off; its slip falls: holds
    spun = torque_limit(state, True, (0.3, 0.1), (7.0, 7.0), top, dt)
    assert spun.limit == pytest.approx(ONSET_SHARE * 8.0 * (1.0 - SPIN_BACKOFF))
    held = torque_limit(spun, True, (0.25, 0.1), (7.0, 7.0), top, dt)
    assert held.limit == spun.limit and held.slip_samples == 3
    # never below the least the pendulum needs
    low = torque_limit(TractionState(), True, (0.2, 0.2), (0.1, 0.1), top, dt)
    assert low.limit == LEAST_SHARE * top
    # gripping again: rises at RECOVERY_RATE, then lets go
    risen = torque_limit(held, False, (0.0, 0.0), (5.0, 5.0), top, dt)
    assert risen.limit == pytest.approx(held.limit + RECOVERY_RATE * top * dt)
    while risen.limit < top:
        risen = torque_limit(risen, False, (0.0, 0.0), (5.0, 5.0), top, dt)
    assert risen.limit == math.inf and risen.slips == 1
