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
The demo drive on a slippery ground: the lowest friction at which it completes upright.

`drive_on` runs a drive script (config/demo_drive.yaml by default) through the two nodes'
own loop in one process (`twbmr_ros.core.simulator.closed_loop._run_nodes`, lockstep), with
the nodes' parameter files (config/realistic.yaml by default: the estimator on the gyro, the
accelerometer and the encoders, which count the wheels and not the ground, so that slip
fools it) and ``terrain.friction`` = mu, the controller with or without
``traction_control``.  `friction_grid` runs it over a grid of mu; `lowest_upright` reads the
lowest mu of the grid from which on every run completes upright.  ``tools/traction_friction.py``
(a step of ``make docs-figures``) prints the table.
"""

from concurrent.futures import ProcessPoolExecutor
from typing import NamedTuple, Sequence, Tuple

from ..core.config_files import config_path, node_configs
from ..core.drive_script import load_script, stamped_script
from ..core.simulator.closed_loop import _run_nodes

__all__ = ['drive_on', 'DriveRun', 'friction_grid', 'lowest_upright']

COMMAND_PERIOD_NS = 100_000_000
"""The drive script's cmd_vel period (10 Hz), stamped and sent ahead."""
TAIL = 1.0
"""s run after the script's end (the robot stops)."""


class DriveRun(NamedTuple):
    """The outcome of one drive on one ground."""

    friction: float
    """mu of the ground."""
    traction_control: bool
    """Whether the controller's traction control was on."""
    upright: bool
    """The drive completed and the robot never fell (true pitch within fall_angle, no fall
    latched by the controller)."""
    worst_pitch: float
    """Largest true |pitch| (rad)."""
    slip_samples: int
    """Controller samples at which a wheel truly slipped."""
    slips: int
    """Wheel slips begun (the simulator's count)."""
    detected: int
    """Controller samples at which traction control found a wheel slipping (0 when off)."""


def drive_on(friction: float, traction_control: bool,
             files: Sequence[str] = ('realistic.yaml',), script: str = '',
             duration: float = 0.0) -> DriveRun:
    """
    Run a drive script on a ground of friction ``friction``; return how it went.

    Parameters
    ----------
    friction : float
        ``terrain.friction`` (mu, > 0).
    traction_control : bool
        The controller's ``traction_control``.
    files : sequence of str
        Parameter files given to both nodes after their own (names in config/ or paths).
    script : str
        The drive script (default: config/demo_drive.yaml).
    duration : float
        s to run (0: the script and `TAIL`).

    Returns
    -------
    DriveRun

    """
    steps = load_script(script or config_path('demo_drive.yaml'))
    commands = [(stamp, v, w) for stamp, _, v, w in
                stamped_script(steps, 0, COMMAND_PERIOD_NS)]
    engine, controllers = node_configs(
        files, simulator={'lockstep': True, 'terrain.friction': float(friction)},
        controller={'cmd_vel_stamped': True, 'traction_control': bool(traction_control)})
    fall_angle = controllers[0].control.fall_angle
    seen = {'pitch': 0.0, 'slipping': 0, 'detected': 0}

    def observe(step):
        sim = step.engine.robots[0].sim
        seen['pitch'] = max(seen['pitch'], abs(sim.state.pitch))
        seen['slipping'] += sim.wheels is not None and any(sim.wheels.modes)
        traction = step.controllers[0].traction
        seen['detected'] += traction is not None and bool(traction.slipping)

    seconds = duration or sum(step[0] for step in steps) + TAIL
    steps_to_run = int(round(seconds / engine.config.physics_period))
    state, ends = _run_nodes(engine, controllers, steps_to_run, commands, observe=observe)
    upright = seen['pitch'] <= fall_angle and not ends[0].supervisor.fallen
    return DriveRun(float(friction), bool(traction_control), bool(upright), seen['pitch'],
                    seen['slipping'], state.robots[0].slip[0], seen['detected'])


def _run(arguments) -> DriveRun:
    return drive_on(*arguments)


def friction_grid(frictions: Sequence[float], files: Sequence[str] = ('realistic.yaml',),
                  workers: int = 1) -> Tuple[DriveRun, ...]:
    """
    Return `drive_on` at every mu of ``frictions``, traction control off and on.

    ``workers`` > 1 runs them in that many processes (the same results: each run is
    deterministic); ordered by mu, off before on.
    """
    jobs = [(mu, on, tuple(files)) for mu in frictions for on in (False, True)]
    if workers <= 1:
        return tuple(map(_run, jobs))
    with ProcessPoolExecutor(workers) as pool:
        return tuple(pool.map(_run, jobs))


def lowest_upright(runs: Sequence[DriveRun], traction_control: bool):
    """
    Return the lowest mu of the grid from which on every run completes upright (or None).

    On a grid of rising mu: the runs above it all complete; below it at least the next one
    falls (a fall above a completed run is possible, slip being a chaotic business, so the
    grid is read from the top).
    """
    mine = sorted((run for run in runs if run.traction_control == traction_control),
                  key=lambda run: run.friction)
    lowest = None
    for run in reversed(mine):
        if not run.upright:
            break
        lowest = run.friction
    return lowest
