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
The compiled batch kernel (numba), parallel over robots; import it through `kernel`.

`second_derivatives` and `rk4_step` are the model's functions
(`twbmr_ros.core.physics.model`) jitted as written, with IEEE semantics (``error_model
'numpy'``: a division by zero gives inf or NaN as in numpy, no exception) and without
``fastmath``, so every robot performs the operations of the numpy path in the same order.
`integrate` and `physics` loop over the robots with ``prange`` (`physics` on the calling
thread alone below `PARALLEL_ROBOTS` robots).

The compiled code is cached (``cache=True``) in `cache_dir`: ``$NUMBA_CACHE_DIR/twbmr_ros``
if set, else ``$XDG_CACHE_HOME/twbmr_ros/numba`` (``~/.cache/...``), else a folder in the
temporary directory, whichever is writable first.  The cache is keyed by a hash of the
sources of the model and of this module, so changing either recompiles.
"""

import ast
import hashlib
import inspect
import math
import os
import tempfile
import textwrap
import threading
import time

# numba's OpenMP threads sleep between two parallel loops instead of spinning (unless the
# user chose otherwise): between two physics steps the closed loop runs numpy on one thread,
# and a spinning thread took the second core from it and from the machine's other work
# (closed loop, 10,000 robots, 2 cores of a loaded machine: 5.2-5.5 M robot-steps/s, against
# 1.2-6.0 M spinning).  Set before numba loads its OpenMP library.
os.environ.setdefault('OMP_WAIT_POLICY', 'PASSIVE')

import numba  # noqa: E402, I100 (after OMP_WAIT_POLICY)
from numba.core import caching  # noqa: E402
import numpy as np  # noqa: E402

from ..physics import model  # noqa: E402
from ..physics.model import Coefficients  # noqa: E402

HALF_PI = 0.5 * math.pi
OPTIONS = {'cache': True, 'error_model': 'numpy', 'nogil': True}
"""numba options of every kernel: cached, IEEE division, no fastmath."""


def _sources_stamp() -> str:
    digest = hashlib.sha256()
    for path in (model.__file__, __file__):
        with open(path, 'rb') as source:
            digest.update(source.read())
    return digest.hexdigest()


def _writable(folder: str) -> bool:
    try:
        os.makedirs(folder, exist_ok=True)
        with tempfile.TemporaryFile(dir=folder):
            pass
        return True
    except OSError:
        return False


def _cache_dir() -> str:
    candidates = []
    if os.environ.get('NUMBA_CACHE_DIR'):
        candidates.append(os.path.join(os.environ['NUMBA_CACHE_DIR'], 'twbmr_ros'))
    base = os.environ.get('XDG_CACHE_HOME') or os.path.join(os.path.expanduser('~'), '.cache')
    candidates.append(os.path.join(base, 'twbmr_ros', 'numba'))
    candidates.append(os.path.join(tempfile.gettempdir(), f'twbmr_ros-numba-{os.getuid()}'))
    for folder in candidates:
        if _writable(folder):
            return folder
    return ''


CACHE_DIR = _cache_dir()
"""Where the compiled kernel is cached ('' when no folder is writable: no cache)."""
if not CACHE_DIR:
    OPTIONS['cache'] = False
SOURCES_STAMP = _sources_stamp()


class KernelCacheLocator(caching._CacheLocator):
    """numba's cache locator for this package's kernels: `CACHE_DIR`, keyed by the sources."""

    def __init__(self, py_func, py_file):
        self._py_file = py_file
        self._lineno = py_func.__code__.co_firstlineno

    def get_cache_path(self):
        """Return the cache folder."""
        return CACHE_DIR

    def get_source_stamp(self):
        """Return the hash of the kernel's sources (a change invalidates the cache)."""
        return SOURCES_STAMP

    def get_disambiguator(self):
        """Return the function's first line number (names are unique per file anyway)."""
        return str(self._lineno)

    @classmethod
    def from_function(cls, py_func, py_file):
        """Return a locator for this package's functions, None for anybody else's."""
        if not CACHE_DIR or not py_func.__module__.startswith('twbmr_ros.'):
            return None
        return cls(py_func, py_file)


# numba tries its cache locators in order: ours first (older numba names the class _CacheImpl).
_LOCATORS = getattr(caching, 'CacheImpl', None) or getattr(caching, '_CacheImpl')
if KernelCacheLocator not in _LOCATORS._locator_classes:
    _LOCATORS._locator_classes.insert(0, KernelCacheLocator)


@numba.njit(**OPTIONS)
def sin(x):
    """Return the C library's sine (what Python's math.sin calls)."""
    return math.sin(x)


@numba.njit(**OPTIONS)
def cos(x):
    """Return the C library's cosine."""
    return math.cos(x)


