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
Control laws as objects: one law from training (twbmr_ros.gym) to sweep and the ROS node.

A `Law` is any object with

* ``period`` (s): the sample period it is written for (the controller's ``sample_period``);
* ``reset()``: forget its memory (called at start, after a fall, a reset, stale sensors, an
  enable);
* ``law(observation) -> (T_L, T_R)``: the wheel torques (N m) answering one sample.

The observation is what the controller receives at a sample, as one vector of `OBSERVATION`
(the measurement the controller node decodes from imu and odom, and the command in force).
The supervisor stays around a law everywhere it runs: the fall latch, enable, stale sensors
and the torque limit (`twbmr_ros.core.controller.supervisor.supervise`).

`LqrLaw` is the built-in LQR (`twbmr_ros.core.controller.law.law`) behind this protocol: for one
robot it computes, bit for bit, what the supervisor's built-in path computes in lockstep (a
test runs both).  It also takes arrays of N observations (``batched``); `vectorised` turns any
law into a policy of N robots (N copies where a law takes one observation only).

`load_law` resolves ``package.module:attribute`` (the controller node's ``law`` parameter and
``sweep --law``): the attribute is a `Law`, or a factory called with the controller's
`ControllerNodeConfig` that returns one (`lqr` is such a factory).  Nothing here imports
gymnasium.
"""

import copy
import importlib
import math
from typing import Optional, Protocol, runtime_checkable

import numpy as np

from .law import ControllerState, law
from .lqr import design_lqr
from ..xp import ARRAY, SCALAR

OBSERVATION = (('pitch', 'rad'), ('velocity', 'm/s'), ('pitch_rate', 'rad/s'),
               ('yaw_rate', 'rad/s'), ('v_command', 'm/s'), ('w_command', 'rad/s'))
"""The elements of an observation, in order, with their units: body pitch theta (positive
leaning forward) from the imu's orientation, forward speed v and yaw rate psi' from odom,
pitch rate theta' from the imu's body rates, and the command ``(v, psi')`` in force (after the
supervisor's cmd_vel timeout)."""

OBSERVATION_NAMES = tuple(name for name, _ in OBSERVATION)
"""The names of `OBSERVATION`."""


@runtime_checkable
class Law(Protocol):
    """A control law: ``period`` (s), ``reset()``, and a call from observation to torques."""

    period: float

    def reset(self) -> None:
        """Forget the memory: the next call is the first of a new run."""

    def __call__(self, observation):
        """Return ``(T_L, T_R)`` (N m) answering ``observation`` (`OBSERVATION`, shape (6,))."""


class LawError(ValueError):
    """A law that cannot be loaded or does not keep the protocol; the message says why."""


class LqrLaw:
    """
    The built-in LQR law (`twbmr_ros.core.controller.law.law`) as a `Law`.

    Parameters
    ----------
    gains : Gains or BatchGains
        The designed LQR (`twbmr_ros.core.controller.lqr.design_lqr`).
    config : ControllerConfig
        The settings the gains were designed with (period, limits).

    Notes
    -----
    Each call is one sample ``period`` after the previous one (the first after a reset uses
    ``period`` too, as the supervisor does).  Called with one observation (shape (6,)) it
    computes on Python floats (`SCALAR`); with N (shape (N, 6)) on arrays (`ARRAY`).

    """

    batched = True
    """Takes arrays of shape (N, 6) too (`vectorised` uses it as it is)."""

    def __init__(self, gains, config):
        self.gains, self.config = gains, config
        self.period = config.sample_period
        self._memory = None

    def reset(self, mask=None) -> None:
        """Forget the memory (of the robots where ``mask``, shape (N,), is true; default all)."""
        if mask is None or self._memory is None or not isinstance(self._memory.v_ref,
                                                                  np.ndarray):
            self._memory = None
            return
        fresh = _fresh_arrays(len(mask))
        self._memory = ControllerState(*(np.where(mask, a, b)
                                         for a, b in zip(fresh, self._memory)))

    def __call__(self, observation):
        """Return ``(T_L, T_R)`` (N m): a tuple of floats, or an array (N, 2) for N rows."""
        values = np.asarray(observation, dtype=float)
        if values.ndim == 1:
            memory = ControllerState() if self._memory is None else self._memory
            measurement = tuple(float(v) for v in values[:4])
            self._memory, torques, _ = law(self.gains, self.config, memory, measurement,
                                           (float(values[4]), float(values[5])), self.period,
                                           SCALAR)
            return torques
        columns = values.T
        memory = self._memory
        if memory is None or np.shape(memory.v_ref) != (values.shape[0],):
            memory = _fresh_arrays(values.shape[0])
        self._memory, torques, _ = law(self.gains, self.config, memory, tuple(columns[:4]),
                                       (columns[4], columns[5]), self.period, ARRAY)
        return np.stack(torques, axis=-1)


def _fresh_arrays(n: int) -> ControllerState:
    zero = np.zeros(n)
    return ControllerState(zero, zero, zero, zero, np.zeros(n, dtype=bool), zero, zero, zero)


def lqr(config) -> LqrLaw:
    """Return the built-in LQR of a `ControllerNodeConfig` (a factory for `load_law`)."""
    return LqrLaw(design_lqr(config.robot, config.control), config.control)


class VectorLaw:
    """
    A law for N robots: ``policy(observations (N, 6)) -> actions (N, 2)``, ``reset(mask)``.

    Made by `vectorised`.
    """

    def __init__(self, law_, num: int):
        self.num = int(num)
        self.period = float(law_.period)
        self.batched = bool(getattr(law_, 'batched', False))
        self.laws = (law_,) if self.batched else tuple(
            copy.deepcopy(law_) for _ in range(self.num))
        for each in self.laws:
            each.reset()

    def reset(self, mask=None) -> None:
        """Forget the memory of the robots where ``mask`` (shape (N,)) is true (None: all)."""
        if self.batched:
            self.laws[0].reset(None if mask is None else np.asarray(mask, dtype=bool))
            return
        for i, each in enumerate(self.laws):
            if mask is None or mask[i]:
                each.reset()

    def __call__(self, observations) -> np.ndarray:
        """Return the torques (N m), shape (N, 2), for observations of shape (N, 6)."""
        observations = np.asarray(observations, dtype=float)
        if self.batched:
            return _torques(self.laws[0](observations), (self.num, 2))
        return np.array([_torques(each(row), (2,)) for each, row in zip(self.laws, observations)])


def _torques(answer, shape) -> np.ndarray:
    """Return a law's answer as torques of ``shape``; else a LawError saying what it was."""
    try:
        values = np.asarray(answer, dtype=float)
    except (TypeError, ValueError):
        raise LawError(f'returned {answer!r}: not numbers (T_L, T_R)') from None
    if values.shape != shape:
        raise LawError(f'returned shape {values.shape}, not {shape} (T_L, T_R)')
    return values


def vectorised(law_, num: int) -> VectorLaw:
    """
    Return ``law_`` as a policy of ``num`` robots (observations (N, 6) -> torques (N, 2)).

    A law with ``batched`` true is called on the arrays as it is (its ``reset`` takes a mask);
    any other is copied once per robot (``copy.deepcopy``) and called row by row.
    """
    check_law(law_, 'the law')
    return VectorLaw(law_, num)


def check_law(candidate, name: str, period: Optional[float] = None):
    """
    Return ``candidate`` if it keeps the `Law` protocol (and has ``period``); else raise.

    Raises
    ------
    LawError
        Naming ``name`` and what is missing.

    """
    missing = [attribute for attribute in ('reset', 'period')
               if not hasattr(candidate, attribute)]
    if isinstance(candidate, type) or not callable(candidate) or missing:
        raise LawError(f'{name} is not a control law: it needs reset(), period (s) and a call '
                       f'from an observation to (T_L, T_R); {type(candidate).__name__} '
                       f'lacks {", ".join(missing) or "a call"}')
    try:
        own = float(candidate.period)
    except (TypeError, ValueError):
        raise LawError(f'{name}: period must be a number of seconds, got '
                       f'{candidate.period!r}') from None
    if not (math.isfinite(own) and own > 0.0):
        raise LawError(f'{name}: period must be > 0 s, got {own}')
    if period is not None and abs(own - period) > 1e-12 * period:
        raise LawError(f'{name} is written for a sample period of {own} s, the controller '
                       f'samples every {period} s (sample_period)')
    return candidate


def load_law(spec: str, config=None, parameter: str = 'law'):
    """
    Return the law named by ``spec``, ``package.module:attribute``.

    Parameters
    ----------
    spec : str
        The module (importable, e.g. from PYTHONPATH) and the attribute in it: a `Law`, or
        a factory ``attribute(config)`` returning one.
    config : ControllerNodeConfig, optional
        Given to a factory; its ``control.sample_period`` must be the law's period.
    parameter : str
        What to name in the errors (the node's parameter, or a command-line option).

    Raises
    ------
    LawError
        If ``spec`` is malformed, the module cannot be imported, the attribute is not there,
        or it is not a law (or a factory of one) for this sample period.

    """
    module_name, _, attribute = str(spec).partition(':')
    if not module_name or not attribute or not all(
            part.isidentifier() for part in module_name.split('.') + attribute.split('.')):
        raise LawError(f'{parameter} must be package.module:attribute (a control law), got '
                       f'{spec!r}')
    try:
        module = importlib.import_module(module_name)
    except Exception as err:     # noqa: B902 - any error of foreign code is a refusal
        raise LawError(f'{parameter} {spec!r}: cannot import {module_name}: '
                       f'{type(err).__name__}: {err}') from None
    target = module
    for part in attribute.split('.'):
        if not hasattr(target, part):
            raise LawError(f'{parameter} {spec!r}: {module_name} has no attribute {attribute}')
        target = getattr(target, part)
    name = f'{parameter} {spec!r}'
    if isinstance(target, type) or not (hasattr(target, 'reset') and hasattr(target, 'period')):
        if not callable(target):
            raise LawError(f'{name} is neither a control law nor a factory of one')
        try:
            target = target(config)
        except Exception as err:     # noqa: B902 - any error of foreign code is a refusal
            raise LawError(f'{name}: the factory failed: {type(err).__name__}: {err}') from None
    period = None if config is None else config.control.sample_period
    return check_law(target, name, period)
