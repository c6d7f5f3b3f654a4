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
The benchmark's in-process figures (no processes, no DDS).

The core against a plain-Python RK4 written out here, the supervisor per sample, a bag
writer alone, the nodes' loop on realistic robots (many at once beside one), the batch closed
loop of many robots on each backend of the batch engine (numpy, and the compiled kernel where
numba is installed), a sweep on 2 Dask workers beside 1 (where dask.distributed is
installed), and the Gymnasium vector environment beside the single one.
"""

import math
import os
import statistics
import tempfile
import time

import numpy as np

from ..core.config_files import configs_from_parameters, node_parameters
from ..core.controller.config import ControllerConfig
from ..core.controller.lqr import design_lqr
from ..core.controller.supervisor import add_command, initial_state, supervise
from ..core.physics.model import Dynamics, State
from ..core.physics.robot import RobotParams
from ..core.physics.terrain import Terrain
from ..core.simulator import batch, kernel
from ..core.simulator.scenario import _run_manoeuvre, simulate, spin_impulse
from ..core.simulator.simulation import physics_step, SimulationState, SimulatorConfig, TimedInput

BATCH_ROBOTS = 256
BACKEND_ROBOTS = 10_000
"""Robots of the backend figures (``batch_integrator_<backend>``, ``batch_closed_loop_...``)."""
BACKEND_GOALS = {'batch_integrator_numba': (10e6, 4.0), 'batch_closed_loop_numba': (5e6, 3.0)}
"""Goals of the compiled kernel on 2 cores: (robot-steps/s, ratio to numpy in the same run)."""


# --------------------------------------------------------------------------------------------
# In-process figures: the core
# --------------------------------------------------------------------------------------------

def reference_derivative(params: RobotParams, y, tau):
    """
    Return the time derivative of the 8-state, written out from the paper, for the reference.

    Appendix A's M, C, D, G and B are evaluated literally at every call (nothing is
    precomputed) and ``M q'' = B tau - (C + D) q' - G`` is solved by Gaussian elimination; the
    planar kinematics give x_C', y_C'.  The same equations as `Dynamics`, written the
    straightforward way.
    """
    x_c, y_c, x, th, psi, v, th_d, psi_d = y
    i1, i2, i3 = params.body_inertia
    m_b, m_w = params.body_mass, params.wheel_mass
    l_, r, d = params.pendulum_length, params.wheel_radius, params.wheel_distance
    j, kw, c_a, g = (params.wheel_inertia_axle, params.wheel_inertia_vertical,
                     params.axle_damping, params.gravity)
    s, c = math.sin(th), math.cos(th)
    k = i3 - i1 - m_b * l_ ** 2
    mass = [[m_b + 2 * m_w + 2 * j / r ** 2, m_b * l_ * c, 0.0],
            [m_b * l_ * c, i2 + m_b * l_ ** 2, 0.0],
            [0.0, 0.0, i3 + 2 * kw + (m_w + j / r ** 2) * d ** 2 / 2 - k * s ** 2]]
    coriolis = [[0.0, -m_b * l_ * th_d * s, -m_b * l_ * psi_d * s],
                [0.0, 0.0, k * psi_d * s * c],
                [m_b * l_ * psi_d * s, -k * psi_d * s * c, -k * th_d * s * c]]
    damping = [[2 * c_a / r ** 2, -2 * c_a / r, 0.0],
               [-2 * c_a / r, 2 * c_a, 0.0],
               [0.0, 0.0, d ** 2 / (2 * r ** 2) * c_a]]
    gravity = [0.0, -m_b * l_ * g * s, 0.0]
    inputs = [[1 / r, 1 / r], [-1.0, -1.0], [-d / (2 * r), d / (2 * r)]]
    q_d = [v, th_d, psi_d]
    rhs = [sum(inputs[i][n] * tau[n] for n in range(2))
           - sum((coriolis[i][n] + damping[i][n]) * q_d[n] for n in range(3)) - gravity[i]
           for i in range(3)]
    a = [row[:] + [b] for row, b in zip(mass, rhs)]          # Gaussian elimination
    for col in range(3):
        for row in range(col + 1, 3):
            factor = a[row][col] / a[col][col]
            a[row] = [e - factor * p for e, p in zip(a[row], a[col])]
    q_dd = [0.0, 0.0, 0.0]
    for row in (2, 1, 0):
        q_dd[row] = (a[row][3] - sum(a[row][n] * q_dd[n] for n in range(row + 1, 3))) \
            / a[row][row]
    return [v * math.cos(psi), v * math.sin(psi), v, th_d, psi_d] + q_dd


def reference_rk4(params: RobotParams, y, tau, dt):
    """Return one classical RK4 step of `reference_derivative` (a textbook, list-based RK4)."""
    k1 = reference_derivative(params, y, tau)
    k2 = reference_derivative(params, [a + 0.5 * dt * b for a, b in zip(y, k1)], tau)
    k3 = reference_derivative(params, [a + 0.5 * dt * b for a, b in zip(y, k2)], tau)
    k4 = reference_derivative(params, [a + dt * b for a, b in zip(y, k3)], tau)
    return [a + dt / 6.0 * (b1 + 2.0 * b2 + 2.0 * b3 + b4)
            for a, b1, b2, b3, b4 in zip(y, k1, k2, k3, k4)]


START = State(pitch=0.05, velocity=0.3, yaw_rate=0.5)
TORQUES = (0.5, 0.4)


def _core_runners(params, config):
    """Return {name: run(steps)} for the three integrators (steps a multiple of 100)."""
    dynamics = Dynamics(params)
    dt, limits, co = config.physics_period, config.step_limits, dynamics.co
    every = config.steps_per_publish

    def ours(steps):
        state, step = START, dynamics.step
        for _ in range(steps // 100):
            for _ in range(100):
                state = step(state, TORQUES, dt)
            if abs(state.pitch) > 0.8:
                state = START
        return state

    def simulator(steps):
        sim = SimulationState(step=0, state=START)
        command = TimedInput(TORQUES, 0)
        for _ in range(steps // 100):
            for k in range(100):
                if k % every == 0:
                    command = TimedInput(TORQUES, sim.step)     # a command per sample
                sim = physics_step(co, limits, sim, command, tilted=dynamics.tilted)
            if abs(sim.state.pitch) > 0.8:
                sim = SimulationState(step=sim.step, state=START)
        return sim.state

    def reference(steps):
        state = list(START)
        for _ in range(steps // 100):
            for _ in range(100):
                state = reference_rk4(params, state, TORQUES, dt)
            if abs(state[3]) > 0.8:
                state = list(START)
        return state

    return {'ours': ours, 'simulator': simulator, 'reference': reference}


def measure_core(seconds):
    """
    Return steps/s of `Dynamics.step`, `physics_step` and the reference, and their agreement.

    The three run interleaved in chunks of about 50 ms for ``seconds`` each, so that a load
    change on the machine hits them alike; each rate is the median over its chunks.
    """
    params, config = RobotParams(), SimulatorConfig()
    runners = _core_runners(params, config)
    dynamics = Dynamics(params)
    ours, theirs = START, list(START)
    for _ in range(1000):
        ours = dynamics.step(ours, TORQUES, config.physics_period)
        theirs = reference_rk4(params, theirs, TORQUES, config.physics_period)
    agreement = max(abs(a - b) for a, b in zip(ours, theirs))
    chunk = {}
    for name, run in runners.items():       # size each chunk to about 50 ms
        began = time.perf_counter()
        run(1000)
        chunk[name] = max(100, int(0.05 / max(time.perf_counter() - began, 1e-6) * 10) * 100)
    rates = {name: [] for name in runners}
    spent = dict.fromkeys(runners, 0.0)
    while min(spent.values()) < seconds:
        for name, run in runners.items():
            began = time.perf_counter()
            run(chunk[name])
            elapsed = time.perf_counter() - began
            spent[name] += elapsed
            rates[name].append(chunk[name] / elapsed)
    return ({name: statistics.median(values) for name, values in rates.items()},
            agreement, {name: len(values) for name, values in rates.items()})


def measure_supervise(samples=2000):
    """Return the mean wall time (s) of one `supervise` call along a closed-loop run."""
    params, config = RobotParams(), ControllerConfig()
    gains = design_lqr(params, config)
    dynamics = Dynamics(params)
    steps = int(round(config.sample_period * 1000.0))
    state, supervisor = State(pitch=0.05), initial_state()
    supervisor = add_command(supervisor, 0, 1.0, 0.5)
    elapsed = 0.0
    for n in range(samples):
        stamp = n * int(config.sample_period * 1e9)
        measurement = (state.pitch, state.velocity, state.pitch_rate, state.yaw_rate)
        began = time.perf_counter()
        supervisor, torques, _ = supervise(gains, config, supervisor, stamp, measurement)
        elapsed += time.perf_counter() - began
        state = dynamics.integrate(state, torques, 0.001, steps)
    return elapsed / samples


def measure_bag_write(messages=20000):
    """Return the wall time (s) of one rosbags mcap ``Writer.write`` of an imu-sized message."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import get_typestore, Stores
    with tempfile.TemporaryDirectory(prefix='twbmr-bench-bag-') as folder:
        writer = Writer(os.path.join(folder, 'bag'), version=9,
                        storage_plugin=StoragePlugin.MCAP)
        writer.open()
        connection = writer.add_connection('/imu', 'sensor_msgs/msg/Imu',
                                           typestore=get_typestore(Stores.ROS2_JAZZY))
        data = bytes(324)
        began = time.perf_counter()
        for n in range(messages):
            writer.write(connection, n, data)
        elapsed = time.perf_counter() - began
        writer.close()
    return elapsed / messages


