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
What the simulator does each physics step, and what its sensors read, as pure functions.

`SimulatorConfig` is the validated configuration of the simulator node; its fields are
settings (`twbmr_ros.core.settings.setting`), so `SIMULATOR_SETTINGS` and the ROS parameter
descriptors come from it.  `physics_step` takes one physics step (command timeout, clipping,
disturbance, integration, the fall onto the ground) for one robot (`SCALAR`) or for many at
once (`ARRAY`), and `sensor_reading` is what the sensors read at a sample.  The simulator
node only paces these against the wall clock, feeds them commands and publishes what they
return; the in-process loops of `twbmr_ros.core.simulator` call the same functions.
"""

from dataclasses import dataclass
import math
from typing import NamedTuple, Optional, Tuple

import numpy as np

from ..physics.actuators import (check_motor_delay, drive, initial_motor_state, MotorConfig,
                                 MotorState)
from ..physics.contact import contact_forces
from ..physics.description import robot_description
from ..physics.ideal_sensors import body_orientation, body_rates, specific_force, yaw_orientation
from ..physics.model import (Coefficients, Dynamics, MODEL_VARIANTS, rk4_step,
                             second_derivatives, State, wheel_angles)
from ..physics.robot import RobotParams
from ..physics.sensor_models import body_angular_acceleration, imu_rate, imu_steps, SensingConfig
from ..physics.slip import (Friction, lateral_skid, ROLLING, slip_step, SlipModel,
                            wheel_accelerations, Wheels)
from ..physics.terrain import Plane, plane, stack_planes, Terrain, to_odom
from ..settings import (ANY_FINITE, between, build, InconsistentParametersError, nested,
                        NON_NEGATIVE, one_of, ParameterError, POSITIVE, Rule, setting, specs,
                        steps_between, validate_fields)
from ..xp import ARRAY, SCALAR

NANOSECONDS = 1_000_000_000
HALF_PI = 0.5 * math.pi
UPRIGHT_RANGE = Rule('|pitch| < pi/2 (above the ground)', lambda v: abs(v) < 0.5 * math.pi,
                     low=-0.5 * math.pi, high=0.5 * math.pi)


@dataclass(frozen=True)
class InitialState:
    """The state the simulation starts from and returns to on a reset (SI units)."""

    x: float = setting(0.0, 'm', 'initial x_C of the axle centre in odom', ANY_FINITE,
                       name='initial_state.x')
    """Axle centre x_C in odom (m)."""
    y: float = setting(0.0, 'm', 'initial y_C of the axle centre in odom', ANY_FINITE,
                       name='initial_state.y')
    """Axle centre y_C in odom (m)."""
    yaw: float = setting(0.0, 'rad', 'initial yaw psi', ANY_FINITE, name='initial_state.yaw')
    """Yaw psi (rad)."""
    pitch: float = setting(0.0, 'rad', 'initial pitch theta, positive forward', UPRIGHT_RANGE,
                           name='initial_state.pitch')
    """Pitch theta (rad), |pitch| < pi/2."""
    velocity: float = setting(0.0, 'm/s', 'initial forward speed', ANY_FINITE,
                              name='initial_state.velocity')
    """Forward speed v (m/s)."""
    pitch_rate: float = setting(0.0, 'rad/s', 'initial pitch rate', ANY_FINITE,
                                name='initial_state.pitch_rate')
    """Pitch rate theta' (rad/s)."""
    yaw_rate: float = setting(0.0, 'rad/s', 'initial yaw rate', ANY_FINITE,
                              name='initial_state.yaw_rate')
    """Yaw rate psi' (rad/s)."""

    def __post_init__(self):
        validate_fields(self)

    @classmethod
    def of(cls, state: State) -> 'InitialState':
        """Return the initial state of a `State` (its travel ``x`` starts from zero)."""
        return cls(x=state.x_c, y=state.y_c, yaw=state.yaw, pitch=state.pitch,
                   velocity=state.velocity, pitch_rate=state.pitch_rate,
                   yaw_rate=state.yaw_rate)

    @property
    def state(self) -> State:
        """Return the model `State` (travel x = 0)."""
        return State(x_c=self.x, y_c=self.y, x=0.0, pitch=self.pitch, yaw=self.yaw,
                     velocity=self.velocity, pitch_rate=self.pitch_rate,
                     yaw_rate=self.yaw_rate)


def _frame_name(value: str) -> bool:
    return bool(value) and not value.startswith('/') and not any(c.isspace() for c in value)


FRAME_NAME = Rule('a frame name: not empty, no leading /, no white space', _frame_name)
FRAME_PREFIX = Rule('empty, or a prefix without a leading / or white space',
                    lambda value: value == '' or _frame_name(value))


def _robot_name(value: str) -> bool:
    return (bool(value) and (value[0].isalpha() or value[0] == '_')
            and all(c.isalnum() or c == '_' for c in value))


ROBOT_NAME = Rule('names of ROS namespaces (letters, digits, _; not starting with a digit), '
                  'each once', _robot_name)


