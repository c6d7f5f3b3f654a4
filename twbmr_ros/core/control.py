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
Balancing and velocity-tracking control design, as pure functions (no rclpy).

The controller is a discrete-time LQR with integral action on the reduced state
``z = (theta, v, theta', psi')`` (pitch, forward speed, pitch rate, yaw rate); the travel ``x``
and the heading ``psi`` are not controlled, the robot tracks a speed and a yaw-rate reference.

Design, `design_lqr`:

1. `linearize` the exact model of Kim & Kwon (2015) -- the same `Dynamics.accelerations` the
   simulator integrates -- about the upright equilibrium at rest by central finite differences:
   ``z' = A z + B u`` with ``u = (T_L, T_R)``.
2. Discretise ``(A, B)`` for the control period ``T`` with a zero-order hold (the matrix
   exponential of the block matrix ``[[A, B], [0, 0]] T``).
3. Augment with the integrals ``xi_v`` of ``v - v_ref`` and ``xi_w`` of ``psi' - psi'_ref``,
   integrated by **forward Euler**, ``xi[k+1] = xi[k] + T (v[k] - v_ref[k])``, which is exactly
   what `control_step` computes, so the design model and the implementation agree.
4. Solve the discrete algebraic Riccati equation and take ``K = (R + B'PB)^-1 B'PA``.

At run time, `control_step` computes ``u = u_ff - K (z_aug - z_ref)`` where
``z_ref = (theta_ff, v_ref, 0, psi'_ref, 0, 0)`` and ``(theta_ff, u_ff)`` is the steady state of
the linear model at the reference speed and yaw rate (it only balances the axle friction), clips
each torque to the motor limit with conditional-integration anti-windup, and cuts the torque
when the robot has fallen.  The speed and yaw-rate references are clipped and rate-limited by
`shape_reference`, which is what keeps the pitch small for large speed steps.

Every function is pure: it returns new values and never changes its arguments.
"""

from dataclasses import dataclass, fields
import math
from typing import NamedTuple, Optional, Sequence, Tuple

import numpy as np
import scipy.linalg

from .model import Dynamics, State
from .params import NonFiniteParameterError, OutOfRangeParameterError, ParameterError
from .params import RobotParams, Setting


# --------------------------------------------------------------------------------------------
# Errors
# --------------------------------------------------------------------------------------------

class ControllerConfigError(ParameterError):
    """A controller setting breaks a rule; the message names the setting and the rule."""


class NonFiniteConfigError(ControllerConfigError, NonFiniteParameterError):
    """A controller setting is NaN or infinite."""


class OutOfRangeConfigError(ControllerConfigError, OutOfRangeParameterError):
    """A controller setting lies outside its allowed range."""


class ControlDesignError(ValueError):
    """The LQR design failed for this robot and these weights."""


class NotStabilisableError(ControlDesignError):
    """The linearised, augmented, discretised pair (A, B) is not stabilisable."""


class UnstableClosedLoopError(ControlDesignError):
    """The designed closed loop has an eigenvalue on or outside the unit circle."""


class InvalidTimeStepError(ValueError):
    """A time step passed to `control_step` is not a finite positive number."""


class InvalidMeasurementError(ValueError):
    """A measurement passed to `control_step` that is not 4 numbers."""


class InvalidImuError(ValueError):
    """An IMU sample that cannot be turned into a measurement (wrong length, non-finite, zero)."""


# --------------------------------------------------------------------------------------------
# Configuration
# --------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class ControllerConfig:
    """
    Settings of the balancing controller (SI units); validated and immutable.

    The LQR weights are those of the discrete cost
    ``sum_k z_aug[k]' Q z_aug[k] + u[k]' R u[k]`` with ``Q = diag(q_pitch, q_velocity,
    q_pitch_rate, q_yaw_rate, q_velocity_integral, q_yaw_rate_integral)`` and
    ``R = r_torque I``.  Construction raises a `ControllerConfigError` subclass naming the
    setting and the rule it breaks (see `validate_config`).
    """

    q_pitch: float = 100.0
    """Weight on the pitch error (1/rad^2)."""

    q_velocity: float = 100.0
    """Weight on the forward-speed error (s^2/m^2)."""

    q_pitch_rate: float = 1.0
    """Weight on the pitch rate (s^2/rad^2)."""

    q_yaw_rate: float = 10.0
    """Weight on the yaw-rate error (s^2/rad^2)."""

    q_velocity_integral: float = 3000.0
    """Weight on the integral of the forward-speed error, i.e. the travel error (1/m^2)."""

    q_yaw_rate_integral: float = 100.0
    """Weight on the integral of the yaw-rate error, i.e. the heading error (1/rad^2)."""

    r_torque: float = 1.0
    """Weight on each wheel torque (1/(N m)^2); must be > 0."""

    period: float = 0.005
    """Control period T (s) the gains are designed for."""

    max_speed: float = 2.5
    """Largest forward-speed reference magnitude (m/s); targets are clipped to it."""

    max_yaw_rate: float = 4.0
    """Largest yaw-rate reference magnitude (rad/s); targets are clipped to it."""

    max_acceleration: float = 0.6
    """
    Rate limit of the forward-speed reference (m/s^2).

    It sets the lean: accelerating at ``a`` needs a pitch of about ``a (m_B l + a11 r) /
    (m_B l g)``, 0.27 rad per m/s^2 for the default robot, so 0.6 m/s^2 keeps ``|pitch|``
    near 0.22 rad including the transient.  With these gains a 2 m/s step without the ramp
    asks for about 70 N m per wheel and leans past 1.3 rad; at the 20 N m limit it falls.
    """

    max_yaw_acceleration: float = 3.0
    """Rate limit of the yaw-rate reference (rad/s^2)."""

    max_wheel_torque: float = 20.0
    """Limit of each wheel torque command (N m); commands are clipped to +- this."""

    fall_angle: float = 0.7
    """Pitch magnitude (rad) beyond which the robot counts as fallen and gets zero torque."""

    command_timeout: float = 0.5
    """Age (s) after which a speed command is stale and the target becomes zero."""

    def __post_init__(self):
        for name, value in validate_config(self).items():
            object.__setattr__(self, name, value)

    def replace(self, **changes) -> 'ControllerConfig':
        """Return a copy with some fields changed (validated again)."""
        values = {f.name: getattr(self, f.name) for f in fields(self)}
        values.update(changes)
        return ControllerConfig(**values)


_WEIGHTS = ('q_pitch', 'q_velocity', 'q_pitch_rate', 'q_yaw_rate', 'q_velocity_integral',
            'q_yaw_rate_integral')
_POSITIVE = ('r_torque', 'period', 'max_speed', 'max_yaw_rate', 'max_acceleration',
             'max_yaw_acceleration', 'max_wheel_torque', 'command_timeout')


CONTROLLER_FIELDS = (
    ('q_pitch', '1/rad^2', '>= 0', 'LQR weight on the pitch error'),
    ('q_velocity', 's^2/m^2', '>= 0', 'LQR weight on the forward-speed error'),
    ('q_pitch_rate', 's^2/rad^2', '>= 0', 'LQR weight on the pitch rate'),
    ('q_yaw_rate', 's^2/rad^2', '>= 0', 'LQR weight on the yaw-rate error'),
    ('q_velocity_integral', '1/m^2', '>= 0', 'LQR weight on the integral of the speed error'),
    ('q_yaw_rate_integral', '1/rad^2', '>= 0',
     'LQR weight on the integral of the yaw-rate error'),
    ('r_torque', '1/(N m)^2', '> 0', 'LQR weight on each wheel torque'),
    ('period', 's', '> 0', 'control period the gains are designed for'),
    ('max_speed', 'm/s', '> 0', 'forward-speed targets are clipped to +- this'),
    ('max_yaw_rate', 'rad/s', '> 0', 'yaw-rate targets are clipped to +- this'),
    ('max_acceleration', 'm/s^2', '> 0', 'rate limit of the forward-speed reference'),
    ('max_yaw_acceleration', 'rad/s^2', '> 0', 'rate limit of the yaw-rate reference'),
    ('max_wheel_torque', 'N m', '> 0', 'wheel torque commands are clipped to +- this'),
    ('fall_angle', 'rad', '> 0 and < pi/2',
     'beyond this |pitch| the robot has fallen and gets zero torque'),
    ('command_timeout', 's', '> 0', 'a speed command older than this counts as zero'),
)
"""``(field, unit, rule, description)`` of every `ControllerConfig` field, in order."""


def controller_settings() -> Tuple[Setting, ...]:
    """Return the `ControllerConfig` fields as `Setting` rows (name = field name)."""
    defaults = ControllerConfig()
    return tuple(Setting(name, getattr(defaults, name), unit, description, rule=rule)
                 for name, unit, rule, description in CONTROLLER_FIELDS)


def controller_config_from_mapping(values) -> ControllerConfig:
    """
    Build a `ControllerConfig` from a mapping of field names to values.

    Parameters
    ----------
    values : Mapping[str, object]
        ``{'max_speed': 1.5, ...}``; missing names take their defaults, other keys are
        ignored.

    Returns
    -------
    ControllerConfig
        The validated configuration.

    Raises
    ------
    ControllerConfigError
        As `validate_config`.

    """
    return ControllerConfig(**{name: values[name] for name, _, _, _ in CONTROLLER_FIELDS
                               if name in values})


def validate_config(config) -> dict:
    """
    Check every field of a `ControllerConfig` and return them as floats.

    Rules: every value is a finite number; the weights ``q_*`` are >= 0; ``r_torque``, the
    period, the limits and the timeout are > 0; ``0 < fall_angle < pi/2``.

    Parameters
    ----------
    config : ControllerConfig
        The configuration (or any object with the same attributes).

    Returns
    -------
    dict
        ``{field name: float value}`` for every field.

    Raises
    ------
    ControllerConfigError
        If a value is not a number.
    NonFiniteConfigError
        If a value is NaN or infinite.
    OutOfRangeConfigError
        If a value breaks its range rule.

    """
    checked = {}
    for f in fields(ControllerConfig):
        value = getattr(config, f.name)
        if isinstance(value, bool):
            raise ControllerConfigError(f'{f.name} must be a number, got {value!r}')
        try:
            value = float(value)
        except (TypeError, ValueError):
            raise ControllerConfigError(f'{f.name} must be a number, got {value!r}') from None
        if not math.isfinite(value):
            raise NonFiniteConfigError(f'{f.name} must be finite, got {value}')
        if f.name in _WEIGHTS and not value >= 0.0:
            raise OutOfRangeConfigError(f'{f.name} must be >= 0, got {value}')
        if f.name in _POSITIVE and not value > 0.0:
            raise OutOfRangeConfigError(f'{f.name} must be > 0, got {value}')
        if f.name == 'fall_angle' and not 0.0 < value < 0.5 * math.pi:
            raise OutOfRangeConfigError(
                f'fall_angle must be > 0 and < pi/2 (1.5708 rad), got {value}')
        checked[f.name] = value
    return checked


# --------------------------------------------------------------------------------------------
# Linearisation and design
# --------------------------------------------------------------------------------------------

REDUCED_STATE = ('pitch', 'velocity', 'pitch_rate', 'yaw_rate')
"""Names of the reduced state z (rad, m/s, rad/s, rad/s), the rows/columns of A."""

AUGMENTED_STATE = REDUCED_STATE + ('velocity_integral', 'yaw_rate_integral')
"""Names of the augmented state (z, xi_v [m], xi_w [rad]), the columns of the gain K."""


def _reduced_derivative(dynamics: Dynamics, z, u) -> np.ndarray:
    """Time derivative of ``z = (theta, v, theta', psi')`` under torques ``u = (T_L, T_R)``."""
    state = State(pitch=z[0], velocity=z[1], pitch_rate=z[2], yaw_rate=z[3])
    x_dd, th_dd, psi_dd = dynamics.accelerations(state, (u[0], u[1]))
    return np.array([z[2], x_dd, th_dd, psi_dd])


def linearize(params: RobotParams, variant: str = 'exact',
              eps: float = 1e-6) -> Tuple[np.ndarray, np.ndarray]:
    """
    Continuous-time linearisation about the upright equilibrium at rest.

    Central finite differences of `Dynamics.accelerations` (the model the simulator
    integrates), so the design follows the model exactly, whatever the variant.

    Parameters
    ----------
    params : RobotParams
        The robot.
    variant : str
        Model variant (see `twbmr_ros.core.model.MODEL_VARIANTS`), default ``'exact'``.
    eps : float
        Finite-difference step, applied to every state (rad, m/s, rad/s) and torque (N m).

    Returns
    -------
    A : ndarray, shape (4, 4)
        ``d z'/d z`` for ``z = (theta, v, theta', psi')``.
    B : ndarray, shape (4, 2)
        ``d z'/d u`` for ``u = (T_L, T_R)`` (1/(kg m) and 1/(kg m^2) units per row).

    """
    dynamics = Dynamics(params, variant)
    z0, u0 = np.zeros(4), np.zeros(2)
    state_matrix = np.empty((4, 4))
    input_matrix = np.empty((4, 2))
    for j in range(4):
        dz = np.zeros(4)
        dz[j] = eps
        state_matrix[:, j] = (_reduced_derivative(dynamics, z0 + dz, u0)
                              - _reduced_derivative(dynamics, z0 - dz, u0)) / (2.0 * eps)
    for j in range(2):
        du = np.zeros(2)
        du[j] = eps
        input_matrix[:, j] = (_reduced_derivative(dynamics, z0, u0 + du)
                              - _reduced_derivative(dynamics, z0, u0 - du)) / (2.0 * eps)
    return state_matrix, input_matrix


def discretize_zoh(state_matrix: np.ndarray, input_matrix: np.ndarray,
                   period: float) -> Tuple[np.ndarray, np.ndarray]:
    """
    Zero-order-hold discretisation: ``expm([[A, B], [0, 0]] T) = [[Ad, Bd], [0, I]]``.

    Parameters
    ----------
    state_matrix : ndarray, shape (n, n)
        Continuous A.
    input_matrix : ndarray, shape (n, m)
        Continuous B.
    period : float
        Sample period T (s).

    Returns
    -------
    Ad : ndarray, shape (n, n)
    Bd : ndarray, shape (n, m)

    """
    n, m = input_matrix.shape
    block = np.zeros((n + m, n + m))
    block[:n, :n] = state_matrix
    block[:n, n:] = input_matrix
    exponential = scipy.linalg.expm(block * period)
    return exponential[:n, :n], exponential[:n, n:]


def augment_with_integrals(ad: np.ndarray, bd: np.ndarray,
                           period: float) -> Tuple[np.ndarray, np.ndarray]:
    """
    Append the forward-Euler integrals of speed and yaw rate to a discrete reduced model.

    ``xi[k+1] = xi[k] + T (C z[k])`` with ``C`` selecting ``(v, psi')``.

    Parameters
    ----------
    ad : ndarray, shape (4, 4)
        Discrete state matrix of ``z``.
    bd : ndarray, shape (4, 2)
        Discrete input matrix.
    period : float
        Sample period T (s).

    Returns
    -------
    A_aug : ndarray, shape (6, 6)
    B_aug : ndarray, shape (6, 2)

    """
    a_aug = np.zeros((6, 6))
    a_aug[:4, :4] = ad
    a_aug[4, 1] = period
    a_aug[5, 3] = period
    a_aug[4, 4] = 1.0
    a_aug[5, 5] = 1.0
    b_aug = np.zeros((6, 2))
    b_aug[:4, :] = bd
    return a_aug, b_aug


def is_stabilisable(ad: np.ndarray, bd: np.ndarray, tol: float = 1e-9) -> bool:
    """
    PBH test for a discrete pair: ``rank [lambda I - A, B] = n`` for every ``|lambda| >= 1``.

    Parameters
    ----------
    ad : ndarray, shape (n, n)
        Discrete state matrix A.
    bd : ndarray, shape (n, m)
        Discrete input matrix B.
    tol : float
        Relative tolerance on the singular values and on ``|lambda| >= 1``.

    Returns
    -------
    bool

    """
    n = ad.shape[0]
    for eigenvalue in np.linalg.eigvals(ad):
        if abs(eigenvalue) < 1.0 - tol:
            continue
        test = np.hstack([eigenvalue * np.eye(n) - ad, bd])
        singular = np.linalg.svd(test, compute_uv=False)
        if singular[-1] <= tol * max(1.0, singular[0]):
            return False
    return True


def dlqr(ad: np.ndarray, bd: np.ndarray, q: np.ndarray,
         r: np.ndarray) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
    """
    Discrete-time infinite-horizon LQR: the stabilising DARE solution and its gain.

    Minimises ``sum x'Qx + u'Ru`` for ``x[k+1] = A x[k] + B u[k]``, ``u = -K x``.

    Parameters
    ----------
    ad : ndarray, shape (n, n)
        Discrete state matrix A.
    bd : ndarray, shape (n, m)
        Discrete input matrix B.
    q : ndarray, shape (n, n)
        Symmetric positive semi-definite state weight.
    r : ndarray, shape (m, m)
        Symmetric positive definite input weight.

    Returns
    -------
    K : ndarray, shape (m, n)
        ``(R + B'PB)^-1 B'PA``.
    P : ndarray, shape (n, n)
        The DARE solution.
    eigenvalues : ndarray, shape (n,)
        Eigenvalues of ``A - B K``.

    Raises
    ------
    NotStabilisableError
        If ``(A, B)`` is not stabilisable or the DARE has no stabilising solution.
    UnstableClosedLoopError
        If some closed-loop eigenvalue has ``|lambda| >= 1``.

    """
    if not is_stabilisable(ad, bd):
        raise NotStabilisableError(
            'the linearised robot model (A, B) is not stabilisable: an unstable or marginal '
            'mode cannot be reached by the wheel torques; check the robot parameters')
    try:
        riccati = scipy.linalg.solve_discrete_are(ad, bd, q, r)
    except (np.linalg.LinAlgError, ValueError) as error:
        raise NotStabilisableError(
            f'the discrete Riccati equation has no stabilising solution ({error}); a mode '
            'with eigenvalue on the unit circle may carry no weight in Q') from None
    gain = np.linalg.solve(r + bd.T @ riccati @ bd, bd.T @ riccati @ ad)
    eigenvalues = np.linalg.eigvals(ad - bd @ gain)
    worst = float(np.max(np.abs(eigenvalues)))
    if not worst < 1.0 - 1e-9:
        raise UnstableClosedLoopError(
            f'the LQR closed loop is not stable (largest |eigenvalue| = {worst:.9f} >= 1); '
            'every integral and unstable mode needs a positive weight')
    return gain, riccati, eigenvalues


def _frozen(array) -> np.ndarray:
    array = np.array(array, dtype=float if np.isrealobj(array) else complex)
    array.setflags(write=False)
    return array


@dataclass(frozen=True, eq=False)
class Gains:
    """
    The result of `design_lqr` (read-only arrays).

    ``u = u_ff - K (z_aug - z_ref)`` with ``z_aug = (theta, v, theta', psi', xi_v, xi_w)``.
    """

    gain: np.ndarray
    """K, shape (2, 6): rows (T_L, T_R) in N m, columns `AUGMENTED_STATE`."""

    closed_loop_eigenvalues: np.ndarray
    """Eigenvalues of ``A_aug - B_aug K`` (discrete, dimensionless), shape (6,)."""

    period: float
    """Control period T (s) the gains are designed for."""

    feedforward: np.ndarray
    """Shape (3, 2): ``(theta_ff [rad], T_L_ff, T_R_ff [N m]) = F (v_ref, w_ref)``, see
    `steady_state_feedforward`."""

    continuous_a: np.ndarray
    """Continuous A of `linearize`, shape (4, 4)."""

    continuous_b: np.ndarray
    """Continuous B of `linearize`, shape (4, 2)."""

    discrete_a: np.ndarray
    """Augmented discrete A (ZOH, forward-Euler integrals), shape (6, 6)."""

    discrete_b: np.ndarray
    """Augmented discrete B, shape (6, 2)."""

    def __post_init__(self):
        for f in fields(self):
            value = getattr(self, f.name)
            if isinstance(value, np.ndarray):
                object.__setattr__(self, f.name, _frozen(value))
        object.__setattr__(self, 'period', float(self.period))
        # Plain-float copies for the per-sample arithmetic of `control_step`.
        object.__setattr__(self, '_k', tuple(tuple(float(v) for v in row) for row in self.gain))
        object.__setattr__(self, '_f', tuple(tuple(float(v) for v in row)
                                             for row in self.feedforward))


def steady_state_feedforward(state_matrix: np.ndarray, input_matrix: np.ndarray) -> np.ndarray:
    """
    Pitch and torques that hold a constant speed and yaw rate in the linear model.

    Solves ``A z + B u = 0`` with ``z = (theta, v, 0, w)`` for ``(theta, T_L, T_R)``.  With
    the linearisation at rest these only balance the axle friction (``T = c_alpha v / r``
    per wheel, ``theta = 0``); the integrators take care of what the linear model misses.

    Parameters
    ----------
    state_matrix : ndarray, shape (4, 4)
        Continuous A.
    input_matrix : ndarray, shape (4, 2)
        Continuous B.

    Returns
    -------
    ndarray, shape (3, 2)
        F with ``(theta [rad], T_L [N m], T_R [N m]) = F (v [m/s], w [rad/s])``.

    """
    unknowns = np.column_stack([state_matrix[1:, 0], input_matrix[1:, :]])
    return np.linalg.solve(unknowns, -state_matrix[1:, [1, 3]])


def design_lqr(params: RobotParams, config: Optional[ControllerConfig] = None,
               variant: str = 'exact') -> Gains:
    """
    Design the discrete LQR with integral action for a robot.

    Parameters
    ----------
    params : RobotParams
        The robot.
    config : ControllerConfig, optional
        Weights and period; default `ControllerConfig()`.
    variant : str
        Model variant to design for, default ``'exact'``.

    Returns
    -------
    Gains
        K (2x6), the discrete closed-loop eigenvalues, the period and the matrices.

    Raises
    ------
    NotStabilisableError, UnstableClosedLoopError
        If no stabilising gain exists for these parameters and weights.

    """
    config = ControllerConfig() if config is None else config
    state_matrix, input_matrix = linearize(params, variant)
    ad, bd = discretize_zoh(state_matrix, input_matrix, config.period)
    a_aug, b_aug = augment_with_integrals(ad, bd, config.period)
    q = np.diag([config.q_pitch, config.q_velocity, config.q_pitch_rate, config.q_yaw_rate,
                 config.q_velocity_integral, config.q_yaw_rate_integral])
    r = config.r_torque * np.eye(2)
    gain, _, eigenvalues = dlqr(a_aug, b_aug, q, r)
    return Gains(gain=gain, closed_loop_eigenvalues=eigenvalues, period=config.period,
                 feedforward=steady_state_feedforward(state_matrix, input_matrix),
                 continuous_a=state_matrix, continuous_b=input_matrix,
                 discrete_a=a_aug, discrete_b=b_aug)


# --------------------------------------------------------------------------------------------
# Reference shaping and timeouts
# --------------------------------------------------------------------------------------------

def _clip(value: float, limit: float) -> float:
    return max(-limit, min(limit, value))


def _rate_limit(previous: float, target: float, max_step: float) -> float:
    return previous + _clip(target - previous, max_step)


def shape_reference(prev_ref: Sequence[float], target: Sequence[float], dt: float,
                    config: ControllerConfig) -> Tuple[float, float]:
    """
    Clip a velocity target to the limits and rate-limit the reference towards it.

    Parameters
    ----------
    prev_ref : sequence of 2 floats
        Previous reference ``(v_ref [m/s], w_ref [rad/s])``.
    target : sequence of 2 floats
        Commanded ``(v [m/s], w [rad/s])``; non-finite values count as 0.
    dt : float
        Time since the previous reference (s), >= 0.
    config : ControllerConfig
        ``max_speed``, ``max_yaw_rate``, ``max_acceleration``, ``max_yaw_acceleration``.

    Returns
    -------
    tuple of float
        New ``(v_ref, w_ref)``: it moves towards the clipped target by at most
        ``max_acceleration dt`` and ``max_yaw_acceleration dt``.

    """
    dt = max(0.0, float(dt))
    v_target, w_target = (float(value) if math.isfinite(value) else 0.0 for value in target)
    v_target = _clip(v_target, config.max_speed)
    w_target = _clip(w_target, config.max_yaw_rate)
    return (_rate_limit(float(prev_ref[0]), v_target, config.max_acceleration * dt),
            _rate_limit(float(prev_ref[1]), w_target, config.max_yaw_acceleration * dt))


def is_stale(stamp: Optional[float], now: float, timeout: float) -> bool:
    """
    Return whether a sample taken at ``stamp`` is too old at time ``now``.

    Parameters
    ----------
    stamp : float or None
        Time of the sample (s); None means never received.
    now : float
        Current time (s), same clock.
    timeout : float
        Largest allowed age (s).

    Returns
    -------
    bool
        True if there is no sample, its age exceeds ``timeout``, or the clock went backwards
        (``now < stamp``, e.g. a simulation restart): a sample from the future is not trusted.

    """
    if stamp is None:
        return True
    age = now - stamp
    return not 0.0 <= age <= timeout


def command_target(last_cmd: Optional[Sequence[float]], last_cmd_time: Optional[float],
                   now: float, timeout: float) -> Tuple[float, float]:
    """
    Return the velocity target to track: the last command while fresh, else zero.

    Parameters
    ----------
    last_cmd : sequence of 2 floats or None
        Last received ``(v [m/s], w [rad/s])``, None if none yet.
    last_cmd_time : float or None
        When it was received (s).
    now : float
        Current time (s).
    timeout : float
        Command timeout (s).

    Returns
    -------
    tuple of float
        ``(v, w)``, or ``(0.0, 0.0)`` when the command is missing, stale (see `is_stale`) or
        not finite.

    """
    if last_cmd is None or is_stale(last_cmd_time, now, timeout):
        return (0.0, 0.0)
    v, w = float(last_cmd[0]), float(last_cmd[1])
    if not (math.isfinite(v) and math.isfinite(w)):
        return (0.0, 0.0)
    return (v, w)


def schedule_command(schedule: Sequence[Tuple[int, float, float]], when: int, v: float,
                     w: float, capacity: int = 64) -> Tuple[Tuple[int, float, float], ...]:
    """
    Return a new command schedule with ``(when, v, w)`` added, sorted by time.

    Parameters
    ----------
    schedule : sequence of (int, float, float)
        ``(time [ns], v [m/s], w [rad/s])`` entries, sorted by time.
    when : int
        Time (ns) from which the command applies: its stamp, or its arrival time.
    v, w : float
        The command (m/s, rad/s).
    capacity : int
        Most entries kept; the earliest are dropped first.

    Notes
    -----
    Commands stamped ahead of time (``drive --lookahead``) wait in the schedule until a
    sample reaches their stamp, so a scripted run does not depend on when they arrived.

    """
    entries = sorted(tuple(schedule) + ((int(when), float(v), float(w)),),
                     key=lambda entry: entry[0])
    return tuple(entries[-capacity:])


def select_command(schedule: Sequence[Tuple[int, float, float]], stamp: int):
    """
    Return the command in force at ``stamp`` (ns) and the schedule without older entries.

    Returns
    -------
    active : tuple or None
        The latest ``(time, v, w)`` with ``time <= stamp``, None if there is none.
    remaining : tuple
        ``active`` and every later entry (what can still matter for later samples).

    """
    active_index = None
    for index, entry in enumerate(schedule):
        if entry[0] <= stamp:
            active_index = index
        else:
            break
    if active_index is None:
        return None, tuple(schedule)
    return schedule[active_index], tuple(schedule[active_index:])


# --------------------------------------------------------------------------------------------
# The controller update
# --------------------------------------------------------------------------------------------

class ControllerState(NamedTuple):
    """Memory of the controller between samples; start from ``ControllerState()``."""

    v_ref: float = 0.0
    """Shaped forward-speed reference (m/s)."""
    w_ref: float = 0.0
    """Shaped yaw-rate reference (rad/s)."""
    integral_v: float = 0.0
    """Integral xi_v of ``v - v_ref`` (m)."""
    integral_w: float = 0.0
    """Integral xi_w of ``psi' - w_ref`` (rad)."""
    fallen: bool = False
    """Whether the previous sample found the robot fallen."""


class Measurement(NamedTuple):
    """What the controller needs from the sensors (SI units)."""

    pitch: float
    """Body pitch theta (rad), positive leaning forward."""
    velocity: float
    """Forward speed v (m/s)."""
    pitch_rate: float
    """Pitch rate theta' (rad/s)."""
    yaw_rate: float
    """Yaw rate psi' (rad/s)."""


ZERO_TORQUES = (0.0, 0.0)


def control_step(gains: Gains, config: ControllerConfig, ctrl_state: ControllerState,
                 measurement: Sequence[float], target: Sequence[float],
                 dt: float) -> Tuple[ControllerState, Tuple[float, float], dict]:
    """
    One controller sample: shape the reference, compute and clip the wheel torques.

    Parameters
    ----------
    gains : Gains
        From `design_lqr`.
    config : ControllerConfig
        Limits (the same config the gains were designed with).
    ctrl_state : ControllerState
        The controller memory from the previous sample.
    measurement : sequence of 4 floats
        ``(pitch [rad], velocity [m/s], pitch_rate [rad/s], yaw_rate [rad/s])``, e.g. a
        `Measurement`.
    target : sequence of 2 floats
        Commanded ``(v [m/s], w [rad/s])`` (see `command_target`); non-finite values count
        as 0.
    dt : float
        Time since the previous sample (s); normally ``gains.period``.

    Returns
    -------
    new_state : ControllerState
        Memory for the next sample.
    torques : tuple of float
        ``(T_L, T_R)`` in N m, each within ``+-config.max_wheel_torque``.
    info : dict
        ``'fallen'`` (bool): ``|pitch| > fall_angle``; torques are zero and the references
        and integrals are reset, so balancing resumes from rest if the robot is put upright
        again (the decision is per sample, not latched).
        ``'invalid_measurement'`` (bool): some measurement is NaN or infinite; torques are
        zero and ``new_state`` equals ``ctrl_state``.
        ``'saturated'`` (tuple of 2 bools): which wheel command was clipped.
        ``'unclipped_torques'`` (tuple of 2 floats, N m), ``'reference'``
        ``(v_ref, w_ref)`` and ``'pitch_reference'`` (rad).

    Raises
    ------
    InvalidTimeStepError
        If ``dt`` is not finite or is negative (zero is allowed: nothing integrates).
    InvalidMeasurementError
        If ``measurement`` is not a sequence of 4 numbers (non-finite numbers are not an
        error, see ``'invalid_measurement'``).

    Notes
    -----
    Anti-windup by conditional integration: while a wheel is saturated, an integral does not
    move in the direction that would push that wheel's unclipped command further beyond the
    limit.  The arguments are never changed.

    """
    try:
        step = float(dt)
    except (TypeError, ValueError):
        step = math.nan
    if isinstance(dt, bool) or not (math.isfinite(step) and step >= 0.0):
        raise InvalidTimeStepError(f'dt must be a finite number >= 0 s, got {dt!r}')
    dt = step
    try:
        pitch, velocity, pitch_rate, yaw_rate = (float(value) for value in measurement)
    except (TypeError, ValueError):
        raise InvalidMeasurementError(
            'measurement must be 4 numbers (pitch, velocity, pitch_rate, yaw_rate), got '
            f'{measurement!r}') from None
    info = {'fallen': False, 'invalid_measurement': False, 'saturated': (False, False),
            'unclipped_torques': ZERO_TORQUES, 'reference': (ctrl_state.v_ref, ctrl_state.w_ref),
            'pitch_reference': 0.0}
    if not (math.isfinite(pitch) and math.isfinite(velocity) and math.isfinite(pitch_rate)
            and math.isfinite(yaw_rate)):
        info['invalid_measurement'] = True
        return ctrl_state, ZERO_TORQUES, info
    if abs(pitch) > config.fall_angle:
        info['fallen'] = True
        info['reference'] = (0.0, 0.0)
        return ControllerState(fallen=True), ZERO_TORQUES, info

    v_ref, w_ref = shape_reference((ctrl_state.v_ref, ctrl_state.w_ref), target, dt, config)
    reference = (v_ref, w_ref)
    ff = gains._f
    pitch_ref = sum(f * r for f, r in zip(ff[0], reference))
    error = (pitch - pitch_ref, velocity - v_ref, pitch_rate, yaw_rate - w_ref,
             ctrl_state.integral_v, ctrl_state.integral_w)
    limit = config.max_wheel_torque
    unclipped = []
    for row, wheel in zip(gains._k, (1, 2)):
        feedback = 0.0
        for k, e in zip(row, error):
            feedback += k * e
        unclipped.append(sum(f * r for f, r in zip(ff[wheel], reference)) - feedback)
    torques = (_clip(unclipped[0], limit), _clip(unclipped[1], limit))
    saturated = (abs(unclipped[0]) > limit, abs(unclipped[1]) > limit)

    increments = [dt * error[1], dt * error[3]]
    if saturated[0] or saturated[1]:
        for i, column in enumerate((4, 5)):
            for wheel in (0, 1):
                # The increment changes this wheel's command by -K[wheel, column] * increment.
                change = -gains._k[wheel][column] * increments[i]
                if saturated[wheel] and change * unclipped[wheel] > 0.0:
                    increments[i] = 0.0
                    break
    new_state = ControllerState(v_ref=v_ref, w_ref=w_ref,
                                integral_v=ctrl_state.integral_v + increments[0],
                                integral_w=ctrl_state.integral_w + increments[1],
                                fallen=False)
    info['saturated'] = saturated
    info['unclipped_torques'] = (unclipped[0], unclipped[1])
    info['reference'] = (v_ref, w_ref)
    info['pitch_reference'] = pitch_ref
    return new_state, torques, info


# --------------------------------------------------------------------------------------------
# Sensors
# --------------------------------------------------------------------------------------------

class ImuMeasurement(NamedTuple):
    """Pitch and rates derived from one IMU sample."""

    pitch: float
    """Body pitch theta (rad), in (-pi, pi]."""
    pitch_rate: float
    """Pitch rate theta' (rad/s)."""
    yaw_rate: float
    """Yaw rate psi' (rad/s), ``omega_z cos(theta) - omega_x sin(theta)``."""


def measurement_from_imu(quaternion_xyzw: Sequence[float],
                         angular_velocity_xyz: Sequence[float]) -> ImuMeasurement:
    """
    Pitch, pitch rate and yaw rate from an IMU sample of the body frame {B}.

    The orientation is ``R = Rz(psi) Ry(theta)`` (INTERFACE.md), whose third row is
    ``(-sin theta, 0, cos theta)`` whatever psi, so
    ``theta = atan2(-R[2, 0], R[2, 2]) = atan2(2 (w y - x z), 1 - 2 (x^2 + y^2))``.  For
    ``|theta| <= pi/2`` this equals ``asin(2 (w y - x z))``; unlike the asin, the atan2 keeps
    a body beyond horizontal (``|theta| > pi/2``) from reading as nearly upright.  The
    body rates are eq. (8), ``(-psi' sin theta, theta', psi' cos theta)``.

    Parameters
    ----------
    quaternion_xyzw : sequence of 4 floats
        Orientation of {B} in the world, ROS order ``(x, y, z, w)``; normalised here.
    angular_velocity_xyz : sequence of 3 floats
        Angular velocity of the body in {B} (rad/s).

    Returns
    -------
    ImuMeasurement
        ``(pitch [rad], pitch_rate [rad/s], yaw_rate [rad/s])``.

    Raises
    ------
    InvalidImuError
        If an array has the wrong length or a non-finite value, or the quaternion is zero.

    """
    try:
        qx, qy, qz, qw = (float(value) for value in quaternion_xyzw)
        wx, wy, wz = (float(value) for value in angular_velocity_xyz)
    except (TypeError, ValueError):
        raise InvalidImuError(
            'IMU sample must have a 4-element orientation (x, y, z, w) and a 3-element '
            f'angular velocity, got {quaternion_xyzw!r} and {angular_velocity_xyz!r}') from None
    values = (qx, qy, qz, qw, wx, wy, wz)
    if not all(math.isfinite(value) for value in values):
        raise InvalidImuError(f'IMU sample has a non-finite value: {values}')
    norm_squared = qx * qx + qy * qy + qz * qz + qw * qw
    if not norm_squared > 1e-12:
        raise InvalidImuError('IMU orientation quaternion has zero length')
    sin_pitch = 2.0 * (qw * qy - qx * qz) / norm_squared
    cos_pitch = 1.0 - 2.0 * (qx * qx + qy * qy) / norm_squared
    pitch = math.atan2(sin_pitch, cos_pitch)
    s, c = math.sin(pitch), math.cos(pitch)
    return ImuMeasurement(pitch=pitch, pitch_rate=wy, yaw_rate=wz * c - wx * s)
