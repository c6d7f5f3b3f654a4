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
Identify a robot's parameters from what it measured: the equation error of eqs. (25)-(27).

The model (`twbmr_ros.core.physics.model`) is linear in the constants of its `Coefficients`
(``a11, m_B l, a22, ...``): every equation of motion is ``sum_f co_f Phi_f(q, q', q'', tau) =
0`` with known signal functions ``Phi_f`` (`regressor`).  The signals are the measured ones
(`Record`); the accelerations are the mean ones of each sample interval, at its midpoint,
so that a torque held over the interval enters exactly (`midpoints`).  Each column is then
low-pass filtered forwards and backwards (the same linear filter on every column keeps the
equations exact and takes the noise of the differentiated rates out).

`fit` finds the free robot parameters (by their parameter names, ``robot.body_mass``) that
minimise the weighted equation error (`scipy.optimize.least_squares`; the model's own
`coefficients` maps the parameters to the constants, so a model variant of the paper is
fitted the same way), with standard errors from a heteroscedasticity- and
autocorrelation-consistent (Newey-West) covariance, the residuals being filtered.
`combinations` fits the exact model's base parameters (the six combinations of `BASE`, in
which the model is linear) and says from the singular values which of them the data
determine.  `predict_pitch` checks a model on held-out data: from measured states it
integrates the model with the measured torques over a short horizon (the robot is unstable
open loop, so a whole-trajectory simulation says nothing after a second).
"""

import math
from typing import NamedTuple, Optional, Sequence, Tuple

import numpy as np

from .physics.model import Coefficients, coefficients, is_tilted, MODEL_VARIANTS, rk4_step
from .physics.robot import RobotParams

__all__ = ['BASE', 'base_values', 'Combination', 'combinations', 'DEFAULT_FREE', 'Estimate',
           'ESTIMABLE', 'excitation_steps', 'FALLEN_PITCH', 'Fit', 'fit', 'fitted_params',
           'identify', 'Identified', 'IdentificationError', 'LAG', 'midpoints', 'NUISANCES',
           'OFFSET', 'parameter_value',
           'predict_pitch', 'Record', 'record_from_imu', 'record_from_wheels', 'regressor',
           'Regressor',
           'RELATIVE_ERROR_LIMIT', 'segments', 'split']

ESTIMABLE = ('robot.body_mass', 'robot.pendulum_length', 'robot.body_inertia[0]',
             'robot.body_inertia[1]', 'robot.body_inertia[2]', 'robot.axle_damping',
             'robot.wheel_mass', 'robot.wheel_inertia_axle', 'robot.wheel_inertia_vertical')
"""The parameters `fit` can estimate (the wheel radius, the track and g are the scale of the
measurements themselves: they are measured, not fitted)."""

DEFAULT_FREE = ESTIMABLE[:6]
"""The default free parameters: with the wheels' mass and inertias known (a wheel is easy to
weigh and swing), these six map one to one onto the six combinations of `BASE`."""

RELATIVE_ERROR_LIMIT = 0.025
"""A value is determined by the data when its standard error is below this fraction of it
(and its direction of the regressor is not numerically null)."""

NULL_LIMIT = 1e-7
"""A singular value of the scaled regressor below this fraction of the largest: null."""

CUTOFF = 8.0
"""Hz: the zero-phase low-pass filter of the regressor's columns (4th-order Butterworth)."""

MIN_SECONDS = 4.0
"""The shortest part of a bag to fit (s): a few periods of the slowest motion."""

BASE = (
    ('a11', 'm_B + 2 m_W + 2 J / r^2', 'kg'),
    ('mbl', 'm_B l', 'kg m'),
    ('a22', 'I2 + m_B l^2', 'kg m^2'),
    ('c_alpha', 'c_alpha', 'N m s/rad'),
    ('a33', 'I3 + 2 K + (m_W + J / r^2) d^2 / 2', 'kg m^2'),
    ('k', 'I3 - I1 - m_B l^2', 'kg m^2'),
)
"""The exact model's base parameters: (name, what it is, unit).  Eqs. (25)-(27) are linear in
them; the individual inertial parameters are seen only through them."""

FIELDS = Coefficients._fields + ('one', 'lag', 'offset')
"""The columns of the regressor: a `Coefficients` field each, the unit torque term, the
torque's lag (`LAG`) and the measured pitch's offset (`OFFSET`, times m_B l)."""

LAG = 'effort_lag'
"""The nuisance parameter always fitted: the fraction of each sample interval over which the
effort reported at its start was still applied (0: the effort reported at its end was applied
over all of it; a drive that applies a command one physics step late has 0.2 at 5 ms)."""

OFFSET = 'pitch_offset'
"""The nuisance parameter always fitted with the `LAG`: the measured pitch minus the model's
(rad), constant.  An attitude filter reads an accelerometer's forward bias ``b`` as a tilt
``-b / g``; an IMU mounted askew, or a centre of mass off the body's z axis, the same.  The
equations are linearised in it (first order: its terms in ``m_B l``), so that its column
enters linearly, with the coefficient ``m_B l`` times the offset."""

NUISANCES = (LAG, OFFSET)
"""The nuisance parameters, in the order they follow the free ones in every fit."""