@dataclass(frozen=True)
class Frames:
    """The frame ids the simulator writes for one robot (messages, /tf, the URDF)."""

    odom_frame: str = setting('odom', '', 'frame of odom and of the odom -> base /tf (REP 105)',
                              FRAME_NAME)
    """Fixed frame of the odometry."""
    base_frame: str = setting('base_link', '', "the robot's base frame: the chassis {C} on "
                              'the ground under the axle centre', FRAME_NAME)
    """Base frame (child of odom)."""
    imu_frame: str = setting('imu_link', '', "frame of imu: the body frame {B} at the body's "
                             'centre of mass', FRAME_NAME)
    """IMU frame."""
    frame_prefix: str = setting('', '', 'prepended to every frame id the simulator writes '
                                '(robot1/ for a robot in namespace /robot1); a named robot '
                                'adds <name>/', FRAME_PREFIX)
    """Prefix of every frame id."""

    def __post_init__(self):
        validate_fields(self)

    @property
    def odom(self) -> str:
        """Return the odom frame id with its prefix."""
        return self.frame_prefix + self.odom_frame

    @property
    def base(self) -> str:
        """Return the base frame id with its prefix."""
        return self.frame_prefix + self.base_frame

    @property
    def imu(self) -> str:
        """Return the imu frame id with its prefix."""
        return self.frame_prefix + self.imu_frame


class StepLimits(NamedTuple):
    """What one physics step needs of the configuration (see `SimulatorConfig.step_limits`)."""

    physics_period: float
    """Integration step (s)."""
    max_wheel_torque: float
    """Motor limit (N m)."""
    torque_timeout_steps: int
    """Command age (physics steps) beyond which the motors get zero torque."""
    disturbance_duration: float
    """How long a disturbance holds (s; 0 = until replaced)."""
    disturbance_steps: int
    """The same in physics steps, rounded up."""
    motor: MotorConfig = MotorConfig()
    """The DC motor model between the command and the wheel (off by default)."""


