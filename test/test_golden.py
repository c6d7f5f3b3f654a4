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
Golden outputs: the numbers of the code as it was before the redesign, bit for bit.

``test/golden/golden.json`` holds the results of three runs of the code before the redesign
(commit 82264a8):

* ``reproduce_paper``: every physics step of every Fig. 4 / Fig. 5 trace, and the CSV files;
* a lockstep closed-loop run of the simulator and controller processes over DDS (the odom
  sequence);
* a small sweep on the vectorised batch core.

For each platform it was recorded on (``platforms``) it keeps SHA-256 digests of the exact
float64 results, and once a subsample of each for every other platform.

What decides the last bit is the platform's floating-point kernels, not only its versions:
the LQR design (``scipy.linalg.solve_discrete_are``, ``expm``) runs in OpenBLAS, which picks
its kernels for the CPU at run time (``OPENBLAS_CORETYPE=Sandybridge`` changes the gains in
the last bit, and so every closed-loop result); numpy dispatches its SIMD loops on the CPU
too, and glibc's libm its variants.  So `fingerprint` holds Python, numpy, scipy, the C
library and the machine, and also the CPU features numpy dispatches on and the kernel set
(core name) of every BLAS loaded.  On a platform of the same fingerprint the digests must
match exactly; anywhere else the subsamples must agree to 1e-9.  To record the digests of a
new platform from the code before the redesign: ``tools/with_ros.sh python3
tools/record_golden_platform.py`` (the README, "Development").
"""

import ctypes
import hashlib
import json
import math
import os
import platform
import subprocess
import sys

import numpy as np
import pytest

TEST_DIR = os.path.dirname(os.path.abspath(__file__))
GOLDEN = os.path.join(TEST_DIR, 'golden', 'golden.json')
RECORD = os.environ.get('TWBMR_RECORD_GOLDEN') == '1'
TOLERANCE = 1e-9
PAPER_EVERY = 250           # physics steps between two subsampled trace rows
LOCKSTEP_EVERY = 50         # samples between two subsampled odom rows
LOCKSTEP_END_NS = 5_500_000_000
BLAS_NAMES = ('blas', 'lapack', 'mkl')
CORENAME_SYMBOLS = ('scipy_openblas_get_corename64_', 'scipy_openblas_get_corename',
                    'openblas_get_corename64_', 'openblas_get_corename')
CONFIG_SYMBOLS = ('scipy_openblas_get_config64_', 'scipy_openblas_get_config',
                  'openblas_get_config64_', 'openblas_get_config')

LEGACY_CONTROLLER = {'max_jerk': 0.0, 'max_yaw_jerk': 0.0, 'acceleration_feedforward': False}
"""Controller parameters that select the behaviour the goldens were recorded with.

