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
The ROS 2 simulation standard's services and action (simulation_interfaces) of the simulator.

Under the simulator node, as Gazebo puts them under ``/gzserver/``:
``/twbmr_simulator/get_simulator_features``, ``get_simulation_state``,
``set_simulation_state``, ``step_simulation``, ``simulate_steps`` (the action),
``reset_simulation``, ``get_entities``, ``get_entity_state``, ``get_entities_states`` and
``set_entity_state``.  Each maps its request to one of the node's simulation-control methods
(the same the ``std_srvs`` services call) through `twbmr_ros.ros.standard`, and answers a
bad request with the standard's result code and a message naming what was wrong.
"""

from rclpy.action import ActionServer, CancelResponse, GoalResponse

from ..core.physics.terrain import plane
from ..core.simulator.engine import ALREADY, INCORRECT, OK
from ..ros.conversions import MessageError
from ..ros.standard import (codes, entity_state_msg, features_response, height_mismatch,
                            InvalidPose, matching, name_filter, placement_from_state,
                            reset_scope, result_msg, set_result, state_msg, state_name,
                            step_count, target_state, Unsupported)


class StandardServices:
    """The simulation_interfaces services and action of a `SimulatorNode`."""

    def __init__(self, node, types):
        self.node, self.types, self.codes = node, types, codes(types)
        srv = types.srv
        blocking = node.blocking_group
        for name, kind, handler, group in (
                ('get_simulator_features', srv.GetSimulatorFeatures, self._features, None),
                ('get_simulation_state', srv.GetSimulationState, self._get_state, None),
                ('set_simulation_state', srv.SetSimulationState, self._set_state, blocking),
                ('step_simulation', srv.StepSimulation, self._step, blocking),
                ('reset_simulation', srv.ResetSimulation, self._reset, blocking),
                ('get_entities', srv.GetEntities, self._entities, None),
                ('get_entity_state', srv.GetEntityState, self._entity_state, None),
                ('get_entities_states', srv.GetEntitiesStates, self._entities_states, None),
                ('set_entity_state', srv.SetEntityState, self._set_entity_state, blocking)):
            node.create_service(kind, f'~/{name}', self._guarded(name, handler),
                                callback_group=group)
        self.action = ActionServer(
            node, types.action.SimulateSteps, '~/simulate_steps', self._simulate_steps,
            goal_callback=self._goal,
            cancel_callback=lambda goal_handle: CancelResponse.ACCEPT,
            callback_group=blocking)

    def _guarded(self, name, handler):
        """Return ``handler`` answering a request it cannot take with a result, not a crash."""
        def serve(request, response):
            try:
                return handler(request, response)
            except Unsupported as err:
                return set_result(response, self.codes.unsupported, str(err))
            except MessageError as err:
                return set_result(response, self.codes.failed, str(err))
            except Exception as err:    # noqa: B902 - a bad request never ends the simulator
                self.node.ports.log('error', f'{name}: {err!r}', key=name)
                if hasattr(response, 'result'):
                    return set_result(response, self.codes.failed, f'{name} failed: {err!r}')
                return response
        return serve

    # ---- the simulation ------------------------------------------------------------------
    def _features(self, request, response):
        return features_response(self.types, response, (
            f'twbmr_ros {self.node.version}: two-wheeled balancing robots (Kim and Kwon 2015); '
            f'one step is one publish period, {self.node.step_period():g} s of simulation '
            'time; the entities are the robots, their state the base_link in its odom frame; '
            'see the README of twbmr_ros'))

    def _get_state(self, request, response):
        response.state = state_msg(self.types, self.node.loop.simulation_state())
        return set_result(response, self.codes.ok)

    def _set_state(self, request, response):
        target = target_state(self.types, request.state)
        if target is None:
            return set_result(response, self.codes.unsupported, (
                f'state {state_name(self.types, request.state)} is not supported: this '
                'simulator has no worlds to load; it plays, pauses, stops and quits'))
        change = self.node.set_simulation_state(target)
        code = {OK: self.codes.ok, ALREADY: self.codes.already,
                INCORRECT: self.codes.incorrect_transition}.get(
                    change.outcome, self.types.srv.SetSimulationState.Response
                    .STATE_TRANSITION_ERROR)
        return set_result(response, code, '' if change.outcome == OK else change.message)

    def _step_result(self, outcome):
        """Return the result code and message of a run of steps (refused: OPERATION_FAILED)."""
        code = self.codes.ok if outcome.kind in ('ok', 'cancelled') else self.codes.failed
        return code, '' if outcome.kind == 'ok' and not outcome.unanswered else outcome.message

    def _steps_asked(self, value):
        """Return the steps asked for (`step_count`); count a refused number, then raise."""
        try:
            return step_count(value)
        except MessageError:
            self.node.loop.stats['steps_refused'] += 1
            raise

    def _step(self, request, response):
        outcome = self.node.loop.run_steps(self._steps_asked(request.steps))
        return set_result(response, *self._step_result(outcome))

    def _settle(self, goal_handle, how):
        """
        End a goal (``how``: 'succeed', 'abort', 'canceled'); quietly if the node is stopping.

        A SIGINT/SIGTERM shuts the context down before the goal's wait for its step ends: its
        status can no longer be published, and that is part of the stop, not an error.
        """
        try:
            getattr(goal_handle, how)()
        except Exception as err:    # noqa: B902 - RCLError once the context is gone
            if not self.node.stopping():
                self.node.ports.log('error', f'simulate_steps: {how}: {err!r}')

    def _goal(self, goal):
        """
        Accept a SimulateSteps goal of 1..MAX_STEPS steps; reject another, saying why.

        A rejected goal carries no message to its client: the reason goes to the log
        (throttled) and the refusal is counted in /diagnostics (``steps_refused``).
        """
        try:
            self._steps_asked(goal.steps)
        except MessageError as err:
            self.node.warn_throttled('goal', f'simulate_steps: rejected a goal: {err} '
                                     '(counted in /diagnostics as steps_refused)')
            return GoalResponse.REJECT
        return GoalResponse.ACCEPT

    def _simulate_steps(self, goal_handle):
        action = self.types.action.SimulateSteps
        result = action.Result()
        steps = int(goal_handle.request.steps)

        def feedback(done):
            try:
                goal_handle.publish_feedback(action.Feedback(completed_steps=done,
                                                             remaining_steps=steps - done))
            except Exception:   # noqa: B902 - the context is gone: the stop ends the goal
                if not self.node.stopping():
                    raise

        try:
            outcome = self.node.loop.run_steps(steps, feedback,
                                               lambda: goal_handle.is_cancel_requested)
        except Exception as err:    # noqa: B902 - a goal never ends the simulator
            self.node.ports.log('error', f'simulate_steps: {err!r}')
            outcome = None
        if outcome is None:
            result.result = result_msg(self.types, self.codes.failed, 'simulate_steps failed')
            self._settle(goal_handle, 'abort')
            return result
        result.result = result_msg(self.types, *self._step_result(outcome))
        self._settle(goal_handle, {'cancelled': 'canceled', 'ok': 'succeed'}.get(
            outcome.kind, 'abort'))
        return result

    def _reset(self, request, response):
        scope = reset_scope(self.types, request)
        done = self.node.loop.request_reset(None if scope.state else (), time=scope.time,
                                            wait=True)
        return set_result(response, self.codes.ok if done else self.codes.failed,
                          '' if done else 'the reset did not complete')

    # ---- the entities: the robots --------------------------------------------------------
    def _names(self):
        return [robot.entity for robot in self.node.robots]

    def _index(self, name):
        names = self._names()
        if name not in names:
            raise KeyError(f'no entity {name!r}: the entities are {names}')
        return names.index(name)

    def _state_of(self, state, index):
        node = self.node
        config = node.robots[index].config
        return entity_state_msg(self.types, node.loop.engine.placement(state, index),
                                node.loop.engine.acceleration(state, index),
                                config.frames.odom, node.stamp(state.step),
                                plane(config.terrain))

    def _entities(self, request, response):
        response.entities = matching(self._names(), name_filter(request.filters))
        return set_result(response, self.codes.ok)

    def _entity_state(self, request, response):
        try:
            index = self._index(request.entity)
        except KeyError as err:
            return set_result(response, self.codes.not_found, err.args[0])
        response.state = self._state_of(self.node.loop.state, index)
        return set_result(response, self.codes.ok)

    def _entities_states(self, request, response):
        names = matching(self._names(), name_filter(request.filters))
        state = self.node.loop.state         # one instant for all of them
        response.entities = names
        response.states = [self._state_of(state, self._names().index(n)) for n in names]
        return set_result(response, self.codes.ok)

    def _set_entity_state(self, request, response):
        try:
            index = self._index(request.entity)
        except KeyError as err:
            return set_result(response, self.codes.not_found, err.args[0])
        config = self.node.robots[index].config
        ground = plane(config.terrain)
        try:
            placement = placement_from_state(request.state, config.frames.odom, ground)
        except InvalidPose as err:
            return set_result(response, self.codes.invalid_pose, str(err))
        if not self.node.loop.place(index, placement):
            return set_result(response, self.codes.failed,
                              'the state was not set: the simulation did not take it in time')
        mismatch = height_mismatch(request.state, ground)
        if mismatch:
            self.node.warn_throttled('placement_z', f'set_entity_state {request.entity!r}: '
                                     f'{mismatch}')
        return set_result(response, self.codes.ok, mismatch)
