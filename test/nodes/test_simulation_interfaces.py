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
The ROS 2 simulation standard (simulation_interfaces) served by the simulator, over real DDS.

First the types: every type the simulator uses must have the type hash of real ROS 2 Jazzy's
simulation_interfaces 1.5.1 (a client built against the apt package talks to the simulator
only then), and the standard's constants and defaults.  On the PyPI path the types are built
by tools/build_interfaces.sh; on a ROS 2 machine they are the apt package's.

Then every service and the action, through rclpy clients over DDS against the simulator as a
process: results and result codes, the states a pause, a stop and a step leave, exact step
counts (in lockstep with a controller too), each reset scope, entity states that round-trip,
bad requests refused with the standard's codes and the simulation unchanged, and a simulator
without simulation_interfaces that runs on.  Simulation time is read from the stamps, so that
nothing depends on the load.
"""

import json
import math
import os

from helpers import pitch_of, stamp_ns
from nav_msgs.msg import Odometry
import pytest
from ros_harness import DEEP, hide_package, LOCKSTEP_PACE
from sensor_msgs.msg import Imu
from std_srvs.srv import SetBool, Trigger

PERIOD_NS = 5_000_000
"""One step: a publish period at the default 200 Hz."""

HASHES = {
    'msg/Bounds':
        'RIHS01_e8624fe51f0f5548197542697d924c5699ac7198f1e4c68e50c3ca2af73f5b3f',
    'msg/EntityCategory':
        'RIHS01_43bdf7933fddf75f6970f7a8fe7078524355d821d390b3954bb46ac36c03dfe1',
    'msg/EntityFilters':
        'RIHS01_8e7b12e8ea062f14c55de4877221fe1b7cd9749665a7ad8a4ab855fc4b148303',
    'msg/EntityState':
        'RIHS01_2e0464a85eb80a939025075d6c20761eca6a4cb9d6baf2c0ba373467c8b598d0',
    'msg/Result':
        'RIHS01_cf43a306adff3337a0a47143d8f5689933bc70a30478f13b077dc1fe3bc5ad17',
    'msg/SimulationState':
        'RIHS01_bb9f87ccdd98fba113052a512d9801e84ce732d0a2b3c2b0cb281828de36e415',
    'msg/SimulatorFeatures':
        'RIHS01_8b101c8529bc0ea3dcf056078254768f39832b9ef0adaf93bd5cea96c0de3305',
    'msg/TagsFilter':
        'RIHS01_5c3efc51e8ed04c266c09cb4691ec95b964cd410558e01d8c83646b038826b45',
    'srv/GetEntities':
        'RIHS01_cb90004c48cd50f37732fb008e22c34c261dd680a723bf0f85d8437ea4498bf7',
    'srv/GetEntitiesStates':
        'RIHS01_0a76170d0c1c90e1eaf805cfab78ea801d1f82df309a28c1f0fae4b570f19754',
    'srv/GetEntityState':
        'RIHS01_749c91f2a2353d98367b64f2995a0f5842ce92a08ec1ffb3e185540a91557fb5',
    'srv/GetSimulationState':
        'RIHS01_3362dcebee4b1afebbf9c4beee5c79c1455385aded62092a892d61fde8644f30',
    'srv/GetSimulatorFeatures':
        'RIHS01_abb9439c8cf196722a469fb6c68b44b484f198c2a1356ac38849a29c2a20a794',
    'srv/ResetSimulation':
        'RIHS01_4ce285d7ff9b8ac70dcc95161f32bf54c05a6f4b13427990e41ab40c36c39646',
    'srv/SetEntityState':
        'RIHS01_ca210e7d2b66629ae133c8e1edf5246e618106d75c78ed0556c0e7a33c59ee5e',
    'srv/SetSimulationState':
        'RIHS01_a868b916dce49974f637ba252141258c4b07b0c06858b88af560e3eb6bfbcb30',
    'srv/StepSimulation':
        'RIHS01_913fe0653690ce6bf8f09f316e6a626747012e9fca31e26719910d417aa8565c',
    'action/SimulateSteps':
        'RIHS01_f0837c898e1219cd73bf4c041feab41e8c533e8e1057e982744dba7b093467eb',
}
"""The RIHS01 hashes of real Jazzy's simulation_interfaces 1.5.1, of every type the simulator
uses (its services and action, and the types nested in them)."""


def _share():
    from ament_index_python.packages import get_package_share_directory, PackageNotFoundError
    try:
        return get_package_share_directory('simulation_interfaces')
    except PackageNotFoundError:
        pytest.skip('simulation_interfaces is not installed (apt: ros-jazzy-simulation-'
                    'interfaces; tools/with_ros.sh builds it on the PyPI path)')


@pytest.mark.parametrize('name', sorted(HASHES))
def test_every_type_used_has_the_type_hash_of_jazzy(name):
    path = os.path.join(_share(), f'{name}.json')
    assert os.path.exists(path), f'{name} is not in simulation_interfaces'
    with open(path) as handle:
        hashes = {entry['type_name']: entry['hash_string']
                  for entry in json.load(handle)['type_hashes']}
    assert hashes[f'simulation_interfaces/{name}'] == HASHES[name]


def test_the_constants_and_defaults_are_the_standards():
    _share()
    from simulation_interfaces.action import SimulateSteps
    from simulation_interfaces.msg import (Bounds, EntityCategory, Result, SimulationState,
                                           SimulatorFeatures, TagsFilter)
    from simulation_interfaces.srv import (ResetSimulation, SetEntityState, SetSimulationState,
                                           StepSimulation)
    assert (Result.RESULT_FEATURE_UNSUPPORTED, Result.RESULT_OK, Result.RESULT_NOT_FOUND,
            Result.RESULT_INCORRECT_STATE, Result.RESULT_OPERATION_FAILED) == (0, 1, 2, 3, 4)
    assert (SimulationState.STATE_STOPPED, SimulationState.STATE_PLAYING,
            SimulationState.STATE_PAUSED, SimulationState.STATE_QUITTING,
            SimulationState.STATE_NO_WORLD, SimulationState.STATE_LOADING_WORLD) == tuple(
                range(6))
    features = {name: getattr(SimulatorFeatures, name) for name in dir(SimulatorFeatures)
                if name.isupper() and not name.startswith('_') and name != 'SLOT_TYPES'}
    assert features == {
        'SPAWNING': 0, 'DELETING': 1, 'NAMED_POSES': 2, 'POSE_BOUNDS': 3, 'ENTITY_TAGS': 4,
        'ENTITY_BOUNDS': 5, 'ENTITY_BOUNDS_BOX': 6, 'ENTITY_BOUNDS_CONVEX': 7,
        'ENTITY_CATEGORIES': 8, 'SPAWNING_RESOURCE_STRING': 9, 'ENTITY_STATE_GETTING': 10,
        'ENTITY_STATE_SETTING': 11, 'ENTITY_INFO_GETTING': 12, 'ENTITY_INFO_SETTING': 13,
        'SPAWNABLES': 14, 'SIMULATION_RESET': 20, 'SIMULATION_RESET_TIME': 21,
        'SIMULATION_RESET_STATE': 22, 'SIMULATION_RESET_SPAWNED': 23,
        'SIMULATION_STATE_GETTING': 24, 'SIMULATION_STATE_SETTING': 25,
        'SIMULATION_STATE_PAUSE': 26, 'STEP_SIMULATION_SINGLE': 31,
        'STEP_SIMULATION_MULTIPLE': 32, 'STEP_SIMULATION_ACTION': 33, 'WORLD_LOADING': 40,
        'WORLD_RESOURCE_STRING': 41, 'WORLD_TAGS': 42, 'WORLD_UNLOADING': 43,
        'WORLD_INFO_GETTING': 44, 'AVAILABLE_WORLDS': 45}
    response = SetSimulationState.Response
    assert (response.ALREADY_IN_TARGET_STATE, response.STATE_TRANSITION_ERROR,
            response.INCORRECT_TRANSITION) == (101, 102, 103)
    request = ResetSimulation.Request
    assert (request.SCOPE_DEFAULT, request.SCOPE_TIME, request.SCOPE_STATE,
            request.SCOPE_SPAWNED, request.SCOPE_ALL) == (0, 1, 2, 4, 255)
    assert SetEntityState.Response.INVALID_POSE == 101
    assert StepSimulation.Request().steps == 1
    assert SimulateSteps.Goal().steps == 0
    assert (Bounds.TYPE_EMPTY, Bounds.TYPE_BOX, Bounds.TYPE_CONVEX_HULL,
            Bounds.TYPE_SPHERE) == (0, 1, 2, 3)
    assert (EntityCategory.CATEGORY_OBJECT, EntityCategory.CATEGORY_ROBOT,
            EntityCategory.CATEGORY_HUMAN, EntityCategory.CATEGORY_DYNAMIC_OBJECT,
            EntityCategory.CATEGORY_STATIC_OBJECT) == (0, 1, 2, 4, 5)
    assert (TagsFilter.FILTER_MODE_ANY, TagsFilter.FILTER_MODE_ALL) == (0, 1)


# ---- the services and the action, over DDS -----------------------------------------------

class Standard:
    """A probe with clients of the simulator's standard services, and its odom by stamp."""

    def __init__(self, ros, process, robots=('',)):
        from simulation_interfaces import action, msg, srv
        self.msg, self.srv, self.action = msg, srv, action
        self.ros, self.sim = ros, process
        self.probe = ros.probe()
        self.odom, self.arrivals = {}, {}     # by stamp; the stamps in order of arrival
        for robot in robots:
            prefix = f'{robot}/' if robot else ''
            self.probe.subscribe(Odometry, prefix + 'odom', self._keep(robot), DEEP)
        self.imu = {}
        self.probe.subscribe(Imu, robots[0] + ('/' if robots[0] else '') + 'imu',
                             lambda m: self.imu.__setitem__(stamp_ns(m.header.stamp), m), DEEP)
        self.clients = {}

    def _keep(self, robot):
        def keep(m):
            self.odom.setdefault(robot, {})[stamp_ns(m.header.stamp)] = m
            self.arrivals.setdefault(robot, []).append(stamp_ns(m.header.stamp))
        return keep

    def call(self, name, request, kind=None):
        kind = kind or getattr(self.srv, ''.join(w.title() for w in name.split('_')))
        if name not in self.clients:
            self.clients[name] = self.probe.node.create_client(kind, f'/twbmr_simulator/{name}')
        response = self.probe.call(self.clients[name], request, timeout=60.0)
        assert response is not None, f'no answer from {name}\n' + self.sim.output()
        return response

    def state(self):
        response = self.call('get_simulation_state', self.srv.GetSimulationState.Request())
        assert response.result.result == self.msg.Result.RESULT_OK
        return response.state.state

    def set_state(self, state):
        request = self.srv.SetSimulationState.Request()
        request.state.state = state
        return self.call('set_simulation_state', request).result

    def entity(self, name):
        response = self.call('get_entity_state', self.srv.GetEntityState.Request(entity=name))
        assert response.result.result == self.msg.Result.RESULT_OK, response.result
        return response.state

    def time_ns(self, name):
        """Return the simulation time now (the stamp of an entity's state)."""
        return stamp_ns(self.entity(name).header.stamp)

    def step(self, steps):
        return self.call('step_simulation', self.srv.StepSimulation.Request(steps=steps)).result

    def newest(self, robot=''):
        odom = self.odom.get(robot, {})
        return max(odom) if odom else -1

    def wait_for_stamp(self, stamp, robot=''):
        assert self.probe.spin_until(lambda: stamp in self.odom.get(robot, {}), 30.0), \
            (stamp, self.newest(robot), self.sim.output())
        return self.odom[robot][stamp]


