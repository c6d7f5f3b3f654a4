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
What the simulator does each physics step, as pure functions of plain values.

`SimulatorConfig` is the validated configuration of the simulator node (built from its ROS
parameters by `simulator_config_from_mapping`); `advance` takes one physics step: command
timeout, clipping, disturbance, integration, and the fall onto the ground.  The node only
paces this against the wall clock, feeds it commands and publishes what it returns.
"""

from dataclasses import dataclass
import math
from typing import NamedTuple, Tuple

from .model import Dynamics, is_finite_state, MODEL_VARIANTS, State
from .params import (check_scalar, InconsistentParametersError, NON_NEGATIVE, ParameterError,
                     POSITIVE, robot_params_from_mapping, robot_settings, RobotParams, Rule,
                     Setting)

ANY_FINITE = Rule('finite', lambda v: True)
UPRIGHT_RANGE = Rule('|pitch| < pi/2 (above the ground)', lambda v: abs(v) < 0.5 * math.pi)
NANOSECONDS = 1_000_000_000

SIMULATOR_SETTINGS = robot_settings(read_only=False) + (
    Setting('physics_rate', 1000.0, 'Hz', 'rate of the fixed-step RK4 integration',
            '> 0, an integer multiple of publish_rate and clock_rate', read_only=True),
    Setting('publish_rate', 200.0, 'Hz', 'rate of odom, imu and joint_states',
            '> 0, divides physics_rate', read_only=True),
    Setting('clock_rate', 200.0, 'Hz', 'rate of /clock when publish_clock is true',
            '> 0, divides physics_rate (never faster than the physics)', read_only=True),
    Setting('publish_clock', True, '', 'publish simulation time on /clock'),
    Setting('model', 'exact', '', 'dynamics: ' + ', '.join(MODEL_VARIANTS),
            'one of ' + ', '.join(MODEL_VARIANTS)),
    Setting('initial_state.x', 0.0, 'm', 'initial x_C of the axle centre in odom', 'finite'),
    Setting('initial_state.y', 0.0, 'm', 'initial y_C of the axle centre in odom', 'finite'),
    Setting('initial_state.yaw', 0.0, 'rad', 'initial yaw psi', 'finite'),
    Setting('initial_state.pitch', 0.0, 'rad', 'initial pitch theta, positive forward',
            '|pitch| < pi/2'),
    Setting('initial_state.velocity', 0.0, 'm/s', 'initial forward speed', 'finite'),
    Setting('initial_state.pitch_rate', 0.0, 'rad/s', 'initial pitch rate', 'finite'),
    Setting('initial_state.yaw_rate', 0.0, 'rad/s', 'initial yaw rate', 'finite'),
    Setting('max_wheel_torque', 20.0, 'N m', 'commands are clipped to +- this', '> 0'),
    Setting('torque_timeout', 0.5, 's', 'simulation time without a fresh command after '
            'which the motors get zero torque', '> 0'),
    Setting('real_time_factor', 1.0, '', 'simulation speed: 1.0 paced to the wall clock, '
            '0.0 as fast as possible', '>= 0'),
    Setting('lockstep', False, '', 'after each published sample wait for the wheel_torques '
            'answering it (header.stamp >= the sample stamp) before integrating on'),
    Setting('lockstep_timeout', 1.0, 's', 'wall time to wait for a lockstep answer before '
            'going on with the last command', '> 0'),
    Setting('disturbance_duration', 0.01, 's', 'simulation time a disturbance_torques '
            'message stays in force (0: until the next message)', '>= 0'),
)
"""Every parameter of the simulator node: names, defaults, units, rules."""


@dataclass(frozen=True)
class SimulatorConfig:
    """Validated simulator configuration (see `SIMULATOR_SETTINGS` for units and rules)."""

    robot: RobotParams = RobotParams()
    """Physical parameters."""
    model: str = 'exact'
    """Model variant, one of MODEL_VARIANTS."""
    physics_rate: float = 1000.0
    """Integration rate (Hz)."""
    publish_rate: float = 200.0
    """Sensor publication rate (Hz)."""
    clock_rate: float = 200.0
    """/clock publication rate (Hz)."""
    publish_clock: bool = True
    """Whether /clock is published."""
    initial_state: State = State()
    """State at t = 0 and after a reset."""
    max_wheel_torque: float = 20.0
    """Torque limit of each motor (N m)."""
    torque_timeout: float = 0.5
    """Command age after which torques go to zero (s, simulation time)."""
    real_time_factor: float = 1.0
    """Simulation time per wall time; 0 = as fast as possible."""
    lockstep: bool = False
    """Wait for the controller's answer to each sample."""
    lockstep_timeout: float = 1.0
    """Longest wait for a lockstep answer (s, wall time)."""
    disturbance_duration: float = 0.01
    """How long a disturbance stays in force (s, simulation time; 0 = until replaced)."""

    @property
    def physics_period(self) -> float:
        """Return the integration step (s)."""
        return 1.0 / self.physics_rate

    @property
    def steps_per_publish(self) -> int:
        """Return the number of physics steps between two sensor samples."""
        return int(round(self.physics_rate / self.publish_rate))

    @property
    def steps_per_clock(self) -> int:
        """Return the number of physics steps between two /clock messages."""
        return int(round(self.physics_rate / self.clock_rate))

    def step_nanoseconds(self, step: int) -> int:
        """Return the simulation time of physics step ``step`` in integer nanoseconds."""
        return (step * NANOSECONDS * 1000) // int(round(self.physics_rate * 1000))

    def timeout_steps(self, seconds: float) -> int:
        """Return a duration (s, simulation time) in whole physics steps, rounded up."""
        return int(math.ceil(seconds * self.physics_rate - 1e-9))


