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
Sweeps in chunks, in-process or on Dask (`twbmr_ros.studies.cluster`).

The same CSV bytes whatever the chunks and the workers, a worker killed mid-run, SIGINT, and bad
input refused with exit 2 and no file written.  One real 2-process LocalCluster for the module.
"""

import fcntl
import http.server
import logging
import os
import signal
import struct
import subprocess
import sys
import termios
import threading
import time

import pytest
from ros_harness import executable

from twbmr_ros.apps import sweep as sw
from twbmr_ros.studies import cluster as sweep_cluster
from twbmr_ros.studies.runs import write_all

MANOEUVRE = sw.spin_impulse(impulse_time=0.2, duration=0.4)
POINTS = sw.random_points({'I1': (0.3, 2.8), 'I3': (0.3, 2.8)}, 24, seed=4)
NODES_POINTS = {'I1': [0.6, 2.0, 1.0]}
NODES_FIXED = {'I2': 1.9, 'I3': 2.0}


def csv_bytes(result, tmp_path, name):
    path = tmp_path / f'{name}.csv'
    sw.write_csv(str(path), result)
    return path.read_bytes()


def batch(chunk, **options):
    return sw.sweep(POINTS, manoeuvre=MANOEUVRE, fixed={'I2': 1.9}, chunk=chunk,
                    backend='numpy', **options)


@pytest.fixture(scope='module')
def cluster():
    distributed = pytest.importorskip('distributed')
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=':0', silence_logs=logging.ERROR) as local:
        with distributed.Client(local, set_as_default=False) as client:
            yield local, client


@pytest.fixture(scope='module')
def reference(tmp_path_factory):
    """Return the CSV bytes of the sweep in one chunk, in this process: every split's."""
    result = batch(len(POINTS['I1']))
    # Some points are impossible (triangle inequality), the others simulated.
    assert 0 < result.valid.sum() < result.valid.size
    return csv_bytes(result, tmp_path_factory.mktemp('reference'), 'reference')


def test_the_bytes_do_not_depend_on_the_chunks(reference, tmp_path):
    for chunk in (5, 11):
        assert csv_bytes(batch(chunk), tmp_path, f'chunk{chunk}') == reference, chunk
    with pytest.raises(sw.AxisValuesError, match='chunk size'):
        batch(0)


def test_the_bytes_do_not_depend_on_the_workers(cluster, reference, tmp_path):
    _, client = cluster
    result = batch(5, client=client)
    assert csv_bytes(result, tmp_path, 'dask') == reference
    # The nodes' loop with realistic sensors: point i's noise is point_seed(seed, i), so the
    # chunks of one point each on two workers give the in-process bytes.
    runs = [sw.sweep(NODES_POINTS, manoeuvre=MANOEUVRE, fixed=NODES_FIXED, chunk=chunk,
                     files=['realistic.yaml'], seed=3, client=on)
            for chunk, on in ((3, None), (1, client))]
    assert runs[0].valid.all()
    assert csv_bytes(runs[0], tmp_path, 'nodes0') == csv_bytes(runs[1], tmp_path, 'nodes1')


RAISING_LAW = """
class Raising:
    period = 0.005

    def reset(self):
        pass

    def __call__(self, observation):
        raise RuntimeError('broken on purpose')


law = Raising()
"""


def test_a_laws_errors_on_the_workers_are_told_here_as_each_chunk_comes(
        cluster, tmp_path, monkeypatch):
    _, client = cluster
    path = tmp_path / 'cluster_failing_law.py'
    path.write_text(RAISING_LAW)
    monkeypatch.syspath_prepend(str(tmp_path))
    client.upload_file(str(path))           # as a Dask user ships a module to the workers
    told = []
    result = sw.sweep(NODES_POINTS, manoeuvre=MANOEUVRE, fixed=NODES_FIXED, chunk=1,
                      law='cluster_failing_law:law', client=client,
                      law_errors=lambda point, text: told.append((point, text)))
    assert sorted(point for point, _ in told) == [0, 1, 2]
    assert all('law cluster_failing_law:law failed at the sample of t = 0.000 s' in text
               and 'RuntimeError: broken on purpose' in text
               for _, text in told)
    assert result.error == tuple(text for _, text in sorted(told))


