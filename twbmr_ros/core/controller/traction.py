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
Traction control (``traction_control``): the wheel torque limit while the wheels slip.

The estimator says when a wheel slips (`twbmr_ros.core.controller.estimation.estimate` with a
``slip_speed``: the encoders against the IMU) and stops trusting the encoders meanwhile.
What the ground gave at that instant is what the wheel's torque was: a wheel slips when its
torque asks for more friction than the ground holds, and the kinetic friction is at most the
static one.  So at the onset the torque limit of both wheels drops to `ONSET_SHARE` of the
largest torque of the sample before; while a wheel's slip speed grows (it spins away) the
limit falls by `SPIN_BACKOFF` per sample, down to `LEAST_SHARE` of ``max_wheel_torque``
(the pendulum still needs some torque to balance); once both wheels grip it rises back to
``max_wheel_torque`` at `RECOVERY_RATE` (a share of it per second).  Pure functions, one
robot or N (``xp``).
"""

from typing import NamedTuple

from ..xp import SCALAR

__all__ = ['LEAST_SHARE', 'ONSET_SHARE', 'RECOVERY_RATE', 'SPIN_BACKOFF', 'torque_limit',
           'TractionState']

ONSET_SHARE = 0.9
"""The limit at a slip's onset, as a share of the largest torque of the sample before."""
SPIN_BACKOFF = 0.02
"""The limit's fall per sample while a wheel's slip speed grows (a share of the limit)."""
LEAST_SHARE = 0.25
"""The lowest limit, as a share of ``max_wheel_torque`` (5 N m of the default 20 N m: about
what the demo drive asks of a wheel as it accelerates, so the pendulum keeps the torque it
needs to balance)."""
RECOVERY_RATE = 2.0
"""The limit's rise once both wheels grip, as a share of ``max_wheel_torque`` per second."""


class TractionState(NamedTuple):
    """What traction control carries from one sample to the next (one robot, or arrays)."""

    limit: float = float('inf')
    """The wheel torque limit (N m); at ``max_wheel_torque`` or above: none of its own."""
    slipping: bool = False
    """The estimator found a wheel slipping at the last sample."""
    worst_slip: float = 0.0
    """The larger wheel slip speed of the last sample (m/s)."""
    slips: int = 0
    """Slips detected since the start (onsets)."""
    slip_samples: int = 0
    """Samples with a wheel slipping since the start."""


def torque_limit(state: TractionState, slipping, wheel_slip, last_torques,
                 max_wheel_torque: float, dt: float, xp=SCALAR) -> TractionState:
    """
    Return the traction state after one sample of the estimator.

    Parameters
    ----------
    state : TractionState
        From the previous sample (or ``TractionState()``).
    slipping : bool or ndarray
        `twbmr_ros.core.controller.estimation.EstimatorState.slipping` of this sample.
    wheel_slip : tuple of 2
        `twbmr_ros.core.controller.estimation.EstimatorState.wheel_slip` (m/s).
    last_torques : tuple of 2
        The torques answered at the sample before (N m).
    max_wheel_torque : float
        The law's own limit (N m).
    dt : float
        Time since the previous sample (s).
    xp : ScalarMath or ArrayMath
        See `twbmr_ros.core.xp`.

    Returns
    -------
    TractionState
        ``limit`` is the torque limit for this sample's law (N m).

    """
    left, right = xp.absolute(wheel_slip[0]), xp.absolute(wheel_slip[1])
    worst = xp.where(left > right, left, right)
    before = xp.where(xp.absolute(last_torques[0]) > xp.absolute(last_torques[1]),
                      xp.absolute(last_torques[0]), xp.absolute(last_torques[1]))
    least = LEAST_SHARE * max_wheel_torque
    held = xp.where(state.limit < max_wheel_torque, state.limit, max_wheel_torque)
    onset = slipping & xp.not_(state.slipping)
    spinning = xp.where(worst > state.worst_slip, held * (1.0 - SPIN_BACKOFF), held)
    during = xp.where(onset, ONSET_SHARE * xp.where(before < held, before, held), spinning)
    during = xp.where(during > least, during, least)
    rising = held + RECOVERY_RATE * max_wheel_torque * dt
    limit = xp.where(slipping, during, xp.where(rising < max_wheel_torque, rising,
                                                float('inf')))
    return TractionState(limit, slipping, worst, state.slips + xp.where(onset, 1, 0),
                         state.slip_samples + xp.where(slipping, 1, 0))