def place(standard, entity, x, y, yaw, v, w):
    request = standard.srv.SetEntityState.Request(entity=entity)
    pose, twist = request.state.pose, request.state.twist
    pose.position.x, pose.position.y = x, y
    pose.orientation.z, pose.orientation.w = math.sin(0.5 * yaw), math.cos(0.5 * yaw)
    twist.linear.x, twist.angular.z = v, w
    return request


def pose_of(state):
    p, q, t = state.pose.position, state.pose.orientation, state.twist
    return (p.x, p.y, p.z, q.x, q.y, q.z, q.w, t.linear.x, t.linear.y, t.linear.z,
            t.angular.x, t.angular.y, t.angular.z)


def close(a, b, tolerance=1e-12):
    return all(abs(x - y) <= tolerance for x, y in zip(a, b))


def test_features_and_the_simulation_states_play_pause_stop_and_quit(ros):
    _share()
    sim = ros.start('simulator', params={'startup_timeout': 0.0})
    si = Standard(ros, sim)
    State, Result = si.msg.SimulationState, si.msg.Result
    features = si.call('get_simulator_features',
                       si.srv.GetSimulatorFeatures.Request()).features
    F = si.msg.SimulatorFeatures
    assert sorted(features.features) == sorted([
        F.SIMULATION_STATE_GETTING, F.SIMULATION_STATE_SETTING, F.SIMULATION_STATE_PAUSE,
        F.STEP_SIMULATION_SINGLE, F.STEP_SIMULATION_MULTIPLE, F.STEP_SIMULATION_ACTION,
        F.SIMULATION_RESET, F.SIMULATION_RESET_TIME, F.SIMULATION_RESET_STATE,
        F.ENTITY_STATE_GETTING, F.ENTITY_STATE_SETTING])
    assert list(features.spawn_formats) == [] and 'twbmr_ros 0.1.0' in features.custom_info
    assert si.state() == State.STATE_PLAYING
    assert si.set_state(State.STATE_PLAYING).result == \
        si.srv.SetSimulationState.Response.ALREADY_IN_TARGET_STATE
    assert si.probe.spin_until(lambda: si.newest() > 0, 30.0), sim.output()
    # Paused: time stands still.
    assert si.set_state(State.STATE_PAUSED).result == Result.RESULT_OK
    assert si.state() == State.STATE_PAUSED
    frozen = si.time_ns('twbmr')
    si.probe.spin_for(0.5)
    assert si.time_ns('twbmr') == frozen > 0
    # Stopped: paused and reset, at t = 0 in the initial state; pausing it is incorrect.
    assert si.set_state(State.STATE_STOPPED).result == Result.RESULT_OK
    assert si.state() == State.STATE_STOPPED and si.time_ns('twbmr') == 0
    assert pose_of(si.entity('twbmr')) == (0.0,) * 6 + (1.0,) + (0.0,) * 6
    refused = si.set_state(State.STATE_PAUSED)
    assert refused.result == si.srv.SetSimulationState.Response.INCORRECT_TRANSITION
    assert 'stopped' in refused.error_message and si.state() == State.STATE_STOPPED
    for unsupported in (State.STATE_NO_WORLD, State.STATE_LOADING_WORLD):
        refused = si.set_state(unsupported)
        assert refused.result == Result.RESULT_FEATURE_UNSUPPORTED and 'world' in \
            refused.error_message
    assert si.set_state(200).result == Result.RESULT_FEATURE_UNSUPPORTED
    assert si.state() == State.STATE_STOPPED
    # A step from stopped leaves it paused; stopping again goes back to t = 0.
    assert si.step(2).result == Result.RESULT_OK
    assert si.state() == State.STATE_PAUSED and si.time_ns('twbmr') == 2 * PERIOD_NS
    assert si.set_state(State.STATE_STOPPED).result == Result.RESULT_OK
    assert si.time_ns('twbmr') == 0
    # Playing again from t = 0; the std_srvs alias pauses the same simulation.
    assert si.set_state(State.STATE_PLAYING).result == Result.RESULT_OK
    assert si.probe.spin_until(lambda: si.time_ns('twbmr') > 0, 30.0)
    assert si.call('pause', SetBool.Request(data=True), SetBool).success
    assert si.state() == State.STATE_PAUSED
    # Quitting: the answer, then the simulator ends with 0.
    assert si.set_state(State.STATE_QUITTING).result == Result.RESULT_OK
    assert sim.wait_exit(30.0) == 0, sim.output()
    assert 'quitting' in sim.output() and 'Traceback' not in sim.output()