class IdentificationError(ValueError):
    """Data from which the parameters asked for cannot be identified; the text says why."""


class Record(NamedTuple):
    """
    What a robot measured, at its sample instants (arrays of shape (N,), SI units).

    ``torque_left/right`` at sample k are the torques applied over the interval that ends at
    k (what joint_states' efforts report).
    """

    t: np.ndarray
    """Sample times (s), increasing."""
    velocity: np.ndarray
    """Forward speed v (m/s)."""
    pitch: np.ndarray
    """Body pitch theta (rad)."""
    pitch_rate: np.ndarray
    """Pitch rate theta' (rad/s)."""
    yaw_rate: np.ndarray
    """Yaw rate psi' (rad/s)."""
    torque_left: np.ndarray
    """T_L (N m)."""
    torque_right: np.ndarray
    """T_R (N m)."""


def record_from_wheels(params: RobotParams, t, wheel_rates, pitch, pitch_rate,
                       efforts) -> Record:
    """
    Return the `Record` of wheel rates, pitch and wheel torques (eq. (6) inverted).

    Parameters
    ----------
    params : RobotParams
        The wheel radius r and the track d are read.
    t : array_like, shape (N,)
        Sample times (s).
    wheel_rates : array_like, shape (N, 2)
        ``(gamma_L', gamma_R')`` (rad/s).
    pitch, pitch_rate : array_like, shape (N,)
        theta (rad), theta' (rad/s).
    efforts : array_like, shape (N, 2)
        ``(T_L, T_R)`` (N m).

    Returns
    -------
    Record
        In the order of the times, a sample repeated with its stamp (a delay line filling
        up) once.

    """
    t = np.asarray(t, dtype=float)
    _, keep = np.unique(t, return_index=True)       # sorted; a repeated stamp once
    rates = np.asarray(wheel_rates, dtype=float).reshape(-1, 2)[keep]
    efforts = np.asarray(efforts, dtype=float).reshape(-1, 2)[keep]
    r, d = params.wheel_radius, params.wheel_distance
    return Record(t[keep], 0.5 * r * (rates[:, 0] + rates[:, 1]),
                  np.asarray(pitch, dtype=float)[keep],
                  np.asarray(pitch_rate, dtype=float)[keep],
                  r / d * (rates[:, 1] - rates[:, 0]), efforts[:, 0], efforts[:, 1])


def record_from_imu(params: RobotParams, t, wheel_rates, efforts, imu_t, imu_pitch,
                    imu_pitch_rate) -> Record:
    """
    Return the `Record` of the wheels' samples with the pitch and its rate of an IMU.

    What a real robot records: the encoders and the drive's efforts at the wheels' stamps,
    the pitch of the IMU's orientation (its attitude filter's) and the pitch rate of its y
    gyro (the body rate about {B}'s y axis is theta', eq. (8)) at the IMU's own stamps,
    interpolated linearly at the wheels' (`record_from_wheels` does the rest).

    Parameters
    ----------
    params : RobotParams
        The wheel radius r and the track d are read.
    t : array_like, shape (N,)
        The wheels' sample times (s).
    wheel_rates, efforts : array_like, shape (N, 2)
        As `record_from_wheels`.
    imu_t : array_like, shape (M,)
        The IMU's sample times (s), increasing.
    imu_pitch, imu_pitch_rate : array_like, shape (M,)
        theta (rad) of its orientation, omega_y (rad/s) of its gyro.

    Returns
    -------
    Record
        The wheel samples within the IMU's time span only (no extrapolation).

    Raises
    ------
    IdentificationError
        No wheel sample within the IMU's samples' span.

    """
    t = np.asarray(t, dtype=float)
    imu_t = np.asarray(imu_t, dtype=float)
    inside = (t >= imu_t[0]) & (t <= imu_t[-1]) if len(imu_t) else np.zeros(len(t), bool)
    if not np.any(inside):
        raise IdentificationError('the IMU samples and the wheel samples do not overlap in '
                                  'time: are both stamped with the same clock?')
    t = t[inside]
    pitch = np.interp(t, imu_t, np.asarray(imu_pitch, dtype=float))
    pitch_rate = np.interp(t, imu_t, np.asarray(imu_pitch_rate, dtype=float))
    return record_from_wheels(params, t, np.asarray(wheel_rates, dtype=float)[inside],
                              pitch, pitch_rate, np.asarray(efforts, dtype=float)[inside])


def split(record: Record, holdout: float) -> Tuple[Record, Record]:
    """Return the first ``1 - holdout`` of a record (to fit) and the rest (to validate)."""
    cut = int(round(len(record.t) * (1.0 - holdout)))
    return (Record(*(column[:cut] for column in record)),
            Record(*(column[cut:] for column in record)))


FALLEN_PITCH = 1.2
"""rad: beyond this lean the robot is falling or lies on the ground (`segments` cuts there)."""

GAP = 1.5
"""A sample interval longer than this many times the median one is a gap (lost messages)."""

MIN_SEGMENT = 1.0
"""s: a piece between gaps shorter than this is left out (too short to filter)."""