@dataclass(frozen=True)
class SimulatorConfig:
    """
    Validated simulator configuration; each field's setting gives its unit and rule.

    Derived on construction: ``step_limits`` (`StepLimits`, what `physics_step` needs),
    ``steps_per_publish``, ``steps_per_clock`` and ``steps_per_imu`` (int: physics steps
    between two publish periods, two /clock messages and two IMU samples).
    """

    robot: RobotParams = nested(RobotParams, per_robot=True)
    """Physical parameters."""
    physics_rate: float = setting(
        1000.0, 'Hz', 'rate of the fixed-step RK4 integration',
        between(0.001, 1e6, '0.001 to 1e6, an integer multiple of publish_rate and '
                'clock_rate'), read_only=True)
    """Integration rate (Hz)."""
    publish_rate: float = setting(200.0, 'Hz', 'rate of odom, imu and joint_states',
                                  Rule('> 0, divides physics_rate', lambda v: v > 0.0, low=0.0),
                                  read_only=True)
    """Sensor publication rate (Hz)."""
    clock_rate: float = setting(200.0, 'Hz', 'rate of /clock when publish_clock is true',
                                Rule('> 0, divides physics_rate (never faster than the '
                                     'physics)', lambda v: v > 0.0, low=0.0), read_only=True)
    """/clock publication rate (Hz)."""
    publish_clock: bool = setting(True, '', 'publish simulation time on /clock')
    """Whether /clock is published."""
    model: str = setting('exact', '', 'dynamics: ' + ', '.join(MODEL_VARIANTS),
                         one_of(MODEL_VARIANTS), per_robot=True)
    """Model variant, one of MODEL_VARIANTS."""
    start: InitialState = nested(InitialState, per_robot=True)
    """State at t = 0 and after a reset."""
    terrain: Terrain = nested(Terrain, per_robot=True)
    """The ground: an inclined plane (flat by default)."""
    max_wheel_torque: float = setting(20.0, 'N m', 'commands are clipped to +- this',
                                      POSITIVE, per_robot=True)
    """Torque limit of each motor (N m)."""
    torque_timeout: float = setting(0.5, 's', 'simulation time without a fresh command after '
                                    'which the motors get zero torque', POSITIVE,
                                    per_robot=True)
    """Command age after which torques go to zero (s, simulation time)."""
    real_time_factor: float = setting(1.0, '', 'simulation speed: 1.0 paced to the wall '
                                      'clock, 0.0 as fast as possible', NON_NEGATIVE)
    """Simulation time per wall time; 0 = as fast as possible."""
    lockstep: bool = setting(False, '', 'after each published sample wait for the '
                             'wheel_torques answering it (header.stamp >= the sample stamp) '
                             'before integrating on')
    """Wait for the controller's answer to each sample."""
    lockstep_timeout: float = setting(0.0, 's', 'wall time to wait for a lockstep answer '
                                      'before going on with the last command (a watchdog; '
                                      '0: wait as long as a controller is there)', NON_NEGATIVE)
    """Longest wait for a lockstep answer (s, wall time; 0 = no limit)."""
    disturbance_duration: float = setting(0.01, 's', 'simulation time a disturbance_torques '
                                          'message stays in force (0: until the next '
                                          'message)', NON_NEGATIVE, per_robot=True)
    """How long a disturbance stays in force (s, simulation time; 0 = until replaced)."""
    start_paused: bool = setting(False, '', 'publish the initial state and wait paused for '
                                 '~/pause false or ~/step', read_only=True)
    """Start paused."""
    startup_timeout: float = setting(10.0, 's', 'before the first step, wait this long (wall '
                                     'time) at most for a controller to answer the first '
                                     'sample (one that is there, its wheel_torques publisher '
                                     'matched, is waited for on as lockstep waits); 0: start '
                                     'at once', NON_NEGATIVE, read_only=True)
    """Longest start-up wait for the controllers (s, wall time)."""
    publish_tf: bool = setting(True, '', 'broadcast odom -> base_link on /tf for every '
                               'published sample', read_only=True)
    """Whether /tf is published."""
    frames: Frames = nested(Frames, read_only=True, per_robot=True)
    """Frame ids."""
    motor: MotorConfig = nested(MotorConfig, per_robot=True)
    """The wheel drives (off by default: the command reaches the wheel)."""
    sensors: SensingConfig = nested(SensingConfig)
    """The sensor models (all off by default: exact sensors) and the noise seed."""
    robots: Tuple[str, ...] = setting((), '', 'names of the robots to simulate, each in its '
                                      'own namespace /<name>/ with its own frames <name>/ '
                                      'and optional <name>.<parameter> overrides; empty: one '
                                      "robot as the node's own", ROBOT_NAME, read_only=True,
                                      array_of='string')
    """Names of the simulated robots (empty: one unnamed robot)."""

    def __post_init__(self):
        validate_fields(self)
        # The number of physics steps between two publish periods and two /clock messages.
        object.__setattr__(self, 'steps_per_publish',
                           steps_between('publish_rate', self.publish_rate, self.physics_rate))
        object.__setattr__(self, 'steps_per_clock',
                           steps_between('clock_rate', self.clock_rate, self.physics_rate))
        # The number of physics steps between two IMU samples (int).
        object.__setattr__(self, 'steps_per_imu', imu_steps(self.sensors.imu, self.physics_rate,
                                                            self.publish_rate))
        rate = imu_rate(self.sensors.imu, self.publish_rate)
        ratio = rate / self.publish_rate
        if abs(ratio - round(ratio)) > 1e-9 * ratio or round(ratio) < 1:
            raise InconsistentParametersError(
                f'imu_rate ({rate} Hz) must be a whole multiple of publish_rate '
                f'({self.publish_rate} Hz): the IMU is the fastest sensor, the controller '
                f'answers each of its samples; imu_rate / publish_rate = {ratio:g}')
        check_motor_delay(self.motor, self.physics_rate)
        delay = self.sensors.latency.sensor_delay / self.publish_rate
        if delay > 1.0:
            raise InconsistentParametersError(
                f'sensor_delay ({self.sensors.latency.sensor_delay} publish periods) must not '
                f'exceed 1 s: {delay:g} s at publish_rate {self.publish_rate:g} Hz')
        if len(set(self.robots)) != len(self.robots):
            raise InconsistentParametersError(f'robots must name each robot once, got '
                                              f'{list(self.robots)}')
        object.__setattr__(self, 'step_limits', StepLimits(
            physics_period=self.physics_period, max_wheel_torque=self.max_wheel_torque,
            torque_timeout_steps=self.timeout_steps(self.torque_timeout),
            disturbance_duration=self.disturbance_duration,
            disturbance_steps=self.timeout_steps(self.disturbance_duration),
            motor=self.motor))

    @property
    def initial_state(self) -> State:
        """Return the model state at t = 0 and after a reset."""
        return self.start.state

    @property
    def physics_period(self) -> float:
        """Return the integration step (s)."""
        return 1.0 / self.physics_rate

    @property
    def imu_per_publish(self) -> int:
        """Return the number of IMU samples per publish period (1: the same rate)."""
        return self.steps_per_publish // self.steps_per_imu

    def step_nanoseconds(self, step: int) -> int:
        """Return the simulation time of physics step ``step`` in integer nanoseconds."""
        return (step * NANOSECONDS * 1000) // int(round(self.physics_rate * 1000))

    def timeout_steps(self, seconds: float) -> int:
        """Return a duration (s, simulation time) in whole physics steps, rounded up."""
        return int(math.ceil(seconds * self.physics_rate - 1e-9))


SIMULATOR_SETTINGS = specs(SimulatorConfig)
"""Every parameter of the simulator node: names, defaults, units, rules."""


ROBOT_SETTINGS = tuple(spec for spec in SIMULATOR_SETTINGS if spec.per_robot)
"""The settings of one robot, which each named robot may override (``<name>.<setting>``)."""


def simulator_config_from_mapping(values) -> SimulatorConfig:
    """
    Build and validate a `SimulatorConfig` from ROS parameter values by name.

    Raises
    ------
    ParameterError
        A subclass naming the parameter and the rule it breaks.

    """
    return build(SimulatorConfig, values)


def robot_defaults(values, name: str) -> dict:
    """Return the defaults of robot ``name``'s settings: the global values, its own frames."""
    defaults = dict(values)
    defaults['frame_prefix'] = values.get('frame_prefix', '') + f'{name}/'
    return defaults


