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

"""The one ``main()`` of the package's nodes: the rclpy Jazzy pattern of ros2/demos."""

import os
import re
import signal
import sys
import tempfile
import threading

import rclpy
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy

from ..core.config_files import check_parameter_file, ConfigFileError, ros_arguments
from ..core.settings import ParameterError

BAD_START = 2
"""The exit status of a node refused at start (a bad parameter, parameter file or argument)."""


class StopFlag:
    """
    A flag set once, from a signal handler or a thread, and read by any thread: no lock.

    Python runs a signal handler on the main thread between two of its bytecodes, so a
    handler must not take a lock that the main thread may hold.  `threading.Event` takes one
    in ``set()``: a second SIGINT whose handler ran while the main thread was inside the
    first ``set()`` waited for that lock for ever, and the node hung at its stop (in 4 of 39
    runs of a test that sends two SIGINTs, three times over).  Setting and reading an
    attribute is atomic.
    """

    def __init__(self):
        self._set = False

    def mark(self) -> None:
        """Set the flag (for good)."""
        self._set = True

    def is_set(self) -> bool:
        """Return whether the flag is set."""
        return self._set


STOPPING = StopFlag()
"""Set as soon as SIGINT or SIGTERM arrives: what fails after that is part of the stop."""


STOP_DEADLINE = 10.0
"""s of wall time the stop of a node may take (its threads joined, the node destroyed, rclpy
shut down) before the process ends anyway (`stop_deadline`)."""

WARN_PERIOD = 2.0
"""s of wall time between two log lines about the same problem (`LogThrottle`)."""


SIMILAR = re.compile(r'(?<![\w.])(?:0x[0-9a-fA-F]+'
                     r'|[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?)')
"""What differs between two similar lines: numbers (times, stamps, values) and addresses,
not the digits of a name (``r2``)."""


def similar(text: str) -> str:
    """Return the shape of a log line: ``text`` with its numbers masked (`SIMILAR`)."""
    return SIMILAR.sub('#', text)


class LogThrottle:
    """
    A node's log, throttled: at most one line per `WARN_PERIOD` about each problem.

    A problem is a kind (any hashable key: a name, or a name and a robot) with the shape of
    its line (`similar`): lines that differ only in their numbers are the same problem, and
    another problem of the same kind is logged at once.  A line about a problem logged less
    than `WARN_PERIOD` ago is suppressed and counted; the next line logged about it says how
    many were, and so does `flush` once the period is over and no line came, with the newest
    suppressed line (a flood that stops is said, and so is how it ended).  Thread-safe (the
    nodes log from their hot thread and their executor); only the newest 64 problems are
    remembered at once.

    Not rclpy's ``throttle_duration_sec``: that one throttles per call site (another problem
    logged from the same line within the period is lost), and counts and says nothing of
    what it suppressed.

    Parameters
    ----------
    logger : rclpy logger
        Where the lines go (`log_line`).
    period : float
        s of wall time between two lines about the same problem.

    """

    def __init__(self, logger, period: float = WARN_PERIOD, keep: int = 64):
        self.logger, self.period, self.keep = logger, period, keep
        self._lock = threading.Lock()
        self._seen = {}         # problem -> [logged at, suppressed since, (level, text) newest]
        self.suppressed = 0
        """Lines suppressed so far, in all (for /diagnostics)."""

    def log(self, level: str, key, text: str, now: float) -> None:
        """
        Log ``text`` at ``level`` about problem ``key`` at wall time ``now`` (s), or count it.

        ``now`` is a monotonic wall clock (``time.monotonic()``).
        """
        problem = (key, similar(text))
        with self._lock:
            seen = self._seen.get(problem)
            if seen is not None and now - seen[0] < self.period:
                seen[1] += 1
                seen[2] = (level, text)
                self.suppressed += 1
                return
            if seen is None and len(self._seen) >= self.keep:
                self._forget(now)
            self._seen[problem] = [now, 0, None]
        if seen is not None and seen[1]:
            text += f' ({_count(seen[1])} suppressed in the last {now - seen[0]:.1f} s)'
        log_line(self.logger, level, text)

    def flush(self, now: float) -> None:
        """Say the problems whose lines were suppressed and whose period is over (a timer)."""
        lines = []
        with self._lock:
            for problem, seen in self._seen.items():
                if seen[1] and now - seen[0] >= self.period:
                    lines.append((seen[2], seen[1], now - seen[0]))
                    self._seen[problem] = [now, 0, None]
        for (level, text), count, elapsed in lines:
            log_line(self.logger, level, f'{text} (the newest of {_count(count)} suppressed in '
                     f'the last {elapsed:.1f} s)')

    def _forget(self, now):
        """Drop the problems not logged within the period (the oldest first, down to keep)."""
        recent = sorted(self._seen.items(), key=lambda item: item[1][0])
        recent = [item for item in recent if now - item[1][0] < self.period or item[1][1]]
        self._seen = dict(recent[len(recent) - self.keep + 1:] if len(recent) >= self.keep
                          else recent)


