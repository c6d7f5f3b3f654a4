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
The identification on robots whose truth is known: the simulator's own runs.

Each robot differs from robot.yaml as issue 34 says (body mass +20 %, centre-of-mass distance
-15 %, pitch inertia +30 %, damping x3, each change drawn from a seed between half and all
of it); the controller is the nominal one (it is not told either), the tool starts from
robot.yaml.  The data are what the simulator publishes on joint_states (the in-process loop
of the two nodes, `_run_nodes`), with exact sensors or with realistic.yaml.  The truth is
compared in the base combinations (`identification.BASE`), written out here from the
paper's Appendix A, not taken from the module.
"""

import math

import numpy as np
import pytest

from twbmr_ros.core import identification as ident
from twbmr_ros.core.config_files import node_configs
from twbmr_ros.core.drive_script import parse_steps, stamped_script
from twbmr_ros.core.physics.ideal_sensors import measurement_from_imu
from twbmr_ros.core.physics.model import MODEL_VARIANTS
from twbmr_ros.core.physics.robot import RobotParams
from twbmr_ros.core.simulator.closed_loop import _run_nodes
from twbmr_ros.studies.simulated_bag import filtered_imu

NOMINAL = RobotParams()


def drawn_robot(seed: int) -> RobotParams:
    """Return robot.yaml changed as issue 34 says, each change scaled by U(0.5, 1)."""
    rng = np.random.default_rng(seed)
    u = rng.uniform(0.5, 1.0, size=4)
    i1, i2, i3 = NOMINAL.body_inertia
    return NOMINAL.replace(body_mass=NOMINAL.body_mass * (1.0 + 0.2 * u[0]),
                           pendulum_length=NOMINAL.pendulum_length * (1.0 - 0.15 * u[1]),
                           body_inertia=(i1, i2 * (1.0 + 0.3 * u[2]), i3),
                           axle_damping=NOMINAL.axle_damping * (1.0 + 2.0 * u[3]))


def true_combinations(robot: RobotParams) -> dict:
    """Return the base parameters of eqs. (25)-(27), written out from Appendix A."""
    i1, i2, i3 = robot.body_inertia
    m_b, m_w, j, k_w = (robot.body_mass, robot.wheel_mass, robot.wheel_inertia_axle,
                        robot.wheel_inertia_vertical)
    r, d, l_ = robot.wheel_radius, robot.wheel_distance, robot.pendulum_length
    return {'a11': m_b + 2 * m_w + 2 * j / r ** 2, 'mbl': m_b * l_,
            'a22': i2 + m_b * l_ ** 2, 'c_alpha': robot.axle_damping,
            'a33': i3 + 2 * k_w + (m_w + j / r ** 2) * d ** 2 / 2,
            'k': i3 - i1 - m_b * l_ ** 2}


def simulated_record(truth: RobotParams, files=(), seconds=60.0, yaw=1.5, speed=1.0,
                     pitch='imu', filter_errors=None):
    """
    Run the two nodes' loop on ``truth`` driving the excitation; return its `Record`.

    ``pitch='imu'``: what a real robot records, with the encoders the pitch of the IMU's
    orientation and its y gyro; the orientation is its attitude filter's (the controller's
    estimator where ``files`` set ``estimator: filter``, as realistic.yaml does: the bag's,
    `filtered_imu`), else the exact one.  ``'joint'``: the exact pitch of the
    body_pitch_joint, no sensor.  ``filter_errors``: a list that receives, per sample of the
    attitude filter, its pitch minus the true one (rad).
    """
    overrides = {'lockstep': True, 'robot.body_mass': truth.body_mass,
                 'robot.pendulum_length': truth.pendulum_length,
                 'robot.body_inertia': list(truth.body_inertia),
                 'robot.axle_damping': truth.axle_damping, 'publish_orientation': True}
    engine, controllers = node_configs(list(files), simulator=overrides,
                                       controller={'cmd_vel_stamped': True})
    steps = parse_steps(ident.excitation_steps(seconds, max_speed=speed, max_yaw_rate=yaw))
    commands = [(stamp, v, w) for stamp, _, v, w in stamped_script(steps, 0, 50_000_000)]
    rows, imu_rows = [], []
    stamp = engine.config.step_nanoseconds

    def observe(step):
        if step.sample.full:
            wheels = step.sample.wheels[0]
            rows.append((stamp(wheels.step) * 1e-9, *wheels.velocities, wheels.pitch,
                         wheels.pitch_rate, *wheels.efforts))
        imu = true = step.sample.imu[0]
        if controllers[0].estimation.estimator == 'filter':
            imu = filtered_imu(imu, step.controllers[0], stamp(imu.step))
            if imu is not None and filter_errors is not None:
                filter_errors.append(
                    measurement_from_imu(imu.orientation, imu.angular_velocity).pitch
                    - measurement_from_imu(true.orientation, true.angular_velocity).pitch)
        if imu is not None:
            measured = measurement_from_imu(imu.orientation, imu.angular_velocity)
            imu_rows.append((stamp(imu.step) * 1e-9, measured.pitch, measured.pitch_rate))

    state, _ = _run_nodes(engine, controllers, int(seconds * 1000), commands=commands,
                          observe=observe)
    assert not state.robots[0].sim.fallen
    data = np.array(rows)
    if pitch == 'joint':
        return ident.record_from_wheels(NOMINAL, data[:, 0], data[:, 1:3], data[:, 3],
                                        data[:, 4], data[:, 5:7])
    imu = np.array(imu_rows)
    return ident.record_from_imu(NOMINAL, data[:, 0], data[:, 1:3], data[:, 5:7], imu[:, 0],
                                 imu[:, 1], imu[:, 2])


@pytest.fixture(scope='module')
def exact_run():
    truth = drawn_robot(34)
    return truth, simulated_record(truth)


@pytest.fixture(scope='module')
def realistic_run():
    truth, errors = drawn_robot(3401), []
    return truth, simulated_record(truth, ['realistic.yaml'], filter_errors=errors), errors


def held_out_pitch_rms(params, record):
    starts, predicted = ident.predict_pitch(params, record, 0.25, 0.1)
    measured = np.array([record.pitch[starts + k] for k in range(predicted.shape[1])]).T
    return float(np.sqrt(np.mean((predicted - measured) ** 2)))


def check_recovery(truth, record, tolerance, required):
    fitted, held = ident.split(record, 0.25)
    combos = ident.combinations(fitted, NOMINAL)
    expected = true_combinations(truth)
    seen = set()
    for estimate in combos.estimates:
        if estimate.name not in expected or not estimate.identifiable:
            continue
        seen.add(estimate.name)
        value = expected[estimate.name]
        assert abs(estimate.estimate - value) <= tolerance * abs(value), estimate
        assert abs(estimate.estimate - value) <= 3.0 * estimate.standard_error, estimate
    assert set(required) <= seen
    found = ident.identify(fitted, NOMINAL)
    for estimate in found.fit.estimates:
        if estimate.name in ident.NUISANCES:
            continue
        value = ident.parameter_value(truth, estimate.name)
        assert abs(estimate.estimate - value) <= 3.0 * estimate.standard_error, estimate
    # The fitted model predicts the held-out pitch as well as the truth does (the data's
    # floor: sensors, sampling, the motor), far better than robot.yaml.
    floor = held_out_pitch_rms(truth, held)
    fitted_rms = held_out_pitch_rms(found.fit.params, held)
    assert fitted_rms <= 1.2 * floor
    assert held_out_pitch_rms(NOMINAL, held) > 2.0 * fitted_rms
    return found


def test_exact_sensors_recover_every_combination_within_a_thousandth(exact_run):
    truth, record = exact_run
    found = check_recovery(truth, record, 1e-3, [name for name, _, _ in ident.BASE])
    assert found.dropped == ()
    for estimate in found.fit.estimates[:-2]:
        value = ident.parameter_value(truth, estimate.name)
        assert abs(estimate.estimate - value) <= 1e-3 * value, estimate


def test_realistic_sensors_recover_the_determined_combinations_within_3_percent(realistic_run):
    # What a real robot records: the pitch of its attitude filter (the controller's
    # estimator, from the noisy, biased gyro and accelerometer) and the quantised encoders.
    truth, record, filter_errors = realistic_run
    found = check_recovery(truth, record, 0.03, ['a11', 'mbl', 'a22', 'a33'])
    names = [estimate.name for estimate in found.fit.estimates]
    assert {'robot.body_mass', 'robot.pendulum_length', 'robot.body_inertia[1]'} <= set(names)
    for estimate in found.dropped:
        assert estimate.estimate is None and not estimate.identifiable
    # The filter reads the accelerometer's forward bias b as a tilt -b / g (it cannot tell
    # them apart), plus its own slower errors; the fit finds that offset of the measured
    # pitch: the filter's mean error over the fitted part, measured in the same run.
    config = node_configs(['realistic.yaml'])[0].configs[0].sensors.imu
    fitted = filter_errors[:int(0.75 * len(filter_errors))]
    expected = float(np.mean(fitted))
    assert abs(expected + config.accel_bias[0] / NOMINAL.gravity) < 0.1 * abs(expected)
    offset = {e.name: e for e in found.fit.estimates}[ident.OFFSET]
    assert offset.identifiable
    assert abs(offset.estimate - expected) <= 3.0 * offset.standard_error, offset


@pytest.mark.parametrize('variant', [v for v in MODEL_VARIANTS if v != 'exact'])
def test_the_papers_erroneous_models_fitted_to_the_exact_data_show_their_bias(
        exact_run, variant):
    truth, record = exact_run
    fitted, held = ident.split(record, 0.25)
    exact = ident.fit(fitted, NOMINAL)
    wrong = ident.fit(fitted, NOMINAL, variant=variant)
    # The exact model explains the data to its discretisation; a wrong one leaves an
    # equation error many times larger, and some parameter biased beyond its uncertainty
    # or not seen at all.
    assert max(w / e for w, e in zip(wrong.residual_rms, exact.residual_rms)) > 10.0
    biased = []
    for estimate in wrong.estimates[:-2]:
        value = ident.parameter_value(truth, estimate.name)
        if (not estimate.identifiable
                or abs(estimate.estimate - value) > 3.0 * estimate.standard_error):
            biased.append(estimate.name)
    assert biased


def test_a_parameter_the_data_do_not_see_is_named_and_never_estimated():
    truth = drawn_robot(7)
    straight = simulated_record(truth, seconds=12.0, yaw=1e-9)
    with pytest.raises(ident.IdentificationError, match=r'robot\.body_inertia\[2\]'):
        ident.identify(straight, NOMINAL, ['robot.body_mass', 'robot.body_inertia[2]'])
    found = ident.identify(straight, NOMINAL)
    dropped = {estimate.name for estimate in found.dropped}
    assert {'robot.body_inertia[0]', 'robot.body_inertia[2]'} <= dropped
    assert found.fit.params.body_inertia[2] == NOMINAL.body_inertia[2]
    combos = {e.name: e for e in ident.combinations(straight, NOMINAL).estimates}
    assert not combos['a33'].identifiable and combos['a33'].estimate is None
    assert not combos['k'].identifiable and combos['k'].estimate is None
    assert combos['a11'].identifiable


def test_too_short_a_record_and_unknown_names_are_refused(exact_run):
    _, record = exact_run
    short = ident.Record(*(column[:300] for column in record))
    with pytest.raises(ident.IdentificationError, match='at least'):
        ident.identify(short, NOMINAL)
    with pytest.raises(ident.IdentificationError, match='robot.wheel_radius'):
        ident.identify(record, NOMINAL, ['robot.wheel_radius'])
    with pytest.raises(ident.IdentificationError, match='robot.wheel_mass'):
        # the wheel's mass and the body's are seen only as their sum (a11)
        ident.identify(record, NOMINAL, ['robot.body_mass', 'robot.wheel_mass',
                                         'robot.pendulum_length', 'robot.body_inertia[1]'])


def test_the_excitation_script_stays_within_the_limits_it_is_given():
    steps = parse_steps(ident.excitation_steps(30.0, max_speed=0.8, max_yaw_rate=1.2))
    assert math.isclose(sum(step[0] for step in steps), 30.0, abs_tol=0.11)
    assert max(abs(step[1]) for step in steps) <= 0.8
    assert max(abs(step[2]) for step in steps) <= 1.2
    assert {round(step[2], 6) for step in steps} == {-1.2, 0.0, 1.2}
    assert steps[0][1:3] == (0.0, 0.0) and steps[-1][1:3] == (0.0, 0.0)
    with pytest.raises(ValueError, match='max_speed'):
        ident.excitation_steps(30.0, max_speed=-1.0)
    with pytest.raises(ValueError, match='duration'):
        ident.excitation_steps(3.0)


def test_a_fall_is_cut_off_and_lost_messages_split_the_record(exact_run):
    truth, record = exact_run
    n = len(record.t)
    keep = np.r_[0:n // 3, n // 3 + 40:n]              # 0.2 s of messages lost
    gapped = ident.Record(*(column[keep] for column in record))
    pitch = gapped.pitch.copy()
    pitch[-200:] = 1.5                                  # the last second: on the ground
    gapped = gapped._replace(pitch=pitch)
    parts, notes = ident.segments(gapped)
    assert len(parts) == 2 and len(notes) == 2
    assert 'a fall' in notes[0] and 'gap' in notes[1]
    assert np.all(np.abs(parts[-1].pitch) <= ident.FALLEN_PITCH)
    assert parts[0].t[-1] < gapped.t[n // 3] <= parts[1].t[0]
    found = ident.identify(parts, NOMINAL)
    expected = true_combinations(truth)
    combos = {e.name: e for e in ident.combinations(parts, NOMINAL).estimates}
    for name in ('a11', 'mbl', 'a22', 'a33'):
        assert abs(combos[name].estimate - expected[name]) <= 1e-3 * expected[name]
    assert found.dropped == ()
    whole, notes = ident.segments(record)
    assert len(whole) == 1 and notes == () and len(whole[0].t) == n
