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

"""The drive script's step parser and schedule (`twbmr_ros.apps.drive`), without DDS."""

import math

import pytest

from twbmr_ros.apps.drive import main
from twbmr_ros.core.drive_script import command_at, load_script, parse_steps, ScriptError


def test_steps_from_mappings_and_rows():
    steps = parse_steps([{'duration': 1, 'linear': 0.5, 'label': 'go'}, (2.0, 0.0, 1.0)])
    assert steps == ((1.0, 0.5, 0.0, 'go'), (2.0, 0.0, 1.0, 'step 2'))
    assert all(isinstance(v, float) for step in steps for v in step[:3])


@pytest.mark.parametrize('raw, text', [
    ([], 'no steps'),
    ([{'linear': 1.0}], 'step 1: duration is missing'),
    ([{'duration': 1.0, 'speed': 1.0}], r"unknown field\(s\) \['speed'\]"),
    ([(1.0, 2.0)], r'step 1: expected \(duration, linear, angular\)'),
    ([(1.0, 'fast', 0.0)], 'must be numbers'),
    ([(1.0, math.nan, 0.0)], 'must be finite'),
    ([(1.0, 0.0, 0.0), (0.0, 1.0, 0.0)], 'step 2: duration must be > 0'),
])
def test_bad_steps_are_refused_naming_the_step(raw, text):
    with pytest.raises(ScriptError, match=text):
        parse_steps(raw)


def test_command_in_force_over_time():
    steps = parse_steps([(1.0, 0.5, 0.0), (2.0, 0.0, 1.0)])
    assert command_at(steps, 0.0)[:4] == (0, 1.0, 0.5, 0.0)
    assert command_at(steps, 0.999)[0] == 0
    assert command_at(steps, 1.0)[0] == 1
    assert command_at(steps, 2.999)[0] == 1
    assert command_at(steps, 3.0) is None


def test_script_files(tmp_path):
    good = tmp_path / 'good.yaml'
    good.write_text('steps:\n  - {duration: 1.0, linear: 0.3}\n  - [2.0, 0.0, 0.5]\n')
    assert load_script(str(good)) == ((1.0, 0.3, 0.0, 'step 1'), (2.0, 0.0, 0.5, 'step 2'))
    missing = tmp_path / 'missing.yaml'
    with pytest.raises(ScriptError, match='cannot read'):
        load_script(str(missing))
    bad = tmp_path / 'bad.yaml'
    bad.write_text('steps: [1.0, {')
    with pytest.raises(ScriptError, match='not valid YAML'):
        load_script(str(bad))
    wrong = tmp_path / 'wrong.yaml'
    wrong.write_text('- 1.0\n')
    with pytest.raises(ScriptError, match='"steps" list'):
        load_script(str(wrong))


def test_the_shipped_demo_script_is_valid():
    import os
    root = os.path.abspath(os.path.join(os.path.dirname(__file__), '..', '..'))
    steps = load_script(os.path.join(root, 'config', 'demo_drive.yaml'))
    assert len(steps) >= 3 and sum(step[0] for step in steps) > 10.0


@pytest.mark.parametrize('option, value, text', [
    ('--rate', '0', '--rate must be > 0 Hz'),
    ('--lookahead', '-1', '--lookahead must be >= 0 s'),
    ('--subscribers', '0', '--subscribers must be >= 1'),
])
def test_bad_options_exit_2_naming_the_option(capsys, option, value, text):
    assert main(['drive', '--step', '1', '0.5', '0', option, value]) == 2
    assert text in capsys.readouterr().err