def _with_globals(function, **names):
    """
    Return ``function`` compiled anew from its own source, ``names`` as its globals.

    Arguments named in ``names`` are dropped from the signature, so that a sine passed as an
    argument becomes the compiled `sin` (numba cannot cache code that takes functions as
    arguments).  The code keeps the file and line numbers of the original.
    """
    tree = ast.parse(textwrap.dedent(inspect.getsource(function)))
    definition = tree.body[0]
    arguments = definition.args.args
    missing = {'sin', 'cos'} - {a.arg for a in arguments}
    if missing:
        raise RuntimeError(f'{function.__qualname__} no longer takes {sorted(missing)}')
    definition.args.args = [a for a in arguments if a.arg not in names]
    definition.decorator_list = []
    ast.increment_lineno(tree, function.__code__.co_firstlineno - 1)
    namespace = dict(function.__globals__, **names)
    exec(compile(tree, inspect.getsourcefile(function), 'exec'), namespace)
    return namespace[function.__name__]


second_derivatives = numba.njit(**OPTIONS)(model.second_derivatives)
"""`twbmr_ros.core.physics.model.second_derivatives`, compiled."""

rk4_step = numba.njit(inline='always', **OPTIONS)(_with_globals(
    model.rk4_step, sin=sin, cos=cos, second_derivatives=second_derivatives))
"""`twbmr_ros.core.physics.model.rk4_step` compiled, without its ``sin, cos`` arguments:
it calls the compiled `sin`, `cos` and `second_derivatives`.  Inlined into the kernels (with
its ``tilted`` argument a call of it was a fifth slower per robot than without it)."""


@numba.njit(inline='always', **OPTIONS)
def _robot(co, i):
    """Return robot ``i``'s `Coefficients` (floats) from stacked ones (arrays)."""
    return Coefficients(co.a11[i], co.mbl[i], co.a22[i], co.a33_0[i], co.k[i], co.k23[i],
                        co.k32_33[i], co.c31[i], co.d11[i], co.d12[i], co.d22[i], co.d33[i],
                        co.inv_r[i], co.half_d_over_r[i], co.mblg[i], co.mblg_sin[i],
                        co.mg_sin[i], co.cos_direction[i], co.sin_direction[i])


@numba.njit(inline='always', **OPTIONS)
def _column(states, i):
    """Return robot ``i``'s state as a tuple of 8 floats."""
    return (states[0, i], states[1, i], states[2, i], states[3, i], states[4, i],
            states[5, i], states[6, i], states[7, i])


CHUNK_ROBOTS = 512
"""Robots per chunk of the parallel loops: the threads take chunks as they come free, so a
thread whose core is busy with other work delays a step by one chunk, not by half the
robots (2 threads, 10,000 robots: 12 M robot-steps/s against 10.7 M with halves, and
1.4x as fast as halves on a loaded machine)."""


@numba.njit(inline='always', **OPTIONS)
def _integrate_robot(co, states, t_left, t_right, dt, tilted, new, i):
    """Write robot ``i``'s state after one RK4 step into column ``i`` of ``new``."""
    after = rk4_step(_robot(co, i), _column(states, i), t_left[i], t_right[i], dt, tilted)
    for k in range(8):
        new[k, i] = after[k]


@numba.njit(inline='always', **OPTIONS)
def _physics_robot(co, states, fallen, t_left, t_right, dt, tilted, new, down, i):
    """Write robot ``i``'s state and fall after one physics step (see `physics`)."""
    old = _column(states, i)
    if fallen[i]:
        for k in range(8):
            new[k, i] = old[k]
        down[i] = True
        return
    after = rk4_step(_robot(co, i), old, t_left[i], t_right[i], dt, tilted)
    finite = True
    for k in range(8):
        finite = finite and math.isfinite(after[k])
    if finite and abs(after[3]) < HALF_PI:
        for k in range(8):
            new[k, i] = after[k]
        down[i] = False
        return
    base = after if finite else old
    pitch = after[3] if math.isfinite(after[3]) else old[3]
    for k in range(8):
        new[k, i] = base[k] if k < 3 or k == 4 else 0.0
    new[3, i] = math.copysign(HALF_PI, pitch)
    down[i] = True


@numba.njit(parallel=True, **OPTIONS)
def _physics_parallel(co, states, fallen, t_left, t_right, dt, tilted):
    n = states.shape[1]
    new, down = np.empty((8, n)), np.empty(n, dtype=np.bool_)
    for i in numba.prange(n):
        _physics_robot(co, states, fallen, t_left, t_right, dt, tilted, new, down, i)
    return new, down


