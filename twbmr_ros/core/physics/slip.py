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
The slipping equations: each wheel's spin a degree of freedom of its own (one robot, floats).

The rolling model (`twbmr_ros.core.physics.model`) eliminates the ground's forward force on
each wheel with the rolling constraint ``r phi_i' = x' -+ (d/2) psi'``.  Here it is kept: the
chassis coordinates ``q = (x, theta, psi)`` with the wheels' spins ``phi_L, phi_R`` and the
traction ``F_L, F_R`` obey

* the chassis equations with M', the mass matrix without the wheels' spin inertia
  (``a11' = m_B + 2 m_W``, ``a33' = a33 - J d^2 / (2 r^2)``), the same C and G, the
  tractions as generalized forces ``(F_L + F_R, 0, (d/2)(F_R - F_L))`` and the motors' and
  the axles' reactions on the body's pitch;
* each wheel's spin, ``J phi_i'' = T_i - c_alpha (phi_i' - theta') - r F_i``;
* per wheel, either rolling (``r phi_i'' = x'' -+ (d/2) psi''``, F_i a constraint force) or
  slipping (``F_i = s_i mu_k N_i``, s_i = +-1 the friction's direction, N_i the normal force
  of `twbmr_ros.core.physics.contact`, affine in the accelerations).

Seven linear equations in ``(x'', theta'', psi'', phi_L'', phi_R'', F_L, F_R)``, solved with
numpy.  With both wheels rolling they are the paper's equations.  A coordinate may be held
(a test stand: ``x``, ``pitch``, ``yaw``, or the wheels locked to the body): its acceleration
is zero and its equation gives the holding force instead.  Derived in the docs (Model,
"Slipping").
"""

import math
from typing import NamedTuple, Tuple

import numpy as np

from .contact import contact_forces
from .model import rk4_step, second_derivatives
from .robot import RobotParams
from .terrain import gravity_in_chassis, Plane

__all__ = ['BISECTIONS', 'Friction', 'HOLDS', 'lateral_skid', 'MAX_EVENTS', 'ROLLING',
           'SlipAccelerations', 'slip_accelerations', 'slip_step', 'slip_velocities',
           'SlipModel', 'SlipStep', 'spin_rates', 'wheel_accelerations', 'Wheels']

ROLLING = 0
"""A wheel's mode: rolling (the other modes, +1 and -1, are the friction's sign along c1)."""

HOLDS = ('x', 'pitch', 'yaw', 'wheels')
"""What a test stand may hold still: the travel, the pitch, the yaw, the wheels (to the body)."""


class SlipAccelerations(NamedTuple):
    """The accelerations and the contact forces of the slipping equations (SI units)."""

    x_dd: float
    """x'' (m/s^2)."""
    pitch_dd: float
    """theta'' (rad/s^2)."""
    yaw_dd: float
    """psi'' (rad/s^2)."""
    spin_dd: Tuple[float, float]
    """(phi_L'', phi_R'') (rad/s^2), the wheels' spin about the axle in {C}."""
    traction: Tuple[float, float]
    """(F_L, F_R) (N), the ground's forward force on each wheel."""
    normal: Tuple[float, float]
    """(N_L, N_R) (N)."""


