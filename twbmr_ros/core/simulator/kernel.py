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
The batch engine's backends: numpy (the reference) or a compiled kernel (numba).

``backend`` is one of `BACKENDS`: ``'numpy'`` runs the batch of N robots on numpy arrays
(`twbmr_ros.core.xp.ARRAY`), ``'numba'`` runs the integration and the fall of each physics
step in a compiled kernel, parallel over the robots (`twbmr_ros.core.simulator.kernel_numba`), and
``'auto'`` takes numba where it is installed, else numpy.  numba is an optional extra: this
module imports it only when the kernel is asked for, and the nodes never do.

The kernel is the model's own code compiled: `twbmr_ros.core.physics.model.rk4_step` and
`second_derivatives` are jitted as they are written (the same operations in the same
order, no ``fastmath``, IEEE division), robot by robot, so its results equal the numpy
path's bit for bit wherever numpy's float64 ``sin``/``cos`` are the C library's (numpy's
own SIMD ``sin``/``cos`` for float64 are used only on AVX-512 CPUs; `sin_cos_agree` checks a
machine).  The supervisor and the control law stay numpy in both backends: they run at the
controller's rate, once per five physics steps, and compiled robot by robot the law was no
faster than numpy's whole-array operations (its divisions and square roots run four to a
SIMD instruction in numpy, one at a time in scalar code).