def measure_batch(sim_seconds, robots=BATCH_ROBOTS):
    """Return robot-steps/s of `simulate_batch` (``robots``) and of `simulate` (one robot)."""
    params = RobotParams()
    manoeuvre = spin_impulse(duration=sim_seconds, impulse_time=0.5 * sim_seconds)
    steps = int(round(sim_seconds * 1000.0))
    gains = design_lqr(params, ControllerConfig())
    simulate(params, manoeuvre.replace(duration=0.1, disturbance_time=None), gains=gains)
    runs, began = 0, time.perf_counter()
    while runs == 0 or time.perf_counter() - began < 0.5:
        simulate(params, manoeuvre, gains=gains)
        runs += 1
    single = runs * steps / (time.perf_counter() - began)
    fleet = [params] * robots
    batch_gains = batch.design_gains(fleet)
    began = time.perf_counter()
    result = batch.simulate_batch(fleet, manoeuvre, gains=batch_gains, record=())
    vectorised = robots * steps / (time.perf_counter() - began)
    return vectorised, single, runs, bool(result.fallen.any())


NODES_FILES = ('realistic.yaml',)
"""The parameter files of the ``batch_nodes_loop`` figure."""


def measure_nodes_loop(sim_seconds, robots=BATCH_ROBOTS, files=NODES_FILES):
    """
    Return robot-steps/s of the nodes' loop on ``files``: ``robots`` at once, and one alone.

    Robot i has ``noise_seed`` i.  Both run `_run_manoeuvre` (the simulator's engine with its
    sensor and motor models, the controller core with its estimator): the batch on arrays
    (`batch._nodes_batch`), the one robot on floats (its second run: the designs and the
    estimator's start-up memo are warm for both).  Also return whether any robot fell.
    """
    simulator = node_parameters('simulator', files, {'lockstep': True})
    controller = node_parameters('controller', files, {'cmd_vel_stamped': True})
    fleet = [configs_from_parameters(dict(simulator, noise_seed=seed), controller)
             for seed in range(robots)]
    manoeuvre = spin_impulse(duration=sim_seconds, impulse_time=0.5 * sim_seconds)
    for _ in range(2):
        began = time.perf_counter()
        state, _ = _run_manoeuvre(*fleet[0], manoeuvre)
        single = state.step / (time.perf_counter() - began)
    engine, controllers = batch._nodes_batch([engine for engine, _ in fleet],
                                             [configs[0] for _, configs in fleet])
    began = time.perf_counter()
    state, _ = _run_manoeuvre(engine, controllers, manoeuvre)
    vectorised = robots * state.step / (time.perf_counter() - began)
    return vectorised, single, bool(np.any(state.robots[0].sim.fallen))