def segments(record: Record) -> Tuple[Tuple[Record, ...], Tuple[str, ...]]:
    """
    Return the pieces of a record the model holds on, and what was left out and why.

    The record is cut at the first sample leaning beyond `FALLEN_PITCH` (a fall: the body
    on the ground is not the model) and split at gaps (`GAP`: lost messages, a paused
    recording); pieces shorter than `MIN_SEGMENT` are left out.

    Returns
    -------
    parts : tuple of Record
    notes : tuple of str
        One line per cut, gap or piece left out (empty when the record is whole).

    """
    notes = []
    fallen = np.flatnonzero(np.abs(record.pitch) > FALLEN_PITCH)
    if len(fallen):
        cut = int(fallen[0])
        notes.append(f'the robot leans beyond {FALLEN_PITCH:g} rad at t = '
                     f'{record.t[cut]:.2f} s (a fall): the data from there on are left out')
        record = Record(*(column[:cut] for column in record))
    if len(record.t) < 3:
        return (), tuple(notes)
    dt = np.diff(record.t)
    breaks = np.flatnonzero(dt > GAP * float(np.median(dt))) + 1
    if len(breaks):
        notes.append(f'{len(breaks)} gap(s) in the samples (the longest '
                     f'{float(np.max(dt)):.3g} s): fitted as separate pieces')
    parts = []
    for piece in np.split(np.arange(len(record.t)), breaks):
        part = Record(*(column[piece] for column in record))
        if len(part.t) > 1 and part.t[-1] - part.t[0] >= MIN_SEGMENT:
            parts.append(part)
        elif len(part.t):
            notes.append(f'{part.t[-1] - part.t[0]:.2f} s from t = {part.t[0]:.2f} s between '
                         f'gaps left out (shorter than {MIN_SEGMENT:g} s)')
    return tuple(parts), tuple(notes)


class Midpoints(NamedTuple):
    """The signals at the midpoints of the sample intervals (arrays of shape (N - 1,))."""

    v: np.ndarray
    p: np.ndarray
    w: np.ndarray
    s: np.ndarray
    c: np.ndarray
    v_dot: np.ndarray
    p_dot: np.ndarray
    w_dot: np.ndarray
    t_sum: np.ndarray
    t_diff: np.ndarray
    lag_sum: np.ndarray
    lag_diff: np.ndarray


def midpoints(record: Record, stride: int = 1) -> Midpoints:
    """
    Return the signals of ``record`` at the midpoints of its intervals of ``stride`` samples.

    The rates are the means of the two ends, the accelerations the rates' difference over the
    interval (the mean acceleration: exact for the torques held over it, to second order in
    the interval), the torques the mean of those reported at the ends of its sample
    intervals (each applied over the sample interval that ends there), and the change of the
    torques over it per sample interval (``lag_*``: start minus end), the `LAG` column's.
    """
    dt = np.diff(record.t)
    if np.any(dt <= 0.0):
        raise IdentificationError('the sample times do not increase')
    ends = np.arange(stride, len(record.t), stride)
    starts = ends - stride

    def mid(values):
        return 0.5 * (values[ends] + values[starts])

    def rate(values):
        return (values[ends] - values[starts]) / (record.t[ends] - record.t[starts])

    def held(values):
        return sum(values[starts + offset] for offset in range(1, stride + 1)) / stride

    pitch = mid(record.pitch)
    t_sum = record.torque_left + record.torque_right
    t_diff = record.torque_right - record.torque_left
    return Midpoints(mid(record.velocity), mid(record.pitch_rate), mid(record.yaw_rate),
                     np.sin(pitch), np.cos(pitch), rate(record.velocity),
                     rate(record.pitch_rate), rate(record.yaw_rate), held(t_sum),
                     held(t_diff), (t_sum[starts] - t_sum[ends]) / stride,
                     (t_diff[starts] - t_diff[ends]) / stride)


class Regressor(NamedTuple):
    """The equation error's columns: ``sum_f co_f columns[f]`` is 0 for the true robot."""

    columns: np.ndarray
    """Shape (len(FIELDS), 3, M): per field of `FIELDS`, its term in eqs. (25), (26), (27)."""
    dt: float
    """The mean sample interval (s)."""


def _lowpass(columns: np.ndarray, dt: float, cutoff: float) -> np.ndarray:
    from scipy.signal import butter, sosfiltfilt
    nyquist = 0.5 / dt
    if cutoff >= nyquist:
        return columns
    sos = butter(4, cutoff / nyquist, output='sos')
    return sosfiltfilt(sos, columns, axis=-1)