def _divides(name: str, rate: float, physics_rate: float) -> None:
    ratio = physics_rate / rate
    if abs(ratio - round(ratio)) > 1e-9 * ratio or round(ratio) < 1:
        raise InconsistentParametersError(
            f'{name} ({rate} Hz) must divide physics_rate ({physics_rate} Hz) a whole number '
            f'of times (and not exceed it); physics_rate / {name} = {ratio:g}')


def simulator_config_from_mapping(values) -> SimulatorConfig:
    """
    Build and validate a `SimulatorConfig` from ROS parameter values by name.

    Raises
    ------
    ParameterError
        A subclass naming the parameter and the rule it breaks.

    """
    def scalar(name, rule):
        return check_scalar(name, values[name], rule)

    physics_rate = scalar('physics_rate', POSITIVE)
    publish_rate = scalar('publish_rate', POSITIVE)
    clock_rate = scalar('clock_rate', POSITIVE)
    if round(physics_rate * 1000) < 1 or physics_rate > 1e6:
        raise ParameterError(f'physics_rate must be between 0.001 and 1e6 Hz, got {physics_rate}')
    _divides('publish_rate', publish_rate, physics_rate)
    _divides('clock_rate', clock_rate, physics_rate)
    model = values['model']
    if model not in MODEL_VARIANTS:
        raise ParameterError(f'model must be one of {", ".join(MODEL_VARIANTS)}, got {model!r}')
    initial = State(
        x_c=scalar('initial_state.x', ANY_FINITE), y_c=scalar('initial_state.y', ANY_FINITE),
        x=0.0, pitch=scalar('initial_state.pitch', UPRIGHT_RANGE),
        yaw=scalar('initial_state.yaw', ANY_FINITE),
        velocity=scalar('initial_state.velocity', ANY_FINITE),
        pitch_rate=scalar('initial_state.pitch_rate', ANY_FINITE),
        yaw_rate=scalar('initial_state.yaw_rate', ANY_FINITE))
    for name in ('publish_clock', 'lockstep'):
        if not isinstance(values[name], bool):
            raise ParameterError(f'{name} must be true or false, got {values[name]!r}')
    return SimulatorConfig(
        robot=robot_params_from_mapping(values), model=model, physics_rate=physics_rate,
        publish_rate=publish_rate, clock_rate=clock_rate,
        publish_clock=values['publish_clock'], initial_state=initial,
        max_wheel_torque=scalar('max_wheel_torque', POSITIVE),
        torque_timeout=scalar('torque_timeout', POSITIVE),
        real_time_factor=scalar('real_time_factor', NON_NEGATIVE),
        lockstep=values['lockstep'], lockstep_timeout=scalar('lockstep_timeout', POSITIVE),
        disturbance_duration=scalar('disturbance_duration', NON_NEGATIVE))


