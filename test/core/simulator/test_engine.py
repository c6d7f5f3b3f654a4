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
The simulator's engine and the nodes' loop in one process, without DDS.

What the simulator node does is the engine's (`twbmr_ros.core.simulator.engine`): the answer rule,
resets, pause and step, the start-up wait, the sensor delay, the IMU's own rate, several
robots.  Here each is checked on the engine itself and through `_run_nodes` (the engine and
the controller core as the nodes run them); the DDS tests keep the wiring, QoS, services and
processes.
"""

import math

from helpers import STATE_FEEDBACK_LAW, write_module
import numpy as np
import pytest

from twbmr_ros.core.config_files import configs_from_parameters, node_configs, node_parameters
from twbmr_ros.core.controller.samples import ImuSample, OdometrySample
from twbmr_ros.core.controller.supervisor import (initial_controller, NOTHING, PAIRING_WAIT, poll,
                                                  receive_imu, receive_odometry, receive_wheels,
                                                  start_up_lines, status_values, watchdog)
from twbmr_ros.core.physics.model import State
from twbmr_ros.core.simulator.batch import _nodes_batch
from twbmr_ros.core.simulator.closed_loop import _run_nodes, received
from twbmr_ros.core.simulator.engine import simulation_status
from twbmr_ros.core.simulator.scenario import (_run_manoeuvre, ManoeuvreError, simulate,
                                               spin_impulse)
from twbmr_ros.core.simulator.simulation import TimedInput

NS = 1_000_000_000


def drive(v, w, until_s, every_ns=NS // 10):
    """Stamped cmd_vel ``(stamp, v, w)`` from 0 to ``until_s`` (s)."""
    return [(stamp, v, w) for stamp in range(0, int(until_s * NS), every_ns)]


def lockstep(files=(), **simulator):
    return node_configs(files, simulator=dict({'lockstep': True}, **simulator))


def test_the_answer_to_a_sample_acts_from_the_next_physics_step():
    engine, _ = lockstep(**{'initial_state.pitch': 0.05})
    start = engine.start()
    start, _ = engine.sample(start)
    answered = engine.take_torques(start, 0, (5.0, 5.0), 0, 1)
    assert not engine.waiting(answered, 0) and engine.waiting(start, 0)
    idle = engine.integrate(start, 2)
    one, two = engine.integrate(answered, 1), engine.integrate(answered, 2)
    # The first step (from the sample) runs on the old command; the second on the answer.
    assert one.robots[0].sim.state == engine.integrate(start, 1).robots[0].sim.state
    assert two.robots[0].sim.state.velocity > idle.robots[0].sim.state.velocity
    # An older answer that comes late does not replace a newer one.
    newer = engine.take_torques(answered, 0, (1.0, 1.0), -1, 1)
    assert newer.robots[0].answer == ((5.0, 5.0), 0)


def test_free_running_a_command_acts_whatever_its_stamp_in_lockstep_one_ahead_is_refused():
    # A node without use_sim_time stamps with the wall clock: decades ahead.
    wall_ns = 1_766_000_000 * NS
    for lockstep_on in (False, True):
        engine, _ = node_configs((), simulator={'lockstep': lockstep_on})
        state, _ = engine.sample(engine.integrate(engine.start(), 5))
        assert engine.stamped_ahead(state, 0, wall_ns)
        assert not engine.stamped_ahead(state, 0, 5 * 10 ** 6)
        taken = engine.take_torques(state, 0, (1.0, -1.0), wall_ns, 5)
        if lockstep_on:
            assert taken == state and engine.waiting(taken, 0)
        else:
            # In force from the step it arrived at; it answers the current sample.
            assert taken.robots[0].command == TimedInput((1.0, -1.0), 5)
            assert taken.robots[0].answered_ns == 5 * 10 ** 6 and not engine.waiting(taken, 0)


def test_the_nodes_loop_balances_tracks_and_a_reset_is_a_fresh_start():
    engine, controllers = lockstep()
    fresh = []
    state, ctl = _run_nodes(engine, controllers, 3000, drive(0.5, 0.5, 10.0),
                            observe=fresh.append)
    robot = state.robots[0].sim.state
    assert robot.velocity == pytest.approx(0.5, abs=0.02)
    assert robot.yaw_rate == pytest.approx(0.5, abs=0.02)
    samples = []
    state = engine.request_reset(state)
    state, ctl = _run_nodes(engine, controllers, 2000, state=state, controllers=ctl,
                            observe=samples.append)
    first = samples[0]
    assert first.sample.reset == (True,) and first.sample.step == 3000
    truth = first.sample.wheels[0].truth
    assert truth.position == (0.0, 0.0) and truth.velocity == 0.0
    # The controller started afresh: its answer is the one to the first sample of the run
    # (the same state, the same command), and time runs on.
    assert first.answers[0][0][1] == fresh[0].answers[0][0][1]
    assert first.answers[0][0][0] == engine.config.step_nanoseconds(3000)
    robot = state.robots[0].sim.state
    assert state.step == 5000 and robot.velocity == pytest.approx(0.5, abs=0.02)


def test_pause_holds_at_a_publish_period_and_a_step_runs_exactly_one():
    engine, _ = lockstep()
    state = engine.pause(engine.begin_period(engine.start()), True)
    state = engine.begin_period(state)
    assert engine.held(state)
    state, number = engine.request_step(state)
    state = engine.begin_period(state)
    assert number == 1 and not engine.held(state) and state.stepping
    steps = 0
    while True:
        state = engine.integrate(state, 1)
        steps += 1
        if state.step % engine.steps_per_publish == 0:
            state = engine.begin_period(state)
            if engine.held(state):
                break
    assert steps == engine.steps_per_publish and state.steps_done == 1
    resumed = engine.begin_period(engine.pause(state, False))
    assert not engine.held(resumed)


def test_the_sensor_delay_is_whole_publish_periods_of_the_same_samples():
    fast = {'physics_rate': 2000.0, 'imu_rate': 400.0, 'initial_state.pitch': 0.05}
    now, _ = lockstep(**fast)
    late, _ = lockstep(sensor_delay=2, **fast)
    assert now.steps_per_imu == 5 and now.steps_per_publish == 10
    a, b = now.start(), late.start()
    seen_now, seen_late = {}, {}
    for _ in range(200):                   # open loop: the robot falls, the samples move
        a, sample_a = now.sample(a)
        b, sample_b = late.sample(b)
        assert sample_a.full == (a.step % 10 == 0)
        seen_now[sample_a.imu[0].step] = sample_a.imu[0]
        seen_late[sample_b.step] = sample_b.imu[0]
        if sample_b.full:
            assert sample_b.wheels[0].step == max(b.step - 20, 0)
        a, b = now.integrate(a, 5), late.integrate(b, 5)
    # The delayed IMU sample at step k is the undelayed one of step k - 2 periods.
    for step, imu in seen_late.items():
        if step >= 20:
            assert imu == seen_now[step - 20]


def test_two_robots_run_each_as_it_runs_alone_noise_included():
    alone_engine, alone_ctl = lockstep(('realistic.yaml',))
    pair_engine, pair_ctl = lockstep(('realistic.yaml',), robots=['r1', 'r2'])
    commands = drive(0.3, 0.0, 2.0)
    alone, _ = _run_nodes(alone_engine, alone_ctl, 1500, commands)
    pair, _ = _run_nodes(pair_engine, pair_ctl, 1500, commands)
    assert pair.robots[0].sim == alone.robots[0].sim          # bit for bit
    assert pair.robots[1].sim != pair.robots[0].sim           # a noise stream of its own
    assert abs(pair.robots[1].sim.state.pitch) < 0.1 and \
        pair.robots[1].sim.state.velocity == pytest.approx(0.3, abs=0.05)


def test_a_sample_published_again_gets_the_same_answer_and_changes_nothing():
    # A lockstep simulator publishes a sample again while its answer is not there (a busy
    # machine): the controller answers it as before, and its state (the estimator's above
    # all) is as it was.
    engine, configs = lockstep(('realistic.yaml',))
    config = configs[0]
    seen = []
    state, controllers = _run_nodes(engine, configs, 600, drive(0.3, 0.0, 2.0),
                                    observe=seen.append)
    odometry, wheels, imu = received(engine, seen[-1].sample, 0)
    again = controllers[0]
    for receive, message in ((receive_wheels, wheels), (receive_imu, imu)):
        again, output = receive(config, again, message)
    again, more = poll(config, again, waited=True)
    assert output.answers + more.answers == seen[-1].answers[0]
    assert again.estimator is not None and again.estimator == controllers[0].estimator
    # And the run goes on bit for bit as without the repeat (from a run of its own: the
    # state holds the sensors' random streams, which a run draws from).
    after, plain = [], []
    _run_nodes(engine, configs, 600, state=state, controllers=(again,), observe=after.append)
    state, controllers = _run_nodes(engine, configs, 600, drive(0.3, 0.0, 2.0))
    _run_nodes(engine, configs, 600, state=state, controllers=controllers,
               observe=plain.append)
    assert [r.answers for r in after] == [r.answers for r in plain]


def test_an_imu_sample_before_the_odometry_period_is_known_waits_for_its_repeat():
    # An imu faster than odom, at start-up (one odom stamp seen: its period unknown): the
    # sample between two odom samples waits on the wall clock, and a lockstep simulator's
    # resend of it ends the wait at once, whatever the wall clock says.
    _, (config,) = lockstep()
    state = initial_controller(config)
    level = ImuSample(0, 'imu_link', (0.0, 0.0, 0.0, 1.0), True, (0.0, 0.0, 0.0),
                      (0.0, 0.0, 9.81))
    state, _ = receive_odometry(config, state, OdometrySample(0, (0.0, 0.0), 0.0, 0.0))
    state, first = receive_imu(config, state, level, wall=10.0)
    assert [stamp for stamp, _ in first.answers] == [0]
    between = level._replace(stamp_ns=2_500_000)
    state, output = receive_imu(config, state, between, wall=10.001)
    assert output.answers == ()
    assert poll(config, state, wall=10.002)[1].answers == ()    # still waiting
    later, output = receive_imu(config, state, between, wall=10.003)
    assert [stamp for stamp, _ in output.answers] == [2_500_000]
    assert later.pending_imu is None
    # Without the repeat, the wait ends on the wall clock, with the same answer.
    _, timed_out = poll(config, state, wall=10.001 + PAIRING_WAIT)
    assert timed_out.answers == output.answers


def test_the_first_sample_waits_for_every_robot():
    engine, controllers = lockstep(robots=['r1', 'r2', 'r3'])
    state, _ = engine.sample(engine.start())
    assert [engine.waiting(state, i) for i in range(3)] == [True] * 3
    state = engine.take_torques(state, 1, (0.0, 0.0), 0, 1)
    assert [engine.waiting(state, i) for i in range(3)] == [True, False, True]
    # A republished sample is the same sample (its controller's answer repeats).
    assert engine.last_sample(state).imu == engine.sample(state)[1].imu


def test_a_fallen_robot_stays_down_and_time_runs_on():
    engine, controllers = lockstep(**{'initial_state.pitch': 1.0})
    state, ctl = _run_nodes(engine, controllers, 2000)
    sim = state.robots[0].sim
    assert sim.fallen and abs(sim.state.pitch) > 1.0 and state.step == 2000
    assert ctl[0].supervisor.fallen
    assert math.isfinite(sim.state.x)


def test_a_disturbance_taken_ahead_acts_from_its_step_for_its_duration():
    engine, _ = lockstep(disturbance_duration=0.004)
    state = engine.take_disturbance(engine.start(), 0, (3.0, -2.0), 5)
    applied = []
    for _ in range(12):
        state = engine.integrate(state)
        applied.append(state.robots[0].sim.disturbance)
    assert applied == [(0.0, 0.0)] * 5 + [(3.0, -2.0)] * 4 + [(0.0, 0.0)] * 3


def test_a_manoeuvre_through_the_nodes_loop_is_the_single_robot_scenario():
    # _run_manoeuvre (engine, controller core, stamped cmd_vel sent ahead, the pitch inverted
    # from the IMU quaternion) against scenario.simulate (the state read directly): one robot,
    # the same to the rounding of the inversion, step by step through a spin and an impulse.
    manoeuvre = spin_impulse(impulse_time=1.0, duration=2.0)
    engine, controllers = node_configs((), {'lockstep': True}, {'cmd_vel_stamped': True})
    states = []
    state, _ = _run_manoeuvre(engine, controllers, manoeuvre,
                              observe_step=lambda s: states.append(s.robots[0].sim.state))
    assert state.step == len(states) == 2000
    trace = simulate(engine.configs[0].robot, manoeuvre).states[1:]
    pitch, yaw_rate = State._fields.index('pitch'), State._fields.index('yaw_rate')
    assert abs(trace[-1][yaw_rate] - math.pi) < 0.01            # spinning at 180 deg/s
    assert max(abs(row[pitch]) for row in trace[1000:]) > 0.005     # the impulse moved it
    for name in ('pitch', 'velocity', 'pitch_rate', 'yaw_rate'):
        column = State._fields.index(name)
        worst = max(abs(s[column] - row[column]) for s, row in zip(states, trace))
        assert worst < 1e-12, (name, worst)
    with pytest.raises(ManoeuvreError, match='cmd_vel_stamped'):
        _run_manoeuvre(engine, node_configs()[1], manoeuvre)


def test_the_simulation_states_and_their_transitions():
    from twbmr_ros.core.simulator.engine import (ALREADY, INCORRECT, OK, PAUSED, PLAYING, QUITTING,
                                                 STOPPED, transition)
    assert transition(PLAYING, PAUSED) == transition(PLAYING, PAUSED)._replace(
        outcome=OK, paused=True, reset=False, quits=False)
    assert transition(PAUSED, PLAYING).paused is False
    stop = transition(PLAYING, STOPPED)
    assert (stop.outcome, stop.paused, stop.reset) == (OK, True, True)
    assert transition(STOPPED, PLAYING).outcome == OK
    assert transition(STOPPED, PAUSED).outcome == INCORRECT
    for state in (PLAYING, PAUSED, STOPPED):
        assert transition(state, state).outcome == ALREADY
        assert transition(state, QUITTING).quits
    assert transition(QUITTING, PLAYING).outcome == INCORRECT


def test_a_time_reset_and_a_placement():
    from twbmr_ros.core.simulator.engine import Placement
    engine, _ = lockstep(**{'initial_state.pitch': 0.05})
    state, _ = engine.sample(engine.start())
    state = engine.take_torques(state, 0, (1.0, 1.0), 0, 1)
    state = engine.integrate(state, 10)
    moved = state.robots[0].sim.state
    # Time back to 0: the robot keeps its state, the answers start afresh.
    state, sample = engine.sample(engine.request_reset(state, (), time=True))
    assert sample.restarted and sample.step == 0 and state.step == 0 and sample.reset == (True,)
    assert state.robots[0].sim.state == moved and state.robots[0].sim.step == 0
    assert engine.waiting(state, 0) and state.robots[0].answered_ns == -1
    # An answer stamped after the current step is dropped: from before the time reset
    # (stamped at most the time reached then), or on another clock (said by the loop).
    assert engine.take_torques(state, 0, (9.0, 9.0), 10 ** 9, 1) == state
    assert state.reached_ns == 10 * 10 ** 6
    assert not engine.stamped_ahead(state, 0, 10 * 10 ** 6)
    assert engine.stamped_ahead(state, 0, 10 ** 9)
    # A placement: x, y, yaw, v and the yaw rate at once; the pitch is kept.
    state, sample = engine.sample(engine.request_placement(
        state, 0, Placement(1.0, -2.0, 0.5 + 2 * math.pi, 0.25, -0.5)))
    placed = state.robots[0].sim.state
    assert sample.reset == (True,) and not sample.restarted
    assert engine.placement(state, 0) == Placement(1.0, -2.0, pytest.approx(0.5), 0.25, -0.5)
    assert (placed.pitch, placed.pitch_rate, placed.x) == (moved.pitch, moved.pitch_rate,
                                                           moved.x)
    assert sample.wheels[0].truth.position == (1.0, -2.0)


def test_on_a_slope_a_placement_goes_onto_the_plane_and_odom_sees_its_height():
    from twbmr_ros.core.physics.terrain import from_odom, normal, plane, Terrain
    from twbmr_ros.core.simulator.engine import Placement
    terrain = Terrain(slope=0.2, slope_direction=0.6)
    ground = plane(terrain)
    engine, _ = lockstep(**{'terrain.slope': terrain.slope,
                            'terrain.slope_direction': terrain.slope_direction})
    state, _ = engine.sample(engine.start())
    state, sample = engine.sample(engine.request_placement(
        state, 0, Placement(1.0, -2.0, 0.5, 0.0, 0.0)))
    placed = state.robots[0].sim.state
    # x, y are odom's: the plane's point there, whose coordinates in {P} are further out
    assert (placed.x_c, placed.y_c) == pytest.approx(from_odom(ground, 1.0, -2.0)[:2])
    assert math.hypot(placed.x_c, placed.y_c) > math.hypot(1.0, -2.0)
    assert engine.placement(state, 0) == Placement(pytest.approx(1.0), pytest.approx(-2.0),
                                                   0.5, 0.0, 0.0)
    truth = sample.wheels[0].truth
    assert truth.position == pytest.approx((1.0, -2.0))
    point = np.array(truth.position + (truth.height,))
    assert abs(np.dot(point, normal(ground))) < 1e-12 and truth.height != 0.0
    assert truth.height == pytest.approx(math.sin(0.2) * math.hypot(placed.x_c, placed.y_c)
                                         * math.cos(math.atan2(placed.y_c, placed.x_c) - 0.6))


def test_an_entity_s_acceleration_is_the_rate_of_change_of_its_twist():
    # The model's accelerations (eqs. 25-27) against a central difference of the integrated
    # velocity in odom over two physics steps of the same torques, turned into base_link's
    # axes: the forward, the centripetal (v psi') and the yaw acceleration.
    engine, _ = node_configs((), simulator={
        'initial_state.pitch': 0.05, 'initial_state.velocity': 0.4, 'initial_state.yaw': 0.3,
        'initial_state.yaw_rate': 0.8})
    state = engine.take_torques(engine.start(), 0, (0.3, -0.2), 0, 0)
    states = [state]
    for _ in range(21):
        states.append(engine.integrate(states[-1]))
    dt = engine.config.physics_period
    before, now, after = (s.robots[0].sim.state for s in states[19:22])

    def velocity(s):
        return (s.velocity * math.cos(s.yaw), s.velocity * math.sin(s.yaw))

    rate = [(b - a) / (2.0 * dt) for a, b in zip(velocity(before), velocity(after))]
    c, s = math.cos(now.yaw), math.sin(now.yaw)
    acceleration = engine.acceleration(states[20], 0)
    assert acceleration.forward == pytest.approx(c * rate[0] + s * rate[1], abs=1e-5)
    assert acceleration.lateral == pytest.approx(-s * rate[0] + c * rate[1], abs=1e-5)
    assert acceleration.yaw == pytest.approx((after.yaw_rate - before.yaw_rate) / (2.0 * dt),
                                             abs=1e-5)
    assert abs(acceleration.forward) > 0.05 and abs(acceleration.yaw) > 0.05
    assert acceleration.lateral == pytest.approx(0.32, abs=0.01)     # v psi', turning
    # A body lying on the ground is at rest.
    down = states[20]._replace(robots=(states[20].robots[0]._replace(
        sim=states[20].robots[0].sim._replace(fallen=True)),))
    assert tuple(engine.acceleration(down, 0)) == (0.0, 0.0, 0.0)


def test_the_control_s_requests_are_numbered_handed_over_and_counted_done():
    from twbmr_ros.core.simulator.engine import (ask_placement, ask_reset, ask_step, change_state,
                                                 edits_waiting, PAUSED, Placement, PLACED, PLAYING,
                                                 QUITTING, Requests, RESET, RESTARTED,
                                                 retract_steps, run_end, simulation_state,
                                                 step_refusal, STOPPED, unanswered_note)
    engine, _ = lockstep(**{'initial_state.pitch': 0.05})
    state, _ = engine.sample(engine.start())
    asked = Requests(paused=False)
    assert simulation_state(asked) == PLAYING
    assert step_refusal(asked).kind == 'running' and 'pause it first' in \
        step_refusal(asked).message

    def period(state, asked):
        """Do what the physics thread does at a publish period, then go one period on."""
        state, asked = engine.hand(state, asked)
        state = engine.begin_period(state)
        if not engine.held(state):
            state = engine.integrate(state, engine.steps_per_publish)
        state, sample = engine.sample(state)
        return state, asked, sample

    state, asked, _ = period(state, asked)
    assert state.step == engine.steps_per_publish
    # Stopped: paused, and the reset asked for gets a ticket, done at the next period.
    asked, change = change_state(asked, STOPPED, state.steps_done)
    assert change.reset and simulation_state(asked) == STOPPED
    asked = ask_reset(asked, range(1), time=True)
    assert asked.edits == 1 and edits_waiting(state, asked)
    state, asked, sample = period(state, asked)
    assert sample.causes == (RESET,) and sample.restarted and state.step == 0
    assert state.edits_done == state.edits_handed == 1 and not edits_waiting(state, asked)
    # Held: the period does not move, and again.
    state, asked, sample = period(state, asked)
    assert state.step == 0 and sample.causes == ('',)
    # Two steps, numbered; a step leaves stopped for paused.
    assert step_refusal(asked) is None
    asked, first = ask_step(asked)
    asked, second = ask_step(asked)
    assert (first, second) == (1, 2) and simulation_state(asked) == PAUSED
    for _ in range(4):
        state, asked, _ = period(state, asked)
    state = engine.begin_period(state)
    assert state.steps_done == 2 and state.step == 2 * engine.steps_per_publish
    # A placement: its ticket, done at the next period; a time reset alone restarts.
    asked = ask_placement(asked, 0, Placement(1.0, 2.0, 0.0, 0.0, 0.0))
    state, asked, sample = period(state, asked)
    assert sample.causes == (PLACED,) and state.edits_done == 2
    state, asked, sample = period(state, ask_reset(asked, (), time=True))
    assert sample.causes == (RESTARTED,) and state.edits_done == 3
    # A step asked for and not done is forgotten on playing; pausing from stopped is
    # incorrect; a run ends when the pause does or the simulator quits.
    asked, _ = ask_step(asked)
    asked, change = change_state(asked, PLAYING, state.steps_done)
    assert asked.steps == state.steps_done == 2 and not asked.paused
    assert run_end(asked, 3).kind == 'failed' and 'after 3 steps' in run_end(asked, 3).message
    asked, _ = change_state(asked, STOPPED, 2)
    assert 'stopped after 1 steps' in run_end(asked, 1).message
    assert change_state(asked, PAUSED, 2)[1].outcome == 'incorrect'
    asked, change = change_state(asked, QUITTING, 2)
    assert change.quits and simulation_state(asked) == QUITTING
    assert step_refusal(asked).kind == run_end(asked, 0).kind == 'failed'
    # Several steps asked at once are numbered after those done, granted one per period, and
    # those not begun are retracted when the run ends (the one under way is finished).
    asked = Requests(paused=True, steps=2)
    asked, last = ask_step(asked, 5, steps_done=3)
    assert last == 8 and run_end(asked, 0) is None
    state = engine.pause(state, True)
    state, asked, _ = period(state, asked)
    state, asked, _ = period(state, asked)
    assert state.steps_requested == 8 and state.stepping
    done = state.steps_done
    state, asked, _ = period(state, retract_steps(asked, done))
    assert state.steps_requested == done + 1 and not state.stepping
    state, asked, _ = period(state, asked)
    assert state.steps_done == done + 1 and engine.held(state)
    # Lockstep samples gone on from without an answer are counted, and said.
    assert engine.go_on(engine.go_on(state)).unanswered == 2
    assert unanswered_note(0, 0.1) == '' and '2 samples' in unanswered_note(2, 0.1)


def test_the_controller_s_diagnostic_values_are_its_state_and_the_measured_times():
    _, configs = node_configs()
    state = initial_controller(configs[0])
    values = status_values(state, (0, 0.0, 0.0, 0.0))
    assert values['samples'] == '0' and values['compute_time_mean_us'] == 'n/a'
    assert values['enabled'] == 'true' and values['fallen'] == 'false'
    values = status_values(state, (4, 2e-4, 8e-5, 6e-4))     # 4 samples, 200 us in all
    assert values['compute_time_mean_us'] == '50.0' and values['compute_time_max_us'] == '80.0'
    assert values['answer_time_mean_us'] == '150.0' and values['v_ref'] == '+0.000'
    assert set(values) == {'enabled', 'fallen', 'samples', 'simulator_paused',
                           'compute_time_mean_us', 'compute_time_max_us',
                           'answer_time_mean_us', 'v_ref', 'w_ref', 'traction'}
    assert values['traction'] == 'off'              # traction_control off by default


def test_the_simulator_s_diagnostic_values_are_the_engine_s_state():
    engine, _ = node_configs((), simulator={'motor_enabled': True, 'initial_state.pitch': 0.05})
    state = engine.start()
    level, message, values, mark = simulation_status(
        engine.config, engine.configs[0], state, 0, 1.0, (0, 0), {'overruns': 3}, False)
    assert (level, message, mark) == ('ok', 'upright', (0, 0))
    assert values['motor_saturated_share'] == 'n/a' and values['overruns'] == '3'
    assert values['pitch'] == '+0.0500' and values['controller'] == 'false'
    # A robot left alone, motors on at zero command: it falls; the counts follow the steps.
    state = engine.integrate(state, 2000)
    level, message, values, mark = simulation_status(
        engine.config, engine.configs[0], state, 0, 2.0, (0, 1000), {}, True)
    assert (level, message) == ('error', 'fallen: lying on the ground')
    assert mark == state.robots[0].saturation and mark[1] == 2000
    assert values['motor_saturated_share'] == f'{mark[0] / 1000:.4f}'
    assert values['simulation_time'] == '2.000' and values['real_time_factor_measured'] == '2.000'
    # Waiting for its controller is a warning; another publisher of its topics an error.
    level, message, values, _ = simulation_status(
        engine.config, engine.configs[0], engine.start(), 0, 0.0, (0, 0), {}, True, 2.5)
    assert (level, message) == ('warn', 'waiting 2.5 s for its controller to answer')
    assert values['waiting_for_controller'] == '2.5'
    level, message, _, _ = simulation_status(
        engine.config, engine.configs[0], state, 0, 0.0, (0, 0), {}, True, 1.5, 'another')
    assert level == 'error' and message == ('fallen: lying on the ground; another; waiting '
                                            '1.5 s for its controller to answer')


def test_the_controllers_start_up_line_names_its_design_and_a_stable_loop():
    _, controllers = lockstep()
    config = controllers[0]
    lines = start_up_lines(config)
    period_ms = config.control.sample_period * 1e3
    took = dict(config.timings)
    assert lines[0].startswith(f'LQR designed in {1e3 * took["lqr"]:.1f} ms for a '
                               f'{period_ms:g} ms sample period')
    largest = float(lines[0].rsplit(' ', 1)[1])
    assert 0.0 < largest < 1.0          # a discrete closed loop: every eigenvalue inside
    assert len(lines) == 1              # the built-in law: no line about a custom one
    assert took['law'] == 0.0


SLOW_IMPORT = 0.5
"""s that the import of the law of `test_a_law_s_import_is_timed_apart_from_the_design`
takes (a law that imports torch takes 8 to 12 s)."""


def test_a_law_s_import_is_timed_apart_from_the_design(tmp_path, monkeypatch):
    # The start-up line said "LQR designed in 11038.4 ms" for a law that imports torch: the
    # law's import and construction are timed apart from the LQR's design.
    source = f'import time\ntime.sleep({SLOW_IMPORT})\n' + STATE_FEEDBACK_LAW
    monkeypatch.syspath_prepend(write_module(tmp_path, 'slow_import_law', source))
    _, (config,) = node_configs((), controller={'law': 'slow_import_law:law'})
    took = dict(config.timings)
    assert took['law'] >= SLOW_IMPORT and took['lqr'] < SLOW_IMPORT
    lqr, law = start_up_lines(config)
    assert lqr.startswith(f'LQR designed in {1e3 * took["lqr"]:.1f} ms for a ')
    assert law.startswith("law 'slow_import_law:law' loaded (imported and constructed) in "
                          f'{1e3 * took["law"]:.1f} ms: StateFeedback every 0.005 s')


def test_a_stall_of_the_controller_itself_is_said_as_its_own_not_the_simulator_s():
    # kill -STOP of the controller for 2 s, then kill -CONT: its watchdog (every 50 ms)
    # looks again 2 s after its previous look, before the control thread has taken the
    # samples queued meanwhile.  It said "is the simulator running?" and, at the next
    # sample, "the simulator runs again".
    _, (config,) = lockstep()
    level = ImuSample(0, 'imu_link', (0.0, 0.0, 0.0, 1.0), True, (0.0, 0.0, 0.0),
                      (0.0, 0.0, 9.81))

    def sample(state, k, wall):
        """Take the odom and the imu of sample ``k`` (5 ms apart) at ``wall``."""
        state, _ = receive_odometry(config, state, OdometrySample(5_000_000 * k, (0.0, 0.0),
                                                                  0.0, 0.0))
        return receive_imu(config, state, level._replace(stamp_ns=5_000_000 * k), wall=wall)

    def looks(state, now_ns, first, last):
        """Run the watchdog every 50 ms of wall time from ``first`` to ``last``."""
        for k in range(round((last - first) / 0.05) + 1):
            state, output = watchdog(config, state, now_ns, first + 0.05 * k)
        return state, output

    state, _ = sample(initial_controller(config), 0, 10.0)
    state, output = watchdog(config, state, 0, 10.04)
    assert output == NOTHING
    state, output = watchdog(config, state, 0, 12.04)           # stopped for 2 s
    ((kind, key, text),) = output.logs
    assert (kind, key) == ('warning', 'own_stall') and 'did not run for 2.000 s' in text
    assert "controller's, not the simulator's" in text and 'simulator running' not in text
    assert output.answers == () and not state.stalled
    state, output = watchdog(config, state, 0, 12.09)
    assert output == NOTHING
    # The samples queued meanwhile are answered, without a word about the simulator.
    state, output = sample(state, 1, 12.1)
    assert len(output.answers) == 1 and output.logs == ()
    # Then none for 1.6 s (the middleware delivering again to a reader that stopped, as seen
    # over DDS): a silence that began as the controller came back, said as that.
    state, output = looks(state, 5_000_000, 12.15, 13.2)
    ((kind, key, text),) = output.logs
    assert (kind, key) == ('error', 'imu_stall') and 'is the simulator' not in text
    assert text.startswith('no imu for 1.100 s of wall time (sensor_stall_timeout 1.0 s), a '
                           'silence that began as this controller came back from its own '
                           'stall') and state.stalled
    state, _ = looks(state, 5_000_000, 13.25, 13.65)
    state, output = sample(state, 2, 13.7)
    ((kind, key, text),) = output.logs
    assert text == ('imu is back after 1.600 s of wall time without it, a silence that began '
                    'as this controller came back from its own stall') and not state.stalled
    # A simulator that stops later, while the controller runs, is the simulator's stall.
    state, output = looks(state, 10_000_000, 13.75, 14.8)
    ((kind, key, text),) = output.logs
    assert (kind, key) == ('error', 'imu_stall') and 'is the simulator' in text
    state, output = sample(state, 3, 15.0)
    assert [text for _, _, text in output.logs] == [
        'imu is back after 1.300 s of wall time without it: the simulator runs again']
    # A stall of its own during the simulator's keeps the simulator's stall (it was first).
    state, output = looks(state, 15_000_000, 15.05, 16.1)
    assert 'is the simulator' in output.logs[0][2]
    stalled, output = watchdog(config, state, 15_000_000, 19.0)
    assert [key for _, key, _ in output.logs] == ['own_stall']
    assert stalled.stalled and stalled.last_sample_wall == state.last_sample_wall
    _, output = watchdog(config, stalled, 15_000_000, 19.05)
    assert 'is the simulator' in output.logs[0][2]
    # With a short sensor_stall_timeout, a gap is its own from 0.25 s on (5 looks).
    short = config._replace(sensor_stall_timeout=0.1)
    state, output = looks(state, 15_000_000, 19.1, 19.3)
    assert [key for _, key, _ in output.logs] == ['imu_stall']
    _, output = watchdog(short, state, 15_000_000, 19.54)
    assert [key for _, key, _ in output.logs] == ['imu_stall']
    _, output = watchdog(short, state, 15_000_000, 19.56)
    assert [key for _, key, _ in output.logs] == ['own_stall']


def test_the_sensors_of_n_robots_are_each_robot_s_through_a_reset():
    # The engine of N robots as one robot of arrays (_nodes_batch) against each robot's own
    # engine, sample for sample, on realistic.yaml (noise, biases, lever arm, counts, the
    # delay, DC motors): the same readings (the rates and forces to the rounding of numpy's
    # sin and cos, the counted wheel rates exactly).  A reset puts every robot back and the
    # noise streams go on.
    simulator = node_parameters('simulator', ['realistic.yaml'], {'lockstep': True})
    controller = node_parameters('controller', ['realistic.yaml'])
    alone, controllers = [], []
    for seed, mass in ((5, 41.0), (6, 30.0), (5, 50.0)):
        engine, control = configs_from_parameters(
            dict(simulator, noise_seed=seed, **{'robot.body_mass': mass}), controller)
        alone.append(engine)
        controllers.append(control[0])
    batch, _ = _nodes_batch(alone, controllers)
    ours, theirs = batch.start(), [engine.start() for engine in alone]
    every = batch.steps_per_imu
    for n in range(0, 60 * every, every):
        if n == 30 * every:
            ours = batch.request_reset(ours)
            theirs = [engine.request_reset(state) for engine, state in zip(alone, theirs)]
        ours, sample = batch.sample(ours)
        stamp = batch.config.step_nanoseconds(n)
        torques = (np.array([2.0, -1.0, 0.5]) * math.sin(0.1 * n), np.array([1.0, 0.0, -3.0]))
        ours = batch.integrate(batch.take_torques(ours, 0, torques, stamp, n + 1), every)
        assert sample.reset == (n == 30 * every,)
        for i, engine in enumerate(alone):
            theirs[i], own = engine.sample(theirs[i])
            theirs[i] = engine.integrate(engine.take_torques(
                theirs[i], 0, (float(torques[0][i]), float(torques[1][i])), stamp, n + 1),
                every)
            imu, own_imu = sample.imu[0], own.imu[0]
            assert imu.step == own_imu.step
            assert np.allclose([v[i] for v in imu.angular_velocity + imu.linear_acceleration],
                               own_imu.angular_velocity + own_imu.linear_acceleration,
                               rtol=0.0, atol=1e-12)
            if sample.full:
                wheels, own_wheels = sample.wheels[0], own.wheels[0]
                assert wheels.step == own_wheels.step
                assert [np.broadcast_to(v, (3,))[i] for v in wheels.velocities] == \
                    list(own_wheels.velocities)
    assert np.allclose(ours.robots[0].sim.state[3],
                       [state.robots[0].sim.state.pitch for state in theirs], rtol=0, atol=1e-12)


def test_a_start_up_estimate_is_not_a_fall():
    # Issue 29: a Monte Carlo sample of realistic.yaml with a 0.031 m pendulum "fell" at
    # 0.036 s: the fall latch closed on the estimator's start-up estimate (0.82 rad) while the
    # robot stood at 0.003 rad, and the motors went off.  Until the estimator has converged a
    # fall must be seen by the gyro too: the latch stays open, the law goes on, and the robot
    # rides out the start-up transient of its estimate (about 0.33 rad of true pitch here).
    from twbmr_ros.apps.sweep import point_seed
    robot = {'robot.pendulum_length': 0.031}
    engine, controllers = node_configs(
        ['realistic.yaml'], simulator=dict(robot, noise_seed=point_seed(3, 185)),
        controller=dict(robot, cmd_vel_stamped=True))
    latched, pitch = [], []
    state, final = _run_manoeuvre(
        engine, controllers, spin_impulse(),
        observe=lambda step: latched.append(bool(step.controllers[0].supervisor.fallen)),
        observe_step=lambda s: pitch.append(abs(s.robots[0].sim.state.pitch)))
    fall_angle = controllers[0].control.fall_angle
    assert not any(latched) and not state.robots[0].sim.fallen
    assert max(pitch) < 0.6 * fall_angle, max(pitch)
    assert final[0].estimator.pitch_covariance is not None     # still starting up at 6 s


def test_a_time_reset_a_placement_and_a_state_reset_while_driving_on_the_estimator():
    # What the DDS test in test_simulation_control.py does, on realistic.yaml (the estimator
    # from the gyro, the accelerometer and the encoders, whose first rate after the sensors
    # start afresh is zero): a teleop sends 1 m/s every 0.1 s (plain Twist: a wall clock);
    # the peak pitch after each call is at most that of the same command from rest.
    from twbmr_ros.core.controller.supervisor import node_time, receive_command
    from twbmr_ros.core.simulator.engine import Placement
    engine, configs = lockstep(('realistic.yaml',))
    config = configs[0]
    run = {'state': engine.start(), 'controllers': (initial_controller(config),),
           'wall': 0.0, 'peak': 0.0}

    def observe_step(state):
        run['peak'] = max(run['peak'], abs(state.robots[0].sim.state.pitch))

    def drive(seconds):
        run['peak'] = 0.0
        for _ in range(int(round(seconds * 10))):
            run['wall'] += 0.1
            controller = run['controllers'][0]
            controller, _ = receive_command(config, controller, None, 1.0, 0.0,
                                            node_time(controller, 0), run['wall'])
            run['state'], run['controllers'] = _run_nodes(
                engine, configs, 20 * engine.steps_per_imu, state=run['state'],
                controllers=(controller,), observe_step=observe_step)
        return run['peak'], engine.placement(run['state'], 0).velocity

    from_rest, speed = drive(4.0)
    assert abs(speed - 1.0) < 0.02 and from_rest > 0.05
    run['state'] = engine.request_reset(run['state'], (), time=True)
    after_time_reset, speed = drive(3.0)
    assert run['state'].step == round(3.0 / engine.config.physics_period)
    assert abs(speed - 1.0) < 0.02
    here = engine.placement(run['state'], 0)
    run['state'] = engine.request_placement(run['state'], 0,
                                            Placement(0.0, 0.0, 0.0, here.velocity, 0.0))
    after_placement, speed = drive(3.0)
    assert abs(speed - 1.0) < 0.02
    run['state'] = engine.request_reset(run['state'])
    after_state_reset, speed = drive(4.0)
    assert abs(speed - 1.0) < 0.02
    figures = (from_rest, after_time_reset, after_placement, after_state_reset)
    assert after_time_reset <= from_rest and after_placement <= from_rest, figures
    assert after_state_reset <= from_rest, figures
    assert not run['controllers'][0].supervisor.fallen
