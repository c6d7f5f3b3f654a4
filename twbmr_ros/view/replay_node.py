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
The node of ``view --bag``: a `Player` on the page, on a wall-clock timer.

A plain rclpy node (``twbmr_view``, as the live view) so that a replay says what it left out
of the bag where the live view says what it could not draw: each topic once in the log, with
the count and the first reason, and the counts in its status on /diagnostics
(`twbmr_ros.view.feed.page_status`).
"""

import time

from diagnostic_msgs.msg import DiagnosticArray
from rclpy.clock import Clock, ClockType
from rclpy.node import Node

from .feed import page_status
from .live import DIAGNOSTIC_PERIOD, FRAME_RATE, HARDWARE_ID, RELIABLE
from .page import Page
from .replay import Player, skipped_lines
from ..ros.conversions import diagnostics_msg

__all__ = ['ReplayNode']


class ReplayNode(Node):
    """
    Plays a recording on a page until the process stops.

    Parameters
    ----------
    host, port : str, int
        Where the page is served.
    recording : twbmr_ros.view.replay.Recording
        The bag.
    descriptions : dict
        URDF by robot for the robots whose robot_description the bag lacks.

    """

    def __init__(self, host: str, port: int, recording, descriptions: dict):
        super().__init__('twbmr_view')
        self.recording = recording
        self.player = Player(recording, descriptions)
        self.page = Page(host, port)
        self.page.add_player(self.player)
        for line in skipped_lines(recording):
            self.get_logger().warning(line + ' (they are left out; the rest plays)')
        self._last = time.monotonic()
        wall = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(1.0 / FRAME_RATE, self._frame, clock=wall)
        self._diagnostics = self.create_publisher(DiagnosticArray, '/diagnostics', RELIABLE)
        self.create_timer(DIAGNOSTIC_PERIOD, self._publish_diagnostics, clock=wall)

    def _frame(self):
        """Play on for the wall time since the last frame and draw it (a wall-clock timer)."""
        now = time.monotonic()
        self.player.advance(now - self._last)
        self._last = now
        self.page.show_position(self.player.position)
        self.page.draw(self.player.state, self.player.position)

    def _publish_diagnostics(self):
        """Publish the replay's status: the bag's messages it plays and those it left out."""
        skipped = self.recording.skipped
        example = ''.join(f'left out of the bag; the first of {topic}: {why}'
                          for topic, (_, why) in sorted(skipped.items())[:1])
        self._diagnostics.publish(diagnostics_msg(self.get_clock().now().nanoseconds, [(
            f'{self.get_fully_qualified_name()[1:]}: page', HARDWARE_ID, *page_status(
                len(self.recording.messages), {topic: count for topic, (count, _)
                                               in skipped.items()},
                example, len(self.recording.robots), 0))]))

    def stop(self):
        """Stop serving the page (at the node's stop)."""
        self.page.stop()