def slip_accelerations(params: RobotParams, co, ground: Plane, state, spin_rates, modes,
                       torques, kinetic_friction: float, held=()) -> SlipAccelerations:
    """
    Solve the slipping equations at one instant.

    Parameters
    ----------
    params : RobotParams
        The robot.
    co : Coefficients
        The model's constants (`twbmr_ros.core.physics.model.coefficients`; its variant's C).
    ground : Plane
        The plane.
    state : State
        The chassis state (SI units).
    spin_rates : tuple of float
        (phi_L', phi_R') (rad/s); a rolling wheel's is ``(x' -+ (d/2) psi') / r``.
    modes : tuple of int
        Per wheel `ROLLING` (0) or the sign (+1, -1) of its kinetic friction force along c1
        (opposite to the contact point's slip velocity ``x' -+ (d/2) psi' - r phi_i'``).
    torques : tuple of float
        (T_L, T_R) (N m).
    kinetic_friction : float
        mu_k (1).
    held : tuple of str
        Any of `HOLDS`.

    Returns
    -------
    SlipAccelerations
        The accelerations, tractions and normal forces.

    """
    m_b, m_w = params.body_mass, params.wheel_mass
    l_, r, d = params.pendulum_length, params.wheel_radius, params.wheel_distance
    j, c_a = params.wheel_inertia_axle, params.axle_damping
    i1, i2, i3 = params.body_inertia
    th, psi, v, p, w = state.pitch, state.yaw, state.velocity, state.pitch_rate, state.yaw_rate
    s, c = np.sin(th), np.cos(th)
    g1, g2, g3 = gravity_in_chassis(ground, psi, params.gravity)
    half_d = 0.5 * d
    a12 = co.mbl * c
    along = np.cos(psi) * co.cos_direction + np.sin(psi) * co.sin_direction
    across = np.sin(psi) * co.cos_direction - np.cos(psi) * co.sin_direction
    rates_sum = spin_rates[0] + spin_rates[1]
    # The normal forces, affine in (theta'', psi''): N_i = n0_i + n_theta_i th'' + n_psi_i psi''
    height = r + l_ * c
    sum0, sum_th = -m_b * l_ * c * p * p - (m_b + 2.0 * m_w) * g3, -m_b * l_ * s
    roll0 = (-m_b * height * (v * w + 2.0 * w * p * l_ * c) - 2.0 * m_w * r * v * w
             + (i3 - i1) * (c * c - s * s) * p * w - i2 * p * w - j * w * rates_sum
             + (m_b * height + 2.0 * m_w * r) * g2)
    roll_psi = -m_b * height * l_ * s + (i3 - i1) * s * c
    normal0 = (0.5 * sum0 + roll0 / d, 0.5 * sum0 - roll0 / d)
    normal_th = 0.5 * sum_th
    normal_psi = (roll_psi / d, -roll_psi / d)
    # Unknowns z = (x'', th'', psi'', phi_L'', phi_R'', F_L, F_R).
    a = np.zeros((7, 7))
    b = np.zeros(7)
    a[0, :] = (co.a11 - 2.0 * j / (r * r), a12, 0.0, 0.0, 0.0, -1.0, -1.0)
    b[0] = co.mbl * s * (p * p + w * w) - co.mg_sin * along
    a[1, :2] = (a12, co.a22)
    b[1] = (-(torques[0] + torques[1]) + c_a * (rates_sum - 2.0 * p) + co.mblg * s
            - co.k23 * w * w * s * c - co.mblg_sin * along * c)
    a[2, 2], a[2, 5], a[2, 6] = co.a33_0 - j * d * d / (2.0 * r * r) - co.k * s * s, half_d, \
        -half_d
    b[2] = -co.c31 * w * s * v + co.k32_33 * p * w * s * c + co.mblg_sin * across * s
    for i in (0, 1):
        a[3 + i, 3 + i], a[3 + i, 5 + i] = j, r
        b[3 + i] = torques[i] - c_a * (spin_rates[i] - p)
        side = -1.0 if i == 0 else 1.0
        if modes[i] == ROLLING:
            a[5 + i, 0], a[5 + i, 2], a[5 + i, 3 + i] = 1.0, side * half_d, -r
        else:
            friction = modes[i] * kinetic_friction
            a[5 + i, 5 + i] = 1.0
            a[5 + i, 1], a[5 + i, 2] = -friction * normal_th, -friction * normal_psi[i]
            b[5 + i] = friction * normal0[i]
    for name, rows in (('x', (0,)), ('pitch', (1,)), ('yaw', (2,)), ('wheels', (3, 4))):
        if name in held:
            for row in rows:        # its acceleration 0 (relative to the body for the wheels)
                a[row, :], b[row] = 0.0, 0.0
                a[row, row] = 1.0
                if name == 'wheels':
                    a[row, 1] = -1.0
    try:
        z = np.linalg.solve(a, b)
    except np.linalg.LinAlgError:
        # over-held (both wheels gripping a stand that holds the yaw and the wheels): the
        # split of the tractions is indeterminate; the least-norm one shares them evenly
        z = np.linalg.lstsq(a, b, rcond=None)[0]
    normal = tuple(normal0[i] + normal_th * z[1] + normal_psi[i] * z[2] for i in (0, 1))
    return SlipAccelerations(z[0], z[1], z[2], (z[3], z[4]), (z[5], z[6]), normal)


class Wheels(NamedTuple):
    """
    The wheels' own state beside the chassis `State` (SI units).

    ``offsets`` are the spin angles past the rolling ones, ``phi_i - (x -+ (d/2) psi) / r``
    (rad), ``offset_rates`` their rates (rad/s): both stay constant while a wheel rolls.
    ``modes`` per wheel `ROLLING` or the friction's sign (+1, -1).
    """

    offsets: Tuple[float, float] = (0.0, 0.0)
    """(rad)."""
    offset_rates: Tuple[float, float] = (0.0, 0.0)
    """(rad/s)."""
    modes: Tuple[int, int] = (ROLLING, ROLLING)
    """Per wheel 0 (rolling), +1 or -1 (slipping, the friction's sign along c1)."""


class Friction(NamedTuple):
    """The ground's grip: mu and mu_k (1), and what a test stand holds (`HOLDS`)."""

    static: float
    """mu."""
    kinetic: float
    """mu_k <= mu."""
    held: tuple = ()
    """Any of `HOLDS`."""


