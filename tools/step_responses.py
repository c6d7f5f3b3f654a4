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
Step responses of speed and yaw rate: the controller's defaults against the legacy law.

Each step is commanded from rest at 0 s and dropped to zero at ``--stop`` (what the
controller sees once teleop stops publishing and the command times out), in the in-process
closed loop (`twbmr_ros.core.simulator.scenario.simulate`: physics at 1 kHz, the controller at
200 Hz, exactly as the two nodes run in lockstep).  "legacy" is the law without jerk limit
and acceleration feedforward (``max_jerk = max_yaw_jerk = 0``,
``acceleration_feedforward = false``).  Prints a table and writes a PNG; deterministic,
a few seconds.
"""

import argparse
import os
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)

import numpy as np  # noqa: E402

from twbmr_ros.core.controller.config import ControllerConfig  # noqa: E402
from twbmr_ros.core.simulator.scenario import step_response  # noqa: E402

LEGACY = {'max_jerk': 0.0, 'max_yaw_jerk': 0.0, 'acceleration_feedforward': False}
"""The settings that give the law before the jerk limit and the acceleration feedforward."""
STEPS = (('speed', 0.5), ('speed', 1.0), ('speed', 2.0), ('yaw', 1.0), ('yaw', 3.0))
"""``(axis, size)``: speed steps (m/s) and yaw-rate steps (rad/s)."""


def table(results):
    """Return the metrics of every run as lines of text."""
    lines = ['step            law     overshoot  settling  stop settl.  |pitch|  |torque|  '
             'start dip  reverse  rollback',
             '                             (%)       (s)          (s)    (rad)     (N m)  '
             '   (/s)       (/s)      (m)']
    for (axis, size), pair in results.items():
        unit = 'm/s' if axis == 'speed' else 'rad/s'
        for name, r in zip(('legacy', 'new'), pair):
            label = f'{axis} {size:g} {unit}' if name == 'legacy' else ''
            lines.append(f'{label:15s} {name:7s} {100.0 * r["overshoot"]:9.1f} '
                         f'{r["settling"]:9.2f} {r["stop_settling"]:12.2f} {r["pitch"]:8.3f} '
                         f'{r["torque"]:9.1f} {r["dip"]:10.3f} {r["reverse"]:8.3f} '
                         f'{r["rollback"]:9.3f}' + ('  FELL' if r['fallen'] else ''))
    return '\n'.join(lines)


def plot(path, results, stop):
    """Draw speed and yaw-rate responses, pitch and torque, before and after, to a PNG."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(2, 2, figsize=(12.0, 8.0), sharex=True)
    colours = ('tab:blue', 'tab:orange', 'tab:green')
    speeds = [key for key in results if key[0] == 'speed']
    yaws = [key for key in results if key[0] == 'yaw']
    for keys, response, column, target_axis, pitch_axis in (
            (speeds, 'velocity', 0, axes[0, 0], axes[1, 0]),
            (yaws, 'yaw_rate', 1, axes[0, 1], axes[1, 1])):
        for colour, key in zip(colours, keys):
            for style, name, r in zip((':', '-'), ('legacy', 'new'), results[key]):
                trace = r['trace']
                target_axis.plot(trace.t, trace.column(response), style, color=colour,
                                 label=f'{key[1]:g}: {name}', lw=1.4)
                if key[0] == 'speed':
                    pitch_axis.plot(trace.t, np.degrees(trace.column('pitch')), style,
                                    color=colour, label=f'{key[1]:g} m/s: {name}', lw=1.4)
                else:
                    pitch_axis.plot(trace.t, trace.motor[:, 1], style, color=colour,
                                    label=f'{key[1]:g} rad/s: {name}', lw=1.4)
            target_axis.plot(trace.t, trace.reference[:, column], '--', color=colour, lw=0.8,
                             alpha=0.6)
    axes[0, 0].set_ylabel('speed (m/s)')
    axes[0, 0].set_title(f'speed steps at 0 s, command 0 from {stop:g} s (dashed: new '
                         'reference)')
    axes[0, 1].set_ylabel('yaw rate (rad/s)')
    axes[0, 1].set_title('yaw-rate steps (dotted: legacy law, solid: new)')
    axes[1, 0].set_ylabel('pitch during the speed steps (deg)')
    axes[1, 1].set_ylabel('right wheel torque during the yaw steps (N m)')
    for axis in axes.flat:
        axis.grid(True, alpha=0.4)
        axis.legend(fontsize=7, ncol=2, loc='upper right')
        axis.axvline(stop, color='k', lw=0.6, alpha=0.5)
    for axis in axes[1]:
        axis.set_xlabel('time (s)')
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def main(argv=None):
    """Run the steps with both laws, print the table, write the figure."""
    parser = argparse.ArgumentParser(prog='step_responses',
                                     description=__doc__.strip().splitlines()[0])
    parser.add_argument('--output', default='step_responses.png',
                        help='PNG file to write (default: %(default)s)')
    parser.add_argument('--stop', type=float, default=7.0,
                        help='time the command drops to zero (s, default: %(default)s)')
    parser.add_argument('--duration', type=float, default=13.0,
                        help='length of each run (s, default: %(default)s)')
    options = parser.parse_args(argv)
    if not 0.0 < options.stop < options.duration:
        parser.error('need 0 < --stop < --duration')
    configs = (ControllerConfig().replace(**LEGACY), ControllerConfig())
    results = {(axis, size): tuple(step_response(config, axis, size, options.stop,
                                                 options.duration) for config in configs)
               for axis, size in STEPS}
    print(table(results))
    plot(options.output, results, options.stop)
    print(f'wrote {options.output}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