def _count(count: int) -> str:
    return f'{count} similar line{"s" if count > 1 else ""}'


def log_line(logger, level: str, text: str) -> None:
    """
    Log ``text`` at ``level`` ('error', 'warning', anything else: info) with an rclpy logger.

    One call site per severity: rclpy refuses a call site whose severity changes.
    """
    if level == 'error':
        logger.error(text)
    elif level == 'warning':
        logger.warning(text)
    else:
        logger.info(text)


def _on_signal(signum, frame):
    # The first SIGINT interrupts the spin; every later signal finds the stop under way.
    first = not STOPPING.is_set()
    STOPPING.mark()
    if first and signum == signal.SIGINT:
        raise KeyboardInterrupt


def hold_further_signals():
    """
    Ignore SIGINT/SIGTERM from now on (`STOPPING` set): the stop under way runs to its end.

    A second Ctrl-C (or a SIGINT after a SIGTERM) during the stop raised KeyboardInterrupt in
    the middle of it, before the node's threads were joined, and the interpreter then
    finalised with a thread still in a wait of the middleware, which aborted the process
    (SIGABRT, a core) instead of exiting 0; one during the interpreter's own finalisation
    killed it (Python resets its handlers to the default there, but leaves an ignored signal
    ignored).  The stop cannot hang: every join in it has a timeout.
    """
    STOPPING.mark()
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_IGN)


def _end_now(name: str) -> None:
    sys.stderr.write(f'[ERROR] [{name}]: the stop did not end within {STOP_DEADLINE:g} s of '
                     'wall time (a thread or the middleware hung): exiting now\n')
    sys.stderr.flush()
    os._exit(0)


def stop_deadline(name: str) -> threading.Timer:
    """
    Start the stop's safety net: the process ends (exit 0) if the stop hangs; return it.

    A stop was asked for (a signal, or the context shut down), so nothing is left to do but
    to clean up; if that hangs (a thread that does not end, a middleware call that does not
    return), the terminal or the launcher must not wait for ever.  It says so on stderr.
    Cancel it once the stop is done.
    """
    timer = threading.Timer(STOP_DEADLINE, _end_now, (name,))
    timer.daemon = True
    timer.start()
    return timer


def install_stop_handlers():
    """
    Make SIGINT/SIGTERM set `STOPPING`; the first of them, if a SIGINT, raises KeyboardInterrupt.

    Call before ``rclpy.init``, which chains its own handlers to these: rclpy still shuts the
    context down, and the program knows that a failure from then on is the stop.
    """
    signal.signal(signal.SIGINT, _on_signal)
    signal.signal(signal.SIGTERM, _on_signal)


class StartError(Exception):
    """The node cannot start as it was asked to (its command line); the text says why."""


def _rcl_text(error) -> str:
    """Return the gist of an RCLError of rcl's argument parsing, on one line."""
    text = re.sub(r', at \S+:\d+', '', str(error)).replace('failed to initialize rcl: ', '')
    return ' '.join(text.split())


_RCLPY_TYPE_ERROR = re.compile(r"Trying to set parameter '(?P<name>[^']+)' to '(?P<value>.*)' "
                               r"of type '(?P<given>\w+)', expecting type '(?P<kind>\w+)'")
_TYPE_WORDS = {'BOOL': 'true or false', 'INTEGER': 'an integer', 'DOUBLE': 'a number',
               'STRING': 'a string'}