def core_figures(report, durations, backends: bool = True):
    """
    Measure and record the core's figures; return the integrators' rates.

    ``backends``: the batch engine's backend figures too (`backend_figures`).
    """
    rates, agreement, chunks = measure_core(durations.core)
    setup = report.setup('in-process', {
        'what': 'the core in this process, no rclpy; default robot (config/robot.yaml), '
                'exact model, dt 1 ms'})
    timing = (f'integrators interleaved in ~50 ms chunks for {durations.core:g} s each; the '
              'median chunk rate')
    reference = ('plain-Python RK4', rates['reference'], 'steps/s',
                 'written out in this benchmark, not calling the package: M, C, D, G, B of '
                 "Appendix A evaluated literally at every call, M q'' = B tau - (C + D) q' - G "
                 'solved by Gaussian elimination, a generic list-based RK4; agrees with '
                 f'Dynamics.step to {agreement:.1e} after 1000 steps')
    conditions = {'state': 'pitch 0.05 rad, 0.3 m/s, yaw rate 0.5 rad/s (reset at 0.8 rad)',
                  'torques_Nm': list(TORQUES), 'chunks': chunks, 'timing': timing}
    report.add('core_step', 'RK4 steps/s of the core, one robot (Dynamics.step)',
               rates['ours'], 'steps/s', conditions, reference, setup=setup)
    report.add('core_physics_step', "steps/s of the simulator's physics_step (command "
               'timeout, clipping, disturbance, fall check, RK4)', rates['simulator'],
               'steps/s', {'command': 'a new TimedInput every 5 steps, as per sample',
                           'timing': timing}, reference, setup=setup)
    vectorised, single, runs, fell = measure_batch(durations.batch_sim)
    report.add('batch_closed_loop', f'closed-loop robot-steps/s, {BATCH_ROBOTS} robots at '
               'once (core/simulator/batch.simulate_batch)', vectorised, 'robot-steps/s',
               {'robots': BATCH_ROBOTS, 'manoeuvre': 'spin at 180 deg/s, 10 N m impulse on '
                'both wheels half-way', 'simulated_seconds': durations.batch_sim,
                'rates': 'physics 1000 Hz, controller 200 Hz', 'lqr_design': 'not timed',
                'any_fell': fell},
               ('scenario.simulate', single, 'robot-steps/s',
                f'one robot through the same manoeuvre, the same closed loop (core/simulator/'
                f'closed_loop.run), {runs} runs'), setup=setup)
    nodes, nodes_single, nodes_fell = measure_nodes_loop(durations.batch_sim)
    report.add('batch_nodes_loop', f"the nodes' loop robot-steps/s on {', '.join(NODES_FILES)}, "
               f'{BATCH_ROBOTS} robots at once (core/simulator/batch._nodes_batch)', nodes,
               'robot-steps/s',
               {'robots': BATCH_ROBOTS, 'files': list(NODES_FILES), 'noise_seed': 'robot i: i',
                'manoeuvre': 'spin at 180 deg/s, 10 N m impulse on both wheels half-way',
                'simulated_seconds': durations.batch_sim, 'designs': 'not timed',
                'any_fell': nodes_fell},
               ("the nodes' loop, one robot", nodes_single, 'robot-steps/s',
                "one robot (noise_seed 0) through the same manoeuvre, the same nodes' loop "
                '(core/simulator/closed_loop._run_nodes) on floats'), setup=setup)
    slope_figure(report, durations, setup)
    friction_figure(report, durations, setup)
    if backends:
        backend_figures(report, durations, setup, {
            'integrator': ('Dynamics.step', rates['ours'], 'one robot, the core_step figure'),
            'closed_loop': ('scenario.simulate', single, 'one robot, the reference of '
                            'batch_closed_loop')})
        dask_figures(report, durations, setup)
    return rates