def regressor(record: Record, params: RobotParams, cutoff: float = CUTOFF,
              stride: int = 1) -> Regressor:
    """
    Return the columns of the equation error of eqs. (25)-(27) for a record.

    Parameters
    ----------
    record : Record
        The measured signals.
    params : RobotParams
        Its wheel radius and track (the torques' lever arms, for the `LAG` column).
    cutoff : float
        Hz: the zero-phase low-pass filter applied to every column (the same linear filter
        on each column of a linear equation keeps it exact).
    stride : int
        Samples per interval (`midpoints`): 2 for the discretisation error's estimate.

    Returns
    -------
    Regressor
        Rows: eq. (25) (forward force, N), eq. (26) (pitch torque, N m), eq. (27) (yaw
        torque, N m).

    """
    m = midpoints(record, stride)
    zero = np.zeros_like(m.v)
    rows = {
        'a11': (m.v_dot, zero, zero),
        'mbl': (m.c * m.p_dot - m.s * (m.p * m.p + m.w * m.w), m.c * m.v_dot, zero),
        'a22': (zero, m.p_dot, zero),
        'a33_0': (zero, zero, m.w_dot),
        'k': (zero, zero, -m.s * m.s * m.w_dot),
        'k23': (zero, m.w * m.w * m.s * m.c, zero),
        'k32_33': (zero, zero, -m.p * m.w * m.s * m.c),
        'c31': (zero, zero, m.w * m.s * m.v),
        'd11': (m.v, zero, zero),
        'd12': (m.p, m.v, zero),
        'd22': (zero, m.p, zero),
        'd33': (zero, zero, m.w),
        'inv_r': (-m.t_sum, zero, zero),
        'half_d_over_r': (zero, zero, -m.t_diff),
        'mblg': (zero, -m.s, zero),
        # The slope's terms: the ground is flat here (the record has no heading to the slope).
        'mblg_sin': (zero, zero, zero),
        'mg_sin': (zero, zero, zero),
        'cos_direction': (zero, zero, zero),
        'sin_direction': (zero, zero, zero),
        'one': (zero, m.t_sum, zero),
        'lag': (-m.lag_sum / params.wheel_radius, m.lag_sum,
                -m.lag_diff * params.wheel_distance / (2.0 * params.wheel_radius)),
        # d/d(offset) of the m_B l terms at theta = measured - offset, over m_B l.
        'offset': (m.s * m.p_dot + m.c * (m.p * m.p + m.w * m.w),
                   m.s * m.v_dot + params.gravity * m.c, -m.w * m.c * m.v),
    }
    dt = stride * float(np.mean(np.diff(record.t)))
    columns = np.array([rows[name] for name in FIELDS])
    return Regressor(_lowpass(columns, dt, cutoff), dt)


# ---- the robot's parameters as a vector ----------------------------------------------------

def parameter_value(params: RobotParams, name: str) -> float:
    """Return the value of an `ESTIMABLE` parameter (``robot.body_inertia[1]``: I2)."""
    field = name[len('robot.'):]
    if field.startswith('body_inertia['):
        return float(params.body_inertia[int(field[len('body_inertia['):-1])])
    return float(getattr(params, field))


class _Values(NamedTuple):
    """The fields of `RobotParams` that `coefficients` reads, without its validation."""

    wheel_distance: float
    pendulum_length: float
    wheel_radius: float
    body_mass: float
    wheel_mass: float
    wheel_inertia_axle: float
    wheel_inertia_vertical: float
    body_inertia: tuple
    axle_damping: float
    gravity: float

    @property
    def inertia_difference(self) -> float:
        i1, _, i3 = self.body_inertia
        return i3 - i1 - self.body_mass * self.pendulum_length * self.pendulum_length


def _values(prior: RobotParams, free: Sequence[str], x) -> _Values:
    values = {name: getattr(prior, name) for name in _Values._fields}
    inertia = list(prior.body_inertia)
    for name, value in zip(free, x):
        field = name[len('robot.'):]
        if field.startswith('body_inertia['):
            inertia[int(field[len('body_inertia['):-1])] = float(value)
        else:
            values[field] = float(value)
    values['body_inertia'] = tuple(inertia)
    return _Values(**values)


def _coefficient_vector(prior, free, x, variant) -> np.ndarray:
    """Return the co of `FIELDS` for ``x`` (the free parameters, then the `NUISANCES`)."""
    co = np.array(coefficients(_values(prior, free, x[:-2]), variant), dtype=float)
    return np.append(co, (1.0, x[-2], x[-1]))


def _coefficient_jacobian(prior, free, x, variant) -> np.ndarray:
    """Return d co / d x, shape (len(FIELDS), len(free)), by central differences."""
    jac = np.empty((len(FIELDS), len(x)))
    for j in range(len(x)):
        h = 1e-6 * max(abs(x[j]), 1e-6)
        up, down = np.array(x, dtype=float), np.array(x, dtype=float)
        up[j] += h
        down[j] -= h
        jac[:, j] = (_coefficient_vector(prior, free, up, variant)
                     - _coefficient_vector(prior, free, down, variant)) / (2.0 * h)
    return jac


def fitted_params(prior: RobotParams, free: Sequence[str], x) -> RobotParams:
    """Return ``prior`` with the free parameters set to ``x`` (validated: `ParameterError`)."""
    values = _values(prior, free, x)
    return prior.replace(**{name: getattr(values, name) for name in _Values._fields})


# ---- the fit ---------------------------------------------------------------------------------

class Estimate(NamedTuple):
    """One estimated value."""

    name: str
    """Its parameter name (``robot.body_mass``) or combination name (`BASE`)."""
    estimate: Optional[float]
    """The value (None where the data do not determine it)."""
    standard_error: Optional[float]
    """Its standard error (None where the data do not determine it)."""
    identifiable: bool
    """Whether the data determine it (`RELATIVE_ERROR_LIMIT`)."""
    prior: Optional[float] = None
    """The value it started from (the parameter file's)."""