No jerk limit (the reference ramps at the acceleration limits) and no acceleration
feedforward (the pitch and torque references only balance the friction at the reference
speed): the law before those settings, bit for bit.  ``approach_factor`` only acts with
both.
"""


def legacy_config():
    """Return the `ControllerConfig` of `LEGACY_CONTROLLER` (built as the node builds it)."""
    from twbmr_ros.core.controller.config import controller_config_from_mapping
    return controller_config_from_mapping(LEGACY_CONTROLLER)


def _c_string(library, names):
    """Return the string of the first of the functions ``names`` the library has, or None."""
    for name in names:
        function = getattr(library, name, None)
        if function is not None:
            function.restype = ctypes.c_char_p
            return function().decode(errors='replace').strip()
    return None


def loaded_libraries():
    """Return the paths of the shared libraries loaded in this process (Linux; else [])."""
    try:
        with open('/proc/self/maps') as handle:
            return sorted({line.split()[-1] for line in handle
                           if line.rstrip().endswith('.so') or '.so.' in line})
    except OSError:
        return []


def blas_kernels():
    """
    Return the BLAS libraries loaded, each with the kernels it chose for this CPU.

    An OpenBLAS built with ``DYNAMIC_ARCH`` (numpy's and scipy's wheels, Debian's package)
    picks its kernels at load time from the CPU (``Haswell``, ``SkylakeX``, ``Zen``...): its
    core name and configuration are what makes two machines with the same versions compute
    other last bits.
    """
    import scipy.linalg  # noqa: F401 - loads scipy's BLAS and LAPACK
    kernels = []
    for path in loaded_libraries():
        name = os.path.basename(path)
        if not name.startswith('lib') or not any(part in name.lower() for part in BLAS_NAMES):
            continue                # (extension modules linked to a BLAS report it too)
        try:
            library = ctypes.CDLL(path)
        except OSError:
            kernels.append(name)
            continue
        core = _c_string(library, CORENAME_SYMBOLS)
        config = _c_string(library, CONFIG_SYMBOLS)
        kernels.append(' '.join(part for part in (name, core, config) if part))
    return kernels


def simd_features():
    """Return the CPU features numpy found among those it builds and dispatches loops for."""
    try:
        from numpy._core import _multiarray_umath as umath
    except ImportError:             # numpy 1.x
        from numpy.core import _multiarray_umath as umath
    targets = list(umath.__cpu_baseline__) + list(umath.__cpu_dispatch__)
    return [name for name in targets if umath.__cpu_features__.get(name)]


def fingerprint():
    """Return what decides the last bit of the results (see the module docstring)."""
    import scipy
    return {'python': platform.python_version(), 'numpy': np.__version__,
            'scipy': scipy.__version__, 'libc': ' '.join(platform.libc_ver()),
            'machine': platform.machine(), 'simd': simd_features(), 'blas': blas_kernels()}


def digest(*arrays):
    """Return the SHA-256 of the float64 bytes of some arrays."""
    sha = hashlib.sha256()
    for array in arrays:
        sha.update(np.ascontiguousarray(array, dtype='<f8').tobytes())
    return sha.hexdigest()


def text_digest(path):
    with open(path, 'rb') as handle:
        return hashlib.sha256(handle.read()).hexdigest()


def load():
    with open(GOLDEN) as handle:
        return json.load(handle)


def platform_digests(golden, here):
    """Return the digests recorded on the platform of fingerprint ``here``, or None."""
    for entry in golden.get('platforms', ()):
        if entry['fingerprint'] == here:
            return entry['sha256']
    return None


def split(values):
    """Return ``(digests, subsamples)`` of a section's values (digest keys: sha256_...)."""
    digests = {k: v for k, v in values.items() if k.startswith('sha256')}
    return digests, {k: v for k, v in values.items() if k not in digests}


def store(section, values):
    """Record this platform's digests of ``section`` (and its subsamples if there are none)."""
    data = load() if os.path.exists(GOLDEN) else {}
    here = fingerprint()
    digests, subsamples = split(values)
    platforms = data.setdefault('platforms', [])
    entry = next((e for e in platforms if e['fingerprint'] == here), None)
    if entry is None:
        entry = {'fingerprint': here, 'sha256': {}}
        platforms.append(entry)
    entry['sha256'][section] = digests
    data.setdefault(section, subsamples)
    os.makedirs(os.path.dirname(GOLDEN), exist_ok=True)
    with open(GOLDEN, 'w') as handle:
        json.dump(data, handle, indent=1, sort_keys=True)
        handle.write('\n')


def within_tolerance(got, value):
    """Return whether ``got`` agrees with ``value`` to `TOLERANCE` (relative above 1)."""
    got, value = np.asarray(got, dtype=float), np.asarray(value, dtype=float)
    scale = np.maximum(1.0, np.abs(value))
    return bool(np.all((np.abs(got - value) <= TOLERANCE * scale)
                       | (np.isnan(got) & np.isnan(value))))


def compare(section, values, golden=None, here=None):
    """
    Record, or check ``values`` against the golden ``section``; return the check made.

    The subsamples always agree to `TOLERANCE`; on a recorded platform (``here``, default
    this one's `fingerprint`) every digest matches exactly.  Returns ``'exact'`` or
    ``'tolerance'``.
    """
    if RECORD:
        store(section, values)
        return 'recorded'
    golden = load() if golden is None else golden
    here = fingerprint() if here is None else here
    digests, subsamples = split(values)
    expected = golden[section]
    assert set(subsamples) == set(expected), section
    for key, value in expected.items():
        assert np.shape(subsamples[key]) == np.shape(value), (section, key)
        assert within_tolerance(subsamples[key], value), (section, key)
    recorded = platform_digests(golden, here)
    if recorded is None:
        print(f'\n[golden {section}] a platform without recorded digests: within '
              f'{TOLERANCE:g} ({here})')
        return 'tolerance'
    assert set(digests) == set(recorded[section]), section
    for key, value in recorded[section].items():
        assert digests[key] == value, f'{section} {key}: the results changed'
    print(f'\n[golden {section}] bit for bit, on a recorded platform')
    return 'exact'


def paper_values(folder):
    """Return the digests and subsamples of the paper's runs (CSV files into ``folder``)."""
    from twbmr_ros.apps.reproduce_paper import reproduce
    data = reproduce(str(folder), config=legacy_config())
    values = {f'sha256_{name}': text_digest(data['files'][name])
              for name in ('fig4.csv', 'fig5.csv', 'summary.csv')}
    for figure in data['runs'].values():
        for key, trace in figure['traces'].items():
            values[f'sha256_trace_{key}'] = digest(
                trace.t, trace.states, trace.motor, trace.disturbance, trace.reference)
            values[f'trace_{key}'] = trace.states[::PAPER_EVERY].tolist()
    return values


def sweep_values():
    """Return the digests and results of three small sweeps on the batch core."""
    from twbmr_ros.apps import sweep as sw
    manoeuvre = sw.spin_impulse(impulse_time=2.0, duration=4.0)
    values = {}
    for name, axes, fixed in (
            ('inertia', {'I1': [0.4, 1.2, 2.0, 2.8], 'I3': [0.4, 1.2, 2.0, 2.8]},
             {'I2': 1.9}),
            ('length_mass', {'pendulum_length': [0.05, 0.14, 0.4],
                             'body_mass': [10.0, 41.0, 100.0]}, {}),
            ('weights', {'q_pitch': [1.0, 100.0], 'r_torque': [0.01, 1.0]}, {})):
        points, shape = sw.grid(axes)
        result = sw.sweep(points, config=legacy_config(), manoeuvre=manoeuvre, fixed=fixed,
                          shape=shape)
        arrays = [result.fell.astype(float), result.fall_time, result.rms_deviation,
                  result.peak_deviation, result.peak_pitch]
        values[f'sha256_{name}'] = digest(*arrays)
        values[name] = [a.tolist() for a in arrays]
    return values


def lockstep_odom(ros):
    """Run the processes in lockstep closed loop; return the odom rows and their stamps."""
    from ros_harness import deterministic_run
    received = deterministic_run(ros, ros.probe('golden'), LOCKSTEP_END_NS, LEGACY_CONTROLLER)
    stamps = sorted(received)
    rows = []
    for stamp in stamps:
        m = received[stamp]
        rows.append((m.pose.pose.position.x, m.pose.pose.position.y, m.pose.pose.orientation.z,
                     m.pose.pose.orientation.w, m.twist.twist.linear.x,
                     m.twist.twist.angular.z))
    return rows, stamps


def in_process_odom():
    """Return the odom rows and their stamps of the same run in one process (`_run_nodes`)."""
    from ros_harness import in_process_run
    odom = in_process_run(LOCKSTEP_END_NS, LEGACY_CONTROLLER)
    stamps = sorted(odom)
    return [odom[s] for s in stamps], stamps


def lockstep_values(ros=None):
    """Return the digest and subsample of the lockstep odom sequence (in-process: no ros)."""
    rows, stamps = lockstep_odom(ros) if ros is not None else in_process_odom()
    assert stamps == [i * 5_000_000 for i in range(LOCKSTEP_END_NS // 5_000_000 + 1)]
    array = np.array(rows)
    assert math.isfinite(array.sum())
    return {'sha256_odom': digest(array), 'odom': array[::LOCKSTEP_EVERY].tolist()}


def test_reproduce_paper_is_unchanged(tmp_path):
    compare('reproduce_paper', paper_values(tmp_path))


def test_sweep_is_unchanged():
    compare('sweep', sweep_values())


@pytest.mark.ros
def test_lockstep_closed_loop_is_unchanged(ros):
    compare('lockstep', lockstep_values(ros))


def test_the_nodes_loop_in_one_process_gives_the_lockstep_goldens():
    """The lockstep goldens came from the two processes: the engine in-process gives them."""
    compare('lockstep', lockstep_values())


def other_kernels():
    """Return an OpenBLAS core type other than the one this machine chose, or None."""
    cores = {entry.split()[1] for entry in blas_kernels() if len(entry.split()) > 1}
    if platform.machine() != 'x86_64' or not cores:
        return None
    return next(core for core in ('Nehalem', 'Sandybridge') if core not in cores)


def test_with_the_blas_kernels_of_another_cpu_the_goldens_hold_to_tolerance():
    """
    The other-CPU path, on this machine: OpenBLAS made to pick another CPU's kernels.

    ``OPENBLAS_CORETYPE`` selects the kernels of another x86 CPU: the fingerprint changes,
    so the digests are not compared, and the sweep's results must still agree to the
    tolerance.  (``OPENBLAS_CORETYPE=Nehalem make test`` runs every golden test so.)
    """
    core = other_kernels()
    if RECORD:
        pytest.skip('recording this platform')
    if core is None:
        pytest.skip('no x86 OpenBLAS with selectable kernels here')
    env = dict(os.environ, OPENBLAS_CORETYPE=core)
    script = ('import json, sys; sys.path.insert(0, sys.argv[1]); import test_golden as g; '
              'print(json.dumps({"here": g.fingerprint(), "sweep": g.sweep_values()}))')
    done = subprocess.run([sys.executable, '-c', script, TEST_DIR], env=env,
                          capture_output=True, text=True, check=True)
    foreign = json.loads(done.stdout.strip().splitlines()[-1])
    here = foreign['here']
    assert here != fingerprint() and any(core in entry for entry in here['blas']), here
    assert compare('sweep', foreign['sweep'], here=here) == 'tolerance'
    recorded = platform_digests(load(), fingerprint())
    if recorded is not None:
        changed = sorted(key for key, value in recorded['sweep'].items()
                         if foreign['sweep'][key] != value)
        print(f'\n[golden] with the {core} kernels {len(changed)} of the digests differ '
              "from this platform's")


def test_compare_is_bit_exact_on_a_recorded_platform_and_within_tolerance_elsewhere():
    values = np.array([[0.1, -2.5, 1e3], [np.nan, 0.0, 7.0]])
    recorded = {'fingerprint': {'cpu': 'a'}, 'sha256': {'s': {'sha256_v': digest(values)}}}
    golden = {'s': {'v': values.tolist()}, 'platforms': [recorded]}
    one_bit = values.copy()
    one_bit[0, 0] = np.nextafter(one_bit[0, 0], 1.0)
    near = values * (1.0 + 1e-12)

    def check(array, here):
        return compare('s', {'sha256_v': digest(array), 'v': array.tolist()}, golden, here)

    assert check(values, {'cpu': 'a'}) == 'exact'
    with pytest.raises(AssertionError, match='the results changed'):
        check(one_bit, {'cpu': 'a'})
    assert check(one_bit, {'cpu': 'b'}) == check(near, {'cpu': 'b'}) == 'tolerance'
    far = values.copy()
    far[1, 2] += 1e-8
    with pytest.raises(AssertionError):
        check(far, {'cpu': 'b'})
    assert platform_digests(golden, {'cpu': 'a', 'blas': []}) is None    # all keys must agree
