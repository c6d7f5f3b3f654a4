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
Conversions between simulation_interfaces messages and the core's values.

The sibling of `twbmr_ros.ros.conversions` for the ROS 2 simulation standard
(simulation_interfaces): the one module that knows its fields and constants.  The package is
optional: `standard_types` returns None where it is not installed, and the simulator then
runs without the standard's services.
"""

import math
import re
from typing import NamedTuple, Optional, Sequence, Tuple

from .conversions import MessageError, stamp_from_nanoseconds
from ..core.physics.ideal_sensors import yaw_orientation
from ..core.physics.terrain import FLAT, from_odom, off_plane, Plane
from ..core.simulator.engine import Acceleration, PAUSED, Placement, PLAYING, QUITTING, STOPPED
from ..core.xp import SCALAR

POSE_TOLERANCE = 1e-6
"""How far a requested pose may be from one of the ground (z = 0, a rotation about z only,
a unit quaternion): the robot's base_link moves in the plane and turns about z only."""


class Unsupported(MessageError):
    """A request asks for a feature the simulator does not have; the text says which."""


class InvalidPose(MessageError):
    """A requested pose the robot cannot take; the text says why."""


class Types(NamedTuple):
    """The simulation_interfaces types the simulator uses."""

    msg: object
    """``simulation_interfaces.msg``."""
    srv: object
    """``simulation_interfaces.srv``."""
    action: object
    """``simulation_interfaces.action``."""


def standard_types() -> Tuple[Optional[Types], str]:
    """
    Return the simulation_interfaces modules, or None and why where they cannot be imported.

    Returns
    -------
    tuple
        ``(Types, '')``, or ``(None, reason)``.

    """
    try:
        from simulation_interfaces import action, msg, srv
        for module, names in ((msg, ('EntityState', 'Result', 'SimulationState',
                                     'SimulatorFeatures')),
                              (srv, ('GetEntities', 'GetEntitiesStates', 'GetEntityState',
                                     'GetSimulationState', 'GetSimulatorFeatures',
                                     'ResetSimulation', 'SetEntityState', 'SetSimulationState',
                                     'StepSimulation')),
                              (action, ('SimulateSteps',))):
            for name in names:
                getattr(module, name)
    except (ImportError, AttributeError) as err:
        return None, str(err)
    return Types(msg, srv, action), ''


class Codes(NamedTuple):
    """Result codes of the standard (`codes`)."""

    ok: int
    unsupported: int
    not_found: int
    failed: int
    already: int
    incorrect_transition: int
    invalid_pose: int


def codes(types: Types) -> Codes:
    """Return the result codes: those of `Result`, and the services' own."""
    result, state = types.msg.Result, types.srv.SetSimulationState.Response
    return Codes(ok=result.RESULT_OK, unsupported=result.RESULT_FEATURE_UNSUPPORTED,
                 not_found=result.RESULT_NOT_FOUND, failed=result.RESULT_OPERATION_FAILED,
                 already=state.ALREADY_IN_TARGET_STATE,
                 incorrect_transition=state.INCORRECT_TRANSITION,
                 invalid_pose=types.srv.SetEntityState.Response.INVALID_POSE)


def set_result(response, code: int, message: str = ''):
    """Fill ``response.result`` (a `Result`) and return the response."""
    response.result.result = int(code)
    response.result.error_message = message
    return response


def result_msg(types: Types, code: int, message: str = ''):
    """Return a `Result` message."""
    return types.msg.Result(result=int(code), error_message=message)


# ---- features and the simulation's state -----------------------------------------------

FEATURES = ('SIMULATION_STATE_GETTING', 'SIMULATION_STATE_SETTING', 'SIMULATION_STATE_PAUSE',
            'STEP_SIMULATION_SINGLE', 'STEP_SIMULATION_MULTIPLE', 'STEP_SIMULATION_ACTION',
            'SIMULATION_RESET', 'SIMULATION_RESET_TIME', 'SIMULATION_RESET_STATE',
            'ENTITY_STATE_GETTING', 'ENTITY_STATE_SETTING')
"""The features the simulator has, by their names in `SimulatorFeatures`: exactly those
implemented (GetEntities needs none)."""


def features_response(types: Types, response, custom_info: str):
    """Fill a GetSimulatorFeatures response with `FEATURES` and ``custom_info``."""
    features = types.msg.SimulatorFeatures
    response.features.features = [int(getattr(features, name)) for name in FEATURES]
    response.features.spawn_formats = []
    response.features.custom_info = custom_info
    return response


def _states(types: Types):
    state = types.msg.SimulationState
    return {PLAYING: state.STATE_PLAYING, PAUSED: state.STATE_PAUSED,
            STOPPED: state.STATE_STOPPED, QUITTING: state.STATE_QUITTING}


