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
One identification of a robot whose truth is known: the figures of doc/identification.md.

A robot that differs from robot.yaml (body mass +20 %, centre-of-mass distance -15 %, pitch
inertia +30 %, damping x3) drives the 60 s excitation script (``identify --excitation``)
with realistic.yaml (noise, bias, encoders, delay, motors) in the in-process loop of the two
nodes; the bag (`twbmr_ros.studies.simulated_bag`: the imu's orientation is the robot's
attitude filter's) is given to ``identify`` with robot.yaml, which reads the pitch from the imu.
Writes ``--output``/identification.json (the truth, the report, the wall time of identify
on the 60 s bag) and identification.png (identify's held-out plot).  Then the same robot
with exact sensors, fitted with the exact model and with each of the paper's erroneous ones
(``variants`` in the JSON: each one's equation error and estimates).  Deterministic but for
the time; about a minute.
"""

import argparse
import contextlib
import io
import json
import os
import sys
import tempfile
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)

from twbmr_ros.apps import identify  # noqa: E402
from twbmr_ros.core import identification as ident  # noqa: E402
from twbmr_ros.core.config_files import config_path, node_configs  # noqa: E402
from twbmr_ros.core.physics.model import MODEL_VARIANTS  # noqa: E402
from twbmr_ros.core.physics.robot import RobotParams  # noqa: E402
from twbmr_ros.studies.simulated_bag import robot_overrides, write_simulated_bag  # noqa: E402

SECONDS = 60.0


def true_robot() -> RobotParams:
    """Return robot.yaml with the changes of issue 34, each in full."""
    nominal = RobotParams()
    i1, i2, i3 = nominal.body_inertia
    return nominal.replace(body_mass=nominal.body_mass * 1.2,
                           pendulum_length=nominal.pendulum_length * 0.85,
                           body_inertia=(i1, i2 * 1.3, i3),
                           axle_damping=nominal.axle_damping * 3.0)


def main():
    """Run it; exit 0."""
    parser = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    parser.add_argument('--output', default=os.path.join(ROOT, 'doc', 'figures'))
    options = parser.parse_args()
    truth = true_robot()
    with tempfile.TemporaryDirectory(prefix='twbmr-identify-') as work:
        bag = os.path.join(work, 'bag')
        fell = write_simulated_bag(bag, ident.excitation_steps(SECONDS), SECONDS,
                                   ['realistic.yaml'], robot_overrides(truth))
        if fell:
            raise SystemExit('the robot fell: no figures')
        report = os.path.join(work, 'report.json')
        text = io.StringIO()
        began = time.perf_counter()
        with contextlib.redirect_stdout(text):
            code = identify.main(['--bag', bag, '--params-file', config_path('robot.yaml'),
                                  '--output', os.path.join(work, 'fitted.yaml'), '--report',
                                  report, '--plot',
                                  os.path.join(options.output, 'identification.png')])
        seconds = time.perf_counter() - began
        if code:
            raise SystemExit(f'identify exited {code}')
        with open(report) as stream:
            document = json.load(stream)
        exact_bag = os.path.join(work, 'exact')
        if write_simulated_bag(exact_bag, ident.excitation_steps(SECONDS), SECONDS, (),
                               robot_overrides(truth)):
            raise SystemExit('the robot fell: no figures')
        fitted, _ = ident.split(identify.read_record(exact_bag, RobotParams()).record,
                               0.25)
        variants = {}
        for variant in MODEL_VARIANTS:
            result = ident.fit(fitted, RobotParams(), ident.DEFAULT_FREE, variant)
            variants[variant] = {
                'residual_rms': list(result.residual_rms),
                'parameters': [{'name': e.name, 'estimate': e.estimate,
                                'standard_error': e.standard_error,
                                'identifiable': e.identifiable}
                               for e in result.estimates if e.name not in ident.NUISANCES]}
    truth_values = {name: ident.parameter_value(truth, name) for name in ident.ESTIMABLE}
    truth_values.update(dict(zip((name for name, _, _ in ident.BASE),
                                 (float(v) for v in ident.base_values(truth)))))
    # The attitude filter reads the accelerometer's forward bias b as a tilt -b / g.
    imu = node_configs(['realistic.yaml'])[0].configs[0].sensors.imu
    truth_values[ident.OFFSET] = -imu.accel_bias[0] / truth.gravity
    document.update(truth=truth_values, bag_seconds=SECONDS, identify_seconds=seconds,
                    variants=variants,
                    files=['robot.yaml (given)', 'realistic.yaml (simulated)'],
                    bags=['60 s excitation, realistic.yaml'])
    with open(os.path.join(options.output, 'identification.json'), 'w') as stream:
        json.dump(document, stream, indent=2)
        stream.write('\n')
    sys.stdout.write(text.getvalue())
    print(f'identify took {seconds:.1f} s on the {SECONDS:g} s bag; wrote '
          f'{options.output}/identification.{{json,png}}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