def test_steps_are_exact_in_lockstep_and_the_action_reports_and_cancels(ros):
    _share()
    ctl = ros.start('controller')
    sim = ros.start('simulator', params={'lockstep': True, 'real_time_factor': LOCKSTEP_PACE,
                                         'start_paused': True, 'initial_state.pitch': 0.02})
    si = Standard(ros, sim)
    Result = si.msg.Result
    assert si.probe.spin_until(lambda: 'answered the first sample' in sim.output(), 30.0), \
        sim.output()
    assert si.probe.wait_for_publishers(), sim.output()
    assert si.state() == si.msg.SimulationState.STATE_PAUSED     # start_paused: PAUSED
    assert si.time_ns('twbmr') == 0
    # StepSimulation: exactly N publish periods, each answered by the controller.
    assert si.step(5).result == Result.RESULT_OK
    assert si.time_ns('twbmr') == 5 * PERIOD_NS
    si.wait_for_stamp(5 * PERIOD_NS)
    si.probe.spin_for(0.3)
    assert si.newest() == 5 * PERIOD_NS, 'the simulation went on after the steps'
    refused = si.step(0)
    assert refused.result == Result.RESULT_OPERATION_FAILED and 'steps' in \
        refused.error_message and si.time_ns('twbmr') == 5 * PERIOD_NS
    # The std_srvs alias: one step.
    assert si.call('step', Trigger.Request(), Trigger).success
    assert si.time_ns('twbmr') == 6 * PERIOD_NS
    # SimulateSteps: feedback after each step, the result at the end.
    from rclpy.action import ActionClient
    client = ActionClient(si.probe.node, si.action.SimulateSteps,
                          '/twbmr_simulator/simulate_steps')
    assert client.wait_for_server(timeout_sec=30.0), sim.output()
    feedback = []

    def run_goal(steps, cancel_after=None):
        feedback.clear()
        sent = client.send_goal_async(
            si.action.SimulateSteps.Goal(steps=steps),
            feedback_callback=lambda m: feedback.append((m.feedback.completed_steps,
                                                         m.feedback.remaining_steps)))
        assert si.probe.spin_until(sent.done, 30.0)
        handle = sent.result()
        assert handle.accepted
        if cancel_after is not None:
            assert si.probe.spin_until(lambda: len(feedback) >= cancel_after, 60.0)
            cancelling = handle.cancel_goal_async()
            assert si.probe.spin_until(cancelling.done, 30.0)
        result = handle.get_result_async()
        assert si.probe.spin_until(result.done, 120.0), sim.output()
        return result.result()

    done = run_goal(10)
    assert done.result.result.result == Result.RESULT_OK
    assert si.probe.spin_until(lambda: len(feedback) == 10, 10.0)
    assert feedback == [(k, 10 - k) for k in range(1, 11)]
    assert si.time_ns('twbmr') == 16 * PERIOD_NS
    cancelled = run_goal(1_000_000, cancel_after=3)
    from action_msgs.msg import GoalStatus
    assert cancelled.status == GoalStatus.STATUS_CANCELED
    stepped = si.time_ns('twbmr') // PERIOD_NS - 16
    assert 3 <= stepped < 1_000_000 and f'after {stepped} steps' in \
        cancelled.result.result.error_message
    si.probe.spin_for(0.3)
    assert si.time_ns('twbmr') == (16 + stepped) * PERIOD_NS, 'steps went on after the cancel'
    # Every step's samples were answered: the robot balances, no lockstep wait gave up.
    assert 'lockstep: no wheel_torques' not in sim.output()
    assert max(abs(pitch_of(m)) for m in si.imu.values()) < 0.05
    # Playing: steps are refused with RESULT_OPERATION_FAILED (the service's comment, and
    # Gazebo), the simulation unchanged.
    assert si.set_state(si.msg.SimulationState.STATE_PLAYING).result == Result.RESULT_OK
    refused = si.step(1)
    assert refused.result == Result.RESULT_OPERATION_FAILED and 'pause' in \
        refused.error_message
    aborted = run_goal(5)
    assert aborted.status == GoalStatus.STATUS_ABORTED
    assert aborted.result.result.result == Result.RESULT_OPERATION_FAILED and feedback == []
    # A reset of everything while playing in lockstep: time back to 0, the controller
    # starts afresh and balances from the initial state.
    assert si.probe.spin_until(lambda: si.newest() >= 0.5e9, 60.0), sim.output()
    before = len(si.arrivals[''])
    reset = si.call('reset_simulation', si.srv.ResetSimulation.Request(
        scope=si.srv.ResetSimulation.Request.SCOPE_ALL)).result
    assert reset.result == Result.RESULT_OK

    def run_after_reset():
        stamps = si.arrivals[''][before:]
        return stamps[stamps.index(0):] if 0 in stamps else []

    assert si.probe.spin_until(lambda: run_after_reset() and run_after_reset()[-1] >= 2e9,
                               120.0), sim.output()
    stamps = run_after_reset()
    assert all(b - a == PERIOD_NS for a, b in zip(stamps, stamps[1:])), 'time jumped'
    assert max(abs(pitch_of(m)) for s, m in si.imu.items() if s <= 2_000_000_000) < 0.05
    assert 'went backwards' in ctl.output() or 'starting afresh' in ctl.output()
    assert 'lockstep: no wheel_torques' not in sim.output()
    client.destroy()
    assert sim.stop() == 0 and 'Traceback' not in sim.output() + ctl.output()


