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
The compiled batch kernel (numba) against the numpy path, on the same inputs, with ==.

Both backends run in this process on the same machine: the integrator (`kernel.integrate`)
for robots of every model variant, the physics step (clipping, disturbance, a DC motor
model, falls, a NaN command, robots already on the ground) and the closed loop
(`simulate_batch`, robots that balance and robots that fall), and a sweep's CSV.  Bit
identity needs numpy's float64 sin and cos to be the C library's (`sin_cos_agree`); where
they are not (numpy's SIMD sin/cos of AVX-512 CPUs) the comparison is to 1e-12 instead.
Plus the choice of the backend and its errors, the cache, and that the nodes never import
numba.  The kernel compiles once per machine (a few seconds) and loads from its cache after.
"""

import ast
import math
import os
import tempfile

from helpers import random_robots, random_states
import numpy as np
import pytest

from twbmr_ros.apps import sweep
from twbmr_ros.core.physics.actuators import MotorConfig
from twbmr_ros.core.physics.model import MODEL_VARIANTS
from twbmr_ros.core.physics.terrain import Terrain
from twbmr_ros.core.simulator import batch, kernel
from twbmr_ros.core.simulator.scenario import Manoeuvre
from twbmr_ros.core.simulator.simulation import (physics_step, SimulationState, SimulatorConfig,
                                                 TimedInput)
from twbmr_ros.core.xp import ARRAY

numba = pytest.importorskip('numba')
kernel_numba = pytest.importorskip('twbmr_ros.core.simulator.kernel_numba')

SAME_LIBM = kernel.sin_cos_agree()
PITCH = batch.STATE_ROWS.index('pitch')


def assert_same(numpy_value, numba_value):
    """Equal bit for bit (NaN where NaN) where numpy's sin/cos are the C library's."""
    numpy_value, numba_value = np.asarray(numpy_value), np.asarray(numba_value)
    assert numpy_value.shape == numba_value.shape
    if SAME_LIBM or numpy_value.dtype == bool:
        assert np.array_equal(numpy_value, numba_value, equal_nan=True)
    else:
        assert np.allclose(numpy_value, numba_value, rtol=0.0, atol=1e-12, equal_nan=True)


@pytest.fixture(scope='module')
def compiled():
    """Return the compiled namespace (compiling or loading the kernel once per module)."""
    return kernel.array_math('numba')


@pytest.mark.parametrize('sloped', [False, True], ids=['flat', 'on slopes'])
def test_integrator_is_bit_identical_for_every_variant(compiled, sloped):
    count = kernel_numba.PARALLEL_ROBOTS + 76                  # on all threads
    robots = random_robots(count)
    rng = np.random.default_rng(32)
    terrains = [Terrain(slope=rng.uniform(0.0, 0.6) if sloped else 0.0,
                        slope_direction=rng.uniform(-4.0, 4.0)) for _ in range(count)]
    co = batch.batch_coefficients(robots, [MODEL_VARIANTS[i % len(MODEL_VARIANTS)]
                                           for i in range(count)], terrains)
    states = batch.stack_states(random_states(count, pitch_max=1.0))
    torques = np.random.default_rng(4).uniform(-10.0, 10.0, (2, count))
    ours = theirs = states
    for _ in range(50):
        ours = kernel.integrate(co, ours, torques[0], torques[1], 1e-3, 'numpy')
        theirs = kernel.integrate(co, theirs, torques[0], torques[1], 1e-3, 'numba')
    assert np.all(np.isfinite(ours)) and not np.array_equal(ours, states)   # it moved
    assert_same(ours, theirs)


@pytest.mark.parametrize('copies', [1, kernel_numba.PARALLEL_ROBOTS // 8 + 1],
                         ids=['8 robots, one thread', 'over 1024 robots, all threads'])
def test_physics_step_is_bit_identical_with_motors_falls_and_a_nan_command(compiled, copies):
    robots = random_robots(8, seed=2)
    states = random_states(8, seed=3, pitch_max=0.4)
    states[5] = states[5]._replace(pitch=1.568, pitch_rate=5.0)     # falls in the first step
    commands = np.array([[30.0, -30.0, 5.0, 0.0, -3.0, 1.0, math.nan, 2.0],
                         [25.0, 2.0, -40.0, 0.0, 3.0, 1.0, 0.5, 2.0]])
    fallen = np.zeros(8, dtype=bool)
    fallen[7] = True                                                 # on the ground already
    co = batch.batch_coefficients(robots * copies)
    commands, fallen = np.tile(commands, copies), np.tile(fallen, copies)
    for motor in (MotorConfig(), MotorConfig(enabled=True)):
        limits = SimulatorConfig(max_wheel_torque=20.0, motor=motor).step_limits
        start = SimulationState(step=0, state=batch.stack_states(states * copies),
                                fallen=fallen)
        ours = theirs = start
        for _ in range(20):
            command, push = TimedInput((commands[0], commands[1]), 0), TimedInput((5.0, 5.0), 3)
            ours = physics_step(co, limits, ours, command, push, ARRAY)
            theirs = physics_step(co, limits, theirs, command, push, compiled)
            assert_same(ours.state, theirs.state)
            assert_same(ours.fallen, theirs.fallen)
            assert_same(ours.applied, theirs.applied)
        assert list(np.nonzero(theirs.fallen[:8])[0]) == [5, 6, 7]  # NaN torque lands too
        assert theirs.state[PITCH, 5] == 0.5 * math.pi
        assert np.array_equal(theirs.state[:, 7], start.state[:, 7])


def test_closed_loop_is_bit_identical_with_balancing_and_falling_robots(compiled):
    robots = random_robots(8, seed=5)
    variants = [MODEL_VARIANTS[i % len(MODEL_VARIANTS)] for i in range(len(robots))]
    # A hard push half-way: some robots recover, the ones started far out fall.
    manoeuvre = Manoeuvre(duration=0.6, commands=((0.0, 1.0, 0.5), (0.3, 0.0, math.pi)),
                          disturbance_time=0.25, disturbance_torques=(30.0, 30.0),
                          disturbance_duration=0.05)
    initial = np.zeros((8, len(robots)))
    initial[PITCH] = np.linspace(-1.2, 1.2, len(robots))
    results = [batch.simulate_batch(robots, manoeuvre, variants, record=batch.STATE_ROWS,
                                    record_every=1, window=(0.25, 0.6), initial_states=initial,
                                    backend=backend) for backend in ('numpy', 'numba')]
    ours, theirs = results
    assert ours.fallen.any() and not ours.fallen.all()
    for name in batch.STATE_ROWS:
        assert_same(ours.records[name], theirs.records[name])
    for name in ('final_states', 'fallen', 'fall_time', 'peak_deviation', 'rms_deviation',
                 'peak_pitch'):
        assert_same(getattr(ours, name), getattr(theirs, name))


def test_the_compiled_batch_on_slippery_grounds_is_the_numpy_batch(compiled):
    # Each robot on its own ground (mu from ice to a dry floor, mu_k, slopes), braking from
    # 1 m/s: the compiled kernel's rolling steps and the slipping robots' own steps give
    # the numpy path's run, robot for robot.
    count = 6
    rng = np.random.default_rng(8)
    grounds = [Terrain(friction=mu, slope=0.1 * (i % 2), slope_direction=rng.uniform(-3, 3))
               for i, mu in enumerate(np.linspace(0.05, 1.0, count))]
    initial = np.zeros((8, count))
    initial[batch.STATE_ROWS.index('velocity')] = 1.0
    manoeuvre = Manoeuvre(duration=0.5, commands=((0.0, 0.0, 0.3),))
    ours, theirs = (batch.simulate_batch(random_robots(count, seed=9), manoeuvre,
                                         terrain=grounds, record=batch.STATE_ROWS,
                                         record_every=1, initial_states=initial,
                                         backend=backend) for backend in ('numpy', 'numba'))
    assert ours.slip_time.any() and not ours.slip_time.all()
    for name in batch.STATE_ROWS:
        assert_same(ours.records[name], theirs.records[name])
    assert_same(ours.slip_time, theirs.slip_time)
    assert_same(ours.fallen, theirs.fallen)


def test_sweep_csv_is_the_same_on_both_backends(compiled, tmp_path):
    points, shape = sweep.grid({'I1': np.array([0.5, 2.0, 3.5]),
                                'pendulum_length': np.array([0.05, 0.3])})
    manoeuvre = Manoeuvre(duration=0.6, commands=((0.0, 0.0, math.pi),),
                          disturbance_time=0.3, disturbance_torques=(10.0, 10.0))
    texts = []
    for backend in ('numpy', 'numba'):
        path = tmp_path / f'{backend}.csv'
        result = sweep.sweep(points, manoeuvre=manoeuvre, shape=shape, fixed={'I2': 1.9},
                             backend=backend)
        assert result.backend == backend and f'; {backend}' in sweep.describe('s', result)
        sweep.write_csv(str(path), result)
        texts.append(path.read_text())
    assert texts[0].count('\n') == 7
    if SAME_LIBM:
        assert texts[0] == texts[1]


def test_backend_choice_and_its_errors(monkeypatch, tmp_path, capsys):
    assert kernel.resolve_backend('numpy') == 'numpy'
    assert kernel.resolve_backend('auto') == 'numba'            # numba is installed here
    assert kernel.array_math('numpy') is ARRAY
    assert kernel.array_math('auto').physics_kernel is not None
    with pytest.raises(kernel.BackendError,
                       match='backend must be one of auto, numpy, numba; got .cuda.'):
        kernel.resolve_backend('cuda')
    # Without numba (find_spec finds none) the reason is that; a broken numba says why.
    real_find_spec = kernel.importlib.util.find_spec
    monkeypatch.setattr(kernel.importlib.util, 'find_spec',
                        lambda name, *a: None if name == 'numba' else real_find_spec(name, *a))
    assert kernel.numba_problem.__wrapped__().startswith('numba is not installed')
    monkeypatch.undo()
    monkeypatch.setattr(kernel, 'numba_problem',
                        lambda: 'numba does not work here: ImportError: no llvmlite')
    assert not kernel.numba_available()
    assert kernel.resolve_backend('auto') == 'numpy'
    assert kernel.array_math('auto') is ARRAY
    with pytest.raises(kernel.BackendError, match='backend numba: numba does not work here: '
                       'ImportError: no llvmlite; use backend auto or numpy'):
        kernel.resolve_backend('numba')
    assert sweep.main(['--backend', 'numba', '--output', str(tmp_path / 'out')]) == 2
    assert 'sweep: backend numba: numba does not work here' in capsys.readouterr().err
    assert not (tmp_path / 'out').exists()


def test_build_reports_the_compile_and_caches_it(compiled):
    info = kernel.build()
    assert info.seconds > 0.0 and info.threads >= 1 and info.version == numba.__version__
    assert info.compiled + info.loaded >= 2                     # the two parallel kernels
    assert os.path.isdir(info.cache_dir)
    cached = os.listdir(info.cache_dir)
    assert any(name.startswith('kernel_numba._physics_parallel-') and name.endswith('.nbi')
               for name in cached)
    assert any(name.startswith('kernel_numba._integrate_parallel-') for name in cached)


def test_numba_is_imported_only_by_the_kernel_and_only_when_asked_for():
    # Whatever imports the package (the nodes, the loops, the apps) does not import numba:
    # only kernel_numba does, and nothing imports kernel_numba at module level.
    package = os.path.abspath(os.path.join(os.path.dirname(__file__), '..', '..', '..',
                                           'twbmr_ros'))
    importers, eager = set(), set()
    for folder, _, files in os.walk(package):
        for name in (n for n in files if n.endswith('.py')):
            path = os.path.join(folder, name)
            with open(path) as source:
                tree = ast.parse(source.read())
            top_level = set(map(id, tree.body))
            for node in ast.walk(tree):
                names = ([a.name for a in node.names] if isinstance(node, ast.Import) else
                         [node.module or ''] + [a.name for a in node.names]
                         if isinstance(node, ast.ImportFrom) else [])
                if any(n.split('.')[0] in ('numba', 'llvmlite') for n in names):
                    importers.add(os.path.relpath(path, package))
                if any(n.split('.')[-1] == 'kernel_numba' for n in names) \
                        and id(node) in top_level:
                    eager.add(os.path.relpath(path, package))
    assert importers == {os.path.join('core', 'simulator', 'kernel_numba.py')}
    assert not eager


def test_the_cache_goes_to_the_first_writable_folder(monkeypatch, tmp_path):
    monkeypatch.setenv('NUMBA_CACHE_DIR', str(tmp_path / 'numba'))
    assert kernel_numba._cache_dir() == str(tmp_path / 'numba' / 'twbmr_ros')
    blocked = tmp_path / 'a_file'
    blocked.write_text('')                       # no folder can be made under a file
    monkeypatch.setenv('NUMBA_CACHE_DIR', str(blocked))
    monkeypatch.setenv('XDG_CACHE_HOME', str(blocked))
    fallback = kernel_numba._cache_dir()
    assert fallback.startswith(tempfile.gettempdir()) and os.path.isdir(fallback)


def test_the_nodes_loop_on_realistic_sensors_is_the_same_on_both_backends(compiled, tmp_path):
    # The physics by the backend, the sensors, the estimator and the controller in numpy for
    # both: the same numbers, bit for bit.
    points = {'I1': [0.6, 2.0, 1.2], 'I3': [2.0, 0.4, 1.0]}
    manoeuvre = Manoeuvre(duration=0.8, commands=((0.0, 0.2, math.pi),),
                          disturbance_time=0.3, disturbance_torques=(60.0, 60.0))
    results = [sweep.sweep(points, manoeuvre=manoeuvre, fixed={'I2': 1.9},
                           files=['realistic.yaml'], seed=2, backend=backend)
               for backend in ('numpy', 'numba')]
    ours, theirs = results
    assert ours.valid.all()
    for name in ('fell', 'fall_time') + sweep.METRICS:
        assert_same(getattr(ours, name), getattr(theirs, name))     # == where libm agrees
