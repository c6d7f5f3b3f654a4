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
The steepest slope a robot with config/realistic.yaml holds, and what ends it.

For each slope of a grid the two nodes' loop runs in lockstep in one process
(`twbmr_ros.core.simulator.closed_loop._run_nodes`, as the nodes over DDS, bit for bit) on
config/realistic.yaml (noise, biases, encoders, delays, the estimator, the maxon motors) and
config/slope.yaml's controller settings, the robot started upright at rest facing up the fall
line, for ``--duration`` seconds.  It holds if it never falls and stands still at the end
(below 1 cm/s over the last second).  Per slope: the peak lean from the vertical against the
free body's static lean ``asin(m r sin(a) / (m_B l))`` and ``fall_angle``, the peak wheel
torque against ``max_wheel_torque`` and the share of steps at that clip or at the motors'
envelope, and the estimator's worst pitch error after the first second (its start-up: the
first accelerometer sample of a robot that starts to roll reads less than its tilt).  With
``--sensors exact`` the same without realistic.yaml (the IMU's orientation, ideal torque):
what the sensors and the motors cost.  Prints a table and the summary line; deterministic,
about two seconds of computing per slope.
"""

import argparse
import math
import os
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)

import numpy as np  # noqa: E402

from twbmr_ros.core.config_files import node_configs  # noqa: E402
from twbmr_ros.core.physics.ideal_sensors import measured_pitch  # noqa: E402
from twbmr_ros.core.simulator.closed_loop import _run_nodes  # noqa: E402

SENSORS = {'realistic': ('realistic.yaml', 'slope.yaml'), 'exact': ('slope.yaml',)}
"""The parameter files of each set of sensors: realistic.yaml's, or the exact ones."""


def run(slope: float, duration: float, files=SENSORS['realistic']) -> dict:
    """Run one slope; return its figures (see the module docstring)."""
    engine, configs = node_configs(files, simulator={
        'lockstep': True, 'terrain.slope': slope, 'initial_state.pitch': slope})
    control, robot = configs[0].control, configs[0].robot
    ground = engine.dynamics[0].plane
    period = engine.config.physics_period
    steps = int(round(duration / period))
    figures = {'lean': 0.0, 'torque': 0.0, 'clipped': 0, 'envelope': 0, 'steps': 0,
               'estimate': float('nan'), 'fallen': False, 'speeds': []}

    def observe(nodes):
        sim = nodes.engine.robots[0].sim
        estimator = nodes.controllers[0].estimator
        if estimator is not None and not sim.fallen and sim.step * period >= 1.0:
            truth = measured_pitch(sim.state.pitch, sim.state.yaw, ground=ground)
            error = abs(estimator.pitch - truth)
            figures['estimate'] = error if math.isnan(figures['estimate']) else max(
                figures['estimate'], error)

    def observe_step(state):
        sim = state.robots[0].sim
        figures['fallen'] = figures['fallen'] or bool(sim.fallen)
        if sim.fallen:
            return
        lean = measured_pitch(sim.state.pitch, sim.state.yaw, ground=ground)
        figures['lean'] = max(figures['lean'], abs(lean))
        applied = max(abs(sim.applied[0]), abs(sim.applied[1]))
        figures['torque'] = max(figures['torque'], applied)
        figures['clipped'] += applied >= control.max_wheel_torque - 1e-9
        figures['envelope'] += bool(sim.saturated[0] or sim.saturated[1])
        figures['steps'] += 1
        figures['speeds'].append(sim.state.velocity)

    _run_nodes(engine, configs, steps, (), observe=observe, observe_step=observe_step)
    last = np.abs(figures.pop('speeds')[-int(round(1.0 / period)):])
    total = robot.body_mass + 2.0 * robot.wheel_mass
    ratio = total * robot.wheel_radius * math.sin(slope) / (
        robot.body_mass * robot.pendulum_length)
    figures.update(
        slope=slope, held=not figures['fallen'] and bool(np.all(last < 0.01)),
        static_lean=math.asin(ratio) if ratio <= 1.0 else float('nan'),
        fall_angle=control.fall_angle, clip=control.max_wheel_torque,
        holding_torque=0.5 * total * robot.gravity * robot.wheel_radius * math.sin(slope))
    return figures


def table(rows):
    """Return the figures of every slope as lines of text."""
    lines = ['slope  held  peak lean  static lean  peak torque  holding  at clip  envelope  '
             'estimate',
             '(rad)        (rad)      (rad)        (N m/wheel)  (N m)    (%)      (%)       '
             'error (rad)']
    for r in rows:
        share = 100.0 / max(r['steps'], 1)
        lines.append(f'{r["slope"]:5.3f}  {"yes" if r["held"] else "no ":4s}  '
                     f'{r["lean"]:9.3f}  {r["static_lean"]:11.3f}  {r["torque"]:11.1f}  '
                     f'{r["holding_torque"]:7.1f}  {share * r["clipped"]:7.1f}  '
                     f'{share * r["envelope"]:8.1f}  ' + (
                         '        -' if math.isnan(r['estimate']) else f'{r["estimate"]:9.3f}'))
    return '\n'.join(lines)


def summary(rows, sensors='realistic') -> str:
    """Return the steepest slope held and the first that is not, with what ended it."""
    held = [r for r in rows if r['held']]
    failed = [r for r in rows if not r['held'] and (not held or r['slope'] > held[-1]['slope'])]
    steepest = held[-1]['slope'] if held else float('nan')
    if not failed:
        return (f'steepest slope held, {sensors} sensors: {steepest:g} rad '
                '(the whole grid)')
    first = failed[0]
    why = []
    if first['clipped']:
        why.append(f'the wheels at max_wheel_torque {first["clip"]:g} N m for '
                   f'{100.0 * first["clipped"] / max(first["steps"], 1):.0f} % of the run')
    else:
        why.append(f'the torque below the clip (at most {first["torque"]:.1f} of '
                   f'{first["clip"]:g} N m a wheel)')
    if first['envelope']:
        why.append('the motors at their envelope')
    if first['lean'] >= first['fall_angle']:
        why.append(f'the lean past fall_angle {first["fall_angle"]:g} rad (the static lean '
                   f'{first["static_lean"]:.2f} rad)')
    return (f'steepest slope held, {sensors} sensors: {steepest:g} rad; falls from '
            f'{first["slope"]:g} rad: ' + ('; '.join(why) if why else 'other'))


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    parser.add_argument('--slopes', type=float, nargs=3, default=(0.05, 0.45, 0.025),
                        metavar=('FROM', 'TO', 'STEP'), help='grid of slopes (rad), TO included')
    parser.add_argument('--duration', type=float, default=10.0, help='seconds per run')
    parser.add_argument('--sensors', choices=sorted(SENSORS), default='realistic',
                        help="realistic: config/realistic.yaml's sensors, estimator and "
                        'motors (default); exact: without it')
    options = parser.parse_args(argv)
    start, stop, step = options.slopes
    if not (0.0 < start <= stop < 0.5 * math.pi and step > 0.0 and options.duration > 1.0):
        parser.error('need 0 < FROM <= TO < pi/2, STEP > 0 and --duration > 1 s')
    rows = []
    for slope in np.arange(start, stop + 0.5 * step, step):
        rows.append(run(round(float(slope), 6), options.duration, SENSORS[options.sensors]))
        print(table(rows).splitlines()[-1], file=sys.stderr, flush=True)
    print(table(rows))
    print(summary(rows, options.sensors))
    return 0


if __name__ == '__main__':
    sys.exit(main())