def test_lockstep_steps_whose_controller_never_answers_go_on_at_the_timeout(ros):
    # The lockstep timeout rule holds for steps too: each sample not answered within
    # lockstep_timeout is gone on from with the last command, so the steps end, are all
    # counted (the time advances exactly), and their result says so.  The node answers
    # meanwhile and afterwards.
    _share()
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.action import ActionClient
    from sensor_msgs.msg import JointState
    sim = ros.start('simulator', params={'lockstep': True, 'lockstep_timeout': 0.1,
                                         'start_paused': True, 'startup_timeout': 0.0})
    si = Standard(ros, sim)
    Result = si.msg.Result
    diagnostics = []
    si.probe.subscribe(DiagnosticArray, '/diagnostics', diagnostics.append, DEEP)
    silent = si.probe.node.create_publisher(JointState, 'wheel_torques', DEEP)

    def simulator_says(key):
        return [v.value for d in diagnostics for status in d.status for v in status.values
                if v.key == key]

    # (the simulator sees the silent controller: it waits for it)
    assert si.probe.wait_for_subscriber(silent), sim.output()
    assert si.probe.spin_until(lambda: 'true' in simulator_says('controller'), 30.0), \
        sim.output()
    start = si.time_ns('twbmr') // PERIOD_NS
    stepped = si.step(3)
    assert stepped.result == Result.RESULT_OK, stepped
    assert '3 samples were not answered within lockstep_timeout 0.1 s' in \
        stepped.error_message and 'no longer reproducible' in stepped.error_message
    assert si.time_ns('twbmr') == (start + 3) * PERIOD_NS
    si.wait_for_stamp((start + 3) * PERIOD_NS)
    # The action: feedback after each step, the result says it too; the node answers the
    # other services meanwhile.
    client = ActionClient(si.probe.node, si.action.SimulateSteps,
                          '/twbmr_simulator/simulate_steps')
    assert client.wait_for_server(timeout_sec=30.0), sim.output()
    feedback = []
    sent = client.send_goal_async(si.action.SimulateSteps.Goal(steps=4), feedback_callback=(
        lambda m: feedback.append(m.feedback.completed_steps)))
    assert si.probe.spin_until(sent.done, 30.0) and sent.result().accepted
    assert si.state() == si.msg.SimulationState.STATE_PAUSED
    result = sent.result().get_result_async()
    assert si.probe.spin_until(result.done, 60.0), sim.output()
    from action_msgs.msg import GoalStatus
    assert result.result().status == GoalStatus.STATUS_SUCCEEDED
    done = result.result().result.result
    assert done.result == Result.RESULT_OK and '4 samples were not answered' in \
        done.error_message
    assert si.probe.spin_until(lambda: feedback == [1, 2, 3, 4], 10.0), feedback
    assert si.time_ns('twbmr') == (start + 7) * PERIOD_NS
    # The std_srvs step says it too; the watchdog's count is in /diagnostics.
    alias = si.call('step', Trigger.Request(), Trigger)
    assert alias.success and '1 sample was not answered' in alias.message
    assert si.probe.spin_until(lambda: any(int(v) >= 8 for v in simulator_says(
        'lockstep_timeouts')), 30.0), simulator_says('lockstep_timeouts')
    client.destroy()
    assert sim.stop() == 0 and 'Traceback' not in sim.output()