class Fit(NamedTuple):
    """What `fit` found."""

    estimates: Tuple[Estimate, ...]
    """One per free parameter, in the order given, then the `NUISANCES`."""
    covariance: np.ndarray
    """Shape (F + 2, F + 2): the covariance of the free parameters, the `LAG` and the
    `OFFSET` times m_B l."""
    correlation: np.ndarray
    """Shape (F + 2, F + 2): their correlations (the `NUISANCES` last)."""
    residual_rms: Tuple[float, float, float]
    """RMS of the (filtered) equation errors of eqs. (25), (26), (27) (N, N m, N m)."""
    singular_values: Tuple[float, ...]
    """Of the regressor in the free parameters, scaled by their values, largest first."""
    params: Optional[RobotParams]
    """The prior with the estimates (None when a parameter is not determined)."""
    samples: int
    """Equation samples (midpoints) fitted."""
    relative_errors: Tuple[float, ...] = ()
    """Per free parameter (and the `NUISANCES`): its standard error over its value (inf where the
    data do not see it): why an estimate is not determined."""


def _parts(records) -> Tuple[Record, ...]:
    """Return one `Record` or a sequence of them as a tuple."""
    return (records,) if isinstance(records, Record) else tuple(records)


def _stacked(records, params: RobotParams, cutoff: float, stride: int) -> Regressor:
    """Return the regressors of several records side by side (each filtered on its own)."""
    parts = [regressor(part, params, cutoff, stride) for part in _parts(records)]
    return Regressor(np.concatenate([part.columns for part in parts], axis=-1),
                     float(np.mean([part.dt for part in parts])))


def _newey_west(scores: np.ndarray, lags: int) -> np.ndarray:
    """Return the long-run covariance of scores of shape (M, F) (Bartlett weights)."""
    meat = scores.T @ scores
    for lag in range(1, min(lags, len(scores) - 1) + 1):
        gamma = scores[lag:].T @ scores[:-lag]
        meat += (1.0 - lag / (lags + 1.0)) * (gamma + gamma.T)
    return meat


def _weights(reg: Regressor) -> np.ndarray:
    """Return per equation 1 / (scale of its torque term): the first pass's weights."""
    torque = np.abs(reg.columns[FIELDS.index('inv_r')]) + np.abs(
        reg.columns[FIELDS.index('one')]) + np.abs(reg.columns[FIELDS.index('half_d_over_r')])
    scale = np.sqrt(np.mean(torque * torque, axis=1))
    return 1.0 / np.where(scale > 0.0, scale, 1.0)


def _unknown(name: str) -> str:
    return (f'{name} cannot be estimated here; estimable: {", ".join(ESTIMABLE)} '
            '(the wheel radius, the track and g scale the measurements: measure them)')


def _solve(reg: Regressor, model, model_jacobian, x0, scale):
    """
    Minimise the weighted equation error over x (two passes: the weights of the residuals).

    Returns
    -------
    x : ndarray, shape (P,)
    jac : ndarray, shape (3, M, P)
        The weighted residuals' Jacobian.
    errors : ndarray, shape (3, M)
        The equation errors (unweighted).
    weights : ndarray, shape (3,)
        Per equation 1 / RMS of its error.
    reg : Regressor

    """
    from scipy.optimize import least_squares
    phi = reg.columns                                 # (F, 3, M)
    weights = _weights(reg)

    def residual(x, w):
        return (w[:, None] * np.tensordot(model(x), phi, axes=1)).ravel()

    def jacobian(x, w):
        return (w[:, None, None] * np.einsum('fem,fp->emp', phi, model_jacobian(x))
                ).reshape(-1, len(x))

    x = np.array(x0, dtype=float)
    for _ in range(2):
        x = least_squares(residual, x, jac=jacobian, x_scale=scale, method='lm',
                          args=(weights,)).x
        errors = np.tensordot(model(x), phi, axes=1)
        rms = np.sqrt(np.mean(errors * errors, axis=1))
        weights = 1.0 / np.where(rms > 0.0, rms, 1.0)
    return x, jacobian(x, weights).reshape(3, -1, len(x)), errors, weights, reg


def _estimate(record, prior, model, model_jacobian, x0, scale, cutoff):
    """
    Fit x, with its covariance: the noise's (Newey-West) and the discretisation's.

    Returns
    -------
    x : ndarray, shape (P,)
    covariance : ndarray, shape (P, P)
    singular : ndarray
        The singular values of the weighted Jacobian, each column scaled by ``scale``.
    null : list of ndarray
        The right singular vectors (in scaled x) of the null singular values.
    rms : ndarray, shape (3,)
        The equation errors' RMS.
    samples : int

    """
    x, jac, errors, weights, reg = _solve(_stacked(record, prior, cutoff, 1), model,
                                          model_jacobian, x0, scale)
    # The discretisation error: the fit of intervals of two samples differs from this one by
    # at least this one's error (first order or better in the interval: Richardson's estimate
    # without claiming the order), added to the noise's covariance.
    coarse = _solve(_stacked(record, prior, cutoff, 2), model, model_jacobian, x, scale)[0]
    systematic = coarse - x
    scores = np.einsum('emp,em->mp', jac, weights[:, None] * errors)   # (M, P)
    lags = int(math.ceil(2.0 / (cutoff * reg.dt)))                      # 2 filter periods
    inverse = np.linalg.pinv(np.einsum('emp,emq->pq', jac, jac))
    covariance = (inverse @ _newey_west(scores, lags) @ inverse
                  + np.outer(systematic, systematic))
    _, singular, vt = np.linalg.svd(jac.reshape(-1, len(x)) * scale, full_matrices=False)
    null = [row for row, value in zip(vt, singular) if value < NULL_LIMIT * singular[0]]
    rms = np.sqrt(np.mean(errors * errors, axis=1))
    return x, covariance, singular, null, rms, int(errors.shape[-1])


