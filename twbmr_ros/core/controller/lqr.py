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
The LQR design of the balancing controller, as pure functions (no rclpy).

The controller is a discrete-time LQR with integral action on the reduced state
``z = (theta, v, theta', psi')`` (pitch, forward speed, pitch rate, yaw rate); the travel ``x``
and the heading ``psi`` are not controlled, the robot tracks a speed and a yaw-rate reference.

`design_lqr`:

1. `linearize` the exact model of Kim & Kwon (2015) -- the same `Dynamics.accelerations` the
   simulator integrates -- about the upright equilibrium at rest by central finite differences:
   ``z' = A z + B u`` with ``u = (T_L, T_R)``.
2. Discretise ``(A, B)`` for the control period ``T`` with a zero-order hold (the matrix
   exponential of the block matrix ``[[A, B], [0, 0]] T``).
3. Augment with the integrals ``xi_v`` of ``v - v_ref`` and ``xi_w`` of ``psi' - psi'_ref``,
   integrated by **forward Euler**, ``xi[k+1] = xi[k] + T (v[k] - v_ref[k])``, which is exactly
   what `twbmr_ros.core.controller.law.law` computes, so the design model and the
   implementation agree.
4. Solve the discrete algebraic Riccati equation and take ``K = (R + B'PB)^-1 B'PA``.
5. The feedforward, from the same linear model: the pitch and torques that hold a constant
   speed and yaw rate (`steady_state_feedforward`), those of a constant acceleration
   (`acceleration_feedforward`) and the speed correction that makes a jerk-limited
   reference consistent with the pitch dynamics (`speed_per_jerk`, `nmp_time`).
"""

from dataclasses import dataclass, fields
import math
from typing import Optional, Tuple

import numpy as np
import scipy.linalg

from .config import ControllerConfig
from ..physics.model import Dynamics, State
from ..physics.robot import RobotParams


class ControlDesignError(ValueError):
    """The LQR design failed for this robot and these weights."""


class NotStabilisableError(ControlDesignError):
    """The linearised, augmented, discretised pair (A, B) is not stabilisable."""


class UnstableClosedLoopError(ControlDesignError):
    """The designed closed loop has an eigenvalue on or outside the unit circle."""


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
        Model variant (see `twbmr_ros.core.physics.model.MODEL_VARIANTS`), default ``'exact'``.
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

    acceleration_feedforward: np.ndarray
    """Shape (3, 2): ``(theta_ff [rad], T_L_ff, T_R_ff [N m]) = F_a (a_ref, alpha_ref)`` for
    a reference accelerating at ``a_ref`` (m/s^2) and ``alpha_ref`` (rad/s^2), see
    `acceleration_feedforward`."""

    speed_per_jerk: float
    """``mu`` (s^2) of `speed_per_jerk`: the speed the model-consistent reference adds per
    unit of reference jerk (negative)."""

    nmp_time: float
    """``1 / omega_z`` (s) of `nmp_time`, the time scale of the non-minimum-phase zero."""

    grade_lean: float
    """``c`` (rad/m) of `grade_lean`: the lean from the vertical per unit of travel integral
    with which the robot stands on a grade."""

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
        for name in ('period', 'speed_per_jerk', 'nmp_time', 'grade_lean'):
            object.__setattr__(self, name, float(getattr(self, name)))
        # Plain-float copies for the per-sample arithmetic of the law.
        object.__setattr__(self, 'k_rows', tuple(tuple(float(v) for v in row)
                                                 for row in self.gain))
        object.__setattr__(self, 'f_rows', tuple(tuple(float(v) for v in row)
                                                 for row in self.feedforward))
        object.__setattr__(self, 'a_rows', tuple(tuple(float(v) for v in row)
                                                 for row in self.acceleration_feedforward))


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


def acceleration_feedforward(state_matrix: np.ndarray, input_matrix: np.ndarray) -> np.ndarray:
    """
    Pitch and torques that hold a constant acceleration and yaw acceleration (linear model).

    The equilibrium of a robot whose reference accelerates: solves
    ``A z + B u = (0, a, 0, alpha)`` with ``z = (theta, 0, 0, 0)`` for ``(theta, T_L, T_R)``,
    i.e. the lean and torques with zero pitch rate and zero pitch acceleration under which
    the forward acceleration is ``a`` and the yaw acceleration ``alpha``.  By linearity the
    feedforward of a reference ``(v, w)`` accelerating at ``(a, alpha)`` is
    ``F (v, w) + F_a (a, alpha)`` (`steady_state_feedforward` for ``F``).  In the terms of
    Appendix A of Kim & Kwon (2015) at rest this is ``T_L + T_R = a11 r a``, ``theta = a (m_B
    l + a11 r) / (m_B l g)`` (about 0.27 rad per m/s^2 for the default robot) and ``T_R - T_L
    = 2 r a33 alpha / d``; the friction terms vanish at zero speed and pitch rate.  The law
    also uses the rate of that lean, ``F_a (jerk, yaw_jerk)``, as pitch-rate reference.

    Parameters
    ----------
    state_matrix : ndarray, shape (4, 4)
        Continuous A of `linearize`.
    input_matrix : ndarray, shape (4, 2)
        Continuous B.

    Returns
    -------
    ndarray, shape (3, 2)
        F_a with ``(theta [rad], T_L [N m], T_R [N m]) = F_a (a [m/s^2], alpha [rad/s^2])``.

    """
    unknowns = np.column_stack([state_matrix[1:, 0], input_matrix[1:, :]])
    accelerations = np.array([[1.0, 0.0], [0.0, 0.0], [0.0, 1.0]])
    return np.linalg.solve(unknowns, accelerations)


def speed_per_jerk(acceleration_gains: np.ndarray, input_matrix: np.ndarray) -> float:
    """
    Return the speed correction per reference jerk that keeps a reference consistent.

    A reference speed ``s`` accelerating at ``a = s'`` with jerk ``j = a'`` leans the robot
    by ``theta = lambda a`` (``lambda`` the lean per acceleration of
    `acceleration_feedforward`), so ``theta'' = lambda j'``.  Eliminating the common wheel
    torque between the speed row and the pitch row of the linear model (``b1``, ``b2`` the
    entries of ``B`` for equal torques on both wheels) leaves
    ``b2 v' - b1 theta'' = (b2 A[1, 0] - b1 A[2, 0]) theta`` plus friction terms; with
    ``theta = lambda a`` it holds for ``v = s + mu j`` with

    ``mu = lambda b1 / b2``,

    the speed of the model along the reference (the flat output of the pendulum on wheels
    moves at ``s``; friction is neglected here, the feedback takes care of it).  For the
    robot of Kim & Kwon (2015) ``mu = -(a22 + m_B l r) / (m_B l g) = -1 / omega_z^2``,
    -0.060 s^2 for the default robot: to lean into an acceleration the wheels first roll
    back, by ``|mu| J`` at a jerk ``J``.

    Parameters
    ----------
    acceleration_gains : ndarray, shape (3, 2)
        F_a of `acceleration_feedforward` (its ``[0, 0]`` is ``lambda``).
    input_matrix : ndarray, shape (4, 2)
        Continuous B of `linearize`.

    Returns
    -------
    float
        ``mu`` (s^2), < 0 for a pendulum on wheels.

    """
    return float(acceleration_gains[0, 0] * input_matrix[1].sum() / input_matrix[2].sum())


def nmp_time(mu: float) -> float:
    """
    Return the time scale ``1 / omega_z = sqrt(-mu)`` (s) of the non-minimum-phase zero.

    ``omega_z`` is the right-half-plane zero from the wheel torque to the speed of the
    linear model (friction neglected), ``mu`` the `speed_per_jerk`: 0.24 s for the default
    robot.  A reference that brakes its acceleration faster than this makes the speed pass
    its target; `twbmr_ros.core.controller.commands.s_curve` approaches the target with a time
    constant of ``approach_factor`` times this.

    Parameters
    ----------
    mu : float
        `speed_per_jerk` (s^2).

    Returns
    -------
    float
        ``sqrt(max(-mu, 0))`` (s).

    """
    return math.sqrt(max(-mu, 0.0))


def grade_lean(gain: np.ndarray, pitch_stiffness: float) -> float:
    """
    Return the lean per unit of travel integral of the closed loop standing on a grade.

    On a grade the ground adds a pull along the heading and nothing to the pitch equation
    about the vertical, so at rest the body's weight holds the wheel torques about the
    axle, ``m_B g l theta = T_L + T_R`` (linearised), while the law gives
    ``T_L + T_R = -(K[0, 0] + K[1, 0]) theta - (K[0, 4] + K[1, 4]) xi_v`` (the yaw columns
    cancel in the sum).  The steady state therefore has ``theta = c xi_v`` with

    ``c = -(K[0, 4] + K[1, 4]) / (m_B g l + K[0, 0] + K[1, 0])``,

    whatever the grade: the lean the integral stands for.  With ``odom_frame_integral`` the
    law uses it for the rate at which that lean turns with the heading
    (`twbmr_ros.core.controller.law`).

    Parameters
    ----------
    gain : ndarray, shape (2, 6)
        K, columns `AUGMENTED_STATE`.
    pitch_stiffness : float
        ``m_B g l`` (N m/rad), the gravity torque on the body per radian of lean.

    Returns
    -------
    float
        ``c`` (rad/m).

    """
    return float(-(gain[0, 4] + gain[1, 4]) / (pitch_stiffness + gain[0, 0] + gain[1, 0]))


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
    stiffness = params.body_mass * params.gravity * params.pendulum_length
    key = (state_matrix.tobytes(), input_matrix.tobytes(), stiffness, config)
    known = _DESIGNS.get(key)
    if known is None:
        known = _design(state_matrix, input_matrix, stiffness, config)
        if len(_DESIGNS) >= DESIGNS_REMEMBERED:
            _DESIGNS.pop(next(iter(_DESIGNS)))
        _DESIGNS[key] = known
    return known


DESIGNS_REMEMBERED = 256
"""The most designs `design_lqr` remembers (the oldest is forgotten first)."""
_DESIGNS = {}
"""``(A bytes, B bytes, m_B g l, config) -> Gains``: a design depends on the linearisation,
the body's gravity torque and the configuration alone, so robots that share them (a sweep
over I1, which does not enter the model at rest) share one design, computed once."""


def _design(state_matrix, input_matrix, stiffness, config: ControllerConfig) -> Gains:
    """Return `design_lqr`'s gains for the linearisation ``(A, B)``."""
    ad, bd = discretize_zoh(state_matrix, input_matrix, config.sample_period)
    a_aug, b_aug = augment_with_integrals(ad, bd, config.sample_period)
    q = np.diag([config.q_pitch, config.q_velocity, config.q_pitch_rate, config.q_yaw_rate,
                 config.q_velocity_integral, config.q_yaw_rate_integral])
    r = config.r_torque * np.eye(2)
    gain, _, eigenvalues = dlqr(a_aug, b_aug, q, r)
    acceleration_gains = acceleration_feedforward(state_matrix, input_matrix)
    mu = speed_per_jerk(acceleration_gains, input_matrix)
    return Gains(gain=gain, closed_loop_eigenvalues=eigenvalues, period=config.sample_period,
                 feedforward=steady_state_feedforward(state_matrix, input_matrix),
                 acceleration_feedforward=acceleration_gains, speed_per_jerk=mu,
                 nmp_time=nmp_time(mu), grade_lean=grade_lean(gain, stiffness),
                 continuous_a=state_matrix, continuous_b=input_matrix,
                 discrete_a=a_aug, discrete_b=b_aug)