def test_a_huge_step_and_the_calls_behind_it_wedge_nothing(ros):
    # The user's session, as ros2 service call and ros2 action send_goal make it: paused,
    # step_simulation {steps: 18446744073709551615}, two {steps: 1}, a simulate_steps goal.
    # More than uint32 max is refused at once (as Gazebo does); the longest run allowed goes
    # on while every other call answers at once (the steps asked for meanwhile are refused,
    # one run at a time: none of them holds an executor thread); playing ends the run.
    _share()
    from action_msgs.msg import GoalStatus
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.action import ActionClient
    sim = ros.start('simulator', params={'start_paused': True, 'startup_timeout': 0.0})
    si = Standard(ros, sim)
    Result, State = si.msg.Result, si.msg.SimulationState
    diagnostics = []
    si.probe.subscribe(DiagnosticArray, '/diagnostics', diagnostics.append, DEEP)
    start = si.time_ns('twbmr')
    huge = si.step(18446744073709551615)
    assert huge.result == Result.RESULT_OPERATION_FAILED and 'at most 4294967295' in \
        huge.error_message and si.time_ns('twbmr') == start
    stepper = si.probe.node.create_client(si.srv.StepSimulation,
                                          '/twbmr_simulator/step_simulation')
    long_run = stepper.call_async(si.srv.StepSimulation.Request(steps=4294967295))
    assert si.probe.spin_until(lambda: si.time_ns('twbmr') > start, 30.0), sim.output()
    for _ in range(2):
        busy = si.step(1)
        assert busy.result == Result.RESULT_OPERATION_FAILED and 'another run of steps is ' \
            'under way' in busy.error_message and 'of 4294967295 done' in busy.error_message
    client = ActionClient(si.probe.node, si.action.SimulateSteps,
                          '/twbmr_simulator/simulate_steps')
    assert client.wait_for_server(timeout_sec=30.0), sim.output()

    def goal(steps):
        sent = client.send_goal_async(si.action.SimulateSteps.Goal(steps=steps))
        assert si.probe.spin_until(sent.done, 30.0), sim.output()
        return sent.result()

    handle = goal(10)
    result = handle.get_result_async()
    assert handle.accepted and si.probe.spin_until(result.done, 30.0), sim.output()
    assert result.result().status == GoalStatus.STATUS_ABORTED
    assert result.result().result.result.result == Result.RESULT_OPERATION_FAILED and \
        'under way' in result.result().result.result.error_message
    # A goal of 0 steps, or of more than uint32 max, is rejected at the goal, and logged.
    assert not goal(0).accepted and not goal(4294967296).accepted
    assert 'rejected a goal: steps must be at least 1, got 0' in sim.output()
    assert 'rejected a goal: steps must be at most 4294967295' in sim.output()
    # Every other service answers meanwhile: the state, a pause, a reset, the parameters.
    assert si.state() == State.STATE_PAUSED
    assert si.set_state(State.STATE_PAUSED).result == \
        si.srv.SetSimulationState.Response.ALREADY_IN_TARGET_STATE
    reset = si.call('reset_simulation', si.srv.ResetSimulation.Request(
        scope=si.srv.ResetSimulation.Request.SCOPE_STATE))
    assert reset.result.result == Result.RESULT_OK
    assert si.probe.get_parameters('twbmr_simulator', ['real_time_factor']) == {
        'real_time_factor': 1.0}
    assert si.probe.set_parameters('twbmr_simulator', {'real_time_factor': 2.0})[0].successful
    assert not long_run.done()
    # Playing ends the run; its answer says how many steps were done.
    assert si.set_state(State.STATE_PLAYING).result == Result.RESULT_OK
    assert si.probe.spin_until(long_run.done, 30.0), sim.output()
    ended = long_run.result().result
    assert ended.result == Result.RESULT_OPERATION_FAILED and 'the simulation left the ' \
        'pause after' in ended.error_message
    # Every refusal is counted: the huge step, the two steps, the goal and the two rejected.
    assert si.probe.spin_until(lambda: '6' in [
        v.value for d in diagnostics for status in d.status for v in status.values
        if v.key == 'steps_refused'], 30.0), sim.output()
    # Quitting answers while a long run is under way, and ends the simulator cleanly.
    assert si.set_state(State.STATE_PAUSED).result == Result.RESULT_OK
    long_run = stepper.call_async(si.srv.StepSimulation.Request(steps=4294967295))
    assert si.step(1).result == Result.RESULT_OPERATION_FAILED
    assert si.set_state(State.STATE_QUITTING).result == Result.RESULT_OK
    assert sim.wait_exit(30.0) == 0, sim.output()
    client.destroy()
    assert 'Traceback' not in sim.output() and 'never retrieved' not in sim.output(), \
        sim.output()