def state_msg(types: Types, state: str):
    """Return the `SimulationState` message of a core state (`twbmr_ros.core.simulator.engine`)."""
    return types.msg.SimulationState(state=_states(types)[state])


def target_state(types: Types, msg) -> Optional[str]:
    """Return the core state a `SimulationState` asks for; None for one not supported."""
    for state, value in _states(types).items():
        if msg.state == value:
            return state
    return None


def state_name(types: Types, msg) -> str:
    """Return the constant's name of a `SimulationState` (for messages), or its number."""
    names = [n for n in dir(types.msg.SimulationState)
             if n.startswith('STATE_') and getattr(types.msg.SimulationState, n) == msg.state]
    return names[0] if names else str(msg.state)


class ResetScope(NamedTuple):
    """What a ResetSimulation request resets."""

    state: bool
    """The robots' states (as ``~/reset``)."""
    time: bool
    """The simulation time (back to 0)."""


def reset_scope(types: Types, request) -> ResetScope:
    """
    Return what a ResetSimulation request asks for; raise `Unsupported` for what is not.

    SCOPE_DEFAULT and SCOPE_ALL: the states and the time; SCOPE_STATE and SCOPE_TIME, alone or
    together.  SCOPE_SPAWNED (there is no spawning) and unknown bits are not supported.
    """
    scopes = types.srv.ResetSimulation.Request
    scope = int(request.scope)
    if scope in (scopes.SCOPE_DEFAULT, scopes.SCOPE_ALL):
        return ResetScope(True, True)
    if scope & scopes.SCOPE_SPAWNED:
        raise Unsupported('SCOPE_SPAWNED is not supported: this simulator spawns nothing '
                          '(its robots are the robots parameter)')
    unknown = scope & ~(scopes.SCOPE_TIME | scopes.SCOPE_STATE)
    if unknown:
        raise Unsupported(f'scope {scope} has bits no scope defines ({unknown:#x}): use '
                          'SCOPE_TIME, SCOPE_STATE (or both), SCOPE_ALL or SCOPE_DEFAULT')
    return ResetScope(bool(scope & scopes.SCOPE_STATE), bool(scope & scopes.SCOPE_TIME))


MAX_STEPS = 2 ** 32 - 1
"""The most steps one StepSimulation request or SimulateSteps goal may ask for (uint32 max,
as Gazebo bounds them: its WorldControl counts steps in a uint32)."""


def step_count(value) -> int:
    """Return the steps a StepSimulation request or SimulateSteps goal asks for (1..MAX_STEPS)."""
    steps = int(value)
    if steps < 1:
        raise MessageError(f'steps must be at least 1, got {steps}')
    if steps > MAX_STEPS:
        raise MessageError(f'steps must be at most {MAX_STEPS} (uint32 max, as Gazebo), got '
                           f'{steps}: ask for fewer, or play the simulation (STATE_PLAYING)')
    return steps


# ---- entities ------------------------------------------------------------------------------

def name_filter(filters) -> str:
    """
    Return the name filter of an `EntityFilters`; raise `Unsupported` for the other filters.

    Categories, tags and bounds are not supported (no such features): a filter that uses
    them is refused rather than ignored.
    """
    if len(filters.categories):
        raise Unsupported('category filters are not supported (no ENTITY_CATEGORIES feature)')
    if len(filters.tags.tags):
        raise Unsupported('tag filters are not supported (no ENTITY_TAGS feature)')
    if filters.bounds.type != filters.bounds.TYPE_EMPTY or len(filters.bounds.points):
        raise Unsupported('bounds filters are not supported (no ENTITY_BOUNDS feature)')
    return filters.filter


def matching(names: Sequence[str], pattern: str):
    """
    Return the names a filter matches (a regular expression found anywhere in the name).

    As POSIX ``regexec`` does (the standard's filters are POSIX extended expressions, which
    Python's `re` reads alike for the usual ones); an empty filter matches every name.
    Raises `MessageError` for an expression that does not compile.
    """
    if not pattern:
        return list(names)
    try:
        expression = re.compile(pattern)
    except re.error as err:
        raise MessageError(f'filter {pattern!r} is not a valid regular expression: '
                           f'{err}') from None
    return [name for name in names if expression.search(name)]


