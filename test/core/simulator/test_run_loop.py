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
The simulator's run (`SimulationLoop`) in one process, on its own thread, without DDS.

Its ports here are the controller core itself (`twbmr_ros.core.controller.supervisor`), fed
every sample the loop publishes and answering at once, as the controller node does over DDS.
So the run the node makes (start-up, lockstep waits, publish periods, pause, step, resets)
is checked against the in-process loop of the two nodes (`_run_nodes`), bit for bit; the DDS
tests keep the wiring, QoS, services and processes.
"""

import threading
import time

from twbmr_ros.core.config_files import node_configs
from twbmr_ros.core.controller import supervisor as core
from twbmr_ros.core.simulator.closed_loop import _run_nodes, received
from twbmr_ros.core.simulator.engine import PAUSED, PLAYING, STOPPED
from twbmr_ros.core.simulator.run_loop import SimulationLoop

NS = 1_000_000_000
COMMANDS = [(stamp, 0.3, 0.4) for stamp in range(0, 3 * NS, NS // 10)]
"""Stamped cmd_vel sent ahead: 0.3 m/s and 0.4 rad/s for 3 s."""


class ControllerPorts:
    """The loop's ports: each robot's controller core answers every imu sample at once."""

    def __init__(self, engine, configs, stop_at=None, answering=True):
        self.engine, self.configs, self.stop_at = engine, configs, stop_at
        self.answering = answering
        self.controllers = []
        for config in configs:
            controller = core.initial_controller(config)
            for stamp_ns, v, w in COMMANDS:
                controller, _ = core.receive_command(config, controller, stamp_ns, v, w, 0)
            self.controllers.append(controller)
        self.queued = [[] for _ in configs]
        self.published, self.afresh, self.lines, self.paused_flags = [], [], [], []
        self.loop = None
        self._woken = threading.Event()

    def wait(self, timeout):
        ready = [i for i, queue in enumerate(self.queued) if queue]
        if not ready:
            self._woken.wait(timeout)
            self._woken.clear()
        return [i for i, queue in enumerate(self.queued) if queue]

    def wake(self):
        self._woken.set()

    def torques(self, index):
        taken, self.queued[index] = self.queued[index], []
        return taken

    def controlled(self, index):
        return self.answering

    def publish(self, sample, again=False):
        self.published.append((sample.step, again))
        for index, config in enumerate(self.configs):
            odometry, wheels, imu = received(self.engine, sample, index)
            controller, sent = self.controllers[index], ()
            if sample.reset[index]:
                controller, _ = core.receive_reset(controller, self.engine.config
                                                   .step_nanoseconds(sample.step))
            for receive, message in ((core.receive_odometry, odometry),
                                     (core.receive_wheels, wheels),
                                     (core.receive_imu, imu)):
                if message is not None and self.answering:
                    controller, output = receive(config, controller, message)
                    sent += output.answers
            self.controllers[index] = controller
            self.queued[index] += [(0.0, torques, stamp) for stamp, torques in sent]
        if self.stop_at is not None and sample.step >= self.stop_at:
            self.loop.stop()

    def clock(self, step):
        pass

    def claim_clock(self):
        pass

    def paused(self, paused):
        self.paused_flags.append(paused)

    def started_afresh(self, index, step):
        self.afresh.append((index, step))

    def reconfigured(self, configs):
        pass

    def log(self, level, text, key=None):
        self.lines.append((level, text))


def loop_of(files=(), stop_at=None, answering=True, **simulator):
    """Return a loop of the nodes' configurations in lockstep, as fast as possible."""
    engine, configs = node_configs(files, simulator=dict(
        {'lockstep': True, 'real_time_factor': 0.0}, **simulator))
    ports = ControllerPorts(engine, configs, stop_at, answering)
    ports.loop = SimulationLoop(engine, ports, engine.names)
    return ports.loop, ports


def running(loop):
    thread = threading.Thread(target=loop.run, daemon=True)
    thread.start()
    return thread