def test_entities_their_states_round_trip_and_the_reset_scopes(ros):
    _share()
    sim = ros.start('simulator', params={'robots': ['alpha', 'beta'], 'start_paused': True,
                                         'startup_timeout': 0.0})
    si = Standard(ros, sim, robots=('alpha', 'beta'))
    Result, Reset = si.msg.Result, si.srv.ResetSimulation.Request
    assert si.probe.spin_until(lambda: 0 in si.odom.get('alpha', {}), 30.0), sim.output()

    def entities(pattern, **filters):
        request = si.srv.GetEntities.Request()
        request.filters.filter = pattern
        for key, value in filters.items():
            setattr(request.filters, key, value)
        return si.call('get_entities', request)

    assert list(entities('').entities) == ['alpha', 'beta']
    assert list(entities('ph').entities) == ['alpha']
    assert list(entities('^b.*a$').entities) == ['beta']
    assert list(entities('gamma').entities) == []
    bad = entities('(')
    assert bad.result.result == Result.RESULT_OPERATION_FAILED and 'regular' in \
        bad.result.error_message
    unsupported = entities('', categories=[si.msg.EntityCategory(category=1)])
    assert unsupported.result.result == Result.RESULT_FEATURE_UNSUPPORTED
    # The state: base_link in the robot's odom frame, at the simulation time.
    initial = si.entity('alpha')
    assert initial.header.frame_id == 'alpha/odom' and stamp_ns(initial.header.stamp) == 0
    assert pose_of(initial) == (0.0,) * 6 + (1.0,) + (0.0,) * 6
    # Set and get round-trip; the other robot is untouched.
    values = (1.25, -0.5, 0.7, 0.3, -0.2)
    assert si.call('set_entity_state', place(si, 'alpha', *values)).result.result == \
        Result.RESULT_OK
    wanted = pose_of(place(si, 'alpha', *values).state)
    got = pose_of(si.entity('alpha'))
    assert close(got, wanted), (got, wanted)
    assert pose_of(si.entity('beta')) == pose_of(initial)
    both = si.call('get_entities_states', si.srv.GetEntitiesStates.Request())
    assert list(both.entities) == ['alpha', 'beta'] and len(both.states) == 2
    assert pose_of(both.states[0]) == got and both.states[1].header.frame_id == 'beta/odom'
    # The placed state is published (odom of the sample at once, while paused).
    assert si.probe.spin_until(lambda: any(
        abs(m.pose.pose.position.x - 1.25) < 1e-12 for m in si.odom['alpha'].values()), 30.0)
    # Bad requests: the standard's codes, a reason, the state unchanged.
    for request, code, word in (
            (place(si, 'gamma', *values), Result.RESULT_NOT_FOUND, 'gamma'),
            (place(si, 'alpha', math.nan, 0.0, 0.0, 0.0, 0.0),
             si.srv.SetEntityState.Response.INVALID_POSE, 'finite'),
            (place(si, 'alpha', 0.0, math.inf, 0.0, 0.0, 0.0),
             si.srv.SetEntityState.Response.INVALID_POSE, 'finite'),
            (place(si, 'alpha', 0.0, 0.0, 0.0, math.nan, 0.0), Result.RESULT_OPERATION_FAILED,
             'finite')):
        refused = si.call('set_entity_state', request).result
        assert refused.result == code and word in refused.error_message, refused
    tilted = place(si, 'alpha', 0.0, 0.0, 0.0, 0.0, 0.0)
    tilted.state.pose.orientation.x, tilted.state.pose.orientation.w = 0.6, 0.8
    refused = si.call('set_entity_state', tilted).result
    assert refused.result == si.srv.SetEntityState.Response.INVALID_POSE and 'about z' in \
        refused.error_message
    sideways = place(si, 'alpha', 0.0, 0.0, 0.0, 0.0, 0.0)
    sideways.state.twist.linear.y = 1.0
    refused = si.call('set_entity_state', sideways).result
    assert refused.result == Result.RESULT_OPERATION_FAILED and 'sideways' in \
        refused.error_message
    assert si.call('get_entity_state', si.srv.GetEntityState.Request(
        entity='gamma')).result.result == Result.RESULT_NOT_FOUND
    assert pose_of(si.entity('alpha')) == got
    # Three steps: the placed robot moves on from there.  Its acceleration (base_link's,
    # relative to odom, in base_link's axes as the twist) is the central difference of its
    # velocity in odom over the steps around it, turned into base_link's axes.
    steps = []
    for _ in range(3):
        assert si.step(1).result == Result.RESULT_OK
        steps.append(si.entity('alpha'))
    moved = steps[-1]

    def odom_velocity(state):
        yaw = 2.0 * math.atan2(state.pose.orientation.z, state.pose.orientation.w)
        return (state.twist.linear.x * math.cos(yaw), state.twist.linear.x * math.sin(yaw),
                state.twist.angular.z)

    rate = [(b - a) / (2 * PERIOD_NS * 1e-9)
            for a, b in zip(odom_velocity(steps[0]), odom_velocity(steps[2]))]
    middle = steps[1]
    yaw = 2.0 * math.atan2(middle.pose.orientation.z, middle.pose.orientation.w)
    c, s = math.cos(yaw), math.sin(yaw)
    acceleration = middle.acceleration
    assert abs(acceleration.linear.x - (c * rate[0] + s * rate[1])) < 1e-4, acceleration
    assert abs(acceleration.linear.y - (-s * rate[0] + c * rate[1])) < 1e-4, acceleration
    assert abs(acceleration.angular.z - rate[2]) < 1e-4, acceleration
    assert abs(acceleration.linear.y) > 0.05 and abs(acceleration.linear.x) > 0.01
    assert (acceleration.linear.z, acceleration.angular.x, acceleration.angular.y) == \
        (0.0, 0.0, 0.0)
    assert stamp_ns(moved.header.stamp) == 3 * PERIOD_NS and moved.pose.position.x > 1.25
    # SCOPE_STATE: the robots back to their initial state, time runs on.
    assert si.call('reset_simulation', Reset(scope=Reset.SCOPE_STATE)).result.result == \
        Result.RESULT_OK
    state = si.entity('alpha')
    assert pose_of(state) == pose_of(initial) and stamp_ns(state.header.stamp) == \
        3 * PERIOD_NS
    # SCOPE_TIME: time back to 0, the robots keep their state.
    si.call('set_entity_state', place(si, 'alpha', *values))
    assert si.step(2).result == Result.RESULT_OK
    before = pose_of(si.entity('alpha'))
    assert si.call('reset_simulation', Reset(scope=Reset.SCOPE_TIME)).result.result == \
        Result.RESULT_OK
    state = si.entity('alpha')
    assert stamp_ns(state.header.stamp) == 0 and pose_of(state) == before
    # SCOPE_ALL and SCOPE_DEFAULT: both.
    for scope in (Reset.SCOPE_ALL, Reset.SCOPE_DEFAULT):
        si.call('set_entity_state', place(si, 'beta', *values))
        assert si.step(2).result == Result.RESULT_OK
        assert si.call('reset_simulation', Reset(scope=scope)).result.result == \
            Result.RESULT_OK
        for name in ('alpha', 'beta'):
            state = si.entity(name)
            assert stamp_ns(state.header.stamp) == 0 and pose_of(state) == pose_of(initial)
    # Scopes not supported: answered so, nothing reset.
    si.call('set_entity_state', place(si, 'alpha', *values))
    for scope, word in ((Reset.SCOPE_SPAWNED, 'SCOPE_SPAWNED'), (8, 'bits')):
        refused = si.call('reset_simulation', Reset(scope=scope)).result
        assert refused.result == Result.RESULT_FEATURE_UNSUPPORTED and word in \
            refused.error_message
    assert close(pose_of(si.entity('alpha')), wanted)
    assert sim.stop() == 0 and 'Traceback' not in sim.output()


