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
What the controller receives, as core values: one imu, odom or joint_states message each.

`twbmr_ros.ros.conversions` decodes the messages into these, and the controller core
(`twbmr_ros.core.controller.supervisor`) takes them.  A module of its own, so that decoding
them needs nothing of the control design (the simulator decodes them too, and imports no
scipy).
"""

from typing import NamedTuple, Tuple

from ..physics.ideal_sensors import ImuMeasurement, measurement_from_imu


class ImuSample(NamedTuple):
    """One imu message as core values."""

    stamp_ns: int
    """Header stamp (ns)."""
    frame_id: str
    """Header frame id."""
    orientation: Tuple[float, float, float, float]
    """Quaternion (x, y, z, w)."""
    orientation_known: bool
    """False where orientation_covariance[0] is -1 (REP 145: no orientation estimate)."""
    angular_velocity: Tuple[float, float, float]
    """Body rates (rad/s)."""
    linear_acceleration: Tuple[float, float, float]
    """Specific force (m/s^2)."""

    @property
    def measurement(self) -> ImuMeasurement:
        """Return pitch, pitch rate and yaw rate from the orientation and the rates."""
        return measurement_from_imu(self.orientation, self.angular_velocity)


class OdometrySample(NamedTuple):
    """One odom message as core values."""

    stamp_ns: int
    """Header stamp (ns)."""
    position: Tuple[float, float]
    """(x, y) in the odom frame (m)."""
    velocity: float
    """twist.linear.x (m/s)."""
    yaw_rate: float
    """twist.angular.z (rad/s)."""


class WheelRatesSample(NamedTuple):
    """The wheel encoders of one joint_states message."""

    stamp_ns: int
    """Header stamp (ns)."""
    velocities: Tuple[float, float]
    """``(left, right)`` wheel rates (rad/s)."""