class SlipModel(NamedTuple):
    """What the slipping equations need of a robot: `slip_accelerations`' fixed arguments."""

    params: RobotParams
    co: object
    ground: Plane
    friction: Friction


def spin_rates(model: SlipModel, state, wheels: Wheels):
    """Return (phi_L', phi_R') (rad/s): the rolling rates plus the offsets' rates."""
    r, half_d = model.params.wheel_radius, 0.5 * model.params.wheel_distance
    return ((state.velocity - half_d * state.yaw_rate) / r + wheels.offset_rates[0],
            (state.velocity + half_d * state.yaw_rate) / r + wheels.offset_rates[1])


def slip_velocities(model: SlipModel, state, wheels: Wheels):
    """Return each contact point's velocity along c1, ``x' -+ (d/2) psi' - r phi_i'`` (m/s)."""
    return tuple(-model.params.wheel_radius * rate for rate in wheels.offset_rates)


def _accelerations(model: SlipModel, state, wheels: Wheels, torques) -> SlipAccelerations:
    if wheels.modes == (ROLLING, ROLLING) and not model.friction.held:
        # both roll: the paper's accelerations and the contact forces, in closed form
        th, psi = state.pitch, state.yaw
        acc = second_derivatives(model.co, math.sin(th), math.cos(th), state.velocity,
                                 state.pitch_rate, state.yaw_rate, torques[0], torques[1],
                                 math.sin(psi), math.cos(psi))
        forces = contact_forces(model.params, model.ground, state, acc, torques)
        r, half_d = model.params.wheel_radius, 0.5 * model.params.wheel_distance
        return SlipAccelerations(acc[0], acc[1], acc[2],
                                 ((acc[0] - half_d * acc[2]) / r, (acc[0] + half_d * acc[2]) / r),
                                 (forces.traction_left, forces.traction_right),
                                 (forces.normal_left, forces.normal_right))
    return slip_accelerations(model.params, model.co, model.ground, state,
                              spin_rates(model, state, wheels), wheels.modes, torques,
                              model.friction.kinetic, model.friction.held)


def wheel_accelerations(model: SlipModel, state, wheels: Wheels, torques) -> SlipAccelerations:
    """
    Return the accelerations, tractions and normal forces at one instant, in the wheels' modes.

    Parameters
    ----------
    model : SlipModel
        The robot, its constants, the ground and the friction.
    state : State
        The chassis (SI units).
    wheels : Wheels
        The wheels' offsets, their rates and modes.
    torques : tuple of float
        (T_L, T_R) (N m).

    Returns
    -------
    SlipAccelerations
        What `slip_accelerations` solves (the paper's accelerations while both roll).

    """
    return _accelerations(model, state, wheels, torques)


def lateral_skid(model: SlipModel, state, got: SlipAccelerations, torques) -> bool:
    """
    Return whether the wheels would skid sideways (unmodelled: the model keeps them on track).

    The lateral force the chassis needs (`twbmr_ros.core.physics.contact.contact_forces`:
    the turn's centripetal force and the side slope's pull), ``|F_y|``, is more than the
    grip of both wheels together with no traction left, ``mu (N_L + N_R)``: outside every
    wheel's friction circle, whatever its traction.

    Parameters
    ----------
    model : SlipModel
        The robot, the ground and the friction.
    state : State
        The chassis (SI units).
    got : SlipAccelerations
        The accelerations and normal forces at ``state`` (`wheel_accelerations`).
    torques : tuple of float
        (T_L, T_R) (N m).

    Returns
    -------
    bool
        True for a skid (also when the wheels carry no load at all).

    """
    lateral = contact_forces(model.params, model.ground, state,
                             (got.x_dd, got.pitch_dd, got.yaw_dd), torques).lateral
    return bool(abs(lateral) > model.friction.static * (got.normal[0] + got.normal[1]))


def _derivative(model, state, wheels, torques):
    got = _accelerations(model, state, wheels, torques)
    r, half_d = model.params.wheel_radius, 0.5 * model.params.wheel_distance
    psi_dd = got.yaw_dd
    offsets_dd = tuple(0.0 if wheels.modes[i] == ROLLING else
                       got.spin_dd[i] - (got.x_dd + side * half_d * psi_dd) / r
                       for i, side in ((0, -1.0), (1, 1.0)))
    v, yaw = state.velocity, state.yaw
    return ((v * np.cos(yaw), v * np.sin(yaw), v, state.pitch_rate, state.yaw_rate,
             got.x_dd, got.pitch_dd, psi_dd) + tuple(wheels.offset_rates) + offsets_dd)


