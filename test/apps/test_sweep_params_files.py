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

"""``sweep --params-file`` from any folder (`twbmr_ros.core.config_files.parameter_file`)."""

import os
import subprocess

import pytest
from ros_harness import executable

from twbmr_ros.core.config_files import ConfigFileError, parameter_file


def test_a_path_of_the_working_directory_wins_then_the_installed_share(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    installed = parameter_file('config/realistic.yaml')
    assert installed.endswith(os.path.join('config', 'realistic.yaml')) and os.path.isabs(
        installed), installed
    assert parameter_file('realistic.yaml') == installed
    os.makedirs('config')
    with open(os.path.join('config', 'realistic.yaml'), 'w') as handle:
        handle.write('/**:\n  ros__parameters:\n    robot.body_mass: 50.0\n')
    assert parameter_file('config/realistic.yaml') == 'config/realistic.yaml'
    assert parameter_file(str(tmp_path / 'config' / 'realistic.yaml')) == str(
        tmp_path / 'config' / 'realistic.yaml')
    with pytest.raises(ConfigFileError, match=f'config/nothing.yaml found neither in {tmp_path}'):
        parameter_file('config/nothing.yaml')


def test_sweep_params_file_config_realistic_from_another_folder(tmp_path):
    # As the README's example, typed in the user's home rather than in the repository.
    done = subprocess.run(
        [executable('sweep'), '--workers', '0', '--output', 'out', '--axis', 'I1', '0.6',
         '2.0', '2', '--fixed', 'I2=1.9', '--fixed', 'I3=2.0', '--impulse-time', '0.5',
         '--duration', '1', '--params-file', 'config/realistic.yaml'],
        cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    assert (tmp_path / 'out' / 'sweep_custom.csv').exists()
    done = subprocess.run(
        [executable('sweep'), '--workers', '0', '--output', 'out2', '--axis', 'I1', '0.6',
         '2.0', '2', '--params-file', 'config/realistc.yaml'],
        cwd=tmp_path, capture_output=True, text=True, timeout=300)
    lines = done.stderr.strip().splitlines()
    assert done.returncode == 2 and len(lines) == 1, done.stderr
    assert lines[0].startswith('sweep: parameter file config/realistc.yaml found neither in '
                               f'{tmp_path}'), lines
