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
The exact 3-DOF dynamics of Kim & Kwon (IJCAS 2015), eqs. (25)-(29) and Appendix A.

``M(q) q'' + C(q, q') q' + D q' + G(q) = B tau`` with ``q = (x, theta, psi)`` and
``tau = (T_L, T_R)``, plus the planar kinematics ``x_C' = v cos psi``, ``y_C' = v sin psi``.

On an inclined ground (`twbmr_ros.core.physics.terrain`, slope alpha, ascent azimuth beta)
the same Lagrangian gives the same M, C, D and B, and the gravity vector::

    G = ((m_B + 2 m_W) g sin(alpha) cos(psi - beta),
         -m_B l g (cos(alpha) sin(theta) - sin(alpha) cos(psi - beta) cos(theta)),
         -m_B l g sin(alpha) sin(psi - beta) sin(theta))

(the last the side slope's yaw moment through the pitched body's centre of mass), with
``x_C, y_C`` and psi measured in the plane.  At slope 0 it is eq. (29), bit for bit.

The mass matrix is block diagonal, so the accelerations are solved in closed form: a 2x2
system for ``(x'', theta'')`` and a scalar equation for ``psi''``.  The same arithmetic runs on
Python floats (one robot, fast) and on numpy arrays (many robots at once), because the caller
supplies ``sin``/``cos``.

All functions are pure: they return new values and never change their arguments.
"""

import math
from typing import NamedTuple

import numpy as np

from .robot import RobotParams
from .terrain import FLAT, plane as terrain_plane, Terrain
from ..xp import ARRAY, SCALAR


class State(NamedTuple):
    """
    Full simulation state (SI units).

    ``x`` is the forward travel of the axle centre (the paper's x, whose rate is v);
    ``x_c, y_c`` is the axle centre in the plane of {N}.  Wheel angles follow from ``x`` and
    ``yaw`` by eq. (6), see `wheel_angles`.
    """

    x_c: float = 0.0
    """Axle centre position along n1 (m)."""
    y_c: float = 0.0
    """Axle centre position along n2 (m)."""
    x: float = 0.0
    """Forward travel of the axle centre (m)."""
    pitch: float = 0.0
    """Body pitch theta, positive leaning forward (rad)."""
    yaw: float = 0.0
    """Chassis yaw psi, counter-clockwise seen from above (rad)."""
    velocity: float = 0.0
    """Forward speed v = x' (m/s)."""
    pitch_rate: float = 0.0
    """Pitch rate theta' (rad/s)."""
    yaw_rate: float = 0.0
    """Yaw rate psi' (rad/s)."""


MODEL_VARIANTS = ('exact', 'inertia_neglected', 'fixed_frame_pitch_rate', 'no_yaw_coriolis')
"""Names of the models: the exact one and the erroneous ones of the paper (sec. 4.3, 5)."""


class UnknownModelError(ValueError):
    """A model name that is not in `MODEL_VARIANTS`."""


class Coefficients(NamedTuple):
    """Constant coefficients of eqs. (25)-(27) for one robot (floats) or many (arrays)."""

    a11: object
    mbl: object
    a22: object
    a33_0: object
    k: object
    k23: object
    k32_33: object
    c31: object
    d11: object
    d12: object
    d22: object
    d33: object
    inv_r: object
    half_d_over_r: object
    mblg: object
    """m_B l g cos(alpha) (m_B l g on the flat floor)."""
    mblg_sin: object
    """m_B l g sin(alpha): the slope's pitch and yaw moments."""
    mg_sin: object
    """(m_B + 2 m_W) g sin(alpha): the slope's pull along the heading."""
    cos_direction: object
    """cos(beta) of the ascent's azimuth."""
    sin_direction: object
    """sin(beta)."""


def coefficients(params: RobotParams, variant: str = 'exact',
                 terrain: Terrain = Terrain()) -> Coefficients:
    """
    Precompute the constant parts of Appendix A for a model variant, on a ground.

    Parameters
    ----------
    params : RobotParams
        The robot.
    variant : str
        One of `MODEL_VARIANTS`.  ``'exact'`` is eqs. (25)-(29).  The others remove terms
        as the paper describes the errors of earlier work (see the README):
        ``'inertia_neglected'`` sets I1 = I3 = 0 in the centrifugal/Coriolis coupling
        (Case 3, eq. (45)); ``'fixed_frame_pitch_rate'`` removes c31, c33 and the inertia
        terms of c23, c32 (sec. 4.3); ``'no_yaw_coriolis'`` drops the x' psi' term of the yaw
        equation (Case 6, sec. 5.2).  Every variant has the same gravity vector, so the
        slope's terms are in each.
    terrain : Terrain
        The ground (default the paper's flat floor); its friction is not the rolling model's
        (the slipping equations, `twbmr_ros.core.physics.slip`, take it).

    Returns
    -------
    Coefficients
        Constants used by `second_derivatives`.

    """
    if variant not in MODEL_VARIANTS:
        raise UnknownModelError(
            f'model must be one of {", ".join(MODEL_VARIANTS)}; got {variant!r}')
    i1, i2, i3 = params.body_inertia
    m_b, m_w = params.body_mass, params.wheel_mass
    l_, r, d = params.pendulum_length, params.wheel_radius, params.wheel_distance
    j, kw, c_a = params.wheel_inertia_axle, params.wheel_inertia_vertical, params.axle_damping
    mbl = m_b * l_
    ground = terrain_plane(terrain)
    k = params.inertia_difference           # (I3 - I1 - m_B l^2), Appendix A
    k_no_moi = -m_b * l_ * l_               # the same with I1 = I3 = 0
    k23, k32, k33, c31 = k, k, k, mbl       # exact: c23, c32, c33, c31 of Appendix A
    if variant == 'inertia_neglected':
        k23, k32, k33 = k_no_moi, k_no_moi, k_no_moi
    elif variant == 'fixed_frame_pitch_rate':
        k23, k32, k33, c31 = k_no_moi, k_no_moi, 0.0, 0.0
    elif variant == 'no_yaw_coriolis':
        c31 = 0.0
    return Coefficients(
        a11=m_b + 2.0 * m_w + 2.0 * j / (r * r),
        mbl=mbl,
        a22=i2 + m_b * l_ * l_,
        a33_0=i3 + 2.0 * kw + (m_w + j / (r * r)) * d * d / 2.0,
        k=k, k23=k23, k32_33=k32 + k33, c31=c31,
        d11=2.0 * c_a / (r * r), d12=-2.0 * c_a / r, d22=2.0 * c_a,
        d33=d * d / (2.0 * r * r) * c_a,
        inv_r=1.0 / r, half_d_over_r=d / (2.0 * r),
        mblg=mbl * params.gravity * ground.cos_slope,
        mblg_sin=mbl * params.gravity * ground.sin_slope,
        mg_sin=(m_b + 2.0 * m_w) * params.gravity * ground.sin_slope,
        cos_direction=ground.cos_direction, sin_direction=ground.sin_direction,
    )


def is_tilted(co, xp=SCALAR) -> bool:
    """
    Return whether the slope's terms of ``co`` are not all zero: whether to add them.

    False on the flat floor (slope 0): `second_derivatives` and `rk4_step` then leave them
    out and are eq. (29)'s arithmetic, exactly.  For the constants of N robots (arrays, ``xp``
    `ARRAY`) True if any robot's ground is inclined (the flat ones then add zeros).  It is
    read from the values, so constants changed in place take the right path.

    Parameters
    ----------
    co : Coefficients
        From `coefficients` (floats), or stacked (arrays of shape (N,)).
    xp : ScalarMath or ArrayMath
        The namespace of the values (`twbmr_ros.core.xp`).

    """
    return xp.any_of(co.mg_sin) or xp.any_of(co.mblg_sin)


def second_derivatives(co, s, c, v, p, w, t_left, t_right, sin_yaw, cos_yaw, tilted=True):
    """
    Accelerations ``(x'', theta'', psi'')`` from eqs. (25)-(27) in closed form, on the slope.

    Works elementwise on floats or numpy arrays (all arguments broadcast together).

    Parameters
    ----------
    co : Coefficients
        From `coefficients`.
    s, c : float or ndarray
        sin(theta), cos(theta).
    v, p, w : float or ndarray
        x' (m/s), theta' (rad/s), psi' (rad/s).
    t_left, t_right : float or ndarray
        Wheel torques T_L, T_R (N m).
    sin_yaw, cos_yaw : float or ndarray
        sin(psi), cos(psi) (the slope's terms depend on the heading).
    tilted : bool
        Add the slope's terms (the inclined plane's G less eq. (29)'s).  False leaves them
        out, which is exact where they are zero (`is_tilted` of ``co`` False: the flat floor)
        and is then eq. (29)'s arithmetic bit for bit, at its cost.

    Returns
    -------
    tuple
        ``(x'' [m/s^2], theta'' [rad/s^2], psi'' [rad/s^2])``.

    """
    t_sum = t_left + t_right
    a12 = co.mbl * c                                         # a12 = a21 = m_B l cos(theta)
    # Right-hand sides: B tau - C q' - D q' - G, with C q' written out (Appendix A).
    rhs1 = (t_sum * co.inv_r - co.d11 * v - co.d12 * p
            + co.mbl * s * (p * p + w * w))                  # -(c12 theta' + c13 psi')
    rhs2 = (-t_sum - co.d12 * v - co.d22 * p + co.mblg * s   # d21 = d12, -G2 = m_B l g s
            - co.k23 * w * w * s * c)                        # -c23 psi'
    rhs3 = ((t_right - t_left) * co.half_d_over_r - co.d33 * w
            - co.c31 * w * s * v                             # -c31 x'
            + co.k32_33 * p * w * s * c)                     # -(c32 theta' + c33 psi')
    if tilted:
        # The slope's part of G, the last term of each row (so the same operations in the
        # same order as G written whole); cos, sin of (psi - beta) as terrain.heading_terms
        # (written out: the kernel compiles it).
        along = cos_yaw * co.cos_direction + sin_yaw * co.sin_direction
        across = sin_yaw * co.cos_direction - cos_yaw * co.sin_direction
        rhs1 = rhs1 - co.mg_sin * along                      # -G1
        rhs2 = rhs2 - co.mblg_sin * along * c                # -G2, its slope part
        rhs3 = rhs3 + co.mblg_sin * across * s               # -G3 (the side slope)
    det = co.a11 * co.a22 - a12 * a12                        # > 0 (M positive definite)
    x_dd = (co.a22 * rhs1 - a12 * rhs2) / det
    th_dd = (co.a11 * rhs2 - a12 * rhs1) / det
    a33 = co.a33_0 - co.k * s * s
    return x_dd, th_dd, rhs3 / a33


def rk4_step(co, state, t_left, t_right, dt, sin, cos, tilted=True):
    """
    One classical RK4 step of eqs. (25)-(27) and the planar kinematics, torques held.

    The one implementation of the integrator: `Dynamics.step` calls it with floats and
    ``math.sin``/``math.cos``, the batch core with arrays of shape (N,) and numpy's.

    Parameters
    ----------
    co : Coefficients
        From `coefficients` (floats, or arrays of shape (N,)).
    state : sequence of 8
        ``(x_c, y_c, x, theta, psi, v, theta', psi')`` (SI units), floats or arrays.
    t_left, t_right : float or ndarray
        Wheel torques (N m).
    dt : float
        Step (s).
    sin, cos : callable
        The sine and cosine to use.
    tilted : bool
        Whether to add the slope's terms (see `second_derivatives`): `is_tilted` of ``co``.

    Returns
    -------
    tuple
        The 8 state components after the step (new objects).

    """
    x_c, y_c, x, th, psi, v, p, w = state
    h2 = 0.5 * dt

    # (sy, cy: sin and cos of the stage's yaw, one pair alive at a time: on arrays a pair
    # kept per stage made the working set of a batch step larger, and the step slower)
    sy, cy = sin(psi), cos(psi)
    a1, b1, g1 = second_derivatives(co, sin(th), cos(th), v, p, w, t_left, t_right, sy, cy,
                                    tilted)
    v1, p1, w1 = v, p, w
    xc1, yc1 = v * cy, v * sy

    th2, psi2 = th + h2 * p1, psi + h2 * w1
    v2, p2, w2 = v + h2 * a1, p + h2 * b1, w + h2 * g1
    sy, cy = sin(psi2), cos(psi2)
    a2, b2, g2 = second_derivatives(co, sin(th2), cos(th2), v2, p2, w2, t_left, t_right,
                                    sy, cy, tilted)
    xc2, yc2 = v2 * cy, v2 * sy

    th3, psi3 = th + h2 * p2, psi + h2 * w2
    v3, p3, w3 = v + h2 * a2, p + h2 * b2, w + h2 * g2
    sy, cy = sin(psi3), cos(psi3)
    a3, b3, g3 = second_derivatives(co, sin(th3), cos(th3), v3, p3, w3, t_left, t_right,
                                    sy, cy, tilted)
    xc3, yc3 = v3 * cy, v3 * sy

    th4, psi4 = th + dt * p3, psi + dt * w3
    v4, p4, w4 = v + dt * a3, p + dt * b3, w + dt * g3
    sy, cy = sin(psi4), cos(psi4)
    a4, b4, g4 = second_derivatives(co, sin(th4), cos(th4), v4, p4, w4, t_left, t_right,
                                    sy, cy, tilted)
    xc4, yc4 = v4 * cy, v4 * sy

    h6 = dt / 6.0
    return (x_c + h6 * (xc1 + 2.0 * (xc2 + xc3) + xc4),
            y_c + h6 * (yc1 + 2.0 * (yc2 + yc3) + yc4),
            x + h6 * (v1 + 2.0 * (v2 + v3) + v4),
            th + h6 * (p1 + 2.0 * (p2 + p3) + p4),
            psi + h6 * (w1 + 2.0 * (w2 + w3) + w4),
            v + h6 * (a1 + 2.0 * (a2 + a3) + a4),
            p + h6 * (b1 + 2.0 * (b2 + b3) + b4),
            w + h6 * (g1 + 2.0 * (g2 + g3) + g4))


class Dynamics:
    """
    The model of one robot with its constants precomputed.

    Parameters
    ----------
    params : RobotParams
        The robot.
    variant : str
        One of `MODEL_VARIANTS`, default ``'exact'``.
    terrain : Terrain
        The ground, default the paper's flat floor.

    Notes
    -----
    Immutable after construction; every method is a pure function of its arguments.
    ``plane`` is the ground's `twbmr_ros.core.physics.terrain.Plane` (what the sensors read),
    ``tilted`` whether the slope's terms are added (`is_tilted`: False on the flat floor,
    chosen once here).

    """

    __slots__ = ('params', 'variant', 'co', 'plane', 'tilted')

    def __init__(self, params: RobotParams, variant: str = 'exact',
                 terrain: Terrain = Terrain()):
        self.params = params
        self.variant = variant
        self.co = coefficients(params, variant, terrain)
        self.plane = terrain_plane(terrain)
        self.tilted = is_tilted(self.co)

    def accelerations(self, state: State, torques) -> tuple:
        """Return ``(x'', theta'', psi'')`` (m/s^2, rad/s^2, rad/s^2) for ``(T_L, T_R)``."""
        th, psi = state.pitch, state.yaw
        return second_derivatives(self.co, math.sin(th), math.cos(th), state.velocity,
                                  state.pitch_rate, state.yaw_rate, torques[0], torques[1],
                                  math.sin(psi), math.cos(psi), self.tilted)

    def derivative(self, state: State, torques) -> State:
        """Return the time derivative of ``state`` as a `State` of rates."""
        x_dd, th_dd, psi_dd = self.accelerations(state, torques)
        v, yaw = state.velocity, state.yaw
        return State(v * math.cos(yaw), v * math.sin(yaw), v, state.pitch_rate,
                     state.yaw_rate, x_dd, th_dd, psi_dd)

    def step(self, state: State, torques, dt: float) -> State:
        """
        Advance ``state`` by one classical Runge-Kutta (RK4) step.

        Parameters
        ----------
        state : State
            State at time t.
        torques : tuple of float
            ``(T_L, T_R)`` in N m, held constant over the step.
        dt : float
            Step (s).

        Returns
        -------
        State
            State at t + dt (a new object; ``state`` is unchanged).

        """
        return State(*rk4_step(self.co, state, float(torques[0]), float(torques[1]), dt,
                               math.sin, math.cos, self.tilted))

    def integrate(self, state: State, torques, dt: float, steps: int) -> State:
        """Apply `step` ``steps`` times with constant torques; return the final state."""
        for _ in range(steps):
            state = self.step(state, torques, dt)
        return state


def stack_coefficients(per_robot) -> Coefficients:
    """Return the `Coefficients` of N robots (a sequence) as one of arrays of shape (N,)."""
    # (rows of an (F, N) C-ordered array: each field contiguous)
    return Coefficients(*np.array(per_robot, dtype=float).T.copy())


class ArrayDynamics(NamedTuple):
    """
    The model of N robots at once: the `Dynamics` interface the sensors read, on arrays.

    ``co`` holds the stacked `Coefficients` (fields of shape (N,)), ``params`` the
    `twbmr_ros.core.physics.robot.RobotArrays` of the same robots, ``plane`` their ground.
    """

    co: Coefficients
    """The model's constants, arrays of shape (N,)."""
    params: object
    """The parameters the sensors read, arrays of shape (N,)."""
    plane: object = FLAT
    """The ground (`twbmr_ros.core.physics.terrain.Plane`, floats or arrays (N,))."""

    def accelerations(self, state, torques) -> tuple:
        """Return ``(x'', theta'', psi'')`` of every robot, arrays of shape (N,)."""
        th, psi = state[3], state[4]
        return second_derivatives(self.co, np.sin(th), np.cos(th), state[5], state[6],
                                  state[7], torques[0], torques[1], np.sin(psi), np.cos(psi),
                                  is_tilted(self.co, ARRAY))


def accelerations(params: RobotParams, state: State, torques, variant: str = 'exact',
                  terrain: Terrain = Terrain()) -> tuple:
    """
    Accelerations of the model, eqs. (25)-(27), on ``terrain`` (default flat).

    Parameters
    ----------
    params : RobotParams
        The robot.
    state : State
        Current state.
    torques : tuple of float
        ``(T_L, T_R)`` (N m).
    variant : str
        Model variant, default ``'exact'``.
    terrain : Terrain
        The ground.

    Returns
    -------
    tuple
        ``(x'' [m/s^2], theta'' [rad/s^2], psi'' [rad/s^2])``.

    """
    return Dynamics(params, variant, terrain).accelerations(state, torques)


def step(params: RobotParams, state: State, torques, dt: float,
         variant: str = 'exact', terrain: Terrain = Terrain()) -> State:
    """One RK4 step of the model (see `Dynamics.step`); for loops, build `Dynamics` once."""
    return Dynamics(params, variant, terrain).step(state, torques, dt)


def matrices(params: RobotParams, q, q_dot, terrain: Terrain = Terrain()):
    """
    Return the matrices of eq. (28)/(29) with the elements of Appendix A, literally.

    On a slope G is the inclined plane's (the module docstring); M, C, D, B are unchanged.

    Parameters
    ----------
    params : RobotParams
        The robot.
    q : array_like, shape (3,)
        ``(x, theta, psi)``.
    q_dot : array_like, shape (3,)
        ``(x', theta', psi')``.
    terrain : Terrain
        The ground (default flat: eq. (29)).

    Returns
    -------
    M, C, D : ndarray, shape (3, 3)
    G : ndarray, shape (3,)
    B : ndarray, shape (3, 2)

    """
    i1, i2, i3 = params.body_inertia
    m_b, m_w = params.body_mass, params.wheel_mass
    l_, r, d = params.pendulum_length, params.wheel_radius, params.wheel_distance
    j, kw, c_a, g = (params.wheel_inertia_axle, params.wheel_inertia_vertical,
                     params.axle_damping, params.gravity)
    th = q[1]
    th_d, psi_d = q_dot[1], q_dot[2]
    s, c = math.sin(th), math.cos(th)
    k = params.inertia_difference
    a11 = m_b + 2 * m_w + 2 * j / r ** 2
    a12 = m_b * l_ * c
    a22 = i2 + m_b * l_ ** 2
    a33 = i3 + 2 * kw + (m_w + j / r ** 2) * d ** 2 / 2 - k * s ** 2
    mass = np.array([[a11, a12, 0.0], [a12, a22, 0.0], [0.0, 0.0, a33]])
    coriolis = np.array([
        [0.0, -m_b * l_ * th_d * s, -m_b * l_ * psi_d * s],
        [0.0, 0.0, k * psi_d * s * c],
        [m_b * l_ * psi_d * s, -k * psi_d * s * c, -k * th_d * s * c],
    ])
    damping = np.array([[2 * c_a / r ** 2, -2 * c_a / r, 0.0],
                        [-2 * c_a / r, 2 * c_a, 0.0],
                        [0.0, 0.0, d ** 2 / (2 * r ** 2) * c_a]])
    alpha, beta = terrain.slope, terrain.slope_direction
    heading = q[2] - beta
    gravity = np.array([
        (m_b + 2 * m_w) * g * math.sin(alpha) * math.cos(heading),
        -m_b * l_ * g * (math.cos(alpha) * s - math.sin(alpha) * math.cos(heading) * c),
        -m_b * l_ * g * math.sin(alpha) * math.sin(heading) * s])
    inputs = np.array([[1 / r, 1 / r], [-1.0, -1.0], [-d / (2 * r), d / (2 * r)]])
    return mass, coriolis, damping, gravity, inputs


def wheel_angles(params: RobotParams, state: State):
    """
    Wheel angles and rates of eq. (6), relative to the chassis frame {C}.

    Returns
    -------
    tuple
        ``((gamma_L, gamma_R) [rad], (gamma_L', gamma_R') [rad/s])``, angles integrated from
        zero at x = 0, psi = 0.

    """
    r, half_d = params.wheel_radius, 0.5 * params.wheel_distance
    return (((state.x - half_d * state.yaw) / r, (state.x + half_d * state.yaw) / r),
            ((state.velocity - half_d * state.yaw_rate) / r,
             (state.velocity + half_d * state.yaw_rate) / r))


def is_finite_state(state: State) -> bool:
    """Return True if every element of ``state`` is finite."""
    return all(math.isfinite(value) for value in state)
