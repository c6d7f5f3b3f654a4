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
The ``benchmark`` command, run as a user runs it: every figure measured, with its conditions.

``benchmark --quick`` starts the installed executables over real DDS (its own ROS domains,
localhost discovery), so this is one real run of a few seconds per figure; the figures
themselves depend on the machine, so only their presence and sanity are checked, and that
the core's integrator beats the plain-Python reference.
"""

import importlib.util
import json
import math
import os
import signal
import subprocess
import sys
import time

import pytest
from ros_harness import executable, next_domain_id, ros_env

from twbmr_ros.core.simulator import kernel
from twbmr_ros.view.browser import missing

VIEW_FIGURES = ('view_rtf_ratio', 'view_cpu', 'view_page_fps', 'view_rtf_ratio_unpinned')
VIEW_TARGETS = ('view_rtf_ratio', 'view_cpu', 'view_page_fps')

FIGURES = ('core_step', 'core_physics_step', 'batch_closed_loop', 'batch_nodes_loop',
           'pingpong_hotwait', 'free_rtf_clock', 'free_rtf_recorder', 'recorder_cost',
           'lockstep_rtf', 'lockstep_rtf_recorder', 'realtime_drift', 'latency_p50', 'latency_p99',
           'cpu_simulator', 'cpu_controller', 'cpu_total', 'overruns_per_minute',
           'fleet2_lockstep_rtf', 'fleet2_cpu', 'batch_integrator_numpy',
           'batch_closed_loop_numpy', 'batch_slope', 'batch_friction', 'identify_bag') + (
               ('gym_vector_env',) if importlib.util.find_spec('gymnasium') else ()) + (
               ('batch_integrator_numba', 'batch_closed_loop_numba')
               if importlib.util.find_spec('numba') else ()) + (
               ('batch_sweep_dask',) if importlib.util.find_spec('distributed') else ()) + (
               ('paused_steps',) if importlib.util.find_spec('simulation_interfaces') else ()) + (
               () if missing() else VIEW_FIGURES)
ZERO_IS_IDEAL = ('overruns_per_minute',)
"""Counts whose ideal value is 0: measured, but possibly 0."""
TARGETS = ('free_rtf_recorder', 'lockstep_rtf_recorder', 'cpu_total') + tuple(
    key for key in FIGURES if key == 'gym_vector_env' or key in VIEW_TARGETS)


def finite(value):
    return isinstance(value, (int, float)) and math.isfinite(value)


IN_PROCESS_ONLY = tuple(key for key in FIGURES if key.startswith(('batch_integrator_',
                                                                  'batch_closed_loop_',
                                                                  'batch_sweep_', 'gym_',
                                                                  'identify_')))
"""The figures of `--in-process` that `--ros` leaves out (it keeps the references of its own)."""


def measured(tmp_path, *args):
    """Run ``benchmark --quick ARGS --json``; check the run and every figure; return them."""
    output = tmp_path / 'bench.json'
    run = subprocess.run([executable('benchmark'), '--quick', *args, '--json', str(output)],
                         env=ros_env(next_domain_id()), capture_output=True, text=True,
                         timeout=180)
    assert run.returncode == 0, run.stdout[-4000:] + run.stderr[-4000:]
    assert 'Traceback' not in run.stdout + run.stderr, run.stderr[-4000:]
    document = json.loads(output.read_text())
    assert document['errors'] == []
    assert document['mode'] == 'quick'
    machine = document['machine']
    for key in ('cpu_model', 'cores', 'python', 'numpy', 'rclpy', 'rmw_implementation'):
        assert machine.get(key), (key, machine)
    figures = document['figures']
    for key, figure in figures.items():
        value = figure['value']
        assert finite(value), (key, figure)
        assert value >= 0.0 if key in ZERO_IS_IDEAL else value > 0.0, (key, value)
        assert figure['unit'] and figure['title'], key
        assert figure['conditions'], key
        reference = figure['reference']
        assert finite(reference['value']) and reference['value'] > 0.0, (key, reference)
        assert reference['label'] and reference['description'], (key, reference)
        assert finite(figure['ratio']), (key, figure)
        # Progress line as it is measured, and a row of the table.
        assert f'] {key}: ' in run.stdout, key
        assert any(line.startswith(key + ' ') for line in run.stdout.splitlines()), key
    for key in set(TARGETS) & set(figures):
        assert figures[key]['verdict'] in ('PASS', 'MISS'), figures[key]
        assert figures[key]['verdict'] in run.stdout
    # Our integrator must beat the plain-Python reference RK4 of the same equations.
    assert figures['core_step']['ratio'] > 1.0, figures['core_step']
    assert figures['core_physics_step']['ratio'] > 1.0, figures['core_physics_step']
    return document, run.stdout


@pytest.mark.ros
def test_quick_benchmark_measures_every_ros_figure_with_its_conditions(tmp_path):
    # (--ros: the processes' figures and the in-process ones they are compared with; the
    # in-process test below measures the rest: together every figure of a plain run)
    document, stdout = measured(tmp_path, '--ros')
    figures = document['figures']
    assert sorted(figures) == sorted(set(FIGURES) - set(IN_PROCESS_ONLY))
    # The view's figures, or why they were not measured: never a silent hole.
    if missing():
        assert set(document['skipped']) == set(VIEW_FIGURES), document['skipped']
        assert all(name in document['skipped']['view_cpu'] for name in missing())
        assert 'SKIPPED view_cpu' in stdout
    else:
        assert document['skipped'] == {}, document['skipped']
        # the page's frames counted in the browser; the view's CPU is that of its process
        assert figures['view_page_fps']['conditions']['frames'] >= 1, figures['view_page_fps']
        assert figures['view_rtf_ratio']['reference']['label'] == 'without view'
        for key in ('view_rtf_ratio', 'view_cpu'):
            assert figures[key]['extra']['browser_cpu_percent'] > 0.0, figures[key]
    # The processes ran in the domains the conditions name.
    assert figures['lockstep_rtf']['conditions']['ros_domain_id'] == \
        document['ros_domains']['lockstep']
    # The recorder really recorded: a closed bag, its share of the samples measured.  (How
    # large a share a recorder keeps up with, behind a simulator free-running as fast as the
    # CPU allows, is the machine's: a figure, not a property; 0.48 on a slow run here.)
    bag = figures['free_rtf_recorder']['extra']['bag']
    assert bag['messages'] > 100 and 0.0 < bag['complete'] <= 1.0, bag
    assert bag['missing_samples'] >= 0, bag
    recorded = figures['free_rtf_recorder']['conditions']['recorded'].split()
    assert set(recorded) == set(bag['counts']), (recorded, bag['counts'])
    assert '/tf' in recorded or 'tf' in figures['free_rtf_recorder']['conditions']


def test_in_process_measures_the_core_figures_and_starts_no_process(tmp_path):
    document, stdout = measured(tmp_path, '--in-process')
    figures = document['figures']
    assert sorted(figures) == sorted(key for key in FIGURES if key.startswith(
        ('core_', 'batch_', 'gym_', 'identify_'))), sorted(figures)
    assert figures['identify_bag']['conditions']['exit_code'] == 0
    assert 'ping-pong' not in stdout and '[free running]' not in stdout
    # Each backend of the batch engine: the compiled kernel is the numpy path, bit for bit
    # (where numpy's sin and cos are the C library's), and says how it was compiled.
    for key in figures:
        if key.endswith('_numba'):
            conditions = figures[key]['conditions']
            assert conditions['bit_identical_to_numpy'] or not kernel.sin_cos_agree(), key
            built = conditions['compiled_kernel']
            assert built['seconds'] > 0.0 and built['threads'] >= 1, built
            assert figures[key]['reference']['label'] == 'numpy backend'
    # The sweep on 1 and on 2 Dask workers: the same results (and a rate beside each).
    if 'batch_sweep_dask' in figures:
        assert figures['batch_sweep_dask']['conditions']['same_results_on_1_and_2_workers']
        assert figures['batch_sweep_dask']['reference']['label'] == '1 Dask worker'


@pytest.mark.ros
def test_without_tf2_msgs_the_recorder_records_what_the_simulator_publishes(tmp_path):
    blocker = tmp_path / 'no_tf2'
    (blocker / 'tf2_msgs').mkdir(parents=True)
    (blocker / 'tf2_msgs' / '__init__.py').write_text(
        "raise ImportError('tf2_msgs hidden by the test')\n")
    env = ros_env(next_domain_id())
    env['PYTHONPATH'] = str(blocker) + os.pathsep + env.get('PYTHONPATH', '')
    output = tmp_path / 'bench.json'
    run = subprocess.run([executable('benchmark'), '--quick', '--ros', '--only', 'free',
                          '--json', str(output)], env=env, capture_output=True, text=True,
                         timeout=180)
    assert run.returncode == 0, run.stdout[-4000:] + run.stderr[-4000:]
    document = json.loads(output.read_text())
    assert document['errors'] == []
    figures = document['figures']
    assert {'free_rtf_clock', 'free_rtf_recorder', 'recorder_cost'} <= set(figures)
    assert not set(figures) & {'lockstep_rtf', 'pingpong_hotwait', 'cpu_total'}, set(figures)
    # --ros: of the in-process figures only those the ROS figures are compared with.
    assert not [key for key in figures if key.startswith(('batch_integrator', 'gym_'))]
    recorded = figures['free_rtf_recorder']
    assert finite(recorded['value']) and recorded['value'] > 0.0, recorded
    conditions = recorded['conditions']
    assert '/tf' not in conditions['recorded'].split() and 'tf2_msgs' in conditions['tf']
    assert recorded['extra']['bag']['messages'] > 100, recorded['extra']['bag']
    assert '/tf' not in recorded['extra']['bag']['counts']


@pytest.mark.ros
def test_sigterm_stops_the_benchmark_and_its_processes_cleanly(tmp_path):
    proc = subprocess.Popen([executable('benchmark'), '--quick'], env=ros_env(next_domain_id()),
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    lines = []
    try:
        for line in proc.stdout:            # until the in-process figures are done: the
            lines.append(line)              # ping-pong group is starting its processes
            if 'batch_closed_loop:' in line:
                break
        time.sleep(1.0)
        proc.send_signal(signal.SIGTERM)
        rest, _ = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    output = ''.join(lines) + rest
    assert proc.returncode == 0, output
    assert 'Traceback' not in output, output
    assert 'interrupted' in output, output


@pytest.mark.parametrize('args, message', [
    (['--domain-id', '500'], 'out of range'),
    (['--domain-id', 'x'], 'not an integer'),
    (['--json', '/no/such/dir/out.json'], 'no such directory'),
    (['--bogus'], 'unrecognized arguments'),
    (['--in-process', '--ros'], 'not allowed with argument'),
    (['--in-process', '--only', 'free'], 'which --in-process leaves out'),
])
def test_a_bad_argument_is_refused_with_the_reason(args, message):
    run = subprocess.run([executable('benchmark')] + args, capture_output=True, text=True,
                         timeout=60)
    assert run.returncode == 2, run.stdout + run.stderr
    assert message in run.stderr, run.stderr
    assert 'Traceback' not in run.stderr


def proc_cpu_seconds(path: str) -> float:
    """Return utime + stime of /proc/<path>/stat (s): the oracle of the psutil figures."""
    with open(f'/proc/{path}/stat') as handle:
        fields = handle.read().rsplit(')', 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')


def test_the_cpu_times_are_those_of_proc():
    # A process that burns CPU in its main thread and in two others, then only waits: psutil's
    # times, of the process and of each thread, lie between two readings of /proc (to the
    # rounding of user / ticks + system / ticks against (user + system) / ticks).
    pytest.importorskip('psutil')
    from twbmr_ros.bench.harness import cpu_seconds
    from twbmr_ros.bench.processes import thread_seconds
    code = ('import sys, threading, time\n'
            'burnt = threading.Barrier(3)\n'
            'def burn():\n'
            '    end = time.thread_time() + 0.2\n'
            '    while time.thread_time() < end:\n'
            '        pass\n'
            '    burnt.wait()\n'
            'def burn_and_wait():\n'
            '    burn()\n'
            '    threading.Event().wait()\n'
            'for _ in range(2):\n'
            '    threading.Thread(target=burn_and_wait, daemon=True).start()\n'
            'burn()\n'
            'print("ready", flush=True)\n'
            'sys.stdin.read()\n')
    proc = subprocess.Popen([sys.executable, '-c', code], stdin=subprocess.PIPE,
                            stdout=subprocess.PIPE, text=True)
    try:
        assert proc.stdout.readline().strip() == 'ready'
        pid = proc.pid
        tids = sorted(int(tid) for tid in os.listdir(f'/proc/{pid}/task'))
        assert len(tids) == 3 and tids[0] == pid, tids
        before = [proc_cpu_seconds(f'{pid}/task/{tid}') for tid in tids]
        total_before = proc_cpu_seconds(str(pid))
        total, threads = cpu_seconds(pid), thread_seconds(pid)
        after = [proc_cpu_seconds(f'{pid}/task/{tid}') for tid in tids]
        rounding = 1e-9
        assert total_before - rounding <= total <= proc_cpu_seconds(str(pid)) + rounding
        names = ['main thread']
        for index, tid in enumerate(tids[1:], 1):
            with open(f'/proc/{pid}/task/{tid}/comm') as handle:
                names.append(f'{handle.read().strip()} {index}')     # its name and index
        assert sorted(threads) == sorted(names), threads
        for name, low, high in zip(names, before, after):
            assert low - rounding <= threads[name] <= high + rounding, (name, low, high, threads)
            assert threads[name] >= 0.1, threads                  # each burnt 0.2 s
        assert total >= sum(before) - rounding
    finally:
        proc.kill()
        proc.wait()


def test_without_psutil_the_benchmark_says_so_and_exits_2():
    # psutil hidden (None in sys.modules: its import fails as where it is not installed).
    code = ('import sys; sys.modules["psutil"] = None; from twbmr_ros.apps import benchmark; '
            'sys.exit(benchmark.main(["benchmark", "--quick"]))')
    run = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                         timeout=120)
    assert run.returncode == 2, run.stdout + run.stderr
    assert 'benchmark: error: psutil is not installed' in run.stderr, run.stderr
    assert 'python3-psutil' in run.stderr and '--in-process' in run.stderr, run.stderr
    assert 'Traceback' not in run.stderr and run.stdout == '', run.stdout + run.stderr