def robot_configs(config: SimulatorConfig, values) -> Tuple[Tuple[str, SimulatorConfig], ...]:
    """
    Return ``(name, config)`` of every simulated robot.

    Without ``robots`` that is one robot named ``''``, the node's own configuration; a
    named robot's configuration takes ``<name>.<setting>`` where given, else the global value
    (its frame prefix defaults to ``<frame_prefix><name>/``).

    Raises
    ------
    ParameterError
        A subclass naming the robot's parameter and the rule.

    """
    if not config.robots:
        return (('', config),)
    return tuple((name, build(SimulatorConfig, values, prefix=f'{name}.',
                              defaults=robot_defaults(values, name)))
                 for name in config.robots)


class TimedInput(NamedTuple):
    """Wheel torques ``(left, right)`` (N m) in force from physics step ``step``."""

    torques: Tuple[float, float] = (0.0, 0.0)
    step: int = -1


class SimulationState(NamedTuple):
    """
    Everything the simulation carries from one physics step to the next.

    For one robot the fields are floats, a `State` and a bool; for N robots (`ARRAY`) the
    state is an array of shape (8, N), the torques pairs of arrays and ``fallen`` an array.
    """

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
    motor: Optional[MotorState] = None
    """The motor model's lag and delay line (None while the model is off or not started)."""
    saturated: Tuple[bool, bool] = (False, False)
    """Whether each motor's command lay outside its torque-speed envelope over the step."""
    wheels: Optional[Wheels] = None
    """The wheels' spin past the rolling one and their modes, on a ground where they may slip
    (`twbmr_ros.core.physics.slip.Wheels`; one robot); None where they never slip."""
    skidding: bool = False
    """At the end of the step the turn needed more lateral force than the friction gives
    (`twbmr_ros.core.physics.slip.lateral_skid`: unmodelled, the wheels keep their track)."""
    unresolved: bool = False
    """More stick-slip events fell in the step than it locates (`slip.MAX_EVENTS`)."""


def initial_simulation(config: SimulatorConfig, step: int = 0) -> SimulationState:
    """Return the simulation at the configured initial state, at physics step ``step``."""
    return SimulationState(step=step, state=config.initial_state,
                           wheels=Wheels() if config.terrain.slips else None)


def slip_model(config: SimulatorConfig, dynamics: Dynamics) -> Optional[SlipModel]:
    """
    Return what the slipping equations need of a robot, or None on a ground that never slips.

    Parameters
    ----------
    config : SimulatorConfig
        The robot's configuration (its ``terrain.friction`` and ``terrain.kinetic_friction``).
    dynamics : Dynamics
        Its model (the constants of its variant, its ground).

    Returns
    -------
    SlipModel or None
        None for ``terrain.friction`` = .inf: the rolling model, bit for bit.

    """
    return terrain_slip_model(dynamics.params, dynamics.co, config.terrain)


def terrain_slip_model(params: RobotParams, co: Coefficients,
                       terrain: Terrain) -> Optional[SlipModel]:
    """
    Return what the slipping equations need of a robot on ``terrain``, or None.

    Parameters
    ----------
    params : RobotParams
        The robot.
    co : Coefficients
        Its model's constants on that ground (`twbmr_ros.core.physics.model.coefficients`).
    terrain : Terrain
        The ground: its plane, ``friction`` and ``kinetic_friction``.

    Returns
    -------
    SlipModel or None
        None for ``terrain.friction`` = .inf (the wheels never slip).

    """
    if not terrain.slips:
        return None
    return SlipModel(params, co, plane(terrain), Friction(terrain.friction, terrain.kinetic))


class ContactArrays(NamedTuple):
    """The robot parameters `contact_forces` reads, of M robots (arrays (M,); SI units)."""

    body_mass: np.ndarray
    wheel_mass: np.ndarray
    pendulum_length: np.ndarray
    wheel_radius: np.ndarray
    wheel_distance: np.ndarray
    wheel_inertia_axle: np.ndarray
    axle_damping: np.ndarray
    body_inertia: tuple
    """(I1, I2, I3), three arrays (M,)."""
    gravity: np.ndarray


class BatchSlip(NamedTuple):
    """
    N robots (`ARRAY`) of which some stand on a ground where their wheels may slip.

    Made by `batch_slip`; `physics_step` on arrays takes it as its ``slip``.
    """

    models: tuple
    """Per robot its `SlipModel`, None where it never slips (length N)."""
    finite: np.ndarray
    """The indices of the robots with a model (M,), in order."""
    every: bool
    """Every robot has one (M = N)."""
    params: ContactArrays
    """The parameters of those M robots."""
    ground: Plane
    """Their planes (arrays (M,))."""
    static: np.ndarray
    """Their mu (M,)."""


