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
Benchmark of the pure dynamics core: speed, energy drift and accuracy of the RK4 step.

Run as ``python3 benchmarks/bench_integrator.py`` from the package root (takes a few seconds).
It prints

* the physics steps per second of `Dynamics.step` on one robot (about 2 s of stepping),
* the relative drift of the total energy over 10 s at dt = 1 ms with no damping and no
  torque, from a fast-spinning, pitching, rolling state that stays upright,
* the largest state error of dt = 1 ms (the default physics_rate of 1000 Hz) against
  dt = 1/16 ms over the first second.
"""

import math
import os
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from twbmr_ros.core.physics.energy import total_energy  # noqa: E402
from twbmr_ros.core.physics.model import Dynamics, State  # noqa: E402
from twbmr_ros.core.physics.robot_params import RobotParams  # noqa: E402

DT = 1e-3


def steps_per_second(dyn, duration=2.0):
    """Step one robot for about ``duration`` seconds of wall time; return steps per second."""
    state = State(pitch=0.05, velocity=0.3, yaw_rate=0.5)
    torques = (0.5, 0.4)
    steps = 0
    start = time.perf_counter()
    elapsed = 0.0
    while elapsed < duration:
        for _ in range(1000):
            state = dyn.step(state, torques, DT)
        steps += 1000
        elapsed = time.perf_counter() - start
        if abs(state.pitch) > 1.0:                 # keep the numbers ordinary
            state = State(pitch=0.05, velocity=0.3, yaw_rate=0.5)
    return steps / elapsed


def energy_drift(params, seconds=10.0):
    """Return (max |E(t) - E(0)| / |E(0)|, max |pitch|) over ``seconds`` without damping."""
    params = params.replace(axle_damping=0.0)
    dyn = Dynamics(params)
    state = State(pitch=0.3, yaw=0.2, velocity=0.8, pitch_rate=-0.5, yaw_rate=15.0)
    e0 = total_energy(params, state)
    worst = max_pitch = 0.0
    for _ in range(round(seconds / DT)):
        state = dyn.step(state, (0.0, 0.0), DT)
        worst = max(worst, abs(total_energy(params, state) - e0))
        max_pitch = max(max_pitch, abs(state.pitch))
    return worst / abs(e0), max_pitch


def fidelity(dyn, seconds=1.0, refine=16):
    """Return the largest |state(dt) - state(dt / refine)| over ``seconds``, per field."""
    coarse = fine = State(pitch=0.1, velocity=0.5, yaw_rate=1.0)
    torques = (2.5, 1.5)
    worst = [0.0] * len(State._fields)
    for _ in range(round(seconds / DT)):
        coarse = dyn.step(coarse, torques, DT)
        fine = dyn.integrate(fine, torques, DT / refine, refine)
        worst = [max(w, abs(a - b)) for w, a, b in zip(worst, coarse, fine)]
    return worst


def main():
    """Run the three measurements and print them."""
    params = RobotParams()
    dyn = Dynamics(params)
    print('twbmr_ros integrator benchmark (default robot, RK4)')
    rate = steps_per_second(dyn)
    print(f'  Dynamics.step speed                   : {rate:10,.0f} steps/s '
          f'({rate * DT:,.0f}x real time at physics_rate 1000 Hz)')
    drift, max_pitch = energy_drift(params)
    print(f'  energy drift, 10 s at dt = 1 ms       : {drift:10.3e} relative '
          f'(c_alpha = 0, zero torque, max |pitch| {max_pitch:.2f} rad)')
    worst = fidelity(dyn)
    field = max(range(len(worst)), key=worst.__getitem__)
    print(f'  max state error, 1 s, 1 ms vs 1/16 ms : {max(worst):10.3e} '
          f'(largest in {State._fields[field]}; m, rad, m/s, rad/s)')
    if not (math.isfinite(rate) and drift < 1e-9 and max(worst) < 1e-6):
        print('  WARNING: a figure is outside its expected range', file=sys.stderr)
        return 1
    return 0


if __name__ == '__main__':
    sys.exit(main())