def slope_figure(report, durations, setup):
    """Measure and record the batch integrator's speed on a slope beside the flat floor."""
    rates, chunks = measure_slope(durations.core)
    ratio = rates['slope'] / rates['flat']
    report.add('batch_slope', f'batch RK4 robot-steps/s on a {SLOPE.slope:g} rad slope, '
               f'{BACKEND_ROBOTS} robots (kernel.integrate, numpy)', rates['slope'],
               'robot-steps/s',
               {'robots': BACKEND_ROBOTS, 'slope_rad': SLOPE.slope,
                'slope_direction_rad': SLOPE.slope_direction, 'chunks': chunks,
                'timing': f'the two grounds interleaved in ~50 ms chunks for {durations.core:g}'
                          ' s each; the median chunk rate',
                'goal_ratio': SLOPE_GOAL_RATIO, 'goal_met': bool(ratio >= SLOPE_GOAL_RATIO)},
               ('the flat floor', rates['flat'], 'robot-steps/s',
                'the same robots, states and torques on terrain.slope 0, in the same run'),
               setup=setup)


FRICTION = Terrain(friction=0.6)
"""The ground of most robots of the ``batch_friction`` figure: the spin never slips on it."""
ICE = Terrain(friction=0.2)
"""The ground of one robot in `ICE_EVERY` of that figure: the spin's push slips it briefly."""
ICE_EVERY = 64