def fit(record: Record, prior: RobotParams, free: Sequence[str] = DEFAULT_FREE,
        variant: str = 'exact', cutoff: float = CUTOFF) -> Fit:
    """
    Estimate the free parameters of a robot from a record (equation-error least squares).

    Parameters
    ----------
    record : Record or sequence of Record
        The measured signals (at least `MIN_SECONDS` in all; several records, of several
        bags, are fitted together, each filtered on its own).
    prior : RobotParams
        The known values and the starting guesses of the free ones.
    free : sequence of str
        The parameters to estimate, by name (`ESTIMABLE`).
    variant : str
        The model fitted (`MODEL_VARIANTS`): an erroneous one shows its bias.
    cutoff : float
        Hz: the low-pass filter of the regressor (see `regressor`).

    Returns
    -------
    Fit
        ``params`` None where a free parameter is not determined (see its estimate).

    Raises
    ------
    IdentificationError
        A name that cannot be estimated, or a record too short.

    """
    for name in free:
        if name not in ESTIMABLE:
            raise IdentificationError(_unknown(name))
    if variant not in MODEL_VARIANTS:
        raise IdentificationError(f'model must be one of {", ".join(MODEL_VARIANTS)}')
    if len(set(free)) != len(free) or not free:
        raise IdentificationError('name each free parameter once (and at least one)')
    duration = sum(float(part.t[-1] - part.t[0]) for part in _parts(record)
                   if len(part.t) > 1)
    if duration < MIN_SECONDS:
        raise IdentificationError(
            f'the data to fit last {duration:.2f} s; at least {MIN_SECONDS:g} s are needed')
    x0 = np.array([parameter_value(prior, name) for name in free] + [0.0, 0.0])
    scale = np.append(np.abs(x0[:-2]), (1.0, prior.body_mass * prior.pendulum_length))
    x, covariance, singular, directions, rms, samples = _estimate(
        record, prior, lambda x: _coefficient_vector(prior, free, x, variant),
        lambda x: _coefficient_jacobian(prior, free, x, variant), x0, scale, cutoff)
    se = np.sqrt(np.maximum(np.diag(covariance), 0.0))
    null = np.zeros(len(x), dtype=bool)
    for row in directions:
        null |= np.abs(row) > 0.1
    estimates, determined = [], True
    for index, name in enumerate(free):
        ok = bool(not null[index] and np.isfinite(x[index]) and x[index] != 0.0
                  and se[index] < RELATIVE_ERROR_LIMIT * abs(x[index]))
        determined = determined and ok
        estimates.append(Estimate(name, float(x[index]) if ok else None,
                                  float(se[index]) if ok else None, bool(ok),
                                  parameter_value(prior, name)))
    values = _values(prior, free, x[:-2])
    estimates += _nuisances(x[-2:], se[-2:], null[-2:], values.body_mass
                            * values.pendulum_length)
    denominator = np.outer(se, se)
    correlation = np.divide(covariance, denominator, out=np.zeros_like(covariance),
                            where=denominator > 0.0)
    params = None
    if determined:
        params = fitted_params(prior, free, x[:-2])
    with np.errstate(divide='ignore', invalid='ignore'):
        relative = np.where(null | (x == 0.0), math.inf, se / np.abs(x))
    return Fit(tuple(estimates), covariance, correlation, tuple(float(v) for v in rms),
               tuple(float(v) for v in singular), params, samples,
               tuple(float(v) for v in relative))


def _nuisances(x, se, null, mbl) -> list:
    """Return the `Estimate` of the `LAG` and the `OFFSET` (its column's coefficient over mbl)."""
    out = []
    for name, value, error, blind, unit in zip(NUISANCES, x, se, null, (1.0, mbl)):
        value, error = float(value) / unit, float(error) / abs(unit)
        ok = bool(not blind and math.isfinite(error) and error < RELATIVE_ERROR_LIMIT)
        out.append(Estimate(name, value if ok else None, error if ok else None, ok, 0.0))
    return out


class Combination(NamedTuple):
    """The base parameters of the exact model as the data determine them."""

    estimates: Tuple[Estimate, ...]
    """One per `BASE` combination, then the `NUISANCES`."""
    singular_values: Tuple[float, ...]
    """Of the regressor in the base parameters (each column scaled by the prior's value)."""
    null_directions: Tuple[Tuple[Tuple[str, float], ...], ...]
    """Each direction of the base parameters the data do not see: ``((name, weight), ...)``."""