def default_settings() -> dict:
    """Return the default values of `SIMULATOR_SETTINGS` by name."""
    return {s.name: s.default for s in SIMULATOR_SETTINGS}


class TimedInput(NamedTuple):
    """Wheel torques ``(left, right)`` (N m) in force from physics step ``step``."""

    torques: Tuple[float, float] = (0.0, 0.0)
    step: int = -1


class SimulationState(NamedTuple):
    """Everything the simulation carries from one physics step to the next."""

    step: int
    """Physics step count since start; simulation time = step / physics_rate."""
    state: State
    """Mechanical state at this step."""
    applied: Tuple[float, float] = (0.0, 0.0)
    """Motor torques (after clipping and timeout) applied over the last step (N m)."""
    disturbance: Tuple[float, float] = (0.0, 0.0)
    """Disturbance torques applied over the last step (N m)."""
    fallen: bool = False
    """True once the body lies on the ground (|pitch| reached pi/2)."""


def initial_simulation(config: SimulatorConfig, step: int = 0) -> SimulationState:
    """Return the simulation at the configured initial state, at physics step ``step``."""
    return SimulationState(step=step, state=config.initial_state)


def motor_torques(config: SimulatorConfig, command: TimedInput, step: int):
    """Torques the motors apply at ``step``: the command clipped, or zero once stale."""
    if command.step < 0 or (step - command.step) > config.timeout_steps(config.torque_timeout):
        return (0.0, 0.0)
    limit = config.max_wheel_torque
    return tuple(min(limit, max(-limit, t)) for t in command.torques)


def disturbance_torques(config: SimulatorConfig, disturbance: TimedInput, step: int):
    """Disturbance torques in force at ``step`` (zero once older than the duration)."""
    if disturbance.step < 0:
        return (0.0, 0.0)
    if config.disturbance_duration > 0.0 and (
            step - disturbance.step) >= config.timeout_steps(config.disturbance_duration):
        return (0.0, 0.0)
    return disturbance.torques


def advance(dynamics: Dynamics, config: SimulatorConfig, sim: SimulationState,
            command: TimedInput, disturbance: TimedInput = TimedInput()) -> SimulationState:
    """
    One physics step from ``sim`` (pure: returns a new `SimulationState`).

    Parameters
    ----------
    dynamics : Dynamics
        The model in use.
    config : SimulatorConfig
        Limits and period.
    sim : SimulationState
        The simulation at step k.
    command : TimedInput
        The latest motor command and the step at which it arrived.
    disturbance : TimedInput
        The latest disturbance and the step at which it arrived.

    Returns
    -------
    SimulationState
        The simulation at step k + 1.  Once the body reaches the ground (|pitch| >= pi/2)
        it lies there: pitch is held at +-pi/2 and every rate is zero.

    """
    applied = motor_torques(config, command, sim.step)
    extra = disturbance_torques(config, disturbance, sim.step)
    if sim.fallen:
        return sim._replace(step=sim.step + 1, applied=applied, disturbance=extra)
    total = (applied[0] + extra[0], applied[1] + extra[1])
    new = dynamics.step(sim.state, total, config.physics_period)
    fallen = False
    if not is_finite_state(new) or abs(new.pitch) >= 0.5 * math.pi:
        fallen = True
        side = math.copysign(0.5 * math.pi, new.pitch if math.isfinite(new.pitch)
                             else sim.state.pitch)
        base = new if is_finite_state(new) else sim.state
        new = base._replace(pitch=side, velocity=0.0, pitch_rate=0.0, yaw_rate=0.0)
    return SimulationState(step=sim.step + 1, state=new, applied=applied, disturbance=extra,
                           fallen=fallen)