def test_the_run_is_the_nodes_loop_bit_for_bit_on_realistic_robots():
    steps = 2500
    loop, ports = loop_of(['realistic.yaml'], stop_at=steps,
                          robots=['left_robot', 'right_robot'],
                          **{'right_robot.initial_state.pitch': 0.05})
    loop.run()
    engine, configs = node_configs(['realistic.yaml'], simulator={
        'lockstep': True, 'robots': ['left_robot', 'right_robot'],
        'right_robot.initial_state.pitch': 0.05})
    state, _ = _run_nodes(engine, configs, steps, COMMANDS)
    state, _ = engine.sample(state)     # the loop measured the sample it stopped at
    assert loop.state.step == state.step == steps
    for ran, reference in zip(loop.state.robots, state.robots):
        assert ran.sim == reference.sim
        assert ran.sensing.imu == reference.sensing.imu
    assert loop.state.robots[0].sim.state.velocity > 0.2        # it drove, upright
    assert not any(robot.sim.fallen for robot in loop.state.robots)
    assert loop.state.unanswered == 0 and loop.stats['resends'] == 0
    assert any(level == 'info' and text.startswith(
        "every robot's controller answered the first sample after") for level, text in
        ports.lines)


def test_paused_it_steps_whole_publish_periods_and_stopping_resets_the_time():
    loop, ports = loop_of(start_paused=True)
    thread = running(loop)
    try:
        outcome = loop.run_steps(3)
        assert (outcome.kind, outcome.done) == ('ok', 3)
        per_publish = loop.engine.steps_per_publish
        assert loop.state.step == 3 * per_publish and loop.state.steps_done == 3
        assert loop.simulation_state() == PAUSED and ports.paused_flags[:1] == [True]
        stop = loop.set_simulation_state(STOPPED)
        assert stop.outcome == 'ok' and loop.state.step == 0
        assert loop.simulation_state() == STOPPED
        refused = loop.set_simulation_state(PAUSED)     # the standard's incorrect transition
        assert refused.outcome == 'incorrect' and loop.simulation_state() == STOPPED
        assert loop.run_steps(1).done == 1 and loop.state.step == per_publish
        assert loop.simulation_state() == PAUSED        # a step leaves a stop paused
        assert loop.set_simulation_state(PLAYING).outcome == 'ok'
        refusal = loop.run_steps(1)
        assert refusal.kind == 'running' and 'pause it first' in refusal.message
    finally:
        loop.stop()
        thread.join(10.0)
    assert not thread.is_alive()


def test_one_run_of_steps_at_a_time_ended_by_a_cancel_a_stop_or_playing():
    loop, ports = loop_of(start_paused=True)
    thread = running(loop)
    per_publish = loop.engine.steps_per_publish
    try:
        def long_run(cancel=None):
            """Start a run of uint32 max steps on a thread; return its steps and outcome."""
            seen, outcome = [], []
            runner = threading.Thread(target=lambda: outcome.append(loop.run_steps(
                2 ** 32 - 1, seen.append, cancel and cancel.is_set)), daemon=True)
            runner.start()
            while len(seen) < 3:
                threading.Event().wait(0.005)
            return seen, outcome, runner

        cancel = threading.Event()
        seen, outcome, runner = long_run(cancel)
        busy = loop.run_steps(1)
        assert busy.kind == 'busy' and busy.done == 0 and 'under way' in busy.message
        cancel.set()
        runner.join(10.0)
        cancelled = outcome[0]
        assert cancelled.kind == 'cancelled' and cancelled.done >= len(seen) >= 3
        assert seen == list(range(1, len(seen) + 1))
        # The steps not begun were retracted: the physics holds after the last one done.
        assert loop.state.steps_done == loop.state.steps_requested == cancelled.done
        assert loop.state.step == cancelled.done * per_publish
        assert loop.stats['steps_refused'] == 1
        # A stop ends a run (and resets); so does playing.
        _, outcome, runner = long_run()
        assert loop.set_simulation_state(STOPPED).outcome == 'ok'
        runner.join(10.0)
        assert outcome[0].kind == 'failed' and 'stopped after' in outcome[0].message
        assert loop.simulation_state() == STOPPED and loop.state.step == 0
        _, outcome, runner = long_run()
        assert loop.set_simulation_state(PLAYING).outcome == 'ok'
        runner.join(10.0)
        assert outcome[0].kind == 'failed' and 'left the pause after' in outcome[0].message
    finally:
        loop.stop()
        thread.join(10.0)
    assert not thread.is_alive()