def batch_slip(models) -> Optional[BatchSlip]:
    """
    Return the `BatchSlip` of N robots' slip models, or None where none of them slips.

    Parameters
    ----------
    models : sequence of SlipModel or None
        Per robot (`terrain_slip_model`, `slip_model`).

    Returns
    -------
    BatchSlip or None
        None for a batch on grounds that never slip: the rolling model, bit for bit.

    """
    models = tuple(models)
    finite = np.array([i for i, model in enumerate(models) if model is not None],
                      dtype=np.intp)
    if not finite.size:
        return None
    chosen = [models[i] for i in finite]
    robots = [model.params for model in chosen]
    params = ContactArrays(
        **{name: np.array([getattr(robot, name) for robot in robots], dtype=float)
           for name in ContactArrays._fields if name != 'body_inertia'},
        body_inertia=tuple(np.array([robot.body_inertia[k] for robot in robots], dtype=float)
                           for k in range(3)))
    return BatchSlip(models, finite, finite.size == len(models), params,
                     stack_planes([model.ground for model in chosen]),
                     np.array([model.friction.static for model in chosen], dtype=float))


def _rolling_wheels(n: int) -> Wheels:
    """Return the wheels of N robots rolling at the rolling angles (arrays (N,))."""
    return Wheels((np.zeros(n), np.zeros(n)), (np.zeros(n), np.zeros(n)),
                  (np.zeros(n, dtype=np.int64), np.zeros(n, dtype=np.int64)))


def _wheels_now(slip, sim: SimulationState) -> Optional[Wheels]:
    """Return the wheels a step starts from: rolling ones where the ground just got a grip."""
    if isinstance(slip, BatchSlip):
        return _rolling_wheels(len(slip.models)) if sim.wheels is None else sim.wheels
    if slip is not None:
        return Wheels() if sim.wheels is None else sim.wheels
    if sim.wheels is None or sim.wheels.modes == (ROLLING, ROLLING):
        return sim.wheels
    return sim.wheels._replace(offset_rates=(0.0, 0.0), modes=(ROLLING, ROLLING))


ZERO_TORQUES = (0.0, 0.0)


def motor_torques(limits: StepLimits, command: TimedInput, step: int, xp=SCALAR):
    """Torques the motors apply at ``step``: the command clipped, or zero once stale."""
    if command.step < 0 or (step - command.step) > limits.torque_timeout_steps:
        return ZERO_TORQUES
    limit = limits.max_wheel_torque
    return (xp.clip(command.torques[0], limit), xp.clip(command.torques[1], limit))


def disturbance_torques(limits: StepLimits, disturbance: TimedInput, step: int):
    """Disturbance torques in force at ``step`` (zero before its step and after the duration)."""
    if disturbance.step < 0 or step < disturbance.step:
        return ZERO_TORQUES
    if limits.disturbance_duration > 0.0 and (
            step - disturbance.step) >= limits.disturbance_steps:
        return ZERO_TORQUES
    return disturbance.torques


def physics_step(co, limits: StepLimits, sim: SimulationState, command: TimedInput,
                 disturbance: TimedInput = TimedInput(), xp=SCALAR,
                 slip: Optional[SlipModel] = None, tilted: bool = True) -> SimulationState:
    """
    One physics step from ``sim`` (pure: returns a new `SimulationState`).

    Parameters
    ----------
    co : Coefficients
        The model's constants (`Dynamics.co`, or stacked arrays for N robots).
    limits : StepLimits
        Period and limits (`SimulatorConfig.step_limits`).
    sim : SimulationState
        The simulation at step k.
    command : TimedInput
        The latest motor command and the step from which it holds.
    disturbance : TimedInput
        The latest disturbance and the step at which it arrived.
    xp : ScalarMath or ArrayMath
        `SCALAR` for one robot, `ARRAY` for N (see `twbmr_ros.core.xp`).
    slip : SlipModel or BatchSlip, optional
        One robot on a ground where its wheels may slip (`slip_model`): the step is
        `twbmr_ros.core.physics.slip.slip_step` (the stick-slip events located within it),
        ``sim.wheels`` carries the wheels' own spin.  N robots (`ARRAY`) of which some may
        slip (`batch_slip`): the rolling step of all, and the one robot's `slip_step` for
        those whose wheels slip or lose their grip in it (bit for bit the one robot's);
        ``sim.wheels`` holds arrays (N,).  None: the rolling model.
    tilted : bool
        Whether the slope's terms are added: ``is_tilted(co, xp)``
        (`twbmr_ros.core.physics.model.is_tilted`), which the holder of ``co`` decides once
        (the engine when it is built); False only where they are zero (the flat floor), True
        is exact on any ground.

    Returns
    -------
    SimulationState
        The simulation at step k + 1.  Once the body reaches the ground (|pitch| >= pi/2)
        it lies there: pitch is held at +-pi/2, every rate is zero and the wheels roll.

    """
    applied = motor_torques(limits, command, sim.step, xp)
    motor, saturated = sim.motor, sim.saturated
    wheels = _wheels_now(slip, sim)
    if limits.motor.enabled:
        state = sim.state
        if motor is None:
            motor = initial_motor_state(limits.motor, xp, like=state[5])
        # The motors turn with the body: their speed is the wheel rate minus the pitch rate.
        v_r, w_d = state[5] * co.inv_r, state[7] * co.half_d_over_r
        speeds = (v_r - w_d - state[6], v_r + w_d - state[6])
        if wheels is not None:          # a slipping wheel spins at its own rate
            speeds = (speeds[0] + wheels.offset_rates[0], speeds[1] + wheels.offset_rates[1])
        motor, applied, saturated = drive(limits.motor, motor, applied, speeds,
                                          limits.physics_period, xp)
    extra = disturbance_torques(limits, disturbance, sim.step)
    if xp.all_of(sim.fallen):
        return sim._replace(step=sim.step + 1, applied=applied, disturbance=extra, motor=motor,
                            saturated=saturated, wheels=wheels, skidding=False,
                            unresolved=False)
    old = sim.state
    t_left, t_right = applied[0] + extra[0], applied[1] + extra[1]
    if slip is not None and xp is SCALAR:
        return _slip_physics_step(slip, limits, sim, wheels, applied, extra, motor, saturated)
    if xp.physics_kernel is not None:
        # The same integration and fall, compiled (twbmr_ros.core.simulator.kernel).
        new, fallen = xp.physics_kernel(co, old, sim.fallen, t_left, t_right,
                                        limits.physics_period, tilted)
        rolled = SimulationState(step=sim.step + 1, state=new, applied=applied,
                                 disturbance=extra, fallen=fallen, motor=motor,
                                 saturated=saturated)
        return rolled if slip is None else _batch_slip_step(slip, co, limits, sim, wheels,
                                                            rolled)
    new = rk4_step(co, old, t_left, t_right, limits.physics_period, xp.sin, xp.cos, tilted)
    finite = xp.all_finite(new)
    down = xp.not_(finite) | (xp.absolute(new[3]) >= HALF_PI)
    fallen = sim.fallen
    if xp.any_of(down):
        down = down & xp.not_(fallen)
        pitch = xp.where(xp.isfinite(new[3]), new[3], old[3])
        base = [xp.where(finite, value, before) for value, before in zip(new, old)]
        landed = (base[0], base[1], base[2], xp.copysign(HALF_PI, pitch), base[4],
                  0.0, 0.0, 0.0)
        new = tuple(xp.where(down, on_ground, value) for on_ground, value in zip(landed, new))
        fallen = fallen | down
    if xp.any_of(sim.fallen):
        new = tuple(xp.where(sim.fallen, before, value) for before, value in zip(old, new))
    rolled = SimulationState(step=sim.step + 1, state=xp.pack(new, old), applied=applied,
                             disturbance=extra, fallen=fallen, motor=motor,
                             saturated=saturated, wheels=wheels)
    return rolled if slip is None else _batch_slip_step(slip, co, limits, sim, wheels, rolled)


