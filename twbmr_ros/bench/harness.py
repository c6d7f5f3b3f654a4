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
The package's executables as real processes: the one harness of the benchmark and the tests.

`RosProcess` starts an installed executable exactly as ``ros2 run`` would
(``<prefix>/lib/twbmr_ros/<name> --ros-args --params-file ... -p name:=value``), in its own
ROS domain with discovery on localhost only and in a session of its own, logs what it prints
to a file, and stops it by process id.  Nothing here imports rclpy; psutil only for the
benchmark's CPU times (`cpu_seconds`).
"""

import os
import signal
import subprocess
import tempfile
from typing import Mapping, Optional, Sequence


def package_prefix() -> str:
    """Return the install prefix of twbmr_ros (TWBMR_PREFIX, else the ament index)."""
    prefix = os.environ.get('TWBMR_PREFIX')
    if prefix:
        return prefix
    from ament_index_python.packages import get_package_prefix
    return get_package_prefix('twbmr_ros')


def executable(name: str) -> str:
    """Return the installed path of an executable, as ros2 run finds it."""
    return os.path.join(package_prefix(), 'lib', 'twbmr_ros', name)


def config_file(name: str) -> str:
    """Return the installed path of config/<name>."""
    return os.path.join(package_prefix(), 'share', 'twbmr_ros', 'config', name)


def ros_value(value) -> str:
    """Return a parameter value as ``-p name:=value`` wants it (YAML: lists, '' quoted)."""
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, (list, tuple)):
        return '[' + ','.join(ros_value(v) for v in value) + ']'
    if isinstance(value, str) and value == '':
        return "''"                 # YAML for the empty string; `name:=` alone is refused
    return repr(value) if isinstance(value, float) else str(value)


def ros_env(domain_id: int) -> dict:
    """Return the environment of a process in domain ``domain_id``, localhost only."""
    env = dict(os.environ)
    env['ROS_DOMAIN_ID'] = str(domain_id)
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    env.pop('ROS_STATIC_PEERS', None)
    env['PYTHONUNBUFFERED'] = '1'
    env['RCUTILS_LOGGING_BUFFERED_STREAM'] = '0'
    return env


def ros_command(name: str, params: Optional[Mapping] = None,
                param_files: Optional[Sequence[str]] = None, extra_args=()) -> list:
    """
    Return the command line of an installed executable.

    ``param_files`` are names in config/ or paths (default ``robot.yaml`` and
    ``<name>.yaml``), ``params`` single values after them, ``extra_args`` the arguments
    before ``--ros-args``.
    """
    if param_files is None:
        param_files = ['robot.yaml', f'{name}.yaml']
    command = [executable(name)] + list(extra_args) + ['--ros-args']
    for path in param_files:
        command += ['--params-file', path if os.path.isabs(path) else config_file(path)]
    for key, value in (params or {}).items():
        command += ['-p', f'{key}:={ros_value(value)}']
    return command


def cpu_seconds(pid: int) -> float:
    """Return the CPU time (user + system, all threads) of a process so far (s), by psutil."""
    import psutil
    times = psutil.Process(pid).cpu_times()
    return times.user + times.system


class RosProcess:
    """
    One process, started as a user would start it and stopped by its process id.

    Parameters
    ----------
    name : str
        The executable (and the name of the process in messages).
    domain_id : int
        Its ROS domain.
    params, param_files, extra_args
        See `ros_command`.
    command : list, optional
        The whole command line instead (another program).
    log_dir : str, optional
        Where its output goes (a file per process); default a temporary file, removed by
        `kill`.

    """

    def __init__(self, name: str, domain_id: int, params: Optional[Mapping] = None,
                 param_files: Optional[Sequence[str]] = None, extra_args=(),
                 command: Optional[list] = None, log_dir: Optional[str] = None):
        self.name = name
        self.command = ros_command(name, params, param_files, extra_args) \
            if command is None else list(command)
        self._own_log = log_dir is None
        if log_dir is None:
            log = tempfile.NamedTemporaryFile(prefix=f'{name}-', suffix='.log', delete=False)
            self.log = log.name
        else:
            self.log = os.path.join(log_dir, f'{name}-{domain_id}-{len(os.listdir(log_dir))}.log')
            log = open(self.log, 'w')
        with log:
            self.proc = subprocess.Popen(self.command, stdout=log, stderr=subprocess.STDOUT,
                                         stdin=subprocess.DEVNULL, env=ros_env(domain_id),
                                         start_new_session=True)
        self.stopped = False
        """Stopped by `stop`, `interrupt` or `kill` (not ended by itself)."""

    @property
    def pid(self) -> int:
        """Return the process id."""
        return self.proc.pid

    def output(self, tail: Optional[int] = None) -> str:
        """Return what the process printed so far (its last ``tail`` characters)."""
        try:
            with open(self.log, errors='replace') as handle:
                text = handle.read()
        except OSError:
            return ''
        return text if tail is None else text[-tail:]

    def ended(self) -> bool:
        """Return whether the process ended by itself (not stopped here)."""
        return not self.stopped and self.proc.poll() is not None

    def cpu(self) -> float:
        """Return the CPU time of the process so far (s)."""
        return cpu_seconds(self.pid)

    def wait_exit(self, timeout: float = 20.0):
        """Wait for the process to end by itself; return its exit status (None if alive)."""
        try:
            return self.proc.wait(timeout)
        except subprocess.TimeoutExpired:
            return None

    def stop(self, sig=signal.SIGINT, timeout: float = 15.0):
        """Send ``sig``, wait; return the exit status, or None if it hung (then SIGKILL)."""
        self.stopped = True
        if self.proc.poll() is None:
            self.proc.send_signal(sig)
            try:
                self.proc.wait(timeout)
            except subprocess.TimeoutExpired:
                self._kill_group()
                return None
        return self.proc.returncode

    def interrupt(self):
        """
        Send SIGINT to the process group if it still runs: the start of a clean stop.

        Once only: a process already sent its stop signal (`stop`, `interrupt`) is left to
        finish its stop (a second SIGINT is a second Ctrl-C, which `kill` does not send).
        """
        if self.stopped:
            return
        self.stopped = True
        if self.proc.poll() is None:
            try:
                os.killpg(self.proc.pid, signal.SIGINT)
            except ProcessLookupError:
                pass

    def kill(self, grace: float = 5.0):
        """
        End the process group (cleanup): SIGINT, and SIGKILL if it still runs after ``grace``.

        A clean exit, not SIGKILL: a participant killed mid-run leaves Fast DDS's shared-memory
        ports of its domain to be cleaned up by the others, and a participant deleted after
        that crashed its process now and then (SIGSEGV in SharedMemTransport::
        CloseInputChannel, an interprocess mutex, from rcl_node_fini).
        """
        self.interrupt()
        try:
            self.proc.wait(grace)
        except subprocess.TimeoutExpired:
            self._kill_group()
        if self._own_log:
            try:
                os.unlink(self.log)
            except OSError:
                pass

    def _kill_group(self):
        try:
            os.killpg(self.proc.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
        self.proc.wait()
