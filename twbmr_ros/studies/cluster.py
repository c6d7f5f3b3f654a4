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
Where the chunks of a sweep run: in this process, or as tasks on a ``dask.distributed`` cluster.

`connect` gives a Dask client: an embedded `LocalCluster` of ``workers`` processes (one thread
each), or the scheduler of an existing cluster (``tcp://HOST:PORT``), or None for this process.
`run_chunks` runs one function per chunk there and returns the results in chunk order, whatever
order they finish in, so that the output does not depend on the workers.  Dask is imported only
here, and only when a cluster is asked for: the nodes never import it.
"""

import contextlib
import os
import signal
import socket
import sys
import threading
import time
from typing import Callable, List, Optional, Sequence, TextIO

CONNECT_TIMEOUT = 5.0
"""Seconds `connect` waits for a scheduler before it gives up."""


class ClusterError(RuntimeError):
    """A cluster that cannot be started or reached, or Dask missing; the message says which."""


class Interrupted(KeyboardInterrupt):
    """SIGINT during `run_chunks`: the remaining tasks are cancelled; ``done`` of ``total``."""

    def __init__(self, done: int, total: int):
        super().__init__(f'{done} of {total} chunks done')
        self.done, self.total = done, total


def dask_available() -> bool:
    """Return whether ``dask.distributed`` can be imported."""
    import importlib.util
    return importlib.util.find_spec('distributed') is not None


def scheduler_address(scheduler: str, timeout: float) -> str:
    """
    Return the address of a Dask scheduler that answers as one (normalized: with its scheme).

    Checked before a ``Client`` is made, without one: a client that fails to connect stays
    behind, and at exit it prints a ``Client.__del__`` traceback after 10 s of trying to
    close.

    Parameters
    ----------
    scheduler : str
        ``tcp://HOST:PORT`` (or another scheme of ``distributed.comm``; ``HOST:PORT`` is tcp).
    timeout : float
        Seconds to wait for the connection and for the scheduler's answer.

    Raises
    ------
    ClusterError
        If the address cannot be parsed (said so, at once), nothing listens at its host and
        port (refused at once, or no answer in ``timeout``), or what answers there is not a
        Dask scheduler.

    """
    import asyncio
    from distributed.comm import connect as open_comm
    from distributed.comm.addressing import normalize_address, parse_address, parse_host_port
    from distributed.comm.registry import get_backend
    try:
        scheme, location = parse_address(scheduler)
        get_backend(scheme)
        host, port = parse_host_port(location)
    except (ValueError, TypeError) as error:
        raise ClusterError(f'--scheduler {scheduler}: not a Dask scheduler address '
                           f'(tcp://HOST:PORT): {error}') from None
    unreachable = f'cannot reach the Dask scheduler {scheduler} within {timeout:g} s'
    if scheme in ('tcp', 'tls'):
        # (distributed's own connect retries a refused connection until its timeout)
        try:
            socket.create_connection((host, port), timeout=timeout).close()
        except OSError as error:
            raise ClusterError(f'{unreachable}: nothing answers at {host}:{port} '
                               f'({error or type(error).__name__})') from None
    address = normalize_address(scheduler)

    async def identity():
        comm = await open_comm(address, timeout=timeout)
        try:
            await comm.write({'op': 'identity', 'reply': True})
            return await comm.read()
        finally:
            comm.abort()

    def ask(outcome):
        # (a server that is not Dask may wait for more of what it expects: the timeout is
        # on the whole exchange, the handshake of the connection included)
        try:
            outcome['answer'] = asyncio.run(asyncio.wait_for(identity(), timeout))
        except Exception as error:  # noqa: B902 - whatever the other end does, not Dask
            outcome['error'] = error

    # In a thread of its own: its event loop, whatever loop the caller's thread runs.
    outcome = {}
    thread = threading.Thread(target=ask, args=(outcome,), name='scheduler-identity',
                              daemon=True)
    thread.start()
    thread.join()
    if 'error' in outcome:
        error = outcome['error']
        raise ClusterError(f'{unreachable}: {address} does not answer as a Dask scheduler '
                           f'({type(error).__name__}: {error})')
    answer = outcome['answer']
    if not isinstance(answer, dict) or answer.get('type') != 'Scheduler':
        kind = answer.get('type') if isinstance(answer, dict) else type(answer).__name__
        raise ClusterError(f'--scheduler {scheduler} is not a Dask scheduler: a {kind} '
                           "answers there (give the scheduler's address)")
    return address


@contextlib.contextmanager
def connect(workers: int, scheduler: Optional[str] = None, timeout: Optional[float] = None):
    """
    Yield a ``dask.distributed.Client`` for ``workers`` / ``scheduler``, or None (in-process).

    Parameters
    ----------
    workers : int
        Processes of the embedded `LocalCluster` (one thread each); 0 without ``scheduler``:
        no cluster, None is yielded and Dask is not imported.
    scheduler : str, optional
        Address of a running scheduler (``tcp://HOST:PORT``); ``workers`` is then unused.
    timeout : float, optional
        Seconds to wait for the scheduler (default `CONNECT_TIMEOUT`).

    Raises
    ------
    ClusterError
        If Dask is not installed, the workers are negative, the scheduler's address cannot
        be parsed, or the scheduler cannot be reached in ``timeout`` (`scheduler_address`).

    """
    timeout = CONNECT_TIMEOUT if timeout is None else float(timeout)
    if scheduler is None and int(workers) == 0:
        yield None
        return
    if int(workers) < 0:
        raise ClusterError(f'--workers must be >= 0, got {workers}')
    try:
        import logging
        from distributed import Client, LocalCluster
    except ImportError as error:
        raise ClusterError(f'--workers {workers} and --scheduler need dask.distributed '
                           f'({error}); pip install "dask[distributed]", or run in this '
                           'process with --workers 0') from None
    with contextlib.ExitStack() as stack:
        if scheduler is not None:
            address = scheduler_address(scheduler, timeout)
            try:
                client = Client(address, timeout=f'{timeout}s', set_as_default=False)
            except (OSError, TimeoutError, ValueError, TypeError) as error:
                raise ClusterError(f'cannot reach the Dask scheduler {scheduler} within '
                                   f'{timeout:g} s: {error}') from None
        else:
            # The worker processes start with SIGINT ignored (a disposition they inherit): a
            # Ctrl-C reaches the whole process group, and this process alone is to answer it
            # (it cancels the tasks and stops the cluster).
            main = threading.current_thread() is threading.main_thread()
            previous = signal.signal(signal.SIGINT, signal.SIG_IGN) if main else None
            try:
                cluster = LocalCluster(n_workers=int(workers), threads_per_worker=1,
                                       processes=True, dashboard_address=':0',
                                       silence_logs=logging.ERROR)
            finally:
                if main:
                    signal.signal(signal.SIGINT, previous)
            stack.callback(cluster.close)
            client = Client(cluster, set_as_default=False)
        stack.callback(client.close)
        yield client


class Progress:
    """
    The progress of a sweep on ``stream``: chunks done, robot-steps/s, ETA.

    On a terminal (``stream.isatty()``) with tqdm installed (the extra ``progress``), a tqdm
    bar of the points, with the chunks and the robot-steps/s beside it.  Otherwise (a pipe, a
    file, no tqdm) one line at most every ``interval`` s, which a log or a script reads.
    Either way nothing is shown for a run shorter than ``interval``.  Not dask.distributed's
    ``progress``: it waits on the futures itself, counts tasks (not points nor robot-steps)
    and has nothing to follow for a sweep in this process (no client).
    """

    def __init__(self, label: str, chunks: int, points: int, interval: float = 1.0,
                 stream: Optional[TextIO] = None):
        self.label, self.chunks, self.points, self.interval = label, chunks, points, interval
        self.stream = sys.stderr if stream is None else stream
        self.started = self.last = time.monotonic()
        self.bar = None
        """The tqdm bar on a terminal, else None."""
        isatty = getattr(self.stream, 'isatty', None)
        if isatty is not None and isatty():
            try:
                from tqdm import tqdm
            except ImportError:
                return
            try:
                size = os.get_terminal_size(self.stream.fileno())
                known = size.columns > 0 and size.lines > 0
            except (AttributeError, OSError, ValueError):
                known = False
            # A terminal of no known size (0 x 0: `script` without a terminal, some CI) is
            # taken as 80 x 24: there tqdm would draw an empty bar, or none.
            self.bar = tqdm(total=points, desc=label, unit='point', file=self.stream,
                            delay=interval, dynamic_ncols=known,
                            ncols=None if known else 80, nrows=None if known else 24)

    def update(self, chunks: int, points: int, robot_steps: int) -> None:
        """Take the chunks and points done so far and their robot-steps."""
        now = time.monotonic()
        elapsed = now - self.started
        if self.bar is not None:
            rate = f', {robot_steps / elapsed:,.0f} robot-steps/s' if elapsed > 0 else ''
            self.bar.set_postfix_str(f'{chunks}/{self.chunks} chunks{rate}', refresh=False)
            self.bar.update(points - self.bar.n)
            if chunks >= self.chunks:
                self.bar.close()
            return
        if elapsed < self.interval or (now - self.last < self.interval
                                       and chunks < self.chunks):
            return
        self.last = now
        eta = elapsed * (self.points - points) / points if points else float('nan')
        print(f'{self.label}: {chunks}/{self.chunks} chunks, {points}/{self.points} points, '
              f'{robot_steps / elapsed:,.0f} robot-steps/s, ETA {eta:.0f} s',
              file=self.stream, flush=True)


def run_chunks(function: Callable, shared, chunks: Sequence[tuple], client=None,
               progress: Optional[Progress] = None, steps=lambda result: 0,
               points=lambda chunk: 1, arrived: Optional[Callable] = None) -> List:
    """
    Return ``[function(shared, *chunk) for chunk in chunks]``, on ``client`` if one is given.

    On a Dask client every chunk is a task (not cached: ``pure=False``); a worker that dies
    loses nothing, the scheduler runs its tasks again on another worker.  The results come
    back in the order of ``chunks``.

    Parameters
    ----------
    function : callable
        A module-level function (the workers import it by name).
    shared
        The first argument of every call (picklable).
    chunks : sequence of tuple
        The other arguments, one tuple per chunk.
    client : distributed.Client, optional
        None: the chunks run one after another in this process.
    progress : Progress, optional
        Told after each chunk.
    steps, points : callable
        The robot-steps of a result and the points of a chunk, for ``progress``.
    arrived : callable, optional
        ``arrived(index, result)`` as each chunk's result comes (in the order they finish).

    Raises
    ------
    Interrupted
        On KeyboardInterrupt (SIGINT): the tasks not done are cancelled first.

    """
    results: List = [None] * len(chunks)
    done, done_points, done_steps = 0, 0, 0

    def finished(index, result):
        nonlocal done, done_points, done_steps
        results[index] = result
        done, done_points = done + 1, done_points + points(chunks[index])
        done_steps += steps(result)
        if arrived is not None:
            arrived(index, result)
        if progress is not None:
            progress.update(done, done_points, done_steps)

    if client is None:
        try:
            for index, chunk in enumerate(chunks):
                finished(index, function(shared, *chunk))
        except KeyboardInterrupt:
            raise Interrupted(done, len(chunks)) from None
        return results
    from distributed import as_completed
    futures = []
    try:
        futures = [client.submit(function, shared, *chunk, pure=False) for chunk in chunks]
        index_of = {future.key: index for index, future in enumerate(futures)}
        for future, result in as_completed(futures, with_results=True, loop=client.loop):
            finished(index_of[future.key], result)
    except KeyboardInterrupt:
        client.cancel(futures)
        raise Interrupted(done, len(chunks)) from None
    except ImportError as error:
        client.cancel(futures)
        raise ClusterError(f'a Dask worker cannot run the sweep: {error} (every worker needs '
                           'twbmr_ros, and the modules of --law, importable)') from None
    except BaseException:
        client.cancel(futures)
        raise
    return results
