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
Parameter sweeps (`twbmr_ros.sweep`): small grids, files written, physically sensible metric.

The manoeuvre is the Fig. 4 spin at 180 deg/s with the 10 N m impulse, shortened to an
impulse at 2 s and an end at 4 s.
"""

import csv
import math

from helpers import BROKEN_LAWS, STATE_FEEDBACK_LAW, write_module
import numpy as np
import pytest

from twbmr_ros.apps import sweep as sw
from twbmr_ros.core.physics.contact import contact_forces, traction_demand
from twbmr_ros.core.physics.model import accelerations, State
from twbmr_ros.core.physics.robot import RobotParams
from twbmr_ros.core.physics.terrain import FLAT
from twbmr_ros.core.simulator.scenario import simulate

MANOEUVRE = sw.spin_impulse(impulse_time=2.0, duration=4.0)


@pytest.fixture(scope='module')
def inertia():
    points, shape = sw.grid({'I1': [0.4, 1.2, 2.0, 2.8], 'I3': [0.4, 1.2, 2.0, 2.8]})
    return sw.sweep(points, manoeuvre=MANOEUVRE, fixed={'I2': 1.9}, shape=shape)


def test_grid_is_every_combination_in_c_order():
    points, shape = sw.grid({'I1': [1.0, 2.0], 'I3': [0.5, 1.5, 2.5]})
    assert shape == (2, 3)
    assert points['I1'].tolist() == [1.0, 1.0, 1.0, 2.0, 2.0, 2.0]
    assert points['I3'].tolist() == [0.5, 1.5, 2.5, 0.5, 1.5, 2.5]


def test_impossible_inertias_are_marked_and_not_simulated(inertia):
    i1, i3 = inertia.points['I1'], inertia.points['I3']
    possible = (np.abs(i1 - i3) <= 1.9) & (i1 + i3 >= 1.9)
    assert np.array_equal(inertia.valid, possible)
    # (0.4, 0.4), (0.4, 1.2), (1.2, 0.4), (0.4, 2.8), (2.8, 0.4)
    assert (~inertia.valid).sum() == 5
    for i in np.nonzero(~inertia.valid)[0]:
        assert 'triangle inequality' in inertia.reason[i]
        assert math.isnan(inertia.rms_deviation[i]) and not inertia.fell[i]
    assert np.all(np.isfinite(inertia.rms_deviation[inertia.valid]))
    assert inertia.robot_steps == inertia.valid.sum() * 4000


def test_slender_bodies_fluctuate_more_in_the_spin(inertia):
    rms = inertia.rms_deviation.reshape(inertia.shape)
    valid = inertia.valid.reshape(inertia.shape)
    # At fixed I3 the fluctuation grows with I1 (I3 - I1 falls: more slender) ...
    for j in range(rms.shape[1]):
        column = rms[valid[:, j], j]
        assert np.all(np.diff(column) > 0), j
    # ... and at fixed I1 it falls with I3.
    for i in range(rms.shape[0]):
        row = rms[i, valid[i, :]]
        assert np.all(np.diff(row) < 0), i
    # The paper's two cases, at (I1, I3) = (0.4, 2.0) ~ Case 1 and (2.0, 0.4) ~ Case 2.
    case1 = rms[0, 2]
    case2 = rms[2, 0]
    assert case2 > 1.2 * case1
    assert not inertia.fell.any()


def test_sweep_agrees_with_the_single_robot_loop(inertia):
    index = int(np.nonzero(inertia.valid)[0][3])
    values = {'I1': inertia.points['I1'][index], 'I3': inertia.points['I3'][index]}
    robot = RobotParams(body_inertia=(values['I1'], 1.9, values['I3']))
    pitch = simulate(robot, MANOEUVRE).column('pitch')[2000:]
    deviation = pitch[1:] - pitch[0]
    assert inertia.rms_deviation[index] == pytest.approx(np.sqrt(np.mean(deviation ** 2)),
                                                         rel=1e-9)
    assert inertia.peak_deviation[index] == pytest.approx(np.max(np.abs(deviation)), rel=1e-9)


def test_length_and_mass_grid_and_files(tmp_path):
    points, shape = sw.grid({'pendulum_length': [0.05, 0.14, 0.3],
                             'body_mass': [10.0, 41.0, 80.0]})
    result = sw.sweep(points, manoeuvre=MANOEUVRE.replace(duration=6.0), shape=shape)
    assert result.valid.all()
    # A light, short body spinning at 180 deg/s: C23 psi'^2 exceeds the gravity term, the
    # spin turns the inverted pendulum into a stable one and the LQR designed at rest
    # destabilises it: it falls some 2.6 s after the impulse.  Every other point stays up.
    fell = result.fell.reshape(shape)
    assert fell[0, 0] and fell.sum() == 1
    assert 3.0 < result.fall_time[0] < 6.0
    csv_path, png_path = tmp_path / 'sweep.csv', tmp_path / 'sweep.png'
    sw.write_csv(str(csv_path), result)
    sw.plot(str(png_path), result)
    with open(csv_path) as handle:
        rows = list(csv.DictReader(handle))
    assert len(rows) == 9
    assert rows[0]['pendulum_length'] == '0.05' and rows[0]['fell'] == '1'
    with open(png_path, 'rb') as handle:
        assert handle.read(8) == b'\x89PNG\r\n\x1a\n'


def test_weight_axes_and_invalid_weights():
    result = sw.sweep({'q_pitch': [100.0, 1000.0], 'r_torque': [1.0, -1.0]},
                      manoeuvre=MANOEUVRE)
    assert result.valid.tolist() == [True, False]
    assert 'r_torque' in result.reason[1]


def test_slope_axis_holds_where_the_torque_can_and_refuses_a_slope_out_of_range():
    # Standing still on the fall line the wheels must give m g r sin(a) in all: beyond
    # 2 max_wheel_torque no law holds it; the flat floor and a gentle grade it holds.
    robot = RobotParams()
    total = robot.body_mass + 2.0 * robot.wheel_mass
    too_steep = math.asin(2.0 * 20.0 / (total * robot.gravity * robot.wheel_radius)) + 0.05
    hold = sw.spin_impulse(spin_rate=0.0, torque=0.0, duration=4.0)
    result = sw.sweep({'slope': [0.0, 0.1, too_steep, -0.1]}, manoeuvre=hold)
    assert result.valid.tolist() == [True, True, True, False]
    assert 'terrain.slope' in result.reason[3]
    assert result.fell[:3].tolist() == [False, False, True]
    assert sw.describe('slope', result).splitlines()[-1] == (
        f'  steepest slope held: 0.1 rad; falls from {too_steep:.4g} rad')
    # The nodes' loop takes the same ground.
    nodes = sw.sweep({'slope': [0.1, too_steep]}, manoeuvre=hold, files=['robot.yaml'])
    assert nodes.fell.tolist() == [False, True]
    assert sw.PRESETS['slope_mass'][0].keys() == {'slope', 'body_mass'}


def test_main_writes_csv_and_png_for_a_custom_grid_and_a_random_sample(tmp_path, capsys):
    out = tmp_path / 'grid'
    assert sw.main(['--workers', '0',
                    '--output', str(out), '--axis', 'I1', '0.5', '2.5', '3', '--axis', 'I3',
                    '0.5', '2.5', '3', '--fixed', 'I2=1.9', '--impulse-time', '2',
                    '--duration', '3']) == 0
    with open(out / 'sweep_custom.csv') as handle:
        rows = list(csv.DictReader(handle))
    assert len(rows) == 9 and {'I1', 'I3', 'valid', 'fell', 'rms_deviation'} <= set(rows[0])
    assert (out / 'sweep_custom.png').stat().st_size > 1000
    assert 'robot-steps/s' in capsys.readouterr().out
    out = tmp_path / 'random'
    assert sw.main(['--workers', '0',
                    '--output', str(out), '--axis', 'I1', '0.5', '2.5', '2', '--axis', 'I3',
                    '0.5', '2.5', '2', '--random', '12', '--duration', '3',
                    '--impulse-time', '2']) == 0
    with open(out / 'sweep_custom.csv') as handle:
        assert len(list(csv.DictReader(handle))) == 12
    assert (out / 'sweep_custom.png').stat().st_size > 1000


def test_bad_specifications_are_reported(tmp_path, capsys):
    with pytest.raises(sw.UnknownAxisError, match='wheel_count'):
        sw.grid({'wheel_count': [1, 2]})
    with pytest.raises(sw.AxisValuesError, match='non-finite'):
        sw.grid({'I1': [1.0, math.nan]})
    with pytest.raises(sw.AxisValuesError, match='same length'):
        sw.sweep({'I1': [1.0, 2.0], 'I3': [1.0]})
    with pytest.raises(sw.AxisValuesError, match='count'):
        sw.random_points({'I1': (0.5, 1.0)}, 0)
    assert sw.main(['--workers', '0',
                    '--output', str(tmp_path), '--axis', 'I9', '0', '1', '2']) == 2
    assert 'I9' in capsys.readouterr().err


# ---- the nodes' loop: --params-file and --seed ----------------------------------------------
NODES_POINTS = {'I1': [0.6, 2.0], 'I3': [2.0, 0.4]}       # about the paper's Case 1, Case 2
NODES_MANOEUVRE = sw.spin_impulse(impulse_time=1.0, duration=2.0)


def nodes_sweep(files, seed=0, points=NODES_POINTS):
    return sw.sweep(points, manoeuvre=NODES_MANOEUVRE, fixed={'I2': 1.9}, files=files,
                    seed=seed)


def test_the_nodes_loop_on_exact_sensors_is_the_vectorised_sweep():
    # Two implementations of one robot: the nodes' own loop (engine, controller core, stamped
    # cmd_vel, the pitch inverted from the IMU's quaternion) and the vectorised loop reading
    # the state.  They agree to the rounding of that inversion.
    nodes = nodes_sweep(['robot.yaml'])
    batch = sw.sweep(NODES_POINTS, manoeuvre=NODES_MANOEUVRE, fixed={'I2': 1.9})
    assert nodes.valid.all() and batch.valid.all() and not nodes.fell.any()
    for name in sw.METRICS:
        assert np.allclose(getattr(nodes, name), getattr(batch, name), rtol=1e-9, atol=0.0), \
            name
    assert nodes.robot_steps == batch.robot_steps == 2 * 2000


def test_realistic_sweeps_are_reproducible_by_seed_and_differ_from_exact_sensors(tmp_path):
    files = ['realistic.yaml']
    runs = {name: nodes_sweep(files, seed) for name, seed in (('a', 1), ('b', 1), ('c', 2))}
    exact = sw.sweep(NODES_POINTS, manoeuvre=NODES_MANOEUVRE, fixed={'I2': 1.9})
    texts = {}
    for name, result in runs.items():
        assert result.valid.all() and not result.fell.any(), name
        path = tmp_path / f'{name}.csv'
        sw.write_csv(str(path), result)
        texts[name] = path.read_bytes()
    assert texts['a'] == texts['b']                 # the same seed: the same bytes
    assert texts['a'] != texts['c']
    assert not np.array_equal(runs['a'].rms_deviation, runs['c'].rms_deviation)
    # Noise, bias, encoders, the estimator and the motors: another robot than the exact one,
    # with the same ordering of the two cases (the slender body fluctuates more).
    assert np.all(np.abs(runs['a'].rms_deviation - exact.rms_deviation)
                  > 1e-3 * exact.rms_deviation)
    for result in (runs['a'], runs['c'], exact):
        assert result.rms_deviation[1] > result.rms_deviation[0]


def test_each_point_has_its_own_noise_stream_whatever_the_points_around_it():
    both = nodes_sweep(['realistic.yaml'], seed=3)
    assert sw.point_seed(3, 0) != sw.point_seed(3, 1) != sw.point_seed(4, 1)
    # Point 1 alone is point 1 of the pair only with its index: run it as point 1 of a pair
    # whose point 0 is impossible (not simulated).
    alone = nodes_sweep(['realistic.yaml'], seed=3,
                        points={'I1': [0.2, 2.0], 'I3': [0.2, 0.4]})
    assert not alone.valid[0] and alone.valid[1]
    assert alone.rms_deviation[1] == both.rms_deviation[1]
    assert alone.peak_pitch[1] == both.peak_pitch[1]


def test_main_takes_params_files_and_refuses_bad_ones(tmp_path, capsys):
    out = tmp_path / 'nodes'
    assert sw.main(['--workers', '0',
                    '--output', str(out), '--axis', 'I1', '0.6', '2.0', '2', '--fixed',
                    'I2=1.9', '--fixed', 'I3=2.0', '--impulse-time', '1', '--duration', '2',
                    '--params-file', 'realistic.yaml', '--seed', '5']) == 0
    with open(out / 'sweep_custom.csv') as handle:
        rows = list(csv.DictReader(handle))
    assert len(rows) == 2 and all(row['valid'] == '1' for row in rows)
    capsys.readouterr()
    assert sw.main(['--workers', '0',
                    '--output', str(out), '--axis', 'I1', '0.6', '2.0', '2',
                    '--params-file', str(tmp_path / 'missing.yaml')]) == 2
    assert 'missing.yaml' in capsys.readouterr().err
    bad = tmp_path / 'bad.yaml'
    bad.write_text('/**:\n  ros__parameters:\n    robot.wheel_radius: -1.0\n')
    assert sw.main(['--workers', '0',
                    '--output', str(out), '--axis', 'I1', '0.6', '2.0', '2',
                    '--params-file', str(bad)]) == 2
    assert 'robot.wheel_radius' in capsys.readouterr().err


def test_a_law_is_evaluated_by_the_sweep_in_the_nodes_loop(tmp_path, monkeypatch):
    # A law from a file outside the package, from the command line (the built-in LQR as a
    # law object is the built-in path bit for bit: test_law_protocol.py).
    monkeypatch.syspath_prepend(write_module(tmp_path, 'sweep_outside_law', STATE_FEEDBACK_LAW))
    out = tmp_path / 'law'
    assert sw.main(['--workers', '0',
                    '--output', str(out), '--axis', 'I1', '0.6', '2.0', '2', '--fixed',
                    'I2=1.9', '--fixed', 'I3=2.0', '--impulse-time', '1', '--duration', '2',
                    '--law', 'sweep_outside_law:law']) == 0
    with open(out / 'sweep_custom.csv') as handle:
        rows = list(csv.DictReader(handle))
    assert len(rows) == 2 and all(row['valid'] == '1' and row['fell'] == '0'
                                  and row['error'] == '' for row in rows)
    lqr_rows = sw.sweep({'I1': [0.6, 2.0]}, manoeuvre=NODES_MANOEUVRE,
                        fixed={'I2': 1.9, 'I3': 2.0})
    own = np.array([float(row['rms_deviation']) for row in rows])
    assert np.all(own > 0.0) and not np.allclose(own, lqr_rows.rms_deviation, rtol=1e-3)
    assert sw.main(['--workers', '0',
                    '--output', str(out), '--axis', 'I1', '0.6', '2.0', '2',
                    '--law', 'no_such_module_xyz:law']) == 2


def test_a_realistic_sweep_is_the_same_bytes_in_chunks_of_one_and_of_all(tmp_path):
    # A chunk of the nodes' loop is one batch of arrays: chunks of one robot or of three give
    # the same CSV (each point its own noise stream, point_seed(seed, index)).
    points = {'I1': [0.6, 2.0, 0.3], 'I3': [2.0, 0.4, 0.2]}      # point 2 is impossible
    manoeuvre = sw.spin_impulse(impulse_time=0.3, duration=0.6)
    texts = []
    for chunk in (1, 3):
        result = sw.sweep(points, manoeuvre=manoeuvre, fixed={'I2': 1.9},
                          files=['realistic.yaml'], seed=4, chunk=chunk, backend='numpy')
        assert list(result.valid) == [True, True, False]
        path = tmp_path / f'{chunk}.csv'
        sw.write_csv(str(path), result)
        texts.append(path.read_bytes())
    assert texts[0] == texts[1]


# ---- a stranger's law, files and folders (issue 28) ------------------------------------------


LAW_SWEEP = ['--workers', '0', '--axis', 'I1', '0.6', '2.0', '2', '--fixed', 'I2=1.9',
             '--fixed', 'I3=2.0']


@pytest.mark.parametrize('attribute, text', [
    ('PD', "TypeError: unsupported operand type(s) for *: 'ControllerNodeConfig'"),
    ('raising', 'RuntimeError: broken on purpose'), ('not_finite', 'not finite'),
    ('three', 'not (T_L, T_R) (shape (3,))')])
def test_a_law_that_fails_is_told_per_point_in_the_csv_and_by_the_exit_status(
        tmp_path, monkeypatch, capsys, attribute, text):
    monkeypatch.syspath_prepend(write_module(tmp_path, 'sweep_broken_laws', BROKEN_LAWS))
    out = tmp_path / 'out'
    assert sw.main(LAW_SWEEP + ['--output', str(out), '--impulse-time', '0.2', '--duration',
                                '0.4', '--law', f'sweep_broken_laws:{attribute}']) == 1
    captured = capsys.readouterr()
    lines = captured.err.splitlines()
    for i, i1 in enumerate(('0.6', '2')):       # the first error of each point, once
        told = [line for line in lines if line.startswith(f'sweep custom: point {i} (I1 = '
                                                          f'{i1}): law ')]
        assert len(told) == 1 and text in told[0] and 'at the sample of t = 0.000 s' in told[0]
    assert len(lines) == 3 and lines[2].startswith(
        f'sweep custom: the law sweep_broken_laws:{attribute} failed at 2 of 2 points; the '
        'first error of each is in the error column of ')
    assert 'the law failed at 2 points (not ranked)' in captured.out
    assert 'RMS pitch deviation' not in captured.out
    with open(out / 'sweep_custom.csv') as handle:
        rows = list(csv.DictReader(handle))
    assert [row['valid'] for row in rows] == ['1', '1']
    assert all(text in row['error'] for row in rows)


def test_a_robot_down_before_the_impulse_has_no_metrics_not_zero(tmp_path, monkeypatch):
    # The pushing law answers at every sample (no error) and drives the robot over before the
    # impulse at 1 s: its pitch after that was not measured, so it cannot rank as the best.
    monkeypatch.syspath_prepend(write_module(tmp_path, 'sweep_broken_laws', BROKEN_LAWS))
    out = tmp_path / 'out'
    assert sw.main(LAW_SWEEP + ['--output', str(out), '--impulse-time', '1', '--duration',
                                '1.2', '--law', 'sweep_broken_laws:pushing']) == 0
    with open(out / 'sweep_custom.csv') as handle:
        rows = list(csv.DictReader(handle))
    for row in rows:
        assert row['fell'] == '1' and 0.0 < float(row['fall_time']) < 1.0 and row['error'] == ''
        assert [row[name] for name in sw.METRICS] == ['', '', '']
    result = sw.sweep({'I1': [0.6]}, manoeuvre=sw.spin_impulse(impulse_time=1.0, duration=1.2),
                      fixed={'I2': 1.9, 'I3': 2.0}, law='sweep_broken_laws:pushing')
    assert result.fell[0] and all(math.isnan(getattr(result, name)[0]) for name in sw.METRICS)
    # A robot that stays up is measured; an invalid point's cells are empty too.
    result = sw.sweep({'I1': [0.6, 0.05]}, manoeuvre=sw.spin_impulse(impulse_time=0.2,
                                                                     duration=0.4),
                      fixed={'I2': 1.9, 'I3': 2.0})
    sw.write_csv(str(tmp_path / 'lqr.csv'), result)
    with open(tmp_path / 'lqr.csv') as handle:
        good, invalid = csv.DictReader(handle)
    assert float(good['rms_deviation']) > 0.0 and good['fall_time'] == ''
    assert invalid['valid'] == '0' and invalid['rms_deviation'] == invalid['k'] == ''


def one_line(capsys, *texts):
    captured = capsys.readouterr()
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith('sweep: ') and 'Traceback' not in captured.err
    assert all(text in lines[0] for text in texts), lines[0]
    assert 'robot-steps' not in captured.out           # refused before any run
    return lines[0]


def test_bad_files_seeds_and_folders_are_refused_in_one_line_before_the_run(tmp_path, capsys):
    quick = ['--workers', '0', '--axis', 'I1', '0.6', '2.0', '2', '--duration', '0.4',
             '--impulse-time', '0.2']
    out = ['--output', str(tmp_path / 'out')]
    for text in ('- robot.body_mass: 41.0\n', 'robot.body_mass 41.0\n'):
        listed = tmp_path / 'listed.yaml'
        listed.write_text(text)
        assert sw.main(quick + out + ['--params-file', str(listed)]) == 2
        one_line(capsys, str(listed), 'is not a ROS parameter file', 'not a mapping')
    for extra in ([], ['--random', '3'], ['--params-file', 'robot.yaml']):
        assert sw.main(quick + out + ['--seed', '-1'] + extra) == 2
        one_line(capsys, '--seed must be an integer >= 0, got -1')
    with pytest.raises(sw.AxisValuesError, match='seed'):
        sw.sweep({'I1': [0.6]}, seed=-1)
    for extra, text in ((['--impulse-time', '5'], 'the impulse at 5 s (--impulse-time) is not '
                         'within the run, 0 to 0.4 s (--duration)'),
                        (['--impulse-time', '-1'], 'the impulse at -1 s')):
        assert sw.main(quick + out + extra) == 2
        one_line(capsys, text)
    for extra, text in ((['--model', 'exakt'], "argument --model: invalid choice: 'exakt'"),
                        (['--metric', 'rms'], "argument --metric: invalid choice: 'rms'")):
        with pytest.raises(SystemExit) as raised:       # argparse's exit, in one line
            sw.main(quick + out + extra)
        assert raised.value.code == 2
        one_line(capsys, text, '(see sweep --help)')
    with pytest.raises(sw.SweepError, match="unknown model 'exakt'"):
        sw.sweep({'I1': [0.6]}, variant='exakt')
    a_file = tmp_path / 'a_file'
    a_file.write_text('')
    for folder in (a_file, a_file / 'out'):
        assert sw.main(quick + ['--output', str(folder)]) == 2
        one_line(capsys, f'--output {folder}: {a_file} is a file, not a folder')
    assert not (tmp_path / 'out').exists()


# ---- the friction axis: where slip begins ---------------------------------------------------
def test_a_hard_stop_slips_exactly_below_the_friction_its_rolling_run_needs():
    # Until a wheel slips a run is the rolling one, so it slips if and only if mu is below
    # the largest friction demand |F_i| / N_i of the rolling run (mu = .inf) at the ends of
    # its steps (contact_forces, the Newton-Euler forces of the rolling model).
    stop = sw.hard_stop(duration=1.0)
    robot = RobotParams()
    trace = simulate(robot, stop)
    demand = 0.0
    for state, motor, push in zip(trace.states[1:], trace.motor[1:], trace.disturbance[1:]):
        torques = tuple(motor + push)
        forces = contact_forces(robot, FLAT, state,
                                accelerations(robot, State(*state), torques), torques)
        demand = max(demand, *traction_demand(forces))
    assert 0.2 < demand < 1.0               # braking from 1 m/s asks a good deal of grip
    grid = [0.9 * demand, 0.999 * demand, 1.001 * demand, 1.5 * demand]
    result = sw.sweep({'friction': grid}, manoeuvre=stop)
    assert (result.slip_time > 0.0).tolist() == [True, True, False, False]
    lines = sw.describe('stop', result).splitlines()
    assert lines[-1].startswith(f'  lowest friction without slip: {1.001 * demand:.4g} '
                                f'(slips from {0.999 * demand:.4g} down); lowest upright:')
    # the nodes' loop slips at the same points
    nodes = sw.sweep({'friction': grid[1:3]}, manoeuvre=stop, files=['robot.yaml'])
    assert (nodes.slip_time > 0.0).tolist() == [True, False]


def test_the_friction_preset_and_a_monte_carlo_over_friction_from_the_command_line(
        tmp_path, capsys):
    out = tmp_path / 'mc'
    assert sw.main(['--workers', '0', '--output', str(out), '--samples', '6',
                    '--vary', 'terrain.friction=uniform:0.1:1.0', '--duration', '1',
                    '--impulse-time', '0.5', '--impulse', '30']) == 0
    with open(out / 'sweep_montecarlo.csv') as handle:
        rows = list(csv.DictReader(handle))
    assert len(rows) == 6 and all(0.1 <= float(row['friction']) <= 1.0 for row in rows)
    assert all(row['slip_time'] != '' for row in rows)
    # a negative mu drawn is an invalid point, named
    assert sw.main(['--workers', '0', '--output', str(out), '--samples', '4',
                    '--vary', 'terrain.friction=normal:0:1', '--seed', '1', '--duration',
                    '0.2', '--impulse-time', '0.1']) == 0
    with open(out / 'sweep_montecarlo.csv') as handle:
        bad = [row for row in csv.DictReader(handle) if float(row['friction']) <= 0.0]
    assert bad and all(row['valid'] == '0' and 'terrain.friction' in row['reason']
                       for row in bad)
    capsys.readouterr()
    # the hard stop's own manoeuvre takes no spin or push
    assert sw.main(['--workers', '0', '--output', str(out), '--preset', 'friction_stop',
                    '--impulse', '5']) == 2
    err = capsys.readouterr().err
    assert err.count('\n') == 1 and '--impulse do not apply' in err
    assert sw.PRESETS['friction_stop'][0].keys() == {'friction'}
