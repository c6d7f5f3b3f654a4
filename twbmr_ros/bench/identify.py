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

"""The benchmark's ``identify_bag`` figure: ``identify`` on a bag of the excitation script."""

import contextlib
import io
import os
import tempfile
import time

from ..studies.simulated_bag import write_simulated_bag
from ..core.identification import excitation_steps

GOAL_SECONDS = 30.0
"""Goal for a 60 s bag on 2 cores (issue 34)."""


def measure_identify(bag_seconds: float):
    """Return the wall time (s) of ``identify`` on a bag of ``bag_seconds`` (realistic.yaml)."""
    from ..apps import identify
    with tempfile.TemporaryDirectory(prefix='twbmr-bench-identify-') as work:
        bag = os.path.join(work, 'bag')
        write_simulated_bag(bag, excitation_steps(bag_seconds), bag_seconds,
                            ['realistic.yaml'])
        began = time.perf_counter()
        with contextlib.redirect_stdout(io.StringIO()), \
                contextlib.redirect_stderr(io.StringIO()):
            code = identify.main(['--bag', bag, '--output', os.path.join(work, 'fitted.yaml'),
                                  '--report', os.path.join(work, 'report.json')])
        seconds = time.perf_counter() - began
    return seconds, code


def identify_figures(report, quick: bool):
    """Measure and record ``identify_bag``: identify's wall time against the bag's length."""
    bag_seconds = 20.0 if quick else 60.0
    seconds, code = measure_identify(bag_seconds)
    goal = GOAL_SECONDS * bag_seconds / 60.0
    report.add('identify_bag', f'identify on a {bag_seconds:g} s bag (realistic.yaml, the '
               'excitation script), wall time', seconds, 's',
               {'bag_seconds': bag_seconds, 'exit_code': code,
                'what': 'read the bag, fit, the base combinations, the held-out check, the '
                'parameter file and the report (no plot)'},
               ('the bag', bag_seconds, 's', 'the recorded time of the bag'),
               {'goal_seconds': goal, 'goal_met': bool(code == 0 and seconds < goal)})