def test_without_simulation_interfaces_the_simulator_runs_on(ros):
    previous = os.environ.get('PYTHONPATH', '')
    os.environ['PYTHONPATH'] = hide_package('simulation_interfaces')
    try:
        sim = ros.start('simulator', params={'startup_timeout': 0.0})
    finally:
        os.environ['PYTHONPATH'] = previous
    probe = ros.probe()
    odom = probe.collect(Odometry, 'odom')
    assert probe.spin_until(lambda: len(odom) > 50, 30.0), sim.output()
    assert 'simulation_interfaces) are off' in sim.output()
    assert sim.output().count('simulation_interfaces) are off') == 1

    def names():
        return [name for name, _ in probe.node.get_service_names_and_types()]

    assert probe.spin_until(lambda: '/twbmr_simulator/pause' in names(), 30.0)
    assert not any(name.startswith('/twbmr_simulator/') and name.endswith('simulation_state')
                   for name in names())
    client = probe.node.create_client(Trigger, '/twbmr_simulator/reset')
    assert probe.call(client, Trigger.Request()).success
    assert sim.stop() == 0 and 'Traceback' not in sim.output()


@pytest.mark.parametrize('signal_name', ['SIGINT', 'SIGTERM'])
def test_a_signal_ends_the_simulator_cleanly_while_a_goal_and_a_call_wait_for_steps(
        ros, signal_name):
    _share()
    import signal
    from rclpy.action import ActionClient
    from sensor_msgs.msg import JointState
    sim = ros.start('simulator', params={'lockstep': True, 'start_paused': True,
                                         'startup_timeout': 0.0})
    si = Standard(ros, sim)
    # A controller that never answers: in lockstep the steps wait for it.
    silent = si.probe.node.create_publisher(JointState, 'wheel_torques', DEEP)
    assert si.probe.wait_for_subscriber(silent), sim.output()
    client = ActionClient(si.probe.node, si.action.SimulateSteps,
                          '/twbmr_simulator/simulate_steps')
    assert client.wait_for_server(timeout_sec=30.0), sim.output()
    sent = client.send_goal_async(si.action.SimulateSteps.Goal(steps=10))
    assert si.probe.spin_until(sent.done, 30.0) and sent.result().accepted
    stepper = si.probe.node.create_client(si.srv.StepSimulation,
                                          '/twbmr_simulator/step_simulation')
    assert stepper.wait_for_service(timeout_sec=30.0)
    stepper.call_async(si.srv.StepSimulation.Request(steps=3))
    # The other services are served meanwhile (the waits block none of them).
    assert si.state() == si.msg.SimulationState.STATE_PAUSED
    si.probe.spin_for(0.2)
    assert sim.stop(getattr(signal, signal_name)) == 0, sim.output()
    client.destroy()
    assert 'Traceback' not in sim.output() and '[ERROR]' not in sim.output(), sim.output()
    assert 'never retrieved' not in sim.output(), sim.output()