def test_the_command_line_writes_the_same_bytes_for_workers_0_1_2(cluster, tmp_path):
    local, _ = cluster
    grid = ['--axis', 'I1', '0.3', '2.8', '4', '--axis', 'I3', '0.3', '2.8', '3', '--fixed',
            'I2=1.9', '--impulse-time', '0.2', '--duration', '0.4', '--seed', '2']
    outputs = {}
    for name, extra in (('w0', ['--workers', '0', '--chunk-size', '3']),
                        ('w1', ['--workers', '1', '--chunk-size', '5']),
                        ('w2', ['--scheduler', local.scheduler_address, '--chunk-size', '2'])):
        out = tmp_path / name
        assert sw.main(['--output', str(out)] + grid + extra) == 0, name
        outputs[name] = (out / 'sweep_custom.csv').read_bytes()
    assert len(set(outputs.values())) == 1, outputs.keys()


class KillAfterFirstChunk(sweep_cluster.Progress):
    """Progress that kills one worker process of the cluster when the first chunk is back."""

    def __init__(self, pid, chunks, points):
        super().__init__('kill', chunks, points, interval=1e9)
        self.pid, self.killed = pid, False

    def update(self, chunks, points, robot_steps):
        if not self.killed:
            os.kill(self.pid, signal.SIGKILL)
            self.killed = True


def test_a_killed_worker_loses_nothing(cluster, tmp_path):
    _, client = cluster
    client.wait_for_workers(2, timeout=30)
    pids = client.run(os.getpid)
    victim = sorted(pids.values())[0]
    progress = []

    def make(chunks, points):
        progress.append(KillAfterFirstChunk(victim, chunks, points))
        return progress[0]

    points = sw.random_points({'I1': (0.3, 2.8), 'I3': (0.3, 2.8)}, 16, seed=4)
    longer = MANOEUVRE.replace(duration=1.0)
    result = sw.sweep(points, manoeuvre=longer, fixed={'I2': 1.9}, chunk=2, backend='numpy',
                      client=client, progress=make)
    assert progress[0].killed
    alone = sw.sweep(points, manoeuvre=longer, fixed={'I2': 1.9}, chunk=16, backend='numpy')
    assert csv_bytes(result, tmp_path, 'killed') == csv_bytes(alone, tmp_path, 'alone')
    client.wait_for_workers(2, timeout=30)
    assert victim not in client.run(os.getpid).values()     # the nanny started a new one


def as_from_a_shell():
    """
    Start the sweep with SIGINT at its default, as a shell starts it.

    (A pytest worker was seen to start it with SIGINT ignored, twice, on a loaded machine:
    the sweep then ran to its end.)
    """
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def test_sigint_cancels_the_tasks_and_writes_nothing(cluster, tmp_path):
    local, client = cluster
    client.wait_for_workers(2, timeout=30)
    out = tmp_path / 'interrupted'
    proc = subprocess.Popen(
        [executable('sweep'), '--output', str(out), '--scheduler', local.scheduler_address,
         '--axis', 'I1', '0.5', '2.5', '400', '--fixed', 'I2=1.9', '--fixed', 'I3=2.0',
         '--duration', '2', '--impulse-time', '1', '--chunk-size', '4', '--backend', 'numpy'],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, preexec_fn=as_from_a_shell)
    try:
        deadline = time.monotonic() + 60
        while not client.processing() or not any(client.processing().values()):
            assert proc.poll() is None and time.monotonic() < deadline, proc.communicate()
            time.sleep(0.05)
        proc.send_signal(signal.SIGINT)
        stdout, stderr = proc.communicate(timeout=120)     # (over 30 s once, overloaded)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 130, stdout + stderr
    assert 'Traceback' not in stderr, stderr
    lines = [line for line in stderr.splitlines() if line.startswith('sweep: interrupted')]
    assert len(lines) == 1 and 'chunks of custom done' in lines[0], stderr
    assert not out.exists() or not any(out.iterdir())
    # The tasks were cancelled: the scheduler forgets them instead of running 100 chunks.
    deadline = time.monotonic() + 20
    while client.run_on_scheduler(lambda dask_scheduler: len(dask_scheduler.tasks)):
        assert time.monotonic() < deadline
        time.sleep(0.1)