def _slip_physics_step(slip: SlipModel, limits: StepLimits, sim: SimulationState,
                       wheels: Wheels, applied, extra, motor, saturated) -> SimulationState:
    """`physics_step`'s integration and fall for one robot whose wheels may slip."""
    old = sim.state
    torques = (applied[0] + extra[0], applied[1] + extra[1])
    stepped = slip_step(slip, old, wheels, torques, limits.physics_period)
    before, new, wheels = wheels, State(*map(float, stepped.state)), stepped.wheels
    wheels = Wheels(tuple(map(float, wheels.offsets)), tuple(map(float, wheels.offset_rates)),
                    wheels.modes)
    finite = all(map(math.isfinite, new)) and all(map(math.isfinite, wheels.offset_rates))
    if not finite or abs(new.pitch) >= HALF_PI:
        # on the ground: at rest, the wheels at the angles they had
        base = new if finite else old
        pitch = new.pitch if math.isfinite(new.pitch) else old.pitch
        landed = base._replace(pitch=math.copysign(HALF_PI, pitch), velocity=0.0,
                               pitch_rate=0.0, yaw_rate=0.0)
        offsets = wheels.offsets if finite else before.offsets
        return SimulationState(step=sim.step + 1, state=landed, applied=applied,
                               disturbance=extra, fallen=True, motor=motor,
                               saturated=saturated, wheels=Wheels(offsets))
    skidding = lateral_skid(slip, new, wheel_accelerations(slip, new, wheels, torques),
                            torques)
    return SimulationState(step=sim.step + 1, state=new, applied=applied, disturbance=extra,
                           fallen=False, motor=motor, saturated=saturated, wheels=wheels,
                           skidding=skidding, unresolved=stepped.unresolved)


GRIP_SLACK = 1e-9
"""The batch takes a rolling wheel's step as it is where its grip exceeds its demand by this
fraction of both (else the robot's step is `slip_step`'s, which decides exactly)."""


def _element(value, index: int) -> float:
    """Return robot ``index``'s value of a number or an array (N,), as a float."""
    return float(value[index]) if np.ndim(value) else float(value)