def _base_map(params: RobotParams) -> np.ndarray:
    """
    Return d co / d beta, shape (len(FIELDS), 8): the exact model's co, linear in beta.

    beta: the `BASE` combinations, then the `LAG` and m_B l times the `OFFSET`.
    """
    r, d, g = params.wheel_radius, params.wheel_distance, params.gravity
    rows = {'a11': {'a11': 1.0}, 'mbl': {'mbl': 1.0}, 'a22': {'a22': 1.0},
            'a33_0': {'a33': 1.0}, 'k': {'k': 1.0}, 'k23': {'k': 1.0}, 'k32_33': {'k': 2.0},
            'c31': {'mbl': 1.0}, 'd11': {'c_alpha': 2.0 / (r * r)},
            'd12': {'c_alpha': -2.0 / r}, 'd22': {'c_alpha': 2.0},
            'd33': {'c_alpha': d * d / (2.0 * r * r)}, 'mblg': {'mbl': g},
            'lag': {LAG: 1.0}, 'offset': {OFFSET: 1.0}}
    names = [name for name, _, _ in BASE] + list(NUISANCES)
    out = np.zeros((len(FIELDS), len(names)))
    for field, entries in rows.items():
        for base, value in entries.items():
            out[FIELDS.index(field), names.index(base)] = value
    return out


def base_values(params: RobotParams) -> np.ndarray:
    """Return the `BASE` combinations of a robot, shape (6,)."""
    i1, i2, i3 = params.body_inertia
    r, d = params.wheel_radius, params.wheel_distance
    m_b, m_w, j = params.body_mass, params.wheel_mass, params.wheel_inertia_axle
    mbl = m_b * params.pendulum_length
    return np.array([m_b + 2.0 * m_w + 2.0 * j / (r * r), mbl,
                     i2 + mbl * params.pendulum_length, params.axle_damping,
                     i3 + 2.0 * params.wheel_inertia_vertical + (m_w + j / (r * r)) * d * d / 2,
                     params.inertia_difference])


def combinations(record: Record, prior: RobotParams, cutoff: float = CUTOFF) -> Combination:
    """
    Fit the exact model's base parameters (`BASE`); say which of them the data determine.

    Linear least squares, the same equation error as `fit`, weighted the same way; ``r``,
    ``d`` and ``g`` of ``prior`` are used, nothing else of it but the scale of the columns.
    """
    known = np.zeros(len(FIELDS))
    known[FIELDS.index('inv_r')] = 1.0 / prior.wheel_radius
    known[FIELDS.index('half_d_over_r')] = prior.wheel_distance / (2.0 * prior.wheel_radius)
    known[FIELDS.index('one')] = 1.0
    base_map = _base_map(prior)
    prior_values = np.append(base_values(prior), (0.0, 0.0))
    scale = np.append(np.abs(prior_values[:-2]), (1.0, prior_values[1]))
    beta, covariance, singular, null, _, _ = _estimate(
        record, prior, lambda beta: known + base_map @ beta, lambda beta: base_map,
        prior_values, scale, cutoff)
    se = np.sqrt(np.maximum(np.diag(covariance), 0.0))
    names = [name for name, _, _ in BASE] + list(NUISANCES)
    blind = np.zeros(len(names), dtype=bool)
    directions = []
    for row in null:
        blind |= np.abs(row) > 0.1
        directions.append(tuple((names[i], float(row[i])) for i in range(len(names))
                                if abs(row[i]) > 0.1))
    limit = RELATIVE_ERROR_LIMIT * np.abs(beta[:-2])
    estimates = []
    for index, (name, _, _) in enumerate(BASE):
        ok = bool(not blind[index] and se[index] < limit[index])
        estimates.append(Estimate(name, float(beta[index]) if ok else None,
                                  float(se[index]) if ok else None, ok,
                                  float(prior_values[index])))
    estimates += _nuisances(beta[-2:], se[-2:], blind[-2:], beta[1])
    return Combination(tuple(estimates), tuple(float(v) for v in singular), tuple(directions))


# ---- validation on held-out data -------------------------------------------------------------

def predict_pitch(params: RobotParams, record: Record, horizon: float, every: float,
                  variant: str = 'exact', step: float = 0.001):
    """
    Predict the pitch over a horizon from measured states, with the measured torques.

    Parameters
    ----------
    params : RobotParams
        The model's robot.
    record : Record
        Held-out data.
    horizon : float
        s: the length of each prediction.
    every : float
        s: a prediction starts at a sample every this.
    variant : str
        The model (`MODEL_VARIANTS`).
    step : float
        s: the longest integration step (each sample interval is cut into equal steps).

    Returns
    -------
    starts : ndarray of int, shape (S,)
        The sample index where each prediction starts.
    predicted : ndarray, shape (S, H + 1)
        The predicted pitch (rad) at the samples ``starts[i] + 0 .. H``.

    """
    dt = float(np.mean(np.diff(record.t)))
    span = max(1, int(round(horizon / dt)))
    stride = max(1, int(round(every / dt)))
    starts = np.arange(0, len(record.t) - span, stride)
    if not len(starts):
        raise IdentificationError(
            f'the held-out data ({len(record.t)} samples) are shorter than the horizon')
    co = coefficients(params, variant)
    tilted = is_tilted(co)
    zeros = np.zeros(len(starts))
    state = (zeros, zeros, zeros, record.pitch[starts], zeros, record.velocity[starts],
             record.pitch_rate[starts], record.yaw_rate[starts])
    predicted = [state[3]]
    for k in range(span):
        index = starts + k
        interval = record.t[index + 1] - record.t[index]
        substeps = max(1, int(math.ceil(float(np.max(interval)) / step)))
        h = interval / substeps
        t_left, t_right = record.torque_left[index + 1], record.torque_right[index + 1]
        for _ in range(substeps):
            state = rk4_step(co, state, t_left, t_right, h, np.sin, np.cos, tilted)
        predicted.append(state[3])
    return starts, np.array(predicted).T


