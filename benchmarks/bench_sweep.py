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
Benchmark of the vectorised integrator and closed loop (`twbmr_ros.core.loops.batch`).

Run as ``python3 benchmarks/bench_sweep.py [--robots N]`` from the package root (about
20 s).  It prints, side by side,

* the robot-steps per second of the RK4 integrator `rk4_step` on arrays for N robots
  (default 10,000; the integration of the batch's physics step) and of the single-robot
  `Dynamics.step`, and their ratio;
* the same for the closed loop: `batch.simulate_batch` (physics, 200 Hz controller, delay,
  clipping) against `scenario.simulate`, the single-robot loop of the nodes' code;
* the largest difference between the vectorised and the single-robot results (100 robots
  with random parameters, states and torques over 1000 steps; 4 closed-loop runs of the
  four model variants), which must be <= 1e-12.

Exits 1 if the agreement fails or the vectorised integrator is below 1,000,000 robot-steps/s.
"""

import argparse
import math
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from twbmr_ros.core.loops import batch  # noqa: E402
from twbmr_ros.core.loops.scenario import Manoeuvre, simulate  # noqa: E402
from twbmr_ros.core.physics.model import Dynamics, MODEL_VARIANTS, rk4_step, State  # noqa: E402
from twbmr_ros.core.physics.robot_params import RobotParams  # noqa: E402
from twbmr_ros.core.xp import ARRAY  # noqa: E402

DT = 1e-3
TARGET = 1_000_000
TOLERANCE = 1e-12


def random_robots(count, seed=1):
    """Return ``count`` valid robots with random masses, lengths and inertias."""
    rng = np.random.default_rng(seed)
    robots = []
    while len(robots) < count:
        i1, i3 = rng.uniform(0.3, 3.0, 2)
        i2 = rng.uniform(abs(i1 - i3) + 0.05, i1 + i3)
        robots.append(RobotParams(body_mass=rng.uniform(20, 60),
                                  pendulum_length=rng.uniform(0.08, 0.3),
                                  body_inertia=(i1, i2, i3)))
    return robots


def single_rate(seconds):
    """Return the steps per second of `Dynamics.step` on one robot."""
    dynamics = Dynamics(RobotParams())
    state, steps = State(pitch=0.05, velocity=0.3, yaw_rate=0.5), 0
    start = time.perf_counter()
    while time.perf_counter() - start < seconds:
        for _ in range(1000):
            state = dynamics.step(state, (0.5, 0.4), DT)
        steps += 1000
    return steps / (time.perf_counter() - start)


def batch_step(co, states, torques, dt):
    """Return N robots after one RK4 step as the batch's physics step integrates them."""
    return ARRAY.pack(rk4_step(co, states, torques[0], torques[1], dt, ARRAY.sin, ARRAY.cos),
                      states)


def batch_rate(count, seconds):
    """Return the robot-steps per second of `batch_step` on ``count`` robots."""
    co = batch.batch_coefficients([RobotParams()] * count)
    states = np.zeros((8, count))
    states[3], states[5], states[7] = 0.05, 0.3, 0.5
    torques = np.tile([[0.5], [0.4]], (1, count))
    batch_step(co, states, torques, DT)
    steps = 0
    start = time.perf_counter()
    while time.perf_counter() - start < seconds:
        for _ in range(10):
            states = batch_step(co, states, torques, DT)
        steps += 10
    return steps * count / (time.perf_counter() - start)


def closed_loop_rates(count, duration):
    """Return robot-steps per second of the vectorised and the single closed loop."""
    robots = [RobotParams()] * count
    manoeuvre = Manoeuvre(duration=duration, commands=((0.0, 0.0, math.pi),),
                          disturbance_time=0.5 * duration, disturbance_torques=(10.0, 10.0))
    gains = batch.design_gains(robots)
    start = time.perf_counter()
    batch.simulate_batch(robots, manoeuvre, gains=gains, record=(),
                         window=(0.5 * duration, duration))
    vectorised = count * round(duration / DT) / (time.perf_counter() - start)
    single_gains = batch.design_each(robots[:1])[0][0]
    longer = manoeuvre.replace(duration=4.0 * duration, disturbance_time=2.0 * duration)
    start = time.perf_counter()
    simulate(robots[0], longer, gains=single_gains)
    single = round(longer.duration / DT) / (time.perf_counter() - start)
    return vectorised, single


def agreement():
    """Return the largest |vectorised - single| of the dynamics and of the closed loop."""
    rng = np.random.default_rng(2)
    robots = random_robots(100)
    variants = [MODEL_VARIANTS[i % len(MODEL_VARIANTS)] for i in range(len(robots))]
    co = batch.batch_coefficients(robots, variants)
    singles = [Dynamics(p, v) for p, v in zip(robots, variants)]
    states = [State(pitch=rng.uniform(-0.3, 0.3), yaw=rng.uniform(-3, 3),
                    velocity=rng.uniform(-2, 2), pitch_rate=rng.uniform(-1, 1),
                    yaw_rate=rng.uniform(-4, 4)) for _ in robots]
    torques = rng.uniform(-5, 5, (2, len(robots)))
    stacked = batch.stack_states(states)
    worst_dynamics = 0.0
    for _ in range(1000):
        stacked = batch_step(co, stacked, torques, DT)
        states = [d.step(s, tuple(torques[:, i]), DT) for i, (d, s) in
                  enumerate(zip(singles, states))]
        worst_dynamics = max(worst_dynamics,
                             float(np.max(np.abs(stacked - batch.stack_states(states)))))
    manoeuvre = Manoeuvre(duration=3.0, commands=((0.0, 1.0, 0.5), (1.5, 0.0, math.pi)),
                          disturbance_time=2.0, disturbance_torques=(10.0, 10.0))
    loop_robots = robots[:4]
    result = batch.simulate_batch(loop_robots, manoeuvre, list(MODEL_VARIANTS),
                                  record=batch.STATE_ROWS, record_every=1)
    worst_loop = 0.0
    for i, (robot, variant) in enumerate(zip(loop_robots, MODEL_VARIANTS)):
        trace = simulate(robot, manoeuvre, variant)
        for j, name in enumerate(batch.STATE_ROWS):
            worst_loop = max(worst_loop, float(np.max(np.abs(
                trace.states[:, j] - result.records[name][:, i]))))
    return worst_dynamics, worst_loop


def main():
    """Print the rates and the agreement; exit 1 if a requirement fails."""
    parser = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    parser.add_argument('--robots', type=int, default=10_000)
    parser.add_argument('--seconds', type=float, default=2.0,
                        help='wall time per integrator measurement')
    options = parser.parse_args()
    single = single_rate(options.seconds)
    vectorised = batch_rate(options.robots, options.seconds)
    print(f'RK4 step, 1 robot (Dynamics.step):      {single:12,.0f} robot-steps/s')
    print(f'RK4 step, {options.robots:,} robots (rk4_step): {vectorised:12,.0f} '
          f'robot-steps/s  (x{vectorised / single:.1f})')
    loop_vectorised, loop_single = closed_loop_rates(options.robots, 1.0)
    print(f'closed loop, 1 robot (scenario.simulate): {loop_single:12,.0f} robot-steps/s')
    print(f'closed loop, {options.robots:,} robots (simulate_batch): {loop_vectorised:12,.0f} '
          f'robot-steps/s  (x{loop_vectorised / loop_single:.1f})')
    worst_dynamics, worst_loop = agreement()
    print(f'largest |batch - single|: dynamics {worst_dynamics:.3g}, closed loop '
          f'{worst_loop:.3g} (tolerance {TOLERANCE:g})')
    ok = worst_dynamics <= TOLERANCE and worst_loop <= TOLERANCE and vectorised >= TARGET
    print('OK' if ok else 'FAILED')
    return 0 if ok else 1


if __name__ == '__main__':
    sys.exit(main())
