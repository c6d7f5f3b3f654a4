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
Monte Carlo sweeps (`twbmr_ros.studies.montecarlo`, ``sweep --samples N --vary ...``).

The draws, the Wilson interval against its closed forms, and a study in which short, light
bodies fall in the spin (the gyroscopic term beats gravity): the report's probability,
percentiles and most important parameter checked against the CSV it wrote.
"""

import csv
import json
import math

import numpy as np
import pytest

from twbmr_ros.apps import sweep as sw
from twbmr_ros.studies import montecarlo as mc


Z_95 = 1.959963984540054               # the two-sided 95 % quantile of the standard normal


def closed_form_wilson(successes, trials, z=Z_95):
    """Return the Wilson score interval by its formula (the hand-written one scipy replaced)."""
    n, p = float(trials), successes / float(trials)
    centre = p + z * z / (2 * n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n))
    scale = 1 + z * z / n
    low = 0.0 if successes <= 0 else max(0.0, (centre - half) / scale)
    return low, 1.0 if successes >= trials else min(1.0, (centre + half) / scale)


def test_the_wilson_interval_against_its_closed_forms():
    z2 = Z_95 ** 2
    # No success in n trials: [0, z^2 / (n + z^2)]; n of n: [n / (n + z^2), 1].
    assert mc.wilson_interval(0, 10) == pytest.approx((0.0, z2 / (10 + z2)), rel=1e-12)
    assert mc.wilson_interval(10, 10) == pytest.approx((10 / (10 + z2), 1.0), rel=1e-12)
    # Symmetric about 1/2 at half the trials (50 of 100: the textbook 0.404 .. 0.596).
    low, high = mc.wilson_interval(50, 100)
    assert low + high == pytest.approx(1.0, abs=1e-12)
    assert (round(low, 3), round(high, 3)) == (0.404, 0.596)
    assert all(math.isnan(v) for v in mc.wilson_interval(0, 0))


def test_the_wilson_interval_is_the_formula_on_every_count():
    # scipy's interval against the formula, for every k of n up to 40 and across larger n;
    # the ends 0 and 1 exactly at 0 and n successes; the 99 % interval too.
    for trials in list(range(1, 41)) + [97, 1000, 123457]:
        for successes in sorted(set(range(0, trials + 1, max(1, trials // 24))) | {trials}):
            got = mc.wilson_interval(successes, trials)
            assert got == pytest.approx(closed_form_wilson(successes, trials),
                                        rel=1e-12, abs=1e-15), (successes, trials)
            assert 0.0 <= got[0] <= successes / trials <= got[1] <= 1.0
        assert mc.wilson_interval(0, trials)[0] == 0.0
        assert mc.wilson_interval(trials, trials)[1] == 1.0
    z_99 = 2.5758293035489004
    assert mc.wilson_interval(7, 40, 0.99) == pytest.approx(closed_form_wilson(7, 40, z_99),
                                                            rel=1e-12)


def test_a_sample_depends_on_the_seed_its_index_and_its_parameter_only():
    mass = mc.Distribution('normal', 41.0, 2.0)
    length = mc.Distribution('uniform', 0.1, 0.2)
    many = mc.draw({'body_mass': mass, 'pendulum_length': length}, 20000, seed=7)
    few = mc.draw({'body_mass': mass}, 10, seed=7)
    assert np.array_equal(few['body_mass'], many['body_mass'][:10])
    assert not np.array_equal(mc.draw({'body_mass': mass}, 10, seed=8)['body_mass'],
                              few['body_mass'])
    assert np.mean(many['body_mass']) == pytest.approx(41.0, abs=0.05)
    assert np.std(many['body_mass']) == pytest.approx(2.0, rel=0.03)
    assert 0.1 <= many['pendulum_length'].min() and many['pendulum_length'].max() <= 0.2
    assert np.mean(many['pendulum_length']) == pytest.approx(0.15, abs=1e-3)


def test_the_vary_syntax():
    assert mc.parse_vary('robot.body_mass=normal:41:2', sw.AXES, sw.VARY_ALIASES) == \
        ('body_mass', mc.Distribution('normal', 41.0, 2.0))
    assert mc.parse_vary('I1=uniform:0.5:1.5', sw.AXES, sw.VARY_ALIASES) == \
        ('I1', mc.Distribution('uniform', 0.5, 1.5))
    assert mc.parse_vary('terrain.slope=uniform:0:0.2', sw.AXES, sw.VARY_ALIASES) == \
        ('slope', mc.Distribution('uniform', 0.0, 0.2))
    for bad, message in (('body_mass', 'expected NAME='), ('x=normal:1:2', 'unknown parameter'),
                         ('I1=uniform:1:nan', 'finite'), ('I1=normal:1:2:3', 'two numbers')):
        with pytest.raises(mc.DistributionError, match=message):
            mc.parse_vary(bad, sw.AXES, sw.VARY_ALIASES)


def rows_of(path):
    with open(path) as handle:
        return list(csv.DictReader(handle))


def test_monte_carlo_reports_the_fall_probability_percentiles_and_what_matters(
        tmp_path, capsys):
    out = tmp_path / 'mc'
    assert sw.main(['--workers', '0', '--output', str(out), '--samples', '120', '--seed', '5',
                    '--vary', 'robot.pendulum_length=uniform:0.03:0.3',
                    '--vary', 'robot.wheel_mass=normal:2:0.1', '--fixed', 'body_mass=10',
                    '--impulse-time', '1', '--duration', '3.5']) == 0
    text = capsys.readouterr().out
    rows = rows_of(out / 'sweep_montecarlo.csv')
    report = json.loads((out / 'sweep_montecarlo.json').read_text())
    assert len(rows) == report['samples'] == 120
    assert (out / 'sweep_montecarlo_fall.png').stat().st_size > 1000
    fell = np.array([row['fell'] == '1' for row in rows])
    length = np.array([float(row['pendulum_length']) for row in rows])
    # A short, light body spinning at 180 deg/s falls after the impulse; a long one does not.
    assert 0 < fell.sum() < 60
    assert length[fell].max() < np.median(length[~fell])
    assert report['fell'] == fell.sum() and report['valid'] == 120
    p = report['fall_probability']
    assert p == fell.sum() / 120
    low, high = report['confidence_interval']
    assert low < p < high
    assert report['most_important'] == 'pendulum_length'
    rms = np.array([float(row['rms_deviation']) for row in rows])[~fell]
    for q in (5, 50, 95):
        assert report['percentiles']['rms_deviation'][str(q)] == \
            pytest.approx(np.percentile(rms, q), rel=1e-6)
    assert 'fall probability' in text and 'Wilson' in text and 'pendulum_length' in text


def test_monte_carlo_on_realistic_sensors(tmp_path):
    out = tmp_path / 'realistic'
    args = ['--workers', '0', '--samples', '3', '--vary', 'robot.body_mass=normal:41:2',
            '--params-file', 'realistic.yaml', '--impulse-time', '0.5', '--duration', '1']
    assert sw.main(args + ['--output', str(out)]) == 0
    rows = rows_of(out / 'sweep_montecarlo.csv')
    assert len(rows) == 3 and all(row['valid'] == '1' for row in rows)
    report = json.loads((out / 'sweep_montecarlo.json').read_text())
    assert report['fell'] == 0 and report['confidence_interval'][0] == 0.0
    assert report['importance']['against'] == 'rms_deviation'   # nothing fell
