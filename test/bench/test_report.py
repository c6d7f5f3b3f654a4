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

"""benchmark --compare: two runs' figures side by side, each judged in its own direction."""

import json
import subprocess

from ros_harness import executable
from twbmr_ros.bench.report import compare


def document(**values):
    """Return a benchmark --json document with these figures: name=(value, unit)."""
    return {'benchmark': 'twbmr_ros', 'figures': {
        key: {'title': key, 'value': value, 'unit': unit} for key, (value, unit)
        in values.items()}}


def test_a_run_against_itself_is_the_same_and_each_change_is_judged_in_its_direction():
    before = document(core_step=(100_000.0, 'steps/s'), cpu_total=(20.0, '%'),
                      latency=(50.0, 'us'), gone=(1.0, 'steps/s'))
    after = document(core_step=(50_000.0, 'steps/s'), cpu_total=(10.0, '%'),
                     latency=(51.0, 'us'), new=(2.0, 'x real time'))
    assert {row['verdict'] for row in compare(before, before)} == {'same'}
    rows = {row['key']: row for row in compare(before, after, tolerance=0.05)}
    assert rows['core_step']['verdict'] == 'worse' and rows['core_step']['change'] == 0.5
    assert rows['cpu_total']['verdict'] == 'better'        # a CPU share: lower is better
    assert rows['latency']['verdict'] == 'same'            # 2 % worse, within 5 %
    assert rows['gone']['verdict'] == rows['new']['verdict'] == 'missing'
    assert rows['gone']['after'] is None and rows['new']['before'] is None


def test_the_command_prints_the_table_and_names_the_figures_worse(tmp_path):
    before, after = tmp_path / 'before.json', tmp_path / 'after.json'
    before.write_text(json.dumps(document(core_step=(100_000.0, 'steps/s'),
                                          gym_vector_env=(1e6, 'env-steps/s'))))
    after.write_text(json.dumps(document(core_step=(80_000.0, 'steps/s'),
                                         gym_vector_env=(2e6, 'env-steps/s'))))
    run = subprocess.run([executable('benchmark'), '--compare', str(before), str(after)],
                         capture_output=True, text=True, timeout=120)
    assert run.returncode == 0, run.stderr
    rows = {line.split()[0]: line.split()[-1] for line in run.stdout.splitlines()[1:-1]}
    assert rows == {'core_step': 'worse', 'gym_vector_env': 'better'}, run.stdout
    assert run.stdout.splitlines()[-1].startswith('1 of 2 figures worse by more than 5 %')
    strict = subprocess.run([executable('benchmark'), '--compare', str(before), str(after),
                             '--tolerance', '30'], capture_output=True, text=True, timeout=120)
    assert '0 of 2 figures worse by more than 30 %' in strict.stdout, strict.stdout
    bad = subprocess.run([executable('benchmark'), '--compare', str(before), str(tmp_path)],
                         capture_output=True, text=True, timeout=120)
    assert bad.returncode == 2 and '--compare: cannot read' in bad.stderr, bad.stderr