@numba.njit(**OPTIONS)
def _physics_serial(co, states, fallen, t_left, t_right, dt, tilted):
    n = states.shape[1]
    new, down = np.empty((8, n)), np.empty(n, dtype=np.bool_)
    for i in range(n):
        _physics_robot(co, states, fallen, t_left, t_right, dt, tilted, new, down, i)
    return new, down


PARALLEL_ROBOTS = 1024
"""From this many robots on, the kernels run the robots on all of numba's threads; below, on
the calling thread (waking the threads costs more than a step of a few hundred robots, and
much more on a loaded machine)."""


@numba.njit(parallel=True, **OPTIONS)
def _integrate_parallel(co, states, t_left, t_right, dt, tilted):
    new = np.empty((8, states.shape[1]))
    for i in numba.prange(states.shape[1]):
        _integrate_robot(co, states, t_left, t_right, dt, tilted, new, i)
    return new


def _chunked(kernel, *arguments):
    """Run a parallel kernel in chunks of `CHUNK_ROBOTS` robots (this thread's setting)."""
    before = numba.set_parallel_chunksize(CHUNK_ROBOTS)
    try:
        return kernel(*arguments)
    finally:
        numba.set_parallel_chunksize(before)


def integrate(co, states, t_left, t_right, dt, tilted):
    """
    One RK4 step of every robot (`rk4_step`), on all threads.

    Parameters
    ----------
    co : Coefficients
        Fields float64 arrays (N,).
    states : ndarray, shape (8, N)
        C-contiguous float64.
    t_left, t_right : ndarray, shape (N,)
        Wheel torques (N m), C-contiguous float64.
    dt : float
        Step (s).
    tilted : bool
        Whether the slope's terms are added (`twbmr_ros.core.physics.model.is_tilted` of
        ``co``): one flag for the loop, as the numpy path has.

    Returns
    -------
    ndarray, shape (8, N)

    """
    return _chunked(_integrate_parallel, co, states, t_left, t_right, dt, tilted)


def physics(co, states, fallen, t_left, t_right, dt, tilted):
    """
    Integrate every robot over one physics step and let it fall, robot by robot.

    What `twbmr_ros.core.simulator.simulation.physics_step` does on arrays after the torques:
    a robot that lay on the ground keeps its state; the others take an RK4 step, and one
    whose step is not finite or reaches |pitch| >= pi/2 lands (pitch +-pi/2, rates zero, the
    rest of the new state where finite, else the old).

    Parameters
    ----------
    co : Coefficients
        Fields float64 arrays (N,).
    states : ndarray, shape (8, N)
        C-contiguous float64.
    fallen : ndarray of bool, shape (N,)
        The robots on the ground before the step.
    t_left, t_right : ndarray, shape (N,)
        Total wheel torques over the step (N m).
    dt : float
        Step (s).
    tilted : bool
        Whether the slope's terms are added (see `integrate`).

    Returns
    -------
    states : ndarray, shape (8, N)
    fallen : ndarray of bool, shape (N,)

    """
    if states.shape[1] < PARALLEL_ROBOTS:
        return _physics_serial(co, states, fallen, t_left, t_right, dt, tilted)
    return _chunked(_physics_parallel, co, states, fallen, t_left, t_right, dt, tilted)


def set_threads(threads: int) -> int:
    """Set numba's number of threads; return the number before (see `kernel.set_threads`)."""
    before = numba.get_num_threads()
    numba.set_num_threads(int(threads))
    return before


_BUILT = []
_LOCK = threading.Lock()
_KERNELS = (_integrate_parallel, _physics_parallel, _physics_serial)


def build(began: float):
    """
    Compile or load every kernel once (on 2 robots); return the fields of a `kernel.BuildInfo`.

    ``began`` is the `time.perf_counter` before this module was imported; later calls
    return the first call's figures.  (A dict: `kernel` makes the `BuildInfo`, so that this
    module, which `kernel` imports, imports nothing of it.)
    """
    with _LOCK:
        if not _BUILT:
            co = Coefficients(*(np.ones(2) for _ in Coefficients._fields))
            states, torque, fallen = np.zeros((8, 2)), np.zeros(2), np.zeros(2, dtype=np.bool_)
            _integrate_parallel(co, states, torque, torque, 1e-3, True)
            for step in _KERNELS[1:]:
                step(co, states, fallen, torque, torque, 1e-3, True)
            seconds = time.perf_counter() - began
            loaded = sum(sum(k.stats.cache_hits.values()) for k in _KERNELS)
            compiled = sum(sum(k.stats.cache_misses.values()) for k in _KERNELS)
            _BUILT.append({'seconds': seconds, 'compiled': compiled, 'loaded': loaded,
                           'cache_dir': CACHE_DIR, 'threads': numba.get_num_threads(),
                           'threading_layer': numba.threading_layer(),
                           'version': numba.__version__})
        return dict(_BUILT[0])