def measure_friction(sim_seconds, robots=BATCH_ROBOTS, rounds=3):
    """
    Return robot-steps/s of `simulate_batch` on finite grips and on mu = .inf, in turns.

    The spin with a push of ``batch_closed_loop`` (``sim_seconds / 4`` simulated) of
    ``robots`` robots on ``'friction'`` (`FRICTION`, one robot in `ICE_EVERY` on `ICE`),
    ``'grip'`` (all on `FRICTION`: the contact check alone) and ``'rolling'`` (.inf), in
    turn, ``rounds`` times (a load change hits them alike): the median rates, and per key
    the fraction of the robot-steps with a wheel slipping.
    """
    fleet = [RobotParams()] * robots
    duration = 0.25 * sim_seconds
    manoeuvre = spin_impulse(duration=duration, impulse_time=0.5 * duration)
    gains = batch.design_gains(fleet)
    steps = int(round(duration * 1000.0))
    grounds = {'friction': [ICE if i % ICE_EVERY == 0 else FRICTION for i in range(robots)],
               'grip': FRICTION, 'rolling': Terrain()}
    rates, slipping = {key: [] for key in grounds}, {}
    for _ in range(rounds):
        for key, ground in grounds.items():
            began = time.perf_counter()
            result = batch.simulate_batch(fleet, manoeuvre, gains=gains, record=(),
                                          terrain=ground, backend='numpy')
            rates[key].append(robots * steps / (time.perf_counter() - began))
            slipping[key] = float(np.mean(result.slip_time) / duration)
    return {key: statistics.median(values) for key, values in rates.items()}, slipping


def friction_figure(report, durations, setup):
    """Measure and record the batch closed loop's speed with a finite mu beside mu = .inf."""
    rates, slipping = measure_friction(durations.batch_sim)
    robots = BATCH_ROBOTS
    report.add('batch_friction', f'closed-loop robot-steps/s, {robots} robots on a finite '
               'terrain.friction, a few slipping (simulate_batch, numpy)',
               rates['friction'], 'robot-steps/s',
               {'robots': robots, 'friction': FRICTION.friction,
                'ice': f'robot i with i % {ICE_EVERY} == 0 on terrain.friction '
                       f'{ICE.friction:g}',
                'manoeuvre': 'spin at 180 deg/s, 10 N m impulse on both wheels half-way',
                'simulated_seconds': 0.25 * durations.batch_sim,
                'slipping_fraction': slipping['friction'],
                'timing': 'the grounds in turn, 3 rounds; the median rate'},
               ('terrain.friction .inf', rates['rolling'], 'robot-steps/s',
                'the same robots and manoeuvre on rolling wheels, in the same run'),
               extra={'grip_rate': rates['grip'], 'grip_ratio': rates['grip'] / rates['rolling'],
                      'grip': f'every robot on terrain.friction {FRICTION.friction:g}: the '
                              'contact check of every step, no slip',
                      'grip_slipping_fraction': slipping['grip']}, setup=setup)


# --------------------------------------------------------------------------------------------
# In-process figures: the Gymnasium environments
# --------------------------------------------------------------------------------------------

GYM_ROBOTS = 4096
"""Robots of the vector environment of the gym figure."""


def measure_gym(seconds: float, robots: int = GYM_ROBOTS):
    """
    Return env-steps/s of the vector and the single environment, and the chunks measured.

    Interleaved in chunks (a vector step, then ~0.1 s of single steps) for ``seconds`` each;
    the median chunk rate of each.  None when gymnasium is not installed.
    """
    try:
        import gymnasium
        from .. import gym as environments
    except ImportError:
        return None
    task = {'initial_pitch': 0.0, 'v_command_range': (0.0, 0.0), 'w_command_range': (0.0, 0.0)}
    single = gymnasium.make(environments.ENV_ID, **task)
    vector = gymnasium.make_vec(environments.ENV_ID, num_envs=robots,
                                vectorization_mode='vector_entry_point', **task)
    single.reset(seed=0)
    vector.reset(seed=0)
    action, actions = (0.0, 0.0), [[0.0, 0.0]] * robots
    single.step(action)
    vector.step(actions)
    rates = {'single': [], 'vector': []}
    spent = {'single': 0.0, 'vector': 0.0}
    while min(spent.values()) < seconds:
        began = time.perf_counter()
        vector.step(actions)
        elapsed = time.perf_counter() - began
        spent['vector'] += elapsed
        rates['vector'].append(robots / elapsed)
        began, count = time.perf_counter(), 0
        while count == 0 or time.perf_counter() - began < 0.1:
            single.step(action)
            count += 1
        elapsed = time.perf_counter() - began
        spent['single'] += elapsed
        rates['single'].append(count / elapsed)
    return (statistics.median(rates['vector']), statistics.median(rates['single']),
            len(rates['vector']))