def test_ctrl_c_on_the_process_group_stops_the_embedded_cluster_quietly(tmp_path):
    pytest.importorskip('distributed')
    # A Ctrl-C reaches every process of the terminal's group: sweep and its worker processes.
    out = tmp_path / 'ctrl_c'
    proc = subprocess.Popen(
        [executable('sweep'), '--output', str(out), '--workers', '1', '--axis', 'I1', '0.5',
         '2.5', '400', '--fixed', 'I2=1.9', '--fixed', 'I3=2.0', '--duration', '2',
         '--impulse-time', '1', '--chunk-size', '4', '--backend', 'numpy'],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True,
        preexec_fn=as_from_a_shell)
    try:
        line = proc.stderr.readline()           # the first progress line: tasks are running
        assert line.startswith('sweep custom: '), line
        os.killpg(proc.pid, signal.SIGINT)
        stdout, stderr = proc.communicate(timeout=120)     # (over 30 s once, overloaded)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    assert proc.returncode == 130, stdout + stderr
    assert 'Traceback' not in stderr and 'KeyboardInterrupt' not in stderr, stderr
    assert stderr.strip().splitlines()[-1].startswith('sweep: interrupted: '), stderr
    assert not out.exists() or not any(out.iterdir())


@pytest.mark.parametrize('args, message', [
    (['--samples', '10', '--vary', 'robot.wheel_count=normal:1:2'], 'robot.wheel_count'),
    (['--samples', '10', '--vary', 'robot.body_mass=gauss:41:2'], "unknown distribution 'gauss'"),
    (['--samples', '10', '--vary', 'robot.body_mass=normal:41'], 'normal needs two numbers'),
    (['--samples', '10', '--vary', 'robot.body_mass=normal:41:-2'], 'STD must be >= 0'),
    (['--samples', '10', '--vary', 'robot.body_mass=uniform:50:40'], 'LOW must be <= HIGH'),
    (['--samples', '0', '--vary', 'robot.body_mass=normal:41:2'], '--samples must be >= 1'),
    (['--vary', 'robot.body_mass=normal:41:2'], '--vary needs --samples'),
    (['--axis', 'I1', '0.5', '1', '2', '--chunk-size', '0'], '--chunk-size must be >= 1'),
    (['--axis', 'I1', '0.5', '1', '2', '--workers', '-1'], '--workers must be >= 0'),
    (['--axis', 'I1', '0.5', '1', '2', '--scheduler', 'tcp://127.0.0.1:9'],
     'cannot reach the Dask scheduler tcp://127.0.0.1:9'),
    (['--axis', 'I1', '0.5', '1', '2', '--scheduler', 'bogus'],
     '--scheduler bogus: not a Dask scheduler address (tcp://HOST:PORT): missing port number'),
    (['--axis', 'I1', '0.5', '1', '2', '--scheduler', 'tcp://host:port'],
     '--scheduler tcp://host:port: not a Dask scheduler address'),
])
def test_bad_input_is_refused_with_exit_2_and_no_file(args, message, tmp_path, capsys,
                                                      monkeypatch):
    if '--scheduler' in args:
        pytest.importorskip('distributed')
    monkeypatch.setattr(sweep_cluster, 'CONNECT_TIMEOUT', 1.0)
    out = tmp_path / 'out'
    assert sw.main(['--output', str(out), '--workers', '0'] + args) == 2
    err = capsys.readouterr().err
    assert message in err, err
    assert not out.exists()


@pytest.fixture
def dashboard():
    """Yield the address of an HTTP server, as the dashboard's port (8787) of a scheduler."""
    server = http.server.HTTPServer(('127.0.0.1', 0), http.server.BaseHTTPRequestHandler)
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    yield f'tcp://127.0.0.1:{server.server_address[1]}'
    server.shutdown()
    server.server_close()


def test_a_scheduler_address_that_is_wrong_is_one_line_and_exit_2(dashboard, tmp_path):
    # As the user typed them: an address that cannot be parsed, the dashboard's port instead
    # of the scheduler's: one line each, no Client.__del__ traceback at exit.
    pytest.importorskip('distributed')
    cases = {'bogus': 'sweep: --scheduler bogus: not a Dask scheduler address '
             "(tcp://HOST:PORT): missing port number in address 'bogus'",
             dashboard: f'sweep: cannot reach the Dask scheduler {dashboard} within 5 s: '
             f'{dashboard} does not answer as a Dask scheduler'}
    runs = {address: subprocess.Popen(
        [executable('sweep'), '--axis', 'I1', '0.5', '1', '2', '--scheduler', address,
         '--output', str(tmp_path / 'out')], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
        text=True) for address in cases}
    for address, run in runs.items():
        _, stderr = run.communicate(timeout=120)
        lines = stderr.strip().splitlines()
        assert run.returncode == 2 and len(lines) == 1, stderr
        assert lines[0].startswith(cases[address]), lines
    assert not (tmp_path / 'out').exists()


