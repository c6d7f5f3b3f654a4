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
Benchmark of the control core: design time and per-sample cost of the controller.

Run as ``python3 benchmarks/bench_control.py`` from the package root (takes about a second).
It prints

* the time of `design_lqr` for the default robot and configuration (linearisation, ZOH,
  Riccati), mean and worst over 50 designs,
* the wall time of one call of the control law (`twbmr_ros.core.control.law.law`, what the
  supervisor runs at every sample), mean and 99th percentile over 10000 calls on
  measurements along a closed-loop run (so the saturation and anti-windup branches are
  taken as they would be), in microseconds,
* the same for `measurement_from_imu`.
"""

import os
import statistics
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from twbmr_ros.apps.bench_report import percentile  # noqa: E402
from twbmr_ros.core.control.config import ControllerConfig  # noqa: E402
from twbmr_ros.core.control.law import ControllerState, law  # noqa: E402
from twbmr_ros.core.control.lqr import design_lqr  # noqa: E402
from twbmr_ros.core.physics.ideal_sensors import (  # noqa: E402
    body_orientation, body_rates, measurement_from_imu)
from twbmr_ros.core.physics.model import Dynamics, State  # noqa: E402
from twbmr_ros.core.physics.robot_params import RobotParams  # noqa: E402

CALLS = 10000
DESIGNS = 50


def design_times(params, config):
    """Return the wall times (s) of ``DESIGNS`` calls of `design_lqr`."""
    times = []
    for _ in range(DESIGNS):
        start = time.perf_counter()
        design_lqr(params, config)
        times.append(time.perf_counter() - start)
    return times


def closed_loop_samples(params, config, gains):
    """Return ``CALLS`` (state, target) pairs from a closed loop with changing commands."""
    dynamics = Dynamics(params)
    state, ctrl_state = State(), ControllerState()
    steps = int(round(config.period / 0.001))
    samples = []
    for k in range(CALLS):
        t = k * config.period
        target = (1.5 if (t % 8.0) < 4.0 else -0.5, 2.0 if (t % 6.0) < 3.0 else 0.0)
        measurement = (state.pitch, state.velocity, state.pitch_rate, state.yaw_rate)
        samples.append((state, measurement, target))
        ctrl_state, torques, _ = law(gains, config, ctrl_state, measurement, target,
                                     config.period)
        state = dynamics.integrate(state, torques, 0.001, steps)
    return samples


def step_times(gains, config, samples):
    """Return the wall time (s) of each `law` call over ``samples``."""
    ctrl_state = ControllerState()
    times = []
    clock = time.perf_counter
    for _, measurement, target in samples:
        start = clock()
        ctrl_state, _, _ = law(gains, config, ctrl_state, measurement, target, config.period)
        times.append(clock() - start)
    return times


def imu_times(samples):
    """Return the wall time (s) of each `measurement_from_imu` call over ``samples``."""
    inputs = [(body_orientation(state), body_rates(state)) for state, _, _ in samples]
    times = []
    clock = time.perf_counter
    for quaternion, rates in inputs:
        start = clock()
        measurement_from_imu(quaternion, rates)
        times.append(clock() - start)
    return times


def main():
    """Run the measurements and print them."""
    params, config = RobotParams(), ControllerConfig()
    print('twbmr_ros control benchmark (default robot and ControllerConfig)')
    designs = design_times(params, config)
    print(f'  design_lqr                 : mean {1e3 * statistics.mean(designs):7.2f} ms, '
          f'worst {1e3 * max(designs):7.2f} ms over {DESIGNS} designs')
    gains = design_lqr(params, config)
    samples = closed_loop_samples(params, config, gains)
    steps = step_times(gains, config, samples)
    print(f'  law per sample             : mean {1e6 * statistics.mean(steps):7.2f} us, '
          f'p99 {1e6 * percentile(steps, 0.99):7.2f} us over {CALLS} calls '
          f'(budget {1e6 * config.period:.0f} us)')
    imu = imu_times(samples)
    print(f'  measurement_from_imu       : mean {1e6 * statistics.mean(imu):7.2f} us, '
          f'p99 {1e6 * percentile(imu, 0.99):7.2f} us over {CALLS} calls')
    if percentile(steps, 0.99) > 0.1 * config.period:
        print('  WARNING: the law takes more than 10 % of the control period',
              file=sys.stderr)
        return 1
    return 0


if __name__ == '__main__':
    sys.exit(main())