def _batch_slip_step(slip: BatchSlip, co, limits: StepLimits, sim: SimulationState,
                     wheels: Wheels, rolled: SimulationState) -> SimulationState:
    """
    `physics_step` of N robots of which some may slip, from their rolling step ``rolled``.

    The robots whose wheels both rolled and still grip at the step's end with room to spare
    (`GRIP_SLACK`) keep the rolling step, as `slip_step` does for them; the others (a wheel
    slipping, a grip lost, a fall) take the one robot's step again, `slip_step` through
    `_slip_physics_step`: the same code, so robot i of the batch is the one robot bit for
    bit.  The lateral skid of each is `lateral_skid`'s.
    """
    n = len(slip.models)
    pick = slice(None) if slip.every else slip.finite
    new = rolled.state
    rows = new[:, pick]
    total = (rolled.applied[0] + rolled.disturbance[0], rolled.applied[1] + rolled.disturbance[1])
    torques = tuple(np.broadcast_to(t, (n,))[pick] for t in total)
    part = co if slip.every else Coefficients(*(field[pick] for field in co))
    th, psi = rows[3], rows[4]
    acc = second_derivatives(part, np.sin(th), np.cos(th), rows[5], rows[6], rows[7],
                             torques[0], torques[1], np.sin(psi), np.cos(psi))
    forces = contact_forces(slip.params, slip.ground, rows, acc, torques, ARRAY)
    mu = slip.static
    with np.errstate(invalid='ignore'):
        grip = ((wheels.modes[0][pick] == ROLLING) & (wheels.modes[1][pick] == ROLLING)
                & np.logical_not(np.broadcast_to(rolled.fallen, (n,))[pick]))
        for normal, traction in ((forces.normal_left, forces.traction_left),
                                 (forces.normal_right, forces.traction_right)):
            held, needed = mu * normal, np.abs(traction)
            grip &= held - needed > GRIP_SLACK * (np.abs(held) + needed)
        skid = np.abs(forces.lateral) > mu * (forces.normal_left + forces.normal_right)
    skidding, unresolved = np.zeros(n, dtype=bool), np.zeros(n, dtype=bool)
    skidding[pick] = grip & skid
    redo = np.flatnonzero(np.logical_not(grip | np.broadcast_to(sim.fallen, (n,))[pick]))
    if not slip.every:
        redo = slip.finite[redo]
    if not redo.size:
        return rolled._replace(wheels=wheels, skidding=skidding, unresolved=unresolved)
    new, fallen = new.copy(), np.array(np.broadcast_to(rolled.fallen, (n,)), dtype=bool)
    offsets, rates, modes = ([np.array(side) for side in group] for group in wheels)
    for j in redo.tolist():
        one = SimulationState(step=sim.step, state=State(*sim.state[:, j].tolist()))
        got = _slip_physics_step(
            slip.models[j], limits, one,
            Wheels((float(offsets[0][j]), float(offsets[1][j])),
                   (float(rates[0][j]), float(rates[1][j])), (int(modes[0][j]), int(modes[1][j]))),
            tuple(_element(t, j) for t in rolled.applied),
            tuple(_element(t, j) for t in rolled.disturbance), None, (False, False))
        new[:, j], fallen[j] = got.state, got.fallen
        for k in (0, 1):
            offsets[k][j], rates[k][j] = got.wheels.offsets[k], got.wheels.offset_rates[k]
            modes[k][j] = got.wheels.modes[k]
        skidding[j], unresolved[j] = got.skidding, got.unresolved
    return rolled._replace(state=new, fallen=fallen,
                           wheels=Wheels(tuple(offsets), tuple(rates), tuple(modes)),
                           skidding=skidding, unresolved=unresolved)


def _slipping_accelerations(slip: BatchSlip, sim: SimulationState, total, acc) -> tuple:
    """Return ``acc`` (N robots' rolling accelerations) with the slipping robots' own."""
    modes = sim.wheels.modes
    slipping = np.flatnonzero((modes[0] != ROLLING) | (modes[1] != ROLLING))
    if not slipping.size:
        return acc
    acc = tuple(np.array(a, dtype=float) for a in acc)
    wheels = sim.wheels
    for j in slipping.tolist():
        got = wheel_accelerations(
            slip.models[j], State(*sim.state[:, j].tolist()),
            Wheels(tuple(float(a[j]) for a in wheels.offsets),
                   tuple(float(a[j]) for a in wheels.offset_rates),
                   tuple(int(m[j]) for m in modes)),
            tuple(_element(t, j) for t in total))
        for a, value in zip(acc, (got.x_dd, got.pitch_dd, got.yaw_dd)):
            a[j] = value
    return acc


class SensorReading(NamedTuple):
    """What the simulated sensors read at one instant (SI units, REP 103/145 axes)."""

    position: Tuple[float, float]
    """Axle centre's x, y in odom (m): (x_C, y_C) on the flat floor, ``R_P (x_C, y_C, 0)``
    on a slope (`twbmr_ros.core.physics.terrain.to_odom`)."""
    yaw_orientation: Tuple[float, float, float, float]
    """Chassis orientation ``R_P Rz(psi)`` as a quaternion (x, y, z, w)."""
    velocity: float
    """Forward speed v (m/s), in base_link."""
    yaw_rate: float
    """Yaw rate psi' (rad/s)."""
    orientation: Tuple[float, float, float, float]
    """Body orientation ``R_P Rz(psi) Ry(theta)`` as a quaternion (x, y, z, w)."""
    angular_velocity: Tuple[float, float, float]
    """Body rates in {B}, eq. (8) (rad/s)."""
    linear_acceleration: Tuple[float, float, float]
    """Specific force at the centre of mass in {B} (m/s^2)."""
    wheel_positions: Tuple[float, float]
    """Wheel angles (gamma_L, gamma_R) of eq. (6) (rad)."""
    wheel_velocities: Tuple[float, float]
    """Wheel rates (rad/s)."""
    wheel_efforts: Tuple[float, float]
    """Motor torques applied over the last step (N m)."""
    pitch: float
    """Body pitch theta (rad), the body_pitch_joint position."""
    pitch_rate: float
    """Pitch rate theta' (rad/s)."""
    angular_acceleration: Tuple[float, float, float] = (0.0, 0.0, 0.0)
    """Body angular acceleration in {B} (rad/s^2), for an IMU away from the centre of mass."""
    height: float = 0.0
    """The axle centre's ground point's z in odom (m): the height on the plane (0 when flat)."""


