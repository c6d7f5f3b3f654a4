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
The closed loop of simulator and controller in one process: the one implementation.

Both loops drive the simulator's engine (`twbmr_ros.core.simulator.engine.Engine`), which steps the
physics and applies the lockstep answer rule (the answer to the sample at ``t_k`` acts from
``t_k`` + one physics step); neither steps the physics itself.

`_run` is the engine in lockstep with the controller's supervisor
(`twbmr_ros.core.controller.supervisor.supervise`) on what the sensors read exactly, at every
sample (``physics_rate / publish_rate`` steps).  The scripted commands enter the
supervisor's command schedule at each sample, as a drive script's stamped cmd_vel would; the
pitch is the IMU's, from the vertical, on a slope as on the flat floor (`exact_measurement`).
For one robot (`SCALAR`, `twbmr_ros.core.simulator.scenario`) the state is a `State`; for N
(`ARRAY`, `twbmr_ros.core.simulator.batch`, the engine's one robot of arrays) an array of
shape (8, N).

`_run_nodes` is the loop of the two nodes themselves, message for message: the simulator's
`twbmr_ros.core.simulator.engine.Engine` (every sensor and motor model, the delay, the IMU's own
rate, the lockstep answer rule) and each robot's controller core
(`twbmr_ros.core.controller.supervisor`: pairing, estimator, supervisor), fed what the
simulator publishes in the order it publishes it.  With the same parameter files and
commands it gives what the ``simulator`` and ``controller`` nodes give in lockstep, bit for
bit (a test compares them over DDS).  The same loop runs N robots at once
(`twbmr_ros.core.simulator.batch._nodes_batch`): the engine's one robot of arrays with every
sensor model, and the controller core on arrays (the stamps are shared, the values arrays of
shape (N,)); robot i gets what the loop of that robot alone gives it, to the rounding of
numpy's sin and cos against the C library's.
"""

from dataclasses import replace
from typing import Callable, Mapping, NamedTuple, Optional, Sequence, Tuple, Union

import numpy as np

from .engine import Engine, EngineState, Sample
from .simulation import SimulationState, SimulatorConfig
from ..controller import supervisor as node
from ..controller.supervisor import (add_command, Controller, initial_state, supervise,
                                     SupervisorState)
from ..physics.ideal_sensors import measured_pitch
from ..physics.model import State
from ..physics.terrain import FLAT, is_flat, Plane
from ..xp import SCALAR


class Plan(NamedTuple):
    """A manoeuvre in whole physics steps (see `twbmr_ros.core.simulator.scenario.schedule`)."""

    steps: int
    """Number of physics steps to run."""
    sample_every: int
    """Physics steps per controller sample."""
    command_steps: Tuple[int, ...]
    """Physics step from which each command row holds."""
    commands: Tuple[Tuple[float, float], ...]
    """``(v [m/s], w [rad/s])`` of each row."""
    disturbance_step: int
    """Physics step at which the disturbance starts (-1: none)."""


def target_at(plan: Plan, step: int) -> Tuple[float, float]:
    """Return the command ``(v [m/s], w [rad/s])`` in force at physics step ``step``."""
    target = (0.0, 0.0)
    for start, command in zip(plan.command_steps, plan.commands):
        if start <= step:
            target = command
    return target


def exact_measurement(state: Union[State, np.ndarray], ground: Plane = FLAT, xp=SCALAR) -> tuple:
    """
    Return what the controller measures with ideal sensors (pitch, v, rates).

    The pitch is the IMU's, from the vertical (`measured_pitch`, what the controller node
    reads of the simulator's imu); on a flat ground the state's own (bit for bit), as is the
    pitch of a flat robot among N on slopes.  Speed and yaw rate are odom's, the state's.

    Parameters
    ----------
    state : State or ndarray
        One robot's state, or N robots' as an array of shape (8, N).
    ground : Plane
        The plane of the robot (floats) or of each robot (arrays (N,)).
    xp : ScalarMath or ArrayMath
        The namespace of the values.

    Returns
    -------
    tuple
        ``(pitch [rad], velocity [m/s], pitch_rate [rad/s], yaw_rate [rad/s])``.

    """
    pitch = state[3]
    if not is_flat(ground):
        pitch = xp.where(ground.sin_slope == 0.0, pitch,
                         measured_pitch(pitch, state[4], xp, ground))
    return (pitch, state[5], state[6], state[7])


def imu_measurement(state: Union[State, np.ndarray], ground: Plane = FLAT, xp=SCALAR) -> tuple:
    """
    Return what the controller node measures from the simulator's messages.

    The pitch from the IMU's orientation inverted (`measured_pitch`, also on the flat floor:
    equal to `exact_measurement` there to rounding, about 1e-16), the pitch rate its body
    rate about y (the state's), speed and yaw rate from odom.  Arguments as
    `exact_measurement`'s.
    """
    return (measured_pitch(state[3], state[4], xp, ground), state[5], state[6], state[7])


def _run(engine: Engine, gains, config, plan: Plan, sim: SimulationState, disturbance_torques,
         observe: Callable[[int, SimulationState, SupervisorState], None],
         measure: Callable = exact_measurement,
         ground: Optional[Plane] = None) -> Tuple[SimulationState, SupervisorState]:
    """
    Run the closed loop for ``plan.steps`` physics steps: the engine and the supervisor.

    At every sample the supervisor answers what ``measure`` reads of the state; the engine
    holds the answer and puts it in force from the next physics step (`Engine.take_torques`,
    `Engine.integrate`: the lockstep answer rule), as the simulator in lockstep does.

    Parameters
    ----------
    engine : Engine
        One robot (`SCALAR`), or one robot whose fields are arrays (`ARRAY`, the batch's
        stacked constants), in lockstep, sampling every ``plan.sample_every`` steps; its
        configuration gives the physics step's limits and the samples' stamps.
    gains, config
        The controller's gains (stacked for N) and `ControllerConfig`.
    plan : Plan
        Commands and disturbance in physics steps.
    sim : SimulationState
        At step 0.
    disturbance_torques : tuple
        ``(left, right)`` (N m) of the disturbance pulse.
    observe : callable
        ``observe(step, sim, supervisor)`` after every physics step.
    measure : callable
        ``measure(state, ground, xp)`` -> ``(pitch, velocity, pitch_rate, yaw_rate)``
        (`exact_measurement` or `imu_measurement`).
    ground : Plane, optional
        The ground the robots stand on (arrays (N,) for N): what ``measure`` reads the
        pitch on.  Default the one robot's, ``engine.dynamics[0].plane`` (an `ARRAY` engine
        of stacked constants has none: give it).

    Returns
    -------
    sim : SimulationState
        At the end.
    supervisor : SupervisorState
        At the end.

    """
    if not engine.lockstep or engine.steps_per_imu != plan.sample_every:
        raise ValueError(f'the engine must run in lockstep and sample every '
                         f'{plan.sample_every} physics steps (it samples every '
                         f'{engine.steps_per_imu}, lockstep {engine.lockstep})')
    xp, stamp_of = engine.xp, engine.config.step_nanoseconds
    if ground is None:
        if not engine.dynamics:
            raise ValueError('an engine of stacked constants needs the ground of its robots')
        ground = engine.dynamics[0].plane
    state = engine.start([sim], sensors=False)
    supervisor = initial_state()

    def after_step(_, sim):
        observe(sim.step, sim, supervisor)

    for n in range(0, plan.steps, plan.sample_every):
        count = min(plan.sample_every, plan.steps - n)
        if n <= plan.disturbance_step < n + count:
            state = engine.take_disturbance(state, 0, disturbance_torques,
                                            plan.disturbance_step)
        stamp = stamp_of(n)
        supervisor = add_command(supervisor, stamp, *target_at(plan, n))
        supervisor, pending, _ = supervise(gains, config, supervisor, stamp,
                                           measure(state.robots[0].sim.state, ground, xp),
                                           xp=xp)
        state = engine.take_torques(state, 0, pending, stamp, n + 1)
        state = engine.integrate(state, count, after_step)
    return state.robots[0].sim, supervisor


def lockstep_engine(sim_config: SimulatorConfig, xp=SCALAR, coefficients=None,
                    slips=None) -> Engine:
    """
    Return the engine of `_run`: ``sim_config`` in lockstep, one robot (or N, `ARRAY`).

    For N robots ``coefficients`` are their stacked constants and ``slips`` their slip
    models (`Engine`'s).
    """
    config = replace(sim_config, lockstep=True)
    return Engine(config, [('', config)], xp=xp,
                  coefficients=None if coefficients is None else [coefficients], slips=slips)


IDENTITY = (0.0, 0.0, 0.0, 1.0)


def _as_is(value):
    return value


def received(engine: Engine, sample: Sample, index: int) -> tuple:
    """
    Return what robot ``index``'s controller receives of a sample, as the node decodes it.

    Returns
    -------
    odometry : OdometrySample or None
        odom (ground truth), at a publish period.
    wheels : WheelRatesSample or None
        The encoders' rates of joint_states, at a publish period.
    imu : ImuSample
        The imu (identity orientation and ``orientation_known`` False without one, REP 145).

    """
    stamp = engine.config.step_nanoseconds
    # As decoded from a message: floats (for N robots, `ARRAY`, the arrays as measured).
    decoded = float if engine.xp is SCALAR else _as_is
    imu = sample.imu[index]
    orientation = imu.orientation
    imu_sample = node.ImuSample(
        stamp(imu.step), engine.configs[index].frames.imu,
        IDENTITY if orientation is None else tuple(decoded(q) for q in orientation),
        orientation is not None, tuple(decoded(v) for v in imu.angular_velocity),
        tuple(decoded(a) for a in imu.linear_acceleration))
    if not sample.full:
        return None, None, imu_sample
    wheels = sample.wheels[index]
    truth, wheel_stamp = wheels.truth, stamp(wheels.step)
    odometry = node.OdometrySample(wheel_stamp, tuple(decoded(p) for p in truth.position),
                                   decoded(truth.velocity), decoded(truth.yaw_rate))
    rates = node.WheelRatesSample(wheel_stamp, tuple(decoded(r) for r in wheels.velocities))
    return odometry, rates, imu_sample


class NodesStep(NamedTuple):
    """One sample of `_run_nodes`, as the two nodes see it."""

    sample: Sample
    """What the simulator published."""
    answers: Tuple[Tuple[Tuple[int, Tuple[float, float]], ...], ...]
    """Per robot the wheel_torques its controller sent: ``((stamp [ns], (T_L, T_R)), ...)``."""
    engine: EngineState
    """The engine after the answers were taken, before the physics steps to the next sample."""
    controllers: tuple = ()
    """Each robot's `ControllerNodeState` after it answered."""
    logs: tuple = ()
    """Per robot what its controller logged at this sample (`controller.Output.logs`)."""


def _run_nodes(engine: Engine, configs: Sequence[Controller], steps: int,
               commands=(),
               observe: Optional[Callable[[NodesStep], None]] = None,
               state: Optional[EngineState] = None,
               controllers: Optional[Sequence] = None,
               observe_step: Optional[Callable[[EngineState], None]] = None,
               ) -> Tuple[EngineState, tuple]:
    """
    Run the simulator's engine and one controller per robot, as the nodes run in lockstep.

    At every sample the simulator publishes, per robot, its reset event (when the robot was
    put back), odom and joint_states (at a publish period) and then the imu; the controller
    answers (`twbmr_ros.core.controller.supervisor`)
    and the engine holds the answer (`Engine.take_torques`) until the physics steps to the
    next sample (`Engine.integrate`), where the answer rule puts it in force.

    Parameters
    ----------
    engine : Engine
        The simulator (`SCALAR` robots with their sensor models, or N robots as one robot of
        arrays, `twbmr_ros.core.simulator.batch._nodes_batch`), lockstep.
    configs : sequence of Controller
        Each robot's controller (N robots as one: their `Controller` on arrays).
    steps : int
        Physics steps to run (a whole number of IMU samples is run).
    commands : sequence of (int, float, float), or mapping of int to such a sequence
        Stamped cmd_vel ``(stamp [ns], v [m/s], w [rad/s])`` sent to every new controller
        (or, keyed by robot index, to the robots named) before the start, as a drive script
        sends them ahead (``drive --stamped --lookahead``).
    observe : callable, optional
        ``observe(NodesStep)`` at every sample.
    state : EngineState, optional
        Where to start (default `Engine.start`).
    controllers : sequence of ControllerNodeState, optional
        The controllers to go on with (default: new ones, given ``commands``).
    observe_step : callable, optional
        ``observe_step(EngineState)`` after every physics step.

    Returns
    -------
    state : EngineState
        At the end.
    controllers : tuple of ControllerNodeState
        Each controller at the end.

    """
    state = engine.start() if state is None else state
    if controllers is None:
        controllers = []
        for index, config in enumerate(configs):
            controller = node.initial_controller(config)
            mine = commands.get(index, ()) if isinstance(commands, Mapping) else commands
            for stamp_ns, v, w in mine:
                controller, _ = node.receive_command(config, controller, stamp_ns, v, w, 0)
            controllers.append(controller)
    controllers = list(controllers)
    done = 0               # (counted: a time reset puts the step number back)
    while done < steps:
        done += engine.steps_per_imu
        if state.step % engine.steps_per_publish == 0:
            state = engine.begin_period(state)
        state, sample = engine.sample(state)
        answers, logs = [], []
        for index, config in enumerate(configs):
            odometry, wheels, imu = received(engine, sample, index)
            controller, sent, said = controllers[index], (), ()
            if sample.reset[index]:
                controller, _ = node.receive_reset(
                    controller, engine.config.step_nanoseconds(sample.step))
            for receive, message in ((node.receive_odometry, odometry),
                                     (node.receive_wheels, wheels),
                                     (node.receive_imu, imu)):
                if message is not None:
                    controller, output = receive(config, controller, message)
                    sent, said = sent + output.answers, said + output.logs
            controller, output = node.poll(config, controller, waited=True)
            sent, said = sent + output.answers, said + output.logs
            controllers[index] = controller
            for stamp_ns, torques in sent:
                state = engine.take_torques(state, index, torques, stamp_ns, state.step + 1)
            answers.append(sent)
            logs.append(said)
        if observe is not None:
            observe(NodesStep(sample, tuple(answers), state, tuple(controllers), tuple(logs)))
        if observe_step is None:
            state = engine.integrate(state, engine.steps_per_imu)
        else:
            for _ in range(engine.steps_per_imu):
                state = engine.integrate(state)
                observe_step(state)
    return state, tuple(controllers)