def test_a_reset_asked_for_while_running_is_done_at_a_publish_period_and_published():
    loop, ports = loop_of(**{'initial_state.pitch': 0.02})
    thread = running(loop)
    try:
        while loop.state.step < 400:    # (it runs as fast as it can)
            threading.Event().wait(0.01)
        assert loop.request_reset(wait=True)
        assert ports.afresh and ports.afresh[0][0] == 0
        index, step = ports.afresh[0]
        assert step % loop.engine.steps_per_publish == 0 and step >= 400
        assert ('info', f'the robot: reset to the initial state at t = {step / 1000:.3f} s') \
            in ports.lines
    finally:
        loop.stop()
        thread.join(10.0)
    assert not thread.is_alive()


def test_without_a_controller_it_starts_after_the_startup_timeout_and_says_whose():
    loop, ports = loop_of(stop_at=50, answering=False, startup_timeout=0.2)
    loop.run()
    assert loop.state.step >= 50        # it went on without: nothing waits for nobody
    assert ('warning', 'no controller answered the first sample of the robot within '
            'startup_timeout 0.2 s: starting without') in ports.lines


class SilentAfter(ControllerPorts):
    """A controller that answers the first ``answers`` samples and then no more."""

    def __init__(self, *args, answers=3, **kwargs):
        super().__init__(*args, **kwargs)
        self.answers = answers

    def publish(self, sample, again=False):
        if len(self.published) >= self.answers:
            self.answering = False      # still there (a publisher), silent
        super().publish(sample, again)

    def controlled(self, index):
        return True


def test_a_silent_controller_is_waited_for_lockstep_timeout_then_gone_on_from_and_counted():
    engine, configs = node_configs((), simulator={'lockstep': True, 'real_time_factor': 0.0,
                                                  'lockstep_timeout': 0.05})
    ports = SilentAfter(engine, configs, stop_at=40, answers=3)
    loop = ports.loop = SimulationLoop(engine, ports, engine.names)
    loop.run()
    published = [step for step, again in ports.published if not again]
    assert published == list(range(0, 45, 5))      # it went on, sample after sample
    # Every sample after the three answered was waited for and gone on from, but the last
    # (the run stopped there).
    assert loop.state.unanswered == len(published) - 3 - 1
    warnings = [text for level, text in ports.lines if level == 'warning']
    assert len(warnings) == 1 and 'lockstep_timeout 0.05 s' in warnings[0], warnings


class PlainNode(ControllerPorts):
    """
    A user's first controller: a plain rclpy node (use_sim_time false).

    It answers every sample, but stamps its commands with its own clock: ``stamp(sample
    stamp)`` gives the stamp it writes (the wall clock, 1 s ahead, or 0).
    """

    def __init__(self, *args, stamp, gone_at=None, **kwargs):
        super().__init__(*args, **kwargs)
        self.stamp, self.gone_at = stamp, gone_at

    def torques(self, index):
        return [(received, torques, self.stamp(stamp))
                for received, torques, stamp in super().torques(index)]

    def controlled(self, index):
        return self.gone_at is None or time.monotonic() < self.gone_at


def plain_loop(stamp, gone_at=None, **simulator):
    engine, configs = node_configs((), simulator=dict({'real_time_factor': 0.0}, **simulator))
    ports = PlainNode(engine, configs, stamp=stamp, gone_at=gone_at)
    ports.loop = SimulationLoop(engine, ports, engine.names)
    return ports.loop, ports