def gym_figures(report, durations):
    """Measure and record the vector environment's env-steps/s beside the single one's."""
    measured = measure_gym(max(durations.core, 0.5))
    if measured is None:
        print('gym_vector_env: skipped (gymnasium is not installed: pip install gymnasium)',
              flush=True)
        return
    vector, single, chunks = measured
    from ..gym.balance import MIN_BLOCK
    backend = kernel.resolve_backend('auto')
    threads = max(1, min(kernel.usable_cores(), GYM_ROBOTS // MIN_BLOCK)) if backend == 'numpy' \
        else kernel.build().threads
    conditions = {'robots': GYM_ROBOTS, 'environment': 'twbmr_ros/Balance-v0, exact sensors, '
                  'upright at rest, zero torques (no episode ends)',
                  'step': 'one controller sample: 5 physics steps of 1 ms, sensors',
                  'backend': f"the vector environment's physics: {backend} (backend auto)",
                  'threads': f'the vector environment: {threads}; the single one: 1',
                  'timing': 'interleaved chunks (one vector step, then ~0.1 s of single '
                  f'steps), median of {chunks} each'}
    report.add('gym_vector_env', f'env-steps/s of the vector environment, {GYM_ROBOTS} '
               'robots (gymnasium.make_vec, vector_entry_point)', vector, 'env-steps/s',
               conditions, ('gymnasium.make, one robot', single, 'env-steps/s',
                            "the single environment on the simulator's engine with its "
                            'sensor models'))


# --------------------------------------------------------------------------------------------
# In-process figures: the batch engine's backends
# --------------------------------------------------------------------------------------------

def _backends():
    return ('numpy', 'numba') if kernel.numba_available() else ('numpy',)


def measure_integrator_backends(seconds, robots=BACKEND_ROBOTS, backends=None):
    """
    Return robot-steps/s of `kernel.integrate` per backend, and whether they agree bit for bit.

    The backends run interleaved in chunks of about 50 ms for ``seconds`` each (a load change
    hits them alike); each rate is the median over its chunks.  The agreement is checked on
    100 robots with random states and torques over 100 steps.  ``backends`` defaults to every
    backend installed.
    """
    backends = _backends() if backends is None else tuple(backends)
    rng = np.random.default_rng(3)
    co = batch.batch_coefficients([RobotParams()] * 100)
    start = np.zeros((8, 100))
    start[3], start[5], start[6], start[7] = (rng.uniform(-0.3, 0.3, 100),
                                              rng.uniform(-2, 2, 100),
                                              rng.uniform(-1, 1, 100), rng.uniform(-4, 4, 100))
    torques = rng.uniform(-5, 5, (2, 100))
    final = {}
    for backend in backends:
        states = start
        for _ in range(100):
            states = kernel.integrate(co, states, torques[0], torques[1], 1e-3, backend)
        final[backend] = states
    identical = all(np.array_equal(final[backends[0]], other) for other in final.values())
    co = batch.batch_coefficients([RobotParams()] * robots)
    states = dict.fromkeys(backends, np.tile(np.array(START, dtype=float)[:, None], robots))
    left, right = np.full(robots, TORQUES[0]), np.full(robots, TORQUES[1])

    def run(backend, steps):
        for _ in range(steps):
            states[backend] = kernel.integrate(co, states[backend], left, right, 1e-3, backend)

    rates, chunks = _interleaved(run, backends, robots, seconds)
    return rates, identical, chunks


def _interleaved(run, keys, robots: int, seconds: float):
    """
    Run ``run(key, steps)`` for each key in turns of about 50 ms, ``seconds`` each.

    Return the median robot-steps/s of each key (a load change hits them alike) and the
    number of chunks measured.
    """
    chunk = {}
    for key in keys:
        began = time.perf_counter()
        run(key, 2)
        chunk[key] = max(1, int(0.05 / max(time.perf_counter() - began, 1e-6) * 2))
    rates = {key: [] for key in keys}
    spent = dict.fromkeys(keys, 0.0)
    while min(spent.values()) < seconds:
        for key in keys:
            began = time.perf_counter()
            run(key, chunk[key])
            elapsed = time.perf_counter() - began
            spent[key] += elapsed
            rates[key].append(chunk[key] * robots / elapsed)
    return ({key: statistics.median(values) for key, values in rates.items()},
            {key: len(values) for key, values in rates.items()})


SLOPE = Terrain(slope=0.15, slope_direction=0.7)
"""The ground of the ``batch_slope`` figure."""
SLOPE_GOAL_RATIO = 0.9
"""The batch engine's speed on a slope, at least this fraction of its speed on the flat."""


def measure_slope(seconds, robots=BACKEND_ROBOTS, backend: str = 'numpy'):
    """
    Return robot-steps/s of `kernel.integrate` on the flat floor and on `SLOPE`, interleaved.

    The same robots, states and torques on both grounds (`_interleaved`); a dict keyed
    ``'flat'``, ``'slope'``, and the chunks measured.
    """
    fleet = [RobotParams()] * robots
    grounds = {'flat': batch.batch_coefficients(fleet),
               'slope': batch.batch_coefficients(fleet, 'exact', SLOPE)}
    states = dict.fromkeys(grounds, np.tile(np.array(START, dtype=float)[:, None], robots))
    left, right = np.full(robots, TORQUES[0]), np.full(robots, TORQUES[1])

    def run(ground, steps):
        co = grounds[ground]
        for _ in range(steps):
            states[ground] = kernel.integrate(co, states[ground], left, right, 1e-3, backend)

    return _interleaved(run, tuple(grounds), robots, seconds)


def measure_closed_loop_backends(sim_seconds, robots=BACKEND_ROBOTS, rounds=3):
    """
    Return robot-steps/s of `simulate_batch` per backend, and whether they agree bit for bit.

    The backends run the manoeuvre (``sim_seconds / 2`` simulated) in turn, ``rounds`` times
    each, so that a load change on the machine hits them alike; each rate is the median.
    """
    fleet = [RobotParams()] * robots
    duration = 0.5 * sim_seconds
    manoeuvre = spin_impulse(duration=duration, impulse_time=0.5 * duration)
    gains = batch.design_gains(fleet)
    steps = int(round(duration * 1000.0))
    rates, results = {backend: [] for backend in _backends()}, {}
    for _ in range(rounds):
        for backend in reversed(_backends()):
            began = time.perf_counter()
            results[backend] = batch.simulate_batch(
                fleet, manoeuvre, gains=gains, record=('pitch',), record_every=steps,
                window=(0.5 * duration, duration), backend=backend)
            rates[backend].append(robots * steps / (time.perf_counter() - began))
    rates = {backend: statistics.median(values) for backend, values in rates.items()}
    reference = results['numpy']
    identical = all(
        np.array_equal(reference.final_states, other.final_states)
        and np.array_equal(reference.records['pitch'], other.records['pitch'])
        and np.array_equal(reference.fallen, other.fallen)
        and all(np.array_equal(getattr(reference, name), getattr(other, name), equal_nan=True)
                for name in ('fall_time', 'peak_deviation', 'rms_deviation', 'peak_pitch'))
        for other in results.values())
    return rates, identical


def backend_figures(report, durations, setup, single):
    """
    Measure and record ``batch_integrator_<backend>`` and ``batch_closed_loop_<backend>``.

    The numpy figures have the one-robot rates ``single[kind]`` = ``(label, robot-steps/s,
    description)`` as their reference, the numba figures the numpy figures of this run.
    """
    built = kernel.build()._asdict() if kernel.numba_available() else None
    if built is None:
        print('numba is not installed: the batch_*_numba figures are not measured', flush=True)
    shared = {'robots': BACKEND_ROBOTS, 'machine_load': 'the machine may be shared with other '
              'processes: compare the ratio, measured in the same run', 'compiled_kernel':
              built}
    rates, identical, chunks = measure_integrator_backends(durations.core)
    one_thread = None
    if built is not None:
        threads = kernel.set_threads(1)
        try:
            one_thread = measure_integrator_backends(0.5 * durations.core, backends=(
                'numba',))[0]['numba']
        finally:
            kernel.set_threads(threads)
    loop_rates, loop_identical = measure_closed_loop_backends(durations.batch_sim)
    for kind, figures, same, what in (
            ('integrator', rates, identical,
             'one RK4 step of every robot (core/simulator/kernel.integrate)'),
            ('closed_loop', loop_rates, loop_identical,
             'the closed loop (core/simulator/batch.simulate_batch: physics 1000 Hz, controller '
             '200 Hz), spin at 180 deg/s, 10 N m impulse half-way')):
        conditions = dict(shared, what=what, bit_identical_to_numpy=same)
        if kind == 'integrator':
            conditions['timing'] = (f'the backends interleaved in ~50 ms chunks for '
                                    f'{durations.core:g} s each; the median chunk rate')
            conditions['chunks'] = chunks
        else:
            conditions['simulated_seconds'] = 0.5 * durations.batch_sim
            conditions['runs'] = '3 per backend in turn, the median'
        for backend in _backends():
            key, value = f'batch_{kind}_{backend}', figures[backend]
            label, rate, description = single[kind]
            reference = (label, rate, 'robot-steps/s', description) if backend == 'numpy' \
                else ('numpy backend', figures['numpy'], 'robot-steps/s',
                      'the same robots and inputs on numpy arrays, measured in the same run')
            extra = {}
            if key in BACKEND_GOALS:
                goal, ratio = BACKEND_GOALS[key]
                extra = {'goal_robot_steps_per_s': goal, 'goal_ratio': ratio, 'goals_met': bool(
                    value >= goal and value >= ratio * figures['numpy'])}
                if kind == 'integrator':
                    extra['one_thread_robot_steps_per_s'] = one_thread
            report.add(key, f'{kind.replace("_", " ")} robot-steps/s, {BACKEND_ROBOTS} robots, '
                       f'{backend} backend', value, 'robot-steps/s', conditions, reference,
                       extra, setup=setup)


# --------------------------------------------------------------------------------------------
# In-process figures: the sweep on Dask workers
# --------------------------------------------------------------------------------------------

DASK_CHUNKS = 8
"""The study of the ``batch_sweep_dask`` figure: chunks (tasks) of robots."""
DASK_GOAL_RATIO = 1.7
"""Goal of 2 workers over 1 on 2 cores."""


def _warm_worker():
    """Import the sweep and load the compiled kernel in a worker (before the timing)."""
    from ..apps import sweep
    if kernel.numba_available():
        kernel.build()
    return sweep.__name__


def measure_sweep_workers(sim_seconds: float, chunk_robots: int = 1000, rounds: int = 2):
    """
    Return robot-steps/s of one sweep on 1 and on 2 Dask workers, and the study's conditions.

    One embedded LocalCluster (processes, one thread each), first with one worker and then
    scaled to two; every worker imports the sweep and loads the kernel before the timing.  The
    study: ``DASK_CHUNKS`` chunks of ``chunk_robots`` robots differing in I1 (one LQR
    design per chunk), the spin with the impulse half-way, ``sim_seconds`` simulated; the
    median of ``rounds`` runs each.  None when dask.distributed is not installed.
    """
    try:
        import distributed
    except ImportError:
        return None
    from ..apps import sweep
    from ..studies.cluster import connect
    count = DASK_CHUNKS * chunk_robots
    points = {'I1': np.linspace(0.5, 1.5, count)}
    manoeuvre = spin_impulse(duration=sim_seconds, impulse_time=0.5 * sim_seconds)
    rates, outputs = {}, {}
    with connect(1) as client:                  # sweep --workers 1's embedded cluster
        for workers in (1, 2):
            client.cluster.scale(workers)
            client.wait_for_workers(workers, timeout=60)
            client.run(_warm_worker)
            runs = []
            for _ in range(rounds):
                result = sweep.sweep(points, manoeuvre=manoeuvre, chunk=chunk_robots,
                                     fixed={'I2': 1.9, 'I3': 2.0}, client=client)
                runs.append(result.robot_steps / result.seconds)
            rates[workers] = statistics.median(runs)
            outputs[workers] = (result.fell.tolist(), result.rms_deviation.tolist())
    conditions = {'robots': count, 'chunks': DASK_CHUNKS, 'chunk_robots': chunk_robots,
                  'simulated_seconds': sim_seconds, 'backend': result.backend,
                  'runs': f'{rounds} per worker count, the median; 1 worker first, then the '
                  'cluster scaled to 2',
                  'cluster': 'dask.distributed LocalCluster, one process per worker, one thread '
                  "each; the time of a run is sweep's (tasks submitted to results back, LQR "
                  'designs included), without the cluster start',
                  'same_results_on_1_and_2_workers': outputs[1] == outputs[2],
                  'machine_load': 'the machine may be shared with other processes: compare the '
                  'ratio, measured in the same run', 'dask': distributed.__version__}
    return rates, conditions


def dask_figures(report, durations, setup):
    """Measure and record ``batch_sweep_dask``: a sweep on 2 Dask workers against 1."""
    quick = durations.core < 1.0
    measured = measure_sweep_workers(max(0.5 * durations.batch_sim, 0.2),
                                     300 if quick else 1000, 1 if quick else 3)
    if measured is None:
        print('batch_sweep_dask: skipped (dask.distributed is not installed: pip install '
              '"dask[distributed]")', flush=True)
        return
    rates, conditions = measured
    cores = kernel.usable_cores()
    report.add('batch_sweep_dask', 'sweep robot-steps/s on 2 Dask workers (sweep --workers 2)',
               rates[2], 'robot-steps/s', dict(conditions, cores_usable=cores),
               ('1 Dask worker', rates[1], 'robot-steps/s',
                'the same study on the same cluster with one worker, measured in the same run'),
               {'goal_ratio': DASK_GOAL_RATIO, 'goal_met': bool(rates[2] >= DASK_GOAL_RATIO
                                                                * rates[1]),
                'goal_applies': cores >= 2}, setup=setup)