# ---- the excitation ---------------------------------------------------------------------------

def excitation_steps(duration: float = 60.0, max_speed: float = 1.0,
                     max_yaw_rate: float = 1.5, step: float = 0.1):
    """
    Return a drive script that excites every parameter: speed chirps and yaw steps.

    Parameters
    ----------
    duration : float
        s: the whole script (a settle and a stop of 2 s each included).
    max_speed : float
        m/s: the chirp's amplitude (keep it within the controller's ``max_speed``).
    max_yaw_rate : float
        rad/s: the yaw steps' size (within ``max_yaw_rate``).
    step : float
        s: each command's duration (the chirp is sampled at this).

    Returns
    -------
    list of dict
        ``{label, duration, linear, angular}`` per step, as `twbmr_ros.core.drive_script` reads.

    Notes
    -----
    The speed follows a linear chirp from 0.1 Hz to 1 Hz (the controller's acceleration and
    jerk limits shape it further, so it stays safe for a real robot); the yaw rate steps
    between +max_yaw_rate, 0 and -max_yaw_rate every 2.5 s, turning while the robot drives
    and pitches (the coupling terms of eqs. (26) and (27) need both at once).

    """
    for name, value in (('duration', duration), ('max_speed', max_speed),
                        ('max_yaw_rate', max_yaw_rate), ('step', step)):
        if not (math.isfinite(value) and value > 0.0):
            raise ValueError(f'{name} must be a positive number, got {value}')
    if duration < 4.0 + 10 * step:
        raise ValueError(f'duration must be at least {4.0 + 10 * step:g} s, got {duration}')
    steps = [{'label': 'settle', 'duration': 2.0, 'linear': 0.0, 'angular': 0.0}]
    length = duration - 4.0
    count = int(length / step)
    f0, f1 = 0.1, 1.0
    yaw_pattern = (1.0, 0.0, -1.0, 0.0)
    for n in range(count):
        t = (n + 0.5) * step
        phase = 2.0 * math.pi * (f0 * t + 0.5 * (f1 - f0) * t * t / length)
        yaw = yaw_pattern[int(t / 2.5) % len(yaw_pattern)] * max_yaw_rate
        steps.append({'label': 'chirp', 'duration': step,
                      'linear': round(max_speed * math.sin(phase), 4),
                      'angular': round(yaw, 4)})
    steps.append({'label': 'stop', 'duration': 2.0, 'linear': 0.0, 'angular': 0.0})
    return steps


class Identified(NamedTuple):
    """What `identify` found."""

    fit: Fit
    """The fit of the parameters the data determine."""
    dropped: Tuple[Estimate, ...]
    """The default free parameters the data do not determine (kept at the prior's value)."""


def identify(record: Record, prior: RobotParams, free: Optional[Sequence[str]] = None,
             variant: str = 'exact', cutoff: float = CUTOFF) -> Identified:
    """
    Fit the free parameters; by default every one of `DEFAULT_FREE` that the data determine.

    Parameters
    ----------
    record, prior, variant, cutoff
        As `fit`.
    free : sequence of str, optional
        The parameters to estimate.  Each must be determined by the data; None: start from
        `DEFAULT_FREE` and leave out, one at a time, the one of the largest relative
        standard error until the rest are all determined.

    Returns
    -------
    Identified
        ``fit.params`` the prior with the estimates.

    Raises
    ------
    IdentificationError
        A parameter named in ``free`` that the data do not determine (the text names it and
        its relative standard error), none of the default ones determined, or as `fit`.

    """
    names = list(DEFAULT_FREE if free is None else free)
    dropped = []
    while True:
        result = fit(record, prior, names, variant, cutoff)
        blind = [(estimate, result.relative_errors[index])
                 for index, estimate in enumerate(result.estimates[:len(names)])
                 if not estimate.identifiable]
        if not blind:
            return Identified(result, tuple(dropped))
        if free is not None:
            raise IdentificationError('the data do not determine ' + '; '.join(
                f'{estimate.name} ({_blind_reason(error)})' for estimate, error in blind)
                + ': drive the excitation script (identify --excitation), record longer, '
                'or leave it out of --free')
        worst = max(blind, key=lambda item: item[1])[0]
        dropped.append(Estimate(worst.name, None, None, False, worst.prior))
        names.remove(worst.name)
        if not names:
            raise IdentificationError(
                'the data determine none of the parameters ' + ', '.join(DEFAULT_FREE)
                + ': drive the excitation script (identify --excitation) and record again')


def _blind_reason(error: float) -> str:
    if not math.isfinite(error):
        return 'no excitation: the data do not see it'
    return (f'standard error {100.0 * error:.3g} % of its value, more than '
            f'{100.0 * RELATIVE_ERROR_LIMIT:g} %')