def _parameter_text(error) -> str:
    """Return a start-up parameter error as the package words it (rclpy's type errors too)."""
    match = _RCLPY_TYPE_ERROR.match(str(error))
    if isinstance(error, ParameterError) or match is None:
        return str(error)
    given, kind = match['given'], match['kind']
    return (f"{match['name']} must be {_TYPE_WORDS.get(kind, kind.lower())}, got "
            f"'{match['value']}' ({_TYPE_WORDS.get(given, given.lower())})")


def init_ros(args=None) -> None:
    """
    ``rclpy.init(args=args)``, with the ``--params-file`` files checked first.

    rcl refuses a missing or malformed file with a log line of its own and an RCLError (a
    traceback), and takes an empty file, or one that is a plain string, in silence.  Here
    each file is checked first (`check_parameter_file`), and what rcl writes to stderr while
    it parses the arguments is held back: on success it is written out, on failure the
    RCLError says the same in one line.

    Raises
    ------
    StartError
        Naming the file or the argument and what is wrong with it.

    """
    for flag, path in ros_arguments(sys.argv if args is None else args):
        if flag == '--params-file':
            try:
                check_parameter_file(path)
            except ConfigFileError as error:
                raise StartError(f'--params-file: {error}') from None
    sys.stderr.flush()
    saved = os.dup(2)
    with tempfile.TemporaryFile() as held:
        os.dup2(held.fileno(), 2)
        try:
            rclpy.init(args=args)
        except _rclpy.RCLError as error:
            raise StartError(f'cannot start: {_rcl_text(error)}') from None
        finally:
            os.dup2(saved, 2)
            os.close(saved)
        held.seek(0)
        said = held.read()
    if said:
        os.write(2, said)


def run_node(create_node, name, args=None, until=None) -> int:
    """
    Create a node, spin it until SIGINT/SIGTERM (or ``until``), and shut down cleanly.

    Parameters
    ----------
    create_node : callable
        Returns the node; may raise `ParameterError` for an invalid configuration.  A node
        with ``start()``/``stop()`` methods has them called around the spin; one with
        ``make_executor()`` is spun by the executor it returns (default: rclpy's global one).
    name : str
        Logger name for start-up errors.
    args : list of str, optional
        Command-line arguments for ``rclpy.init``.
    until : callable, optional
        ``until(node) -> bool``: stop spinning (exit 0) once it returns True; without it the
        node spins until a signal.

    Returns
    -------
    int
        The process exit status: 0 on a normal stop, `BAD_START` (2) for an invalid
        parameter or parameter file (said in one line).

    """
    install_stop_handlers()
    try:
        init_ros(args)
    except StartError as err:
        sys.stderr.write(f'[FATAL] [{name}]: {err}\n')
        sys.stderr.flush()
        return BAD_START
    node = executor = None
    status = 0
    try:
        node = create_node()
        if hasattr(node, 'make_executor'):
            executor = node.make_executor()
        if hasattr(node, 'start'):
            node.start()
        if until is None:
            rclpy.spin(node, executor=executor)
        elif executor is None:
            while rclpy.ok() and not until(node):
                rclpy.spin_once(node, timeout_sec=0.05)
        else:
            executor.add_node(node)
            while rclpy.ok() and not until(node):
                executor.spin_once(timeout_sec=0.05)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except (ParameterError, ParameterException) as err:
        # ParameterException: rclpy's own, of a parameter it declares (use_sim_time: maybe)
        rclpy.logging.get_logger(name).fatal(f'invalid parameter: {_parameter_text(err)}')
        status = BAD_START
    except Exception:
        # SIGINT/SIGTERM interrupt whatever runs at that moment: a take_message fails with
        # a RuntimeError, a publish with RCLError "context is invalid".  That is a normal
        # stop, not a crash; anything else is re-raised.
        if not STOPPING.is_set() and rclpy.ok():
            raise
    finally:
        hold_further_signals()
        deadline = stop_deadline(name)
        if node is not None:
            if hasattr(node, 'stop'):
                node.stop()
            if executor is not None:
                executor.shutdown()
            node.destroy_node()
        rclpy.try_shutdown()
        deadline.cancel()
    return status