def _rk4(model, state, wheels, torques, dt):
    """One RK4 step of the chassis and the offsets with the modes held (floats)."""
    if wheels.modes == (ROLLING, ROLLING) and not model.friction.held:
        # rolling: the paper's model, its own closed-form step, bit for bit
        return (type(state)(*rk4_step(model.co, state, float(torques[0]), float(torques[1]),
                                      dt, math.sin, math.cos)), wheels)
    y0 = np.array(tuple(state) + tuple(wheels.offsets) + tuple(wheels.offset_rates))

    def at(y):
        return (type(state)(*y[:8]), wheels._replace(offsets=tuple(y[8:10]),
                                                     offset_rates=tuple(y[10:12])))

    k1 = np.array(_derivative(model, *at(y0), torques))
    k2 = np.array(_derivative(model, *at(y0 + 0.5 * dt * k1), torques))
    k3 = np.array(_derivative(model, *at(y0 + 0.5 * dt * k2), torques))
    k4 = np.array(_derivative(model, *at(y0 + dt * k3), torques))
    return at(y0 + dt / 6.0 * (k1 + 2.0 * (k2 + k3) + k4))


def _margins(model, state, wheels, torques):
    """Return per wheel a value that changes sign at its event: < 0 once it has happened."""
    if wheels.modes == (ROLLING, ROLLING) and math.isinf(model.friction.static):
        return (math.inf, math.inf)                    # no slip, whatever the load
    got = _accelerations(model, state, wheels, torques)
    slips = slip_velocities(model, state, wheels)
    return tuple(model.friction.static * got.normal[i] - abs(got.traction[i])
                 if wheels.modes[i] == ROLLING else -wheels.modes[i] * slips[i]
                 for i in (0, 1))


def _switched(model, state, wheels, torques, index):
    """Return the wheels after wheel ``index``'s event: stick, or slip in its force's sense."""
    modes = list(wheels.modes)
    if modes[index] == ROLLING:
        got = _accelerations(model, state, wheels, torques)
        modes[index] = 1 if got.traction[index] > 0.0 else -1
        return wheels._replace(modes=tuple(modes))
    rates = list(wheels.offset_rates)
    rates[index], modes[index] = 0.0, ROLLING          # the spin matches the ground's
    stuck = wheels._replace(offset_rates=tuple(rates), modes=tuple(modes))
    got = _accelerations(model, state, stuck, torques)
    if abs(got.traction[index]) > model.friction.static * got.normal[index]:
        modes[index] = 1 if got.traction[index] > 0.0 else -1   # cannot hold: slips on
        return stuck._replace(modes=tuple(modes))
    return stuck


MAX_EVENTS = 8
"""The most stick-slip events one step locates; more are a chatter the step cannot resolve."""

BISECTIONS = 60
"""Bisection steps per event (the step's length / 2^60: below a double's resolution)."""


class SlipStep(NamedTuple):
    """The outcome of `slip_step`."""

    state: object
    """The chassis `State` at t + dt."""
    wheels: Wheels
    """The wheels at t + dt."""
    events: int
    """How many stick-slip events the step located."""
    unresolved: bool
    """True if more than `MAX_EVENTS` events fell in the step (the rest not located)."""


def slip_step(model: SlipModel, state, wheels: Wheels, torques, dt: float) -> SlipStep:
    """
    Advance the chassis and the wheels by ``dt`` through the stick-slip events.

    RK4 with the wheels' modes held between events; each event (a rolling wheel needing
    more than mu N, a slipping wheel's slip velocity back to zero) is located by bisection
    on the step's length and the step goes on from it with the new modes.  Deterministic:
    the same arguments give the same bits.

    Parameters
    ----------
    model : SlipModel
        The robot, its constants, the ground and the friction.
    state : State
        The chassis at t.
    wheels : Wheels
        The wheels at t (`Wheels()` for rolling wheels at the rolling angles).
    torques : tuple of float
        (T_L, T_R) (N m), held over the step.
    dt : float
        Step (s).

    Returns
    -------
    SlipStep
        The state, the wheels, the events located.

    """
    events, left = 0, dt
    while True:
        new_state, new_wheels = _rk4(model, state, wheels, torques, left)
        after = _margins(model, new_state, new_wheels, torques)
        crossing = [i for i in (0, 1) if after[i] < 0.0]
        if not crossing or events == MAX_EVENTS:
            return SlipStep(new_state, new_wheels, events, bool(crossing))
        low, high = 0.0, left
        for _ in range(BISECTIONS):
            middle = 0.5 * (low + high)
            if middle in (low, high):
                break
            margins = _margins(model, *_rk4(model, state, wheels, torques, middle), torques)
            if min(margins[i] for i in crossing) < 0.0:
                high = middle
            else:
                low = middle
        state, wheels = _rk4(model, state, wheels, torques, high)
        margins = _margins(model, state, wheels, torques)
        first = min(crossing, key=lambda i: margins[i])
        wheels = _switched(model, state, wheels, torques, first)
        events, left = events + 1, left - high