def test_a_workers_address_for_the_schedulers_is_refused(cluster, tmp_path, capsys):
    local, client = cluster
    worker = next(iter(client.scheduler_info()['workers']))
    assert sw.main(['--output', str(tmp_path / 'out'), '--axis', 'I1', '0.5', '1', '2',
                    '--scheduler', worker]) == 2
    err = capsys.readouterr().err
    assert f'--scheduler {worker} is not a Dask scheduler: a Worker answers there' in err, err
    assert not (tmp_path / 'out').exists()


def test_a_failed_write_leaves_no_partial_file(tmp_path):
    def broken(path):
        with open(path, 'w') as handle:
            handle.write('half')
        raise OSError('disk full')

    with pytest.raises(OSError, match='disk full'):
        write_all(str(tmp_path), {'a.csv': lambda path: open(path, 'w').close(),
                                  'b.png': broken})
    assert list(tmp_path.iterdir()) == []


def test_progress_shows_chunks_rate_and_eta(capsys):
    progress = sweep_cluster.Progress('sweep x', 4, 40, interval=0.0, stream=sys.stderr)
    time.sleep(0.01)
    progress.update(1, 10, 5000)
    line = capsys.readouterr().err
    assert line.startswith('sweep x: 1/4 chunks, 10/40 points, ') and 'robot-steps/s, ETA' \
        in line, line


def terminal_output(run, columns=120) -> str:
    """Return what ``run(stream)`` writes on a pseudo-terminal (a TTY), ``columns`` wide."""
    master, slave = os.openpty()
    size = (24, columns) if columns else (0, 0)         # no known size: 0 x 0, as `script`'s
    fcntl.ioctl(slave, termios.TIOCSWINSZ, struct.pack('HHHH', *size, 0, 0))
    try:
        with open(slave, 'w') as stream:
            assert stream.isatty()
            run(stream)
        os.set_blocking(master, False)
        chunks = []
        while True:
            try:
                chunks.append(os.read(master, 65536))
            except (BlockingIOError, OSError):      # nothing more (EIO: the slave is closed)
                break
            if not chunks[-1]:
                break
    finally:
        os.close(master)
    return b''.join(chunks).decode()


@pytest.mark.parametrize('columns', [120, 0])       # 0: a terminal of no known width
def test_on_a_terminal_the_progress_is_a_tqdm_bar(columns):
    pytest.importorskip('tqdm')

    def run(stream):
        progress = sweep_cluster.Progress('sweep x', 4, 40, interval=0.0, stream=stream)
        time.sleep(0.01)
        for done in range(1, 5):
            progress.update(done, 10 * done, 5000 * done)

    text = terminal_output(run, columns)
    final = text.replace('\r\n', '\r').split('\r')
    final = [line for line in final if line.strip()][-1]
    # The bar of the points (tqdm's own rate and ETA) with the chunks and the robot-steps/s.
    assert final.startswith('sweep x: 100%') and '40/40' in final, text
    assert '4/4 chunks, ' in final, text
    assert 'robot-steps/s' in final or columns == 0, text     # (80 columns: cut there)
    assert 'ETA' not in text, text                 # not the lines of a pipe


def test_on_a_terminal_without_tqdm_the_progress_prints_its_lines(monkeypatch):
    monkeypatch.setitem(sys.modules, 'tqdm', None)          # import tqdm: ImportError

    def run(stream):
        progress = sweep_cluster.Progress('sweep x', 4, 40, interval=0.0, stream=stream)
        time.sleep(0.01)
        progress.update(4, 40, 20000)

    line = terminal_output(run).strip()
    assert line.startswith('sweep x: 4/4 chunks, 40/40 points, ') and 'ETA 0 s' in line, line


def test_the_nodes_never_import_dask():
    # The nodes, and a sweep in this process (sweep's --workers 0: no client).
    code = ('import sys; import twbmr_ros.nodes.simulator, twbmr_ros.nodes.controller, '
            'twbmr_ros.apps.sweep as sw; sw.sweep({"I1": [0.5, 1.0]}, fixed={"I2": 1.9, '
            '"I3": 2.0}, manoeuvre=sw.spin_impulse(impulse_time=0.05, duration=0.1)); '
            'print(sorted(m for m in sys.modules if m.split(".")[0] in ("dask", "distributed")))')
    run = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                         timeout=120)
    assert run.returncode == 0, run.stderr
    assert run.stdout.strip().splitlines()[-1] == '[]', run.stdout