def entity_state_msg(types: Types, placement: Placement, acceleration: Acceleration,
                     frame_id: str, stamp_ns: int, ground: Plane = FLAT):
    """
    Return the `EntityState` of a robot: its base_link in its odom frame, ground truth.

    The pose is the axle centre on the ground (z = 0; on a slope the plane's height there
    and its tilt, ``ground``) turned by the yaw; the twist and the acceleration are
    base_link's relative to odom, in base_link's own axes as the standard defines them
    (forward speed and yaw rate, as in odom; `Acceleration`).
    """
    state = types.msg.EntityState()
    state.header.frame_id = frame_id
    state.header.stamp = stamp_from_nanoseconds(stamp_ns)
    state.pose.position.x = float(placement.x)
    state.pose.position.y = float(placement.y)
    state.pose.position.z = float(from_odom(ground, placement.x, placement.y)[2])
    q = state.pose.orientation
    q.x, q.y, q.z, q.w = yaw_orientation(placement.yaw, SCALAR, ground)
    state.twist.linear.x = float(placement.velocity)
    state.twist.angular.z = float(placement.yaw_rate)
    state.acceleration.linear.x = float(acceleration.forward)
    state.acceleration.linear.y = float(acceleration.lateral)
    state.acceleration.angular.z = float(acceleration.yaw)
    return state


def placement_from_state(state, frame_id: str, ground: Plane = FLAT) -> Placement:
    """
    Return the `Placement` an `EntityState` asks for (in ``frame_id``, the robot's odom).

    Raises `InvalidPose` for a pose the robot cannot take (not finite, off the flat ground,
    turned other than about z, not a unit quaternion) and `MessageError` for a twist it
    cannot have (not finite, sideways, vertical, rolling or pitching) or another frame.  On
    a slope (``ground``) the robot goes onto the plane: any z is taken (the plane's height
    is used, see `height_mismatch`), and the orientation is a turn about odom's z or about
    the plane's normal (the pose `entity_state_msg` gives).  The header's stamp and the
    acceleration are ignored.
    """
    frame = state.header.frame_id
    if frame not in ('', frame_id):
        raise MessageError(f'the state must be given in the odom frame of the robot {frame_id!r} '
                           f'(or with an empty frame_id), not {frame!r}')
    p, q = state.pose.position, state.pose.orientation
    pose = (p.x, p.y, p.z, q.x, q.y, q.z, q.w)
    if not all(math.isfinite(v) for v in pose):
        raise InvalidPose(f'the pose has a value that is not finite: position ({p.x}, '
                          f'{p.y}, {p.z}), orientation ({q.x}, {q.y}, {q.z}, {q.w})')
    flat = not ground.sin_slope
    if flat and abs(p.z) > POSE_TOLERANCE:
        raise InvalidPose(f'position.z must be 0 (base_link is on the ground), got {p.z}')
    norm = math.sqrt(q.x * q.x + q.y * q.y + q.z * q.z + q.w * q.w)
    if abs(norm - 1.0) > POSE_TOLERANCE:
        raise InvalidPose(f'the orientation is not a unit quaternion (norm {norm})')
    turn = (q.x, q.y, q.z, q.w)
    if not flat and (abs(q.x) > POSE_TOLERANCE or abs(q.y) > POSE_TOLERANCE):
        turn = off_plane(ground, turn)               # R_P Rz(yaw): about the plane's normal
    if abs(turn[0]) > POSE_TOLERANCE or abs(turn[1]) > POSE_TOLERANCE:
        raise InvalidPose(f'the orientation must be a rotation about z only (base_link '
                          f'turns about z{"" if flat else " or the slope normal"}; the body '
                          f'pitches on its own), got x {q.x}, y {q.y}')
    t = state.twist
    twist = (t.linear.x, t.linear.y, t.linear.z, t.angular.x, t.angular.y, t.angular.z)
    if not all(math.isfinite(v) for v in twist):
        raise MessageError(f'the twist has a value that is not finite: {twist}')
    if any(abs(v) > POSE_TOLERANCE for v in twist[1:5]):
        raise MessageError(f'the twist can only be a forward speed (linear.x) and a yaw rate '
                           f'(angular.z): the robot cannot move sideways or vertically, nor '
                           f'roll or pitch its base; got {twist}')
    return Placement(x=float(p.x), y=float(p.y), yaw=2.0 * math.atan2(turn[2], turn[3]),
                     velocity=float(t.linear.x), yaw_rate=float(t.angular.z))


def height_mismatch(state, ground: Plane) -> str:
    """
    Return why an `EntityState`'s position.z is not the one taken on a slope, or ''.

    The robot stands on the plane, so its z is the plane's height at its x, y: a request
    whose z differs by more than `POSE_TOLERANCE` gets this warning (and is placed).
    """
    p = state.pose.position
    if not ground.sin_slope:
        return ''
    z = from_odom(ground, p.x, p.y)[2]
    if abs(p.z - z) <= POSE_TOLERANCE:
        return ''
    return (f"position.z {p.z:g} is not the slope's height {z:g} m at ({p.x:g}, {p.y:g}): "
            f'the robot is placed on the plane, at z {z:g} (give that z to place it without '
            'this warning)')
