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

"""Smoke test: the installed simulator starts, publishes, and stops cleanly over DDS."""

import signal
import subprocess
import sys
import time

from helpers import stamp_seconds
from nav_msgs.msg import Odometry


def test_simulator_publishes_and_stops(ros):
    sim = ros.start('simulator', params={'startup_timeout': 0.0})
    probe = ros.probe()
    odom = probe.collect(Odometry, 'odom')
    assert probe.spin_until(lambda: len(odom) >= 20, 20.0), sim.output()
    stamps = [stamp_seconds(m.header.stamp) for m in odom]
    assert all(b > a for a, b in zip(stamps, stamps[1:]))
    assert sim.stop() == 0
    assert 'Traceback' not in sim.output()


def test_a_second_ctrl_c_during_the_stop_still_exits_cleanly(ros):
    """
    Two SIGINTs close together (Ctrl-C pressed twice): the nodes still exit 0, no traceback.

    The second lands while the first stop runs (the threads being joined, the node being
    destroyed); it must not cut that short, which ended the process with SIGABRT at exit.
    """
    for gap in (0.0, 0.02, 0.1):
        sim = ros.start('simulator', params={'lockstep': True, 'real_time_factor': 2.0})
        ctl = ros.start('controller')
        probe = ros.probe()
        odom = probe.collect(Odometry, 'odom')
        assert probe.spin_until(lambda: len(odom) >= 50, 30.0), sim.output() + ctl.output()
        for process in (ctl, sim):
            process.proc.send_signal(signal.SIGINT)
        time.sleep(gap)
        for process in (ctl, sim):
            if process.proc.poll() is None:
                process.proc.send_signal(signal.SIGINT)
        for process in (ctl, sim):
            status = process.wait_exit(20.0)
            assert status == 0, (gap, process.name, status, process.output())
            assert 'Traceback' not in process.output(), process.output()
        probe.close()
        ros.probes.remove(probe)


def test_signals_during_the_stop_neither_interrupt_it_nor_deadlock_in_the_handler():
    # After the first SIGINT every signal finds the stop under way: no second
    # KeyboardInterrupt, and no lock taken in the handler (a handler that ran while the main
    # thread held STOPPING's lock waited for it for ever: a node hung at a double Ctrl-C).
    script = ('import os, signal, threading\n'
              'from twbmr_ros.ros import node_main\n'
              'node_main.install_stop_handlers()\n'
              'try:\n'
              '    os.kill(os.getpid(), signal.SIGINT)\n'
              '    threading.Event().wait(10.0)\n'
              '    raise SystemExit("the first SIGINT did not interrupt")\n'
              'except KeyboardInterrupt:\n'
              '    pass\n'
              'def send():\n'
              '    for _ in range(20000):\n'
              '        os.kill(os.getpid(), signal.SIGINT)\n'
              'sender = threading.Thread(target=send)\n'
              'sender.start()\n'
              'sets = 0\n'
              'while not sets or sender.is_alive():\n'
              '    node_main.STOPPING.mark()\n'
              '    sets += 1\n'
              'sender.join()\n'
              'node_main.hold_further_signals()\n'
              'os.kill(os.getpid(), signal.SIGINT)\n'
              'print("stopped", sets, node_main.STOPPING.is_set())\n')
    done = subprocess.run([sys.executable, '-c', script], capture_output=True, text=True,
                          timeout=30.0)        # (a deadlock in the handler would hang it)
    assert done.returncode == 0, done.stdout + done.stderr
    words = done.stdout.split()
    assert words[0] == 'stopped' and words[2] == 'True', done.stdout
    assert done.stderr == '', done.stderr


def test_a_stop_that_hangs_still_ends_the_process_with_0_and_says_why():
    # The stop's safety net (node_main.stop_deadline), on a stop that never ends.
    script = ('import time\n'
              'from twbmr_ros.ros import node_main\n'
              'node_main.STOP_DEADLINE = 0.2\n'
              'node_main.stop_deadline("hanging_node")\n'
              'time.sleep(60.0)\n')
    done = subprocess.run([sys.executable, '-c', script], capture_output=True, text=True,
                          timeout=50.0)        # (it would sleep 60 s)
    assert done.returncode == 0, done.stderr
    assert '[ERROR] [hanging_node]: the stop did not end within 0.2 s' in done.stderr
    assert 'Traceback' not in done.stderr
