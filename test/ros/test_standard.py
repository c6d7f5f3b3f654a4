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
The simulation standard's entity states on a slope, with the real message types.

A placement asked for in odom goes onto the plane: its z is the plane's (a request whose z
differs is placed with a warning), its orientation a turn about odom's z or the plane's
normal; the entity state the simulator reports is the pose on the plane and is taken back
as it is, without a warning.
"""

import math

from helpers import quaternion_matrix
import numpy as np
import pytest

from twbmr_ros.core.physics.terrain import FLAT, normal, plane, Terrain
from twbmr_ros.core.simulator.engine import Acceleration, Placement
from twbmr_ros.ros.standard import (entity_state_msg, height_mismatch, InvalidPose,
                                    placement_from_state, standard_types)

TYPES, WHY = standard_types()
pytestmark = pytest.mark.skipif(TYPES is None, reason=f'no simulation_interfaces: {WHY}')
GROUND = plane(Terrain(slope=0.25, slope_direction=2.0))


def request(x, y, z, quaternion=(0.0, 0.0, 0.0, 1.0)):
    state = TYPES.msg.EntityState()
    state.header.frame_id = 'odom'
    state.pose.position.x, state.pose.position.y, state.pose.position.z = x, y, z
    q = state.pose.orientation
    q.x, q.y, q.z, q.w = quaternion
    return state


def test_the_reported_state_is_on_the_plane_and_taken_back_without_a_warning():
    placement = Placement(1.5, -0.5, 0.7, 0.3, -0.2)
    state = entity_state_msg(TYPES, placement, Acceleration(0.0, 0.0, 0.0), 'odom', 0, GROUND)
    p, q = state.pose.position, state.pose.orientation
    assert abs(np.dot(normal(GROUND), (p.x, p.y, p.z))) < 1e-12 and p.z != 0.0
    rotation = quaternion_matrix((q.x, q.y, q.z, q.w))
    np.testing.assert_allclose(rotation[:, 2], normal(GROUND), atol=1e-12)   # z: the normal
    assert height_mismatch(state, GROUND) == ''
    again = placement_from_state(state, 'odom', GROUND)
    assert again == Placement(1.5, -0.5, pytest.approx(0.7), 0.3, -0.2)


def test_a_request_on_a_slope_takes_the_plane_s_height_with_a_warning():
    # A stranger's request: z = 0 and a yaw about odom's z, as on a flat floor.
    yaw = -1.2
    state = request(2.0, 1.0, 0.0, (0.0, 0.0, math.sin(0.5 * yaw), math.cos(0.5 * yaw)))
    placement = placement_from_state(state, 'odom', GROUND)
    assert (placement.x, placement.y) == (2.0, 1.0)
    assert placement.yaw == pytest.approx(yaw)
    text = height_mismatch(state, GROUND)
    assert 'position.z 0' in text and 'placed on the plane' in text
    # The same on the flat floor: z must be 0, no warning.
    assert height_mismatch(state, FLAT) == ''
    with pytest.raises(InvalidPose, match='position.z must be 0'):
        placement_from_state(request(2.0, 1.0, 0.3), 'odom', FLAT)


def test_a_tilt_other_than_the_plane_s_is_refused():
    tilt = (math.sin(0.15), 0.0, 0.0, math.cos(0.15))            # rolled about x
    with pytest.raises(InvalidPose, match='slope normal'):
        placement_from_state(request(0.0, 0.0, 0.0, tilt), 'odom', GROUND)
