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
The paper's sec. 5 claims, checked on freshly computed runs (`twbmr_ros.reproduce_paper`).

Both experiments run in full (a few seconds).  The claims are asserted from the traces with
plain numpy, not from stored numbers; the module's own summary must agree.
"""

import csv
import json
import math
import os
import signal
import subprocess
import sys

import numpy as np
import pytest

from twbmr_ros.apps import reproduce_paper as rp
from twbmr_ros.core.physics.robot import ParameterError

IMPULSE, END = rp.IMPULSE_TIME, rp.FIG4_DURATION


@pytest.fixture(scope='module')
def fig4():
    return rp.run_fig4(duration=END, impulse_time=IMPULSE)


@pytest.fixture(scope='module')
def fig5():
    return rp.run_fig5()


def after(trace, start, stop):
    selected = (trace.t >= start - 1e-9) & (trace.t <= stop + 1e-9)
    return trace.column('pitch')[selected]


def rms_about_mean(values):
    return float(np.sqrt(np.mean((values - values.mean()) ** 2)))


def test_paper_case_files_are_the_paper_cases():
    case1 = rp.load_robot(rp.config_path('paper_case1.yaml'))
    case2 = rp.load_robot(rp.config_path('paper_case2.yaml'))
    for robot in (case1, case2):     # Table 2
        assert (robot.wheel_distance, robot.pendulum_length, robot.wheel_radius,
                robot.body_mass, robot.wheel_mass, robot.wheel_inertia_axle,
                robot.wheel_inertia_vertical) == (0.59, 0.14, 0.2, 41.0, 2.0, 0.04, 0.02)
    m_l2 = case1.body_mass * case1.pendulum_length ** 2
    i1, i2, i3 = case1.body_inertia
    assert i3 > i1 + m_l2                                      # Case 1
    j1, j2, j3 = case2.body_inertia
    assert j3 < j1                                             # Case 2
    assert i2 == j2                                            # only I1, I3 differ
    assert rp.pitch_coupling(case1)['c23'] > 0 > rp.pitch_coupling(case2)['c23']


def test_case2_fluctuates_more_than_case1(fig4):
    pitch1 = after(fig4['traces']['case1'], IMPULSE, END)
    pitch2 = after(fig4['traces']['case2'], IMPULSE, END)
    assert rms_about_mean(pitch2) > 1.1 * rms_about_mean(pitch1)
    # The first swing is the impulse itself (nearly equal); the rebound is the fluctuation.
    first1, first2 = np.min(pitch1), np.min(pitch2)
    assert first1 < 0 and first2 < 0
    assert np.max(pitch2) > 1.3 * np.max(pitch1)
    assert fig4['claims']['case2_fluctuates_more_than_case1']
    assert not any(trace.fallen for trace in fig4['traces'].values())


def test_case3_is_the_same_for_both_inertia_sets(fig4):
    # The Case 3 model still has I3 in a33 and I1, I3 in its s^2 term; the pitch depends on
    # them only through the yaw rate, which a symmetric impulse reaches in second order, so
    # with the spin steady at the impulse the pitch responses agree to about 2e-6 of their
    # peak.  The tolerance of 1e-4 of the peak is 3700 times below the Case 1 / Case 2
    # difference (0.37 of the peak).
    a = after(fig4['traces']['case3_set1'], IMPULSE, END)
    b = after(fig4['traces']['case3_set2'], IMPULSE, END)
    peak = np.max(np.abs(a))
    assert np.max(np.abs(a - b)) <= rp.SAME_RESPONSE_TOLERANCE * peak
    exact_gap = np.max(np.abs(after(fig4['traces']['case1'], IMPULSE, END)
                              - after(fig4['traces']['case2'], IMPULSE, END)))
    assert exact_gap > 0.1 * peak
    assert fig4['claims']['case3_same_for_both_sets']
    # ... while the yaw responses of the two sets differ (I3 is not neglected in a33).  The
    # controller feeds each set's yaw acceleration forward through its own a33, so the
    # spin-ups differ by only about 6e-3 rad/s (0.27 rad/s without that feedforward), still
    # 1e5 times the pitch difference.
    yaw_a = fig4['traces']['case3_set1'].column('yaw_rate')
    yaw_b = fig4['traces']['case3_set2'].column('yaw_rate')
    assert np.max(np.abs(yaw_a - yaw_b)) > 1e-3


def test_yaw_rate_depends_on_speed_with_the_exact_model_only(fig5):
    traces = fig5['traces']
    start, stop = fig5['window']
    selected = traces['case4'].t >= start

    def difference(a, b):
        return np.max(np.abs(traces[b].column('yaw_rate')[selected]
                             - traces[a].column('yaw_rate')[selected]))

    exact, neglected = difference('case4', 'case5'), difference('case6_1', 'case6_2')
    assert exact >= rp.CORIOLIS_SUBSTANTIAL          # 5 % of the 1 rad/s command
    assert neglected <= 0.1 * exact
    assert neglected <= 0.005
    assert fig5['claims']['exact_differs_between_1_and_2_m_s']
    assert fig5['claims']['case6_same_for_1_and_2_m_s']
    for trace in traces.values():                    # both reach the references
        assert np.mean(trace.column('yaw_rate')[-1000:]) == pytest.approx(1.0, abs=0.01)
    assert np.mean(traces['case5'].column('velocity')[-1000:]) == pytest.approx(2.0, abs=0.02)


def test_coriolis_term_needs_a_lean_so_turning_at_cruise_shows_nothing(fig5):
    # Cruising needs no pitch (sec. 3.4), and x' psi' acts through sin(theta): a turn
    # started at a steady speed gives the same yaw rate at 1 and 2 m/s even in the exact model.
    assert fig5['metrics']['speed_first_exact']['max'] < 1e-5
    assert fig5['metrics']['speed_first_no_yaw_coriolis']['max'] < 1e-5


def test_main_writes_figures_data_and_summary(tmp_path, capsys):
    output = tmp_path / 'paper'
    assert rp.main(['--output', str(output)]) == 0
    for name in ('fig4.png', 'fig5.png'):
        with open(output / name, 'rb') as handle:
            assert handle.read(8) == b'\x89PNG\r\n\x1a\n'
    with open(output / 'fig4.csv') as handle:
        rows = list(csv.reader(handle))
    assert rows[0][:3] == ['t', 'case1_pitch', 'case1_velocity']
    assert len(rows) == 1 + int(round(rp.FIG4_DURATION / 0.005)) + 1
    assert math.isclose(float(rows[-1][0]), rp.FIG4_DURATION)
    with open(output / 'fig5.csv') as handle:
        assert next(csv.reader(handle))[1] == 'case4_pitch'
    with open(output / 'summary.json') as handle:
        data = json.load(handle)
    assert data['all_claims_hold'] is True
    assert data['fig4']['cases']['case2']['rms'] > data['fig4']['cases']['case1']['rms']
    with open(output / 'summary.csv') as handle:
        table = list(csv.DictReader(handle))
    assert {'experiment', 'case', 'quantity', 'value'} == set(table[0])
    assert any(row['quantity'] == 'case2_fluctuates_more_than_case1' and row['value'] == 'True'
               for row in table)
    printed = capsys.readouterr().out
    assert 'Case 2 fluctuates more: True' in printed
    assert "All of the paper's claims hold: True" in printed


def test_load_robot_reports_bad_files(tmp_path):
    missing = tmp_path / 'missing.yaml'
    with pytest.raises(rp.ConfigFileError, match='missing.yaml'):
        rp.load_robot(str(missing))
    empty = tmp_path / 'empty.yaml'
    empty.write_text('other:\n  ros__parameters:\n    rate: 1.0\n')
    with pytest.raises(rp.ConfigFileError, match='no robot'):
        rp.load_robot(str(empty))
    bad = tmp_path / 'bad.yaml'
    bad.write_text('/**:\n  ros__parameters:\n    robot.body_inertia: [3.0, 1.0, 1.0]\n')
    with pytest.raises(ParameterError, match='triangle'):
        rp.load_robot(str(bad))
    with pytest.raises(rp.ConfigFileError, match='nothing.yaml'):
        rp.config_path('nothing.yaml')
    assert os.path.isfile(rp.config_path('robot.yaml'))


@pytest.mark.parametrize('signals', [(signal.SIGINT,), (signal.SIGTERM,),
                                     (signal.SIGINT, signal.SIGINT)])
def test_an_interrupted_reproduction_exits_0_says_so_and_writes_nothing(tmp_path, signals):
    # As every executable: exit 0 and no traceback; and no file, whole or partial.
    output = tmp_path / 'paper'
    process = subprocess.Popen([sys.executable, '-m', 'twbmr_ros.apps.reproduce_paper',
                                '--output', str(output)], stdout=subprocess.PIPE,
                               stderr=subprocess.PIPE, text=True)
    try:
        first = process.stderr.readline()
        assert 'running the experiments' in first, first
        for number in signals:
            process.send_signal(number)
        out, err = process.communicate(timeout=60.0)
    finally:
        process.kill()
    assert process.returncode == 0, out + first + err
    assert 'Traceback' not in err, err
    assert f'interrupted; nothing written to {output}' in err, err
    assert not output.exists() or list(output.iterdir()) == []
