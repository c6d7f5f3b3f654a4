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
The in-process benchmark figures of two checkouts, side by side, best of several runs.

``python3 tools/compare_checkouts.py BEFORE AFTER [--rounds N]`` measures, for each checkout
in a process of its own (importing that checkout's package), alternately, ``N`` rounds:

* ``Dynamics.step`` (steps/s) and one physics step of the simulator (us);
* the control law per sample (us), that of benchmarks/bench_control.py (``control_step``,
  from the cleanup on ``law`` itself, what the supervisor calls); and from the redesign on
  the supervisor around it (``add_command`` + ``supervise``, what the in-process
  closed loop calls per sample: before the redesign that work was done in the node and the
  scenario, and has no figure of its own);
* ``scenario.simulate`` of one robot, the spin with a wheel impulse of
  benchmarks/bench_sweep.py (steps/s), and ``simulate_batch`` of 2,000 robots
  (robot-steps/s);
* ``measurement_from_imu`` (us) and ``design_lqr`` (ms).

Every figure is the best of its runs in every round (on a noisy machine the best is what the
code costs; the mean measures the machine as well), and the table gives AFTER / BEFORE as a
speed ratio (above 1: AFTER is faster).  The controller runs with the law of 82264a8
(``max_jerk`` 0, ``max_yaw_jerk`` 0, no acceleration feedforward) in every checkout, so that
the same work is compared; the S-curve and the feedforward of later checkouts cost more by
design.
"""

import argparse
import importlib
import json
import math
import os
import subprocess
import sys
import time
import timeit

LEGACY_LAW = {'max_jerk': 0.0, 'max_yaw_jerk': 0.0, 'acceleration_feedforward': False}
"""The settings that make a later law compute what the law of 82264a8 computed."""

FIGURES = (
    ('dynamics_step', 'Dynamics.step', 'steps/s', True),
    ('physics_step', 'physics step of the simulator', 'us', False),
    ('control_step', 'control law per sample', 'us', False),
    ('supervised_sample', 'add_command + supervise per sample', 'us', False),
    ('closed_loop_1', 'closed loop, 1 robot (scenario.simulate)', 'steps/s', True),
    ('closed_loop_2000', 'closed loop, 2,000 robots (simulate_batch)', 'robot-steps/s', True),
    ('imu_inversion', 'measurement_from_imu', 'us', False),
    ('design_lqr', 'design_lqr', 'ms', False),
)
"""``(key, what, unit, higher is better)`` of every figure."""


def _module(root, *names):
    """Import the first of the module ``names`` the checkout at ``root`` has (renamed since)."""
    for name in names:
        if os.path.exists(os.path.join(root, *name.split('.')) + '.py'):
            return importlib.import_module(name)
    raise ImportError(f'{root} has none of the modules {", ".join(names)}')


def _modules(root):
    """Return the functions the figures need, from the layout of the checkout at ``root``."""
    sys.path.insert(0, root)
    if os.path.exists(os.path.join(root, 'twbmr_ros', 'core', 'control.py')):
        from twbmr_ros.core import batch
        from twbmr_ros.core.control import control_step, ControllerConfig, ControllerState, \
            design_lqr, measurement_from_imu
        from twbmr_ros.core.model import Dynamics, State
        from twbmr_ros.core.params import RobotParams
        from twbmr_ros.core.scenario import Manoeuvre, simulate
        from twbmr_ros.core.sensors import body_orientation, body_rates
        from twbmr_ros.core.simulation import advance, SimulationState, SimulatorConfig, \
            TimedInput
        config = ControllerConfig()
        gains = design_lqr(RobotParams(), config)
        dynamics, sim_config = Dynamics(RobotParams()), SimulatorConfig()

        def physics(sim, command):
            return advance(dynamics, sim_config, sim, command)

        supervisor = None
    else:
        from twbmr_ros.core.control.config import ControllerConfig
        from twbmr_ros.core.control.lqr import design_lqr
        from twbmr_ros.core.control.supervisor import add_command, initial_state, supervise
        from twbmr_ros.core.loops import batch
        from twbmr_ros.core.loops.scenario import Manoeuvre, simulate
        from twbmr_ros.core.physics.model import Dynamics, State
        RobotParams = _module(root, 'twbmr_ros.core.physics.robot_params',
                              'twbmr_ros.core.physics.params').RobotParams
        sensors = _module(root, 'twbmr_ros.core.physics.ideal_sensors',
                          'twbmr_ros.core.physics.sensors')
        body_orientation, body_rates = sensors.body_orientation, sensors.body_rates
        measurement_from_imu = sensors.measurement_from_imu
        from twbmr_ros.core.physics.simulation import physics_step, SimulationState, \
            SimulatorConfig, TimedInput
        config = ControllerConfig(**LEGACY_LAW)
        gains = design_lqr(RobotParams(), config)
        dynamics = Dynamics(RobotParams())
        limits = SimulatorConfig().step_limits

        def physics(sim, command):
            return physics_step(dynamics.co, limits, sim, command)

        from twbmr_ros.core.control import law as law_module
        from twbmr_ros.core.control.law import ControllerState
        # The checked single-robot entry point until the cleanup, then the law it called.
        control_step = getattr(law_module, 'control_step', law_module.law)

        def supervisor():
            memory = {'state': initial_state(), 'stamp': 0}

            def sample():
                memory['stamp'] += 5_000_000
                with_command = add_command(memory['state'], memory['stamp'], 0.5, 0.3)
                memory['state'] = supervise(gains, config, with_command, memory['stamp'],
                                            (0.01, 0.2, 0.0, 0.1))[0]
            return sample
    return {'batch': batch, 'config': config, 'gains': gains, 'design_lqr': design_lqr,
            'measurement_from_imu': measurement_from_imu, 'Dynamics': Dynamics,
            'State': State, 'RobotParams': RobotParams, 'Manoeuvre': Manoeuvre,
            'simulate': simulate, 'body_orientation': body_orientation,
            'body_rates': body_rates, 'SimulationState': SimulationState,
            'TimedInput': TimedInput, 'physics': physics, 'supervisor': supervisor,
            'control_step': control_step, 'ControllerState': ControllerState}


def _best_time(function, number, repeat):
    """Return the best wall time (s) of one call of ``function`` over ``repeat`` batches."""
    return min(timeit.repeat(function, number=number, repeat=repeat)) / number


def measure(root, repeat=5):
    """Return every figure of the checkout at ``root`` (a dict keyed as `FIGURES`)."""
    m = _modules(root)
    params, state_type = m['RobotParams'](), m['State']
    dynamics = m['Dynamics'](params)
    moving = state_type(pitch=0.05, velocity=0.3, yaw_rate=0.5)
    figures = {'dynamics_step': 1.0 / _best_time(
        lambda: dynamics.step(moving, (0.5, 0.4), 1e-3), 20000, repeat)}
    sim = m['SimulationState'](step=0, state=state_type(pitch=0.01, velocity=0.2))
    command = m['TimedInput']((0.5, 0.4), 0)
    figures['physics_step'] = 1e6 * _best_time(lambda: m['physics'](sim, command), 20000,
                                               repeat)
    memory = m['ControllerState']()
    figures['control_step'] = 1e6 * _best_time(
        lambda: m['control_step'](m['gains'], m['config'], memory, (0.01, 0.2, 0.0, 0.1),
                                  (0.5, 0.3), 0.005), 20000, repeat)
    if m['supervisor'] is not None:
        figures['supervised_sample'] = 1e6 * _best_time(m['supervisor'](), 20000, repeat)
    manoeuvre = m['Manoeuvre'](duration=8.0, commands=((0.0, 0.0, math.pi),),
                               disturbance_time=4.0, disturbance_torques=(10.0, 10.0))
    config, gains = m['config'], m['gains']
    figures['closed_loop_1'] = 8000 / _best_time(
        lambda: m['simulate'](params, manoeuvre, config=config, gains=gains), 1, 3 * repeat)
    robots = [params] * 2000
    short = m['Manoeuvre'](duration=1.0, commands=((0.0, 0.0, math.pi),),
                           disturbance_time=0.5, disturbance_torques=(10.0, 10.0))
    batch_gains = m['batch'].design_gains(robots, config)
    figures['closed_loop_2000'] = 2000 * 1000 / _best_time(
        lambda: m['batch'].simulate_batch(robots, short, config=config, gains=batch_gains,
                                          record=(), window=(0.5, 1.0)), 1, repeat)
    leaning = state_type(pitch=0.1, yaw=0.4, pitch_rate=0.3, yaw_rate=0.5)
    quaternion, rates = m['body_orientation'](leaning), m['body_rates'](leaning)
    figures['imu_inversion'] = 1e6 * _best_time(
        lambda: m['measurement_from_imu'](quaternion, rates), 20000, repeat)
    figures['design_lqr'] = 1e3 * _best_time(lambda: m['design_lqr'](params, config), 20,
                                             repeat)
    return figures


def main(argv=None):
    """Measure two checkouts alternately and print the table."""
    parser = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    parser.add_argument('before', help='checkout to compare against (for example 82264a8)')
    parser.add_argument('after', help='checkout to compare')
    parser.add_argument('--rounds', type=int, default=3, help='rounds of both (default 3)')
    parser.add_argument('--measure', action='store_true', help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.measure:        # a child: one checkout, one round
        print(json.dumps(measure(os.path.abspath(args.before))))
        return 0
    roots = [os.path.abspath(args.before), os.path.abspath(args.after)]
    best = [{}, {}]
    start = time.perf_counter()
    for round_number in range(args.rounds):
        for index, root in enumerate(roots):
            measured = json.loads(subprocess.run(
                [sys.executable, os.path.abspath(__file__), root, root, '--measure'],
                check=True, capture_output=True, text=True, cwd=root).stdout)
            for key, what, unit, higher in FIGURES:
                value = measured.get(key)
                if value is None:
                    continue
                better = max if higher else min
                best[index][key] = better(best[index].get(key, value), value)
            print(f'round {round_number + 1}/{args.rounds}: {root} measured', flush=True)
    print(f'\nbest of {args.rounds} rounds, {time.perf_counter() - start:.0f} s; '
          f'before {roots[0]}, after {roots[1]}; speed ratio after / before')
    print(f'{"figure":45} {"before":>12} {"after":>12} {"unit":14} {"ratio":>6}')
    for key, what, unit, higher in FIGURES:
        before, after = best[0].get(key), best[1].get(key)
        if before is None or after is None:
            shown = [f'{value:12,.2f}' if value is not None else f'{"-":>12}'
                     for value in (before, after)]
            print(f'{what:45} {shown[0]} {shown[1]} {unit:14} {"-":>6}')
            continue
        ratio = after / before if higher else before / after
        print(f'{what:45} {before:12,.2f} {after:12,.2f} {unit:14} {ratio:6.3f}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