def accelerations_now(dynamics: Dynamics, sim: SimulationState,
                      slip: Optional[SlipModel] = None) -> tuple:
    """
    Return one robot's ``(x'', theta'', psi'')`` at ``sim``'s instant (SI units).

    With the torques (motor plus disturbance) of the physics step that ended there; the
    rolling model's, or the slipping equations' in the wheels' modes where ``slip`` is given
    (`slip_model`); a body lying on the ground is at rest (zeros).
    """
    if sim.fallen:
        return (0.0, 0.0, 0.0)
    total = (sim.applied[0] + sim.disturbance[0], sim.applied[1] + sim.disturbance[1])
    if slip is None or sim.wheels is None or sim.wheels.modes == (ROLLING, ROLLING):
        return dynamics.accelerations(sim.state, total)     # rolling: the paper's, closed form
    got = wheel_accelerations(slip, sim.state, sim.wheels, total)
    return (float(got.x_dd), float(got.pitch_dd), float(got.yaw_dd))


def sensor_reading(dynamics: Dynamics, sim: SimulationState, xp=SCALAR,
                   slip: Optional[SlipModel] = None) -> SensorReading:
    """
    Return what the sensors read for the state of ``sim``.

    The accelerometer sees the accelerations at that instant with the torques (motor plus
    disturbance) in force over the step that ended there; a body lying on the ground is at
    rest.  For N robots (``xp`` `ARRAY`) ``dynamics`` is an `ArrayDynamics`, the state an
    array of shape (8, N) and every value read an array of shape (N,).  Where the wheels may
    slip (``sim.wheels``; ``slip``, `slip_model`) the encoders read each wheel's own spin
    (the rolling angle plus its offset) and the accelerometer the slipping equations'
    accelerations.
    """
    params, state = dynamics.params, sim.state
    if xp is not SCALAR:
        state = State(*state)
    total = (sim.applied[0] + sim.disturbance[0], sim.applied[1] + sim.disturbance[1])
    if xp is SCALAR:
        acc = accelerations_now(dynamics, sim, slip)
        efforts = (float(sim.applied[0]), float(sim.applied[1]))
    else:
        acc = dynamics.accelerations(state, total)
        if slip is not None and sim.wheels is not None:
            acc = _slipping_accelerations(slip, sim, total, acc)
        acc = tuple(xp.where(sim.fallen, 0.0, a) for a in acc)
        efforts = (xp.full(sim.applied[0], state.pitch), xp.full(sim.applied[1], state.pitch))
    positions, rates = wheel_angles(params, state)
    if sim.wheels is not None:
        wheels = sim.wheels
        positions = (positions[0] + wheels.offsets[0], positions[1] + wheels.offsets[1])
        rates = (rates[0] + wheels.offset_rates[0], rates[1] + wheels.offset_rates[1])
    ground = dynamics.plane
    x, y, z = to_odom(ground, state.x_c, state.y_c)
    return SensorReading(
        position=(x, y), yaw_orientation=yaw_orientation(state.yaw, xp, ground),
        velocity=state.velocity, yaw_rate=state.yaw_rate,
        orientation=body_orientation(state, xp, ground), angular_velocity=body_rates(state, xp),
        linear_acceleration=specific_force(params, state, acc, xp, ground),
        wheel_positions=positions, wheel_velocities=rates, wheel_efforts=efforts,
        pitch=state.pitch, pitch_rate=state.pitch_rate,
        angular_acceleration=body_angular_acceleration(state, acc, xp), height=z)


def description_for(values: dict, robot: str = '') -> str:
    """
    Return the URDF of the robot that these simulator parameter values describe.

    Parameters
    ----------
    values : dict
        ROS parameter values by name (robot.*, frames, max_wheel_torque; others ignored).
    robot : str
        A named robot ('' for the simulator's own robot).

    Raises
    ------
    ParameterError
        If a value breaks its rule, or the robot is not named in robots.

    """
    if robot:
        values = dict(values, robots=sorted(set(values.get('robots') or []) | {robot}))
    config = simulator_config_from_mapping(values)
    for name, robot_config in robot_configs(config, values):
        if name == robot:
            frames = robot_config.frames
            return robot_description(robot_config.robot, frame_prefix=frames.frame_prefix,
                                     base_frame=frames.base_frame, imu_frame=frames.imu_frame,
                                     max_wheel_torque=robot_config.max_wheel_torque)
    raise ParameterError(f'no robot named {robot!r}')