def wait_until(predicate, timeout=20.0):
    end = time.monotonic() + timeout
    while time.monotonic() < end and not predicate():
        threading.Event().wait(0.01)
    return predicate()


def said(ports, level, text):
    return [line for kind, line in ports.lines if kind == level and text in line]


def test_free_running_commands_stamped_on_another_clock_are_applied_and_said_once():
    # get_clock().now() of a node without use_sim_time: the wall clock, decades ahead.
    loop, ports = plain_loop(lambda stamp: time.time_ns(), startup_timeout=5.0)
    ports.stop_at = 200
    loop.run()
    assert loop.state.step >= 200     # it counted as an answer: the start-up is over
    assert said(ports, 'info', "every robot's controller answered the first sample")
    robot = loop.state.robots[0]
    assert robot.command.torques != (0.0, 0.0) and robot.answered_ns <= 200 * 10**6
    lines = said(ports, 'info', 'ahead of the simulation time')
    assert len(lines) == 1 and 'applied as it arrives' in lines[0], ports.lines
    assert 'use_sim_time' in lines[0] and 'torques_ahead' in lines[0]
    assert loop.robot_stats[0]['torques_ahead'] >= 40


def test_in_lockstep_a_command_stamped_ahead_is_refused_said_once_and_the_wait_seen():
    # One second ahead of the sample: it answers no sample.  In lockstep the simulation
    # waits (as long as the publisher is there), says why, and /diagnostics sees the wait.
    loop, ports = plain_loop(lambda stamp: stamp + NS, lockstep=True, startup_timeout=0.2)
    thread = running(loop)
    try:
        assert wait_until(lambda: loop.waited(0) > 0.0), ports.lines
        assert wait_until(lambda: said(ports, 'info', 'start-up: waited'))
        assert loop.state.step == 0 and loop.state.robots[0].answered_ns < 0
        refused = said(ports, 'warning', 'ahead of the simulation time')
        assert len(refused) == 1 and 'refused' in refused[0] and 'use_sim_time' in refused[0]
        note = said(ports, 'info', 'start-up: waited')[0]
        assert "the robot's controller (its wheel_torques has a publisher)" in note
        assert 'none of them an answer (the newest stamped t = 1.000 s)' in note
        assert loop.robot_stats[0]['torques_ahead'] > 1
    finally:
        loop.stop()
        thread.join(10.0)
    assert not thread.is_alive() and loop.waited(0) == 0.0
    assert not said(ports, 'warning', 'starting without')


def test_a_lockstep_wait_for_a_controller_is_said_and_so_is_its_publisher_gone():
    # A controller that stamps every command 0 answers the first sample only; then it is
    # killed: its publisher stays (DDS drops it later), the wait is said after WAIT_NOTE,
    # and when the publisher is gone the run goes on and says so (paced at real time: the
    # wait said, pacing starts afresh, without a resync warning).
    gone_at = time.monotonic() + 2.0
    loop, ports = plain_loop(lambda stamp: 0, gone_at=gone_at, lockstep=True,
                             startup_timeout=5.0, real_time_factor=1.0)
    thread = running(loop)
    try:
        assert wait_until(lambda: loop.waited(0) > 0.0), ports.lines
        assert loop.state.step == loop.engine.steps_per_imu    # held at t = 0.005
        assert wait_until(lambda: said(ports, 'warning', 'lockstep: waited'))
        note = said(ports, 'warning', 'lockstep: waited')[0]
        assert "the robot's controller (its wheel_torques has a publisher) to answer " \
            't = 0.005 s' in note, note
        assert 'the newest stamped t = 0.000 s' in note and 'use_sim_time' in note
        assert 'kill -9' in note and 'lockstep_timeout 0' in note
        assert wait_until(lambda: loop.state.step > 100), ports.lines
    finally:
        loop.stop()
        thread.join(10.0)
    assert not thread.is_alive()
    gone = said(ports, 'warning', 'lockstep: stopped waiting for the robot after')
    assert len(gone) == 1 and 'no publisher any more' in gone[0], ports.lines
    assert len(said(ports, 'warning', 'lockstep: waited')) == 1
    assert not said(ports, 'warning', 'behind real_time_factor')