def test_on_a_slope_set_entity_state_places_the_robot_on_the_plane(ros):
    # A stranger's request as on a flat floor (z = 0, a yaw about odom's z) on a ramp: the
    # robot goes onto the plane at that x, y, with a warning about the z; its state then
    # reports the plane's height and tilt, and is taken back as it is, without a warning.
    _share()
    slope, direction = 0.2, 0.5
    sim = ros.start('simulator', params={'start_paused': True, 'startup_timeout': 0.0,
                                         'terrain.slope': slope,
                                         'terrain.slope_direction': direction})
    si = Standard(ros, sim)
    assert si.probe.spin_until(lambda: 0 in si.odom.get('', {}), 30.0), sim.output()
    Result = si.msg.Result
    answer = si.call('set_entity_state', place(si, 'twbmr', 2.0, 1.0, 0.4, 0.0, 0.0)).result
    assert answer.result == Result.RESULT_OK and 'placed on the plane' in \
        answer.error_message, answer
    state = si.entity('twbmr')
    p, q = state.pose.position, state.pose.orientation
    height = math.tan(slope) * (2.0 * math.cos(direction) + 1.0 * math.sin(direction))
    assert (p.x, p.y) == pytest.approx((2.0, 1.0), abs=1e-12)
    assert p.z == pytest.approx(height, abs=1e-12) and abs(p.z) > 0.1
    # base_link's z is the plane's normal, tilted by the slope from odom's z
    assert 1.0 - 2.0 * (q.x * q.x + q.y * q.y) == pytest.approx(math.cos(slope), abs=1e-12)
    again = si.srv.SetEntityState.Request(entity='twbmr', state=state)
    answer = si.call('set_entity_state', again).result
    assert answer.result == Result.RESULT_OK and answer.error_message == '', answer
    assert si.probe.spin_until(lambda: any(
        abs(m.pose.pose.position.z - height) < 1e-12 for m in si.odom[''].values()), 30.0)
    assert sim.output().count("set_entity_state 'twbmr': position.z 0 is not") == 1, \
        sim.output()
