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
``make demo``: the simulator, the controller and a scripted drive as separate processes.

Starts ``simulator`` and ``controller`` from the install tree with the installed config files
(exactly what ``ros2 run twbmr_ros ...`` runs), records every topic to a rosbag2 mcap
directory (``ros2 bag record -a`` where ``ros2 bag`` works, else the package's rosbags-based
``record``), plays config/demo_drive.yaml with ``drive``, then stops everything and plots the
bag to a PNG.

The bag holds every topic from the first sample: the simulator starts paused
(``start_paused``, its first sample published again every 0.5 s), the drive is started, and
the simulator runs only once the recorder subscribes to every topic the three publish (and
the paused sample was published once more after that).  It runs in the user's
``ROS_DOMAIN_ID`` (an RViz of theirs sees it), or, where none is set, in a domain no other
process on this machine uses, with discovery on localhost only.
"""

import argparse
import os
import random
import shutil
import signal
import socket
import subprocess
import sys
import time

from ament_index_python.packages import get_package_prefix, get_package_share_directory

from .plot import plot_series, read_bag, summary

DOMAIN_IDS = range(1, 102)
"""The domains chosen from where ROS_DOMAIN_ID is not set (0 is every user's default; up to
101 the ports of a domain stay clear of Linux's ephemeral ports)."""
PARTICIPANT_IDS = 120
"""Participants per domain whose ports tell that a domain is in use (Fast DDS's limit)."""
NODES = ('twbmr_simulator', 'twbmr_controller', 'twbmr_drive')
"""The nodes whose topics the bag must hold from the first sample."""
RECORDERS = {'ros2 bag': 'rosbag2_recorder', 'record': 'twbmr_record'}
"""The recorder's node name, by recorder."""
START_TIMEOUT = 60.0   # s of wall time for the recorder to subscribe to every topic
DRIVE_TIMEOUT = 300.0  # s of wall time for the drive script


class DemoError(RuntimeError):
    """Something the demo cannot go on with; the message says what and where to look."""


def domain_in_use(domain_id: int) -> bool:
    """
    Return whether a DDS participant on this machine uses ``domain_id``.

    Each participant of a domain listens on its own unicast discovery port of the RTPS port
    mapping (Fast DDS and Cyclone DDS alike, whatever the discovery range): 7400 + 250
    domain + 10 + 2 participant.  One of them taken is a domain in use.
    """
    base = 7400 + 250 * int(domain_id) + 10
    for participant in range(PARTICIPANT_IDS):
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
            try:
                probe.bind(('', base + 2 * participant))
            except OSError:
                return True
    return False


def demo_environment(environ) -> tuple:
    """
    Return the environment of the demo's processes and a line saying which domain and why.

    Parameters
    ----------
    environ : mapping
        The user's environment.  A ``ROS_DOMAIN_ID`` set there is kept, with the user's
        discovery settings; otherwise a domain that no other process on this machine uses
        (`domain_in_use`) is chosen, with discovery on localhost only.

    Raises
    ------
    DemoError
        If ROS_DOMAIN_ID is not a domain id, or every domain of `DOMAIN_IDS` is in use.

    """
    env = dict(environ, PYTHONUNBUFFERED='1')
    given = environ.get('ROS_DOMAIN_ID', '').strip()
    if given:
        if not given.isdigit() or int(given) > 232:
            raise DemoError(f'ROS_DOMAIN_ID={given!r} is not a ROS domain id (an integer, 0 '
                            'to 232; 0 to 101 on Linux): set another, or unset it')
        return env, f'ROS_DOMAIN_ID={given} (yours, from the environment)'
    for domain in random.sample(DOMAIN_IDS, len(DOMAIN_IDS)):
        if not domain_in_use(domain):
            env.update(ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
            return env, (f'ROS_DOMAIN_ID={domain} (none set: a domain no other process here '
                         f'uses, localhost only; `export ROS_DOMAIN_ID={domain}` before '
                         'starting RViz to see the robot, or set yours before make demo)')
    raise DemoError(f'every ROS domain {DOMAIN_IDS.start} to {DOMAIN_IDS.stop - 1} is in use '
                    'on this machine: set ROS_DOMAIN_ID')


def ros2_bag(env) -> tuple:
    """
    Return whether ``ros2 bag record`` works here, and why not.

    ``ros2`` alone is not enough: ros2cli without rosbag2 has no ``bag`` verb (its
    ``ros2 bag`` exits 2 with "invalid choice: 'bag'").
    """
    if shutil.which('ros2', path=env.get('PATH')) is None:
        return False, 'no ros2 on PATH'
    try:
        done = subprocess.run(['ros2', 'bag', 'record', '--help'], env=env, timeout=60,
                              stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                              stderr=subprocess.PIPE, text=True)
    except (OSError, subprocess.TimeoutExpired) as error:
        return False, f'ros2 bag record --help failed: {error}'
    if done.returncode != 0:
        lines = done.stderr.strip().splitlines() or ['']
        return False, f'ros2 bag record --help exited {done.returncode}: {lines[-1][:160]}'
    return True, ''


def _start(command, env, log_path):
    log = open(log_path, 'w')
    return subprocess.Popen(command, stdout=log, stderr=subprocess.STDOUT, env=env,
                            stdin=subprocess.DEVNULL, start_new_session=True), log


def _stop(procs, timeout=15.0):
    """Send SIGINT to every process still running, then wait; return their exit statuses."""
    for proc in procs:
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
    codes = []
    deadline = time.monotonic() + timeout
    for proc in procs:
        try:
            codes.append(proc.wait(max(0.0, deadline - time.monotonic())))
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
            codes.append(-9)
    return codes


def _tail(path, lines=3):
    try:
        with open(path, errors='replace') as handle:
            return ' | '.join(handle.read().strip().splitlines()[-lines:])
    except OSError:
        return ''


class _Watch:
    """The demo's own node: sees what the recorder subscribes to and unpauses the simulator."""

    def __init__(self, domain_id: int, recorder: str):
        import rclpy
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.qos import qos_profile_sensor_data
        from rclpy.signals import SignalHandlerOptions
        from rosgraph_msgs.msg import Clock
        from std_srvs.srv import SetBool
        self.context = Context()
        rclpy.init(args=[], context=self.context, domain_id=domain_id,
                   signal_handler_options=SignalHandlerOptions.NO)
        self.node = rclpy.create_node('twbmr_demo', context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.recorder = recorder
        self.clocks = 0
        self.node.create_subscription(Clock, '/clock', self._on_clock, qos_profile_sensor_data)
        self.pause = self.node.create_client(SetBool, '/twbmr_simulator/pause')
        self._request = SetBool.Request

    def _on_clock(self, msg):
        self.clocks += 1

    def spin(self, timeout=0.1):
        """Take what arrived, waiting at most ``timeout`` s."""
        self.executor.spin_once(timeout_sec=timeout)

    def unrecorded(self, nodes) -> list:
        """Return what the recorder does not record yet: topics of ``nodes``, missing nodes."""
        from rclpy.topic_or_service_is_hidden import topic_or_service_is_hidden
        node, missing, seen = self.node, [], set()
        for topic, _ in node.get_topic_names_and_types():
            if topic_or_service_is_hidden(topic):
                continue
            publishers = {info.node_name for info in node.get_publishers_info_by_topic(topic)}
            seen |= publishers
            if publishers & set(nodes) and not any(
                    info.node_name == self.recorder
                    for info in node.get_subscriptions_info_by_topic(topic)):
                missing.append(topic)
        return missing + [f'node {name}' for name in nodes if name not in seen]

    def run_simulator(self, timeout=20.0):
        """Unpause the simulator; raise DemoError if it does not answer yes."""
        if not self.pause.wait_for_service(timeout_sec=timeout):
            raise DemoError(f'/twbmr_simulator/pause not there after {timeout:g} s')
        future = self.pause.call_async(self._request(data=False))
        self.executor.spin_until_future_complete(future, timeout_sec=timeout)
        if not future.done() or not future.result().success:
            raise DemoError('the simulator did not start running: ' + (
                future.result().message if future.done() else f'no answer in {timeout:g} s'))

    def close(self):
        """Destroy the node and its context."""
        self.executor.shutdown()
        self.node.destroy_node()
        self.context.try_shutdown()


def _ended(processes, output):
    """Return a line for each process of ``processes`` that ended already, with its log."""
    lines = []
    for name, (proc, log) in processes.items():
        if proc.poll() is not None:
            tail = _tail(os.path.join(output, f'{name}.log')) if log is not None else ''
            lines.append(f'{name} exited {proc.returncode}' + (f' ({tail})' if tail else ''))
    return lines


def _wait_recorded(watch, processes, output, nodes, republished=0):
    """
    Wait until the recorder records every topic of ``nodes``.

    With ``republished``, until the paused sample was then published that many times more:
    twice makes sure that one of them was published after the recorder subscribed (the
    first may have been on its way already), so the bag has it.
    """
    deadline = time.monotonic() + START_TIMEOUT
    clocks = None           # /clock count when everything was first seen recorded
    while True:
        ended = _ended(processes, output)
        if ended:
            raise DemoError('before the drive started: ' + '; '.join(ended))
        missing = watch.unrecorded(nodes)
        if missing:
            clocks = None
        elif clocks is None:
            clocks = watch.clocks
        if clocks is not None and watch.clocks >= clocks + republished:
            return
        if time.monotonic() > deadline:
            raise DemoError(f'after {START_TIMEOUT:g} s the recorder ({watch.recorder}) does '
                            f'not record {", ".join(missing) or "the paused sample"} (see '
                            f'{output}/record.log)')
        watch.spin(0.1)


def _interrupt(signum, frame):
    raise KeyboardInterrupt


def main(args=None):
    """Run the demo; exit 0 when every process ended cleanly and the robot stayed up."""
    parser = argparse.ArgumentParser(prog='demo', description=__doc__.splitlines()[1])
    parser.add_argument('--output', default='demo_output', help='folder for bag, PNG, logs')
    parser.add_argument('--script', help='drive script (default: config/demo_drive.yaml)')
    parser.add_argument('--config', default='', metavar='NAME',
                        help='an extra parameter file config/NAME.yaml given last to both '
                        'nodes, e.g. realistic (sensor noise, motors, the estimator)')
    options = parser.parse_args(args)
    share = get_package_share_directory('twbmr_ros')
    lib = os.path.join(get_package_prefix('twbmr_ros'), 'lib', 'twbmr_ros')
    config = os.path.join(share, 'config')
    script = options.script or os.path.join(config, 'demo_drive.yaml')
    extra = []
    if options.config:
        extra_file = os.path.join(config, f'{options.config}.yaml')
        if not os.path.isfile(extra_file):
            parser.error(f'--config {options.config}: no {extra_file}')
        extra = ['--params-file', extra_file]
    try:
        env, domain_line = demo_environment(os.environ)
    except DemoError as error:
        print(f'demo: {error}', file=sys.stderr)
        return 2
    output = os.path.abspath(options.output)
    bag = os.path.join(output, 'demo_bag')
    os.makedirs(output, exist_ok=True)
    if os.path.exists(bag):
        shutil.rmtree(bag)

    def node(name, *more):
        return [os.path.join(lib, name), '--ros-args', '--params-file',
                os.path.join(config, 'robot.yaml'), '--params-file',
                os.path.join(config, f'{name}.yaml')] + extra + list(more)

    works, why_not = ros2_bag(env)
    if works:
        recorder, recorder_cmd = 'ros2 bag', ['ros2', 'bag', 'record', '-a', '-s', 'mcap',
                                              '--use-sim-time', '-o', bag]
    else:
        recorder, recorder_cmd = 'record', [os.path.join(lib, 'record'), '--output', bag]
    print(f'demo: {domain_line}; output in {output}', flush=True)
    print(f'demo: recording with {recorder}'
          + (f' ({why_not})' if not works and why_not != 'no ros2 on PATH' else ''),
          flush=True)
    processes, failed, drive = {}, [], None
    watch = None
    signal.signal(signal.SIGTERM, _interrupt)
    try:
        for name, command in (('record', recorder_cmd),
                              ('simulator', node('simulator', '-p', 'start_paused:=true')),
                              ('controller', node('controller'))):
            processes[name] = _start(command, env, os.path.join(output, f'{name}.log'))
            print(f'demo: started {name}: {" ".join(command)}', flush=True)
        os.environ.update(env)      # (the discovery range of the demo's own node)
        watch = _Watch(int(env['ROS_DOMAIN_ID']), RECORDERS[recorder])
        _wait_recorded(watch, processes, output, NODES[:2])
        # (--subscribers 2: the controller and the recorder; it starts once the clock runs)
        drive_cmd = [os.path.join(lib, 'drive'), '--script', script, '--subscribers', '2']
        drive = subprocess.Popen(drive_cmd, env=env, stdin=subprocess.DEVNULL,
                                 start_new_session=True)
        print(f'demo: driving: {" ".join(drive_cmd)}', flush=True)
        _wait_recorded(watch, dict(processes, drive=(drive, None)), output, NODES,
                       republished=2)
        watch.run_simulator()
        print('demo: every topic is recorded; the simulator runs', flush=True)
        started = time.monotonic()
        while drive.poll() is None:
            ended = _ended(processes, output)
            if ended:
                raise DemoError('during the drive: ' + '; '.join(ended))
            if time.monotonic() - started > DRIVE_TIMEOUT:
                raise DemoError(f'the drive did not finish in {DRIVE_TIMEOUT:g} s')
            watch.spin(0.5)
        print(f'demo: drive finished (exit {drive.returncode}) after '
              f'{time.monotonic() - started:.1f} s', flush=True)
        if drive.returncode != 0:
            failed.append(f'drive exited {drive.returncode}')
    except DemoError as error:
        failed.append(str(error))
    except KeyboardInterrupt:
        failed.append('interrupted')
    finally:
        if watch is not None:
            watch.close()
        if drive is not None and drive.poll() is None:
            _stop([drive])
        # (all at once: the recorder finishes the bag while the nodes stop)
        codes = _stop([proc for proc, _ in processes.values()])
        for (name, (_, log)), code in zip(processes.items(), codes):
            log.close()
            if code != 0 and not failed:
                failed.append(f'{name} exited {code} (see {output}/{name}.log)')
    try:
        series = read_bag(bag)
    except Exception as error:  # noqa: B902 - rosbags' errors have no common base
        print(f'demo: FAILED: {"; ".join(failed) + "; " if failed else ""}no readable bag '
              f'{bag}: {error}', file=sys.stderr)
        return 1
    png = os.path.join(output, 'demo.png')
    plot_series(series, png, title='twbmr_ros demo: simulator + controller + drive script'
                + (f' ({options.config}.yaml)' if options.config else ''))
    facts = summary(series)
    with open(os.path.join(output, 'simulator.log')) as handle:
        if 'fell' in handle.read():
            failed.append('the robot fell')
    print(f'demo: recorded {bag} ({len(series["t_imu"])} imu samples over '
          f'{facts["duration"]:.1f} s of simulation time)')
    print(f'demo: worst |pitch| {facts["worst_pitch"]:.3f} rad, distance travelled '
          f'{facts["distance"]:.2f} m')
    if facts['wheel_slips'] is not None:
        print(f'demo: {facts["wheel_slips"]} wheel slips (the simulator\'s /diagnostics; '
              'the plot shades the seconds they fell in)')
    print(f'demo: plot written to {png}')
    print(f'demo: replay it in the browser: ros2 run twbmr_ros view --bag {bag}')
    if failed:
        print('demo: FAILED: ' + '; '.join(failed), file=sys.stderr)
        return 1
    print('demo: OK')
    return 0


if __name__ == '__main__':
    sys.exit(main())
