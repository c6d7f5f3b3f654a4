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
The demo drive over a grid of friction mu, traction control off and on: the lowest mu.

Each run is the demo drive (config/demo_drive.yaml) through the two nodes' own loop in one
process, lockstep, with config/realistic.yaml's sensors (the estimator on the gyro, the
accelerometer and the encoders) and ``terrain.friction`` = mu
(`twbmr_ros.studies.traction`).  Prints a table and the lowest mu of the grid from which on
every run completes upright, with and without ``traction_control``; deterministic, a few
minutes (two processes).
"""

import argparse
import os
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)

from twbmr_ros.studies.traction import friction_grid, lowest_upright  # noqa: E402


def table(runs) -> str:
    """Return the runs as lines of text, and the two lowest mu."""
    lines = ['    mu  traction   outcome  |pitch| max  slip samples  slips  detected',
             '                                 (rad)  (true, 200 Hz)         (200 Hz)']
    for run in runs:
        lines.append(f'{run.friction:6.3f}  {"on" if run.traction_control else "off":>8s}  '
                     f'{"upright" if run.upright else "FELL":>8s}  {run.worst_pitch:11.3f}  '
                     f'{run.slip_samples:12d}  {run.slips:5d}  {run.detected:8d}')
    off, on = lowest_upright(runs, False), lowest_upright(runs, True)

    def said(mu):
        return 'none of the grid' if mu is None else f'{mu:.3f}'

    lines.append(f'lowest mu completing the demo drive upright: traction_control off '
                 f'{said(off)}, on {said(on)}' + (
                     f' ({off - on:.3f} lower, {100.0 * (off - on) / off:.0f} %)'
                     if off is not None and on is not None else ''))
    return '\n'.join(lines)


def main(argv=None):
    """Run the grid, print the table, write it to --output."""
    parser = argparse.ArgumentParser(prog='traction_friction',
                                     description=__doc__.strip().splitlines()[0])
    parser.add_argument('--output', default='traction_friction.txt',
                        help='text file to write the table to (default: %(default)s)')
    parser.add_argument('--low', type=float, default=0.05, help='lowest mu (%(default)s)')
    parser.add_argument('--high', type=float, default=0.15, help='highest mu (%(default)s)')
    parser.add_argument('--step', type=float, default=0.01, help='grid step (%(default)s)')
    parser.add_argument('--workers', type=int, default=2,
                        help='processes (default: %(default)s)')
    options = parser.parse_args(argv)
    if not (0.0 < options.low <= options.high and options.step > 0.0):
        parser.error('need 0 < --low <= --high and --step > 0')
    count = int(round((options.high - options.low) / options.step)) + 1
    grid = [round(options.low + i * options.step, 6) for i in range(count)]
    text = table(friction_grid(grid, workers=options.workers))
    print(text)
    with open(options.output, 'w') as handle:
        handle.write(text + '\n')
    return 0


if __name__ == '__main__':
    sys.exit(main())
