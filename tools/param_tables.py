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

"""Rewrite the parameter tables of README.md from the nodes' Setting tables (one source)."""

import os
import re
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)

from twbmr_ros.core.controller.estimation import ESTIMATOR_SETTINGS  # noqa: E402
from twbmr_ros.core.controller.supervisor import CONTROLLER_NODE_SETTINGS  # noqa: E402
from twbmr_ros.core.physics.actuators import MOTOR_SETTINGS  # noqa: E402
from twbmr_ros.core.physics.sensor_models import SENSING_SETTINGS  # noqa: E402
from twbmr_ros.core.simulator.simulation import SIMULATOR_SETTINGS  # noqa: E402

REALISM = {s.name for s in SENSING_SETTINGS + MOTOR_SETTINGS}
ESTIMATOR = {s.name for s in ESTIMATOR_SETTINGS}
TABLES = (
    ('simulator', [s for s in SIMULATOR_SETTINGS if s.name not in REALISM]),
    ('realism', [s for s in SIMULATOR_SETTINGS if s.name in REALISM]),
    ('controller', [s for s in CONTROLLER_NODE_SETTINGS if s.name not in ESTIMATOR]),
    ('estimator', [s for s in CONTROLLER_NODE_SETTINGS if s.name in ESTIMATOR]))


def table(settings):
    """Return a markdown table of the non-robot settings."""
    rows = ['| parameter | default | unit | meaning | rule | change at run time |',
            '|---|---|---|---|---|---|']
    for s in settings:
        if s.name.startswith('robot.'):
            continue
        default = ('true' if s.default else 'false') if isinstance(s.default, bool) \
            else 'unset' if s.default is None else s.default
        row = (f'| `{s.name}` | {default} | {s.unit} | {s.description} | {s.rule.text} | '
               f'{"no" if s.read_only else "yes"} |')
        rows.append(row.replace('|pitch|', '\\|pitch\\|'))
    return '\n'.join(rows)


def main():
    """Replace the text between the table markers in README.md."""
    path = os.path.join(ROOT, 'README.md')
    with open(path) as handle:
        text = handle.read()
    for name, settings in TABLES:
        pattern = re.compile(rf'(<!-- params:{name} -->\n).*?(\n<!-- end -->)', re.S)
        text, count = pattern.subn(lambda m: m.group(1) + table(settings) + m.group(2), text)
        if count != 1:
            raise SystemExit(f'README.md: no <!-- params:{name} --> ... <!-- end --> markers')
    with open(path, 'w') as handle:
        handle.write(text)


if __name__ == '__main__':
    main()