Compiled code is cached on disk between runs (`BuildInfo.cache_dir`), keyed by the kernel's
sources, so a change to the model recompiles it; `build` reports how long the first use
took.
"""

import functools
import importlib.util
import math
import os
import time
from typing import NamedTuple

import numpy as np

from ..physics.model import is_tilted, rk4_step
from ..xp import ARRAY, ArrayMath

BACKENDS = ('auto', 'numpy', 'numba')
"""The values of ``backend``."""


class BackendError(ValueError):
    """An unknown backend, or ``numba`` where numba is not installed; the message says which."""


@functools.lru_cache(maxsize=None)
def numba_problem() -> str:
    """
    Return why the compiled kernel cannot be used here, or '' where it can.

    Without numba nothing is imported; with it, numba and `twbmr_ros.core.simulator.kernel_numba`
    are (a numba that does not work with this numpy, say, is a problem).
    """
    if importlib.util.find_spec('numba') is None:
        return 'numba is not installed (pip install numba, or the python3-numba package)'
    try:
        from . import kernel_numba  # noqa: F401
    except Exception as error:                  # whatever a broken installation raises
        return f'numba does not work here: {type(error).__name__}: {error}'
    return ''


def numba_available() -> bool:
    """Return whether the compiled kernel can be used (see `numba_problem`)."""
    return not numba_problem()


def resolve_backend(backend: str = 'auto') -> str:
    """
    Return the backend that ``backend`` selects: ``'numpy'`` or ``'numba'``.

    Raises
    ------
    BackendError
        For a name not in `BACKENDS`, or ``'numba'`` without numba installed.

    """
    if backend not in BACKENDS:
        raise BackendError(f'backend must be one of {", ".join(BACKENDS)}; got {backend!r}')
    if backend == 'numpy' or (backend == 'auto' and not numba_available()):
        return 'numpy'
    if not numba_available():
        raise BackendError(f'backend numba: {numba_problem() or "numba is not installed"}; '
                           'use backend auto or numpy')
    return 'numba'


class BuildInfo(NamedTuple):
    """How the compiled kernel was obtained in this process."""

    seconds: float
    """Wall time of the first use (s): compile, or load from the cache, and numba's import
    where it was not imported before (`numba_available` imports it)."""
    compiled: int
    """Kernels compiled in this process (0: all loaded from the cache)."""
    loaded: int
    """Kernels loaded from the on-disk cache."""
    cache_dir: str
    """Where the compiled code is cached."""
    threads: int
    """Threads the kernel runs the robots on (numba's ``get_num_threads``)."""
    threading_layer: str
    """numba's threading layer (``omp``, ``tbb`` or ``workqueue``)."""
    version: str
    """numba's version."""


def build() -> BuildInfo:
    """Compile (or load) the kernel once per process and return how that went."""
    began = time.perf_counter()
    from . import kernel_numba
    return BuildInfo(**kernel_numba.build(began))


class CompiledArrayMath(ArrayMath):
    """The `ARRAY` namespace with the compiled physics kernel (see the module docstring)."""

    def __init__(self):
        build()

    @staticmethod
    def physics_kernel(co, states, fallen, t_left, t_right, dt: float, tilted: bool):
        """
        Integrate N robots and let them fall as `physics_step` does, compiled.

        Parameters
        ----------
        co : Coefficients
            Stacked model constants, fields of shape (N,).
        states : ndarray, shape (8, N)
            The states before the step (SI units).
        fallen : ndarray of bool, shape (N,)
            The robots on the ground before the step.
        t_left, t_right : float or ndarray, shape (N,)
            Total wheel torques over the step (N m).
        dt : float
            Step (s).
        tilted : bool
            Whether the slope's terms are added (`is_tilted` of ``co``; False only where they
            are zero).

        Returns
        -------
        states : ndarray, shape (8, N)
        fallen : ndarray of bool, shape (N,)

        """
        from . import kernel_numba
        n = states.shape[1]
        return kernel_numba.physics(co, np.ascontiguousarray(states, dtype=float),
                                    np.ascontiguousarray(fallen, dtype=bool),
                                    torque_row(t_left, n), torque_row(t_right, n), float(dt),
                                    bool(tilted))


_COMPILED = []


def array_math(backend: str = 'auto') -> ArrayMath:
    """
    Return the `xp` namespace of N robots for ``backend`` (`ARRAY` for numpy).

    Raises
    ------
    BackendError
        See `resolve_backend`.

    """
    if resolve_backend(backend) == 'numpy':
        return ARRAY
    if not _COMPILED:
        _COMPILED.append(CompiledArrayMath())
    return _COMPILED[0]


def usable_cores() -> int:
    """Return the number of cores this process may run on."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:
        return max(1, os.cpu_count() or 1)


def set_threads(threads: int) -> int:
    """
    Run the compiled kernel on ``threads`` threads (at most numba's ``NUMBA_NUM_THREADS``).

    Returns
    -------
    int
        The number of threads before.

    """
    build()
    from . import kernel_numba
    return kernel_numba.set_threads(threads)


def integrate(co, states, t_left, t_right, dt: float, backend: str = 'auto') -> np.ndarray:
    """
    One RK4 step of N robots, torques held: `rk4_step` on arrays, or the compiled kernel.

    The slope's terms are added where some robot's ground is inclined (`is_tilted`).

    Parameters
    ----------
    co : Coefficients
        Stacked model constants, fields of shape (N,)
        (`twbmr_ros.core.simulator.batch.batch_coefficients`).
    states : ndarray, shape (8, N)
        Rows ``x_c, y_c, x, pitch, yaw, velocity, pitch_rate, yaw_rate`` (SI units).
    t_left, t_right : ndarray, shape (N,)
        Wheel torques (N m).
    dt : float
        Step (s).
    backend : str
        One of `BACKENDS`.

    Returns
    -------
    ndarray, shape (8, N)
        The states after the step (a new array).

    """
    tilted = is_tilted(co, ARRAY)
    if resolve_backend(backend) == 'numpy':
        return np.array(rk4_step(co, states, t_left, t_right, dt, np.sin, np.cos, tilted))
    build()
    from . import kernel_numba
    n = states.shape[1]
    return kernel_numba.integrate(co, np.ascontiguousarray(states, dtype=float),
                                  torque_row(t_left, n), torque_row(t_right, n), float(dt),
                                  tilted)


def torque_row(value, n: int) -> np.ndarray:
    """Return a torque (N m; a number, or one per robot) as a contiguous float array (N,)."""
    if np.ndim(value) == 0:
        return np.full(n, float(value))
    return np.ascontiguousarray(value, dtype=float)


def sin_cos_agree(samples: int = 4096, seed: int = 0) -> bool:
    """
    Return whether numpy's float64 sin and cos equal the C library's on this machine.

    Where they do the compiled kernel, which calls the C library, equals the numpy path bit
    for bit.  Checked on pitches and yaws of every size the loops meet (|x| up to 1e4 rad).
    """
    rng = np.random.default_rng(seed)
    x = rng.uniform(-1.0, 1.0, samples) * np.logspace(-3, 4, samples)
    return (all(float(a) == math.sin(v) for a, v in zip(np.sin(x), x.tolist()))
            and all(float(a) == math.cos(v) for a, v in zip(np.cos(x), x.tolist())))
