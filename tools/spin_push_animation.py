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
An animated GIF of a spin with a push, drawn by twbmr_ros.core.render from a run.

The manoeuvre of the paper's Fig. 4 (`twbmr_ros.core.simulator.scenario.spin_impulse`: a
spin on the spot at 180 deg/s) with a stronger push (30 N m on both wheels for 0.1 s at 40 %
of the run), the reference closed loop of one robot with the default parameters
(`twbmr_ros.core.simulator.scenario.simulate`); each frame shows the robot from the
camera that follows it (left) and from its right side (right, where the pitch shows), with
the simulation time.  Prints the peak pitch after the push; deterministic, under a minute.
"""

import argparse
import os
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)

import numpy as np  # noqa: E402
from PIL import Image, ImageDraw  # noqa: E402

from twbmr_ros.core.physics.model import State  # noqa: E402
from twbmr_ros.core.physics.robot import RobotParams  # noqa: E402
from twbmr_ros.core.render import frame_config, Renderer, tile  # noqa: E402
from twbmr_ros.core.simulator.scenario import simulate, spin_impulse  # noqa: E402


PUSH_DURATION = 0.1
"""Length of the push (s)."""


def run(duration: float, fps: float, push: float):
    """Return the robot, the times (s) and states of the frames of the manoeuvre."""
    robot = RobotParams()
    manoeuvre = spin_impulse(duration=duration, impulse_time=0.4 * duration, torque=push,
                             impulse_duration=PUSH_DURATION)
    trace = simulate(robot, manoeuvre)
    every = max(1, int(round(1.0 / (fps * (trace.t[1] - trace.t[0])))))
    frames = [(t, State(*row)) for t, row in zip(trace.t[::every], trace.states[::every])]
    return robot, frames, every * float(trace.t[1] - trace.t[0]), manoeuvre


def main(argv=None) -> int:
    """Write the GIF; return the exit status."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--output', default='doc/figures/spin_push.gif', help='GIF to write')
    parser.add_argument('--duration', type=float, default=6.0, help='simulated s')
    parser.add_argument('--fps', type=float, default=20.0, help='frames per simulated s')
    parser.add_argument('--push', type=float, default=30.0,
                        help='the push: torque on each wheel (N m) for PUSH_DURATION')
    parser.add_argument('--width', type=int, default=480, help='pixels (two views)')
    parser.add_argument('--height', type=int, default=180, help='pixels')
    args = parser.parse_args(argv)
    robot, samples, interval, manoeuvre = run(args.duration, args.fps, args.push)
    half = args.width // 2
    views = [Renderer(frame_config(half, args.height, camera))
             for camera in ('follow', 'side')]
    images = []
    for t, state in samples:
        frame = tile([view.render(robot, state) for view in views], args.height, args.width)
        image = Image.fromarray(frame)
        pushed = manoeuvre.disturbance_time <= t < (manoeuvre.disturbance_time
                                                    + manoeuvre.disturbance_duration + 0.2)
        ImageDraw.Draw(image).text((6, 4), f't = {t:4.2f} s' + ('   push' if pushed else ''),
                                   fill=(20, 20, 20))
        # One palette for every frame (the first's), so that what stays still stays the same.
        images.append(image.quantize(colors=32) if not images
                      else image.quantize(palette=images[0], dither=Image.Dither.NONE))
    os.makedirs(os.path.dirname(os.path.abspath(args.output)), exist_ok=True)
    images[0].save(args.output, save_all=True, append_images=images[1:],
                   duration=int(round(1000.0 * interval)), loop=0, optimize=True)
    after = [abs(state.pitch) for t, state in samples if t >= manoeuvre.disturbance_time]
    print(f'wrote {args.output}: {len(images)} frames of {args.width} x {args.height}, '
          f'{interval * 1000.0:.0f} ms each; peak |pitch| after the push '
          f'{np.max(after):.3f} rad')
    return 0


if __name__ == '__main__':
    sys.exit(main())