class Late(ControllerPorts):
    """A controller that is there (its publisher matched) but answers only from ``ready``."""

    def __init__(self, *args, ready, **kwargs):
        super().__init__(*args, **kwargs)
        self.ready = ready

    def publish(self, sample, again=False):
        self.answering = time.monotonic() >= self.ready
        super().publish(sample, again)

    def controlled(self, index):
        return True


def test_a_controller_there_that_answers_after_the_startup_timeout_is_waited_for():
    # A law that imports a large library: its node exists (wheel_torques matched) for
    # seconds before it answers.  Free running, the robot would fall if it started without.
    engine, configs = node_configs((), simulator={
        'real_time_factor': 0.0, 'startup_timeout': 0.2, 'initial_state.pitch': 0.05})
    ports = Late(engine, configs, stop_at=1500, ready=time.monotonic() + 1.5)
    loop = ports.loop = SimulationLoop(engine, ports, engine.names)
    loop.run()
    assert not said(ports, 'warning', 'starting without'), ports.lines
    note = said(ports, 'info', 'start-up: waited')
    assert len(note) == 1 and "the robot's controller (its wheel_torques has a publisher)" \
        in note[0] and 'startup_timeout 0.2 s' in note[0], ports.lines
    assert said(ports, 'info', "every robot's controller answered the first sample after")
    assert loop.state.step >= 1500 and not loop.state.robots[0].sim.fallen


def test_wheel_slip_and_a_lateral_skid_are_said_once_each_time_they_begin():
    # mu 0.15, at 1 m/s turning at 2 rad/s: v psi' = 2 m/s^2 is past the friction circle
    # (mu g = 1.47 m/s^2), and the controller's first answers ask more than the wheels grip
    loop, ports = loop_of(stop_at=200, **{'terrain.friction': 0.15,
                                          'initial_state.velocity': 1.0,
                                          'initial_state.yaw_rate': 2.0})
    loop.run()
    slips, skids, _ = loop.state.robots[0].slip
    slip_lines = [text for level, text in ports.lines if 'wheel slip:' in text]
    skid_lines = [text for level, text in ports.lines if 'lateral skid' in text]
    assert slips >= 1 and skids == 1 and len(skid_lines) == 1
    assert 1 <= len(slip_lines) <= slips
    assert 'terrain.friction 0.15' in slip_lines[0] and 'wheel odometry' in slip_lines[0]
    assert all(level == 'warning' for level, text in ports.lines
               if 'wheel slip:' in text or 'lateral skid' in text)
    # on a ground that grips, not a word of it
    loop, ports = loop_of(stop_at=200, **{'initial_state.velocity': 1.0,
                                          'initial_state.yaw_rate': 2.0})
    loop.run()
    assert not [text for _, text in ports.lines if 'slip' in text or 'skid' in text]


def test_a_wheel_lift_off_is_said_once_each_time_it_begins():
    # At 4 m/s turning at 4 rad/s the turn's centrifugal moment takes all the load off the
    # inner wheel (v psi' = 16 m/s^2, above g d / (2 (r + l)) = 8.5 m/s^2): a warning, once
    # per lift-off begun; the default turn of this file (0.12 m/s^2) lifts nothing.
    loop, ports = loop_of(stop_at=100, **{'initial_state.velocity': 4.0,
                                          'initial_state.yaw_rate': 4.0})
    loop.run()
    lifted = [(level, text) for level, text in ports.lines if 'wheel lift-off' in text]
    count = loop.state.robots[0].lift_off[0]
    assert count >= 1 and len(lifted) == count
    assert all(level == 'warning' for level, _ in lifted)
    assert 'left wheel carries no load' in lifted[0][1] and 'not physical' in lifted[0][1]
    loop, ports = loop_of(stop_at=100)
    loop.run()
    assert loop.state.robots[0].lift_off == (0, False)
    assert not [text for _, text in ports.lines if 'lift-off' in text]
