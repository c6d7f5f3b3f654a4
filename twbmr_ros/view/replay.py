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
``view --bag DIR``: a recorded run on the page, with a time slider, play, pause and speed.

The bag (mcap or sqlite3, as ``make demo``, ``record`` or ``ros2 bag record`` write it;
read with rosbags) is read once: its /clock and its robots' odom, joint_states, cmd_vel and
robot_description (`twbmr_ros.view.feed.FEEDS`), in the order of their bag times.  The
player's time is the bag time since its first message; showing time T feeds a fresh
`ViewState` the messages of the `WINDOW` before it (a scrub), playing feeds the ones since
the last frame, so the page shows exactly what the live page showed at that moment.  A
robot whose robot_description was not recorded is drawn from the URDF of ``--params-file``.
"""

import bisect
from pathlib import Path
from typing import NamedTuple, Optional, Sequence, Tuple

from .feed import feed, robot_of, string_data
from ..core.view_state import ViewState, WINDOW
from ..ros.conversions import MessageError

__all__ = ['BagError', 'Player', 'Recording', 'SPEEDS', 'read_recording', 'skipped_lines']

SPEEDS = ('x0.25', 'x0.5', 'x1', 'x2', 'x4', 'x8')
"""The playback speeds the page offers."""


class BagError(ValueError):
    """A bag that cannot be played; the text says why."""


class Recording(NamedTuple):
    """The messages of a bag that the page draws, in bag-time order."""

    times: Tuple[float, ...]
    """Bag time of each message since the first message of the bag (s)."""
    messages: Tuple[Tuple[str, str, bytes], ...]
    """(topic, type name, serialized message) of each."""
    duration: float
    """Bag time of the last message (s)."""
    robots: Tuple[str, ...]
    """The robots (namespaces) that have odom."""
    descriptions: dict
    """The newest recorded robot_description (URDF) by robot."""
    skipped: dict
    """Messages the page cannot draw, left out: topic -> (how many, why the first)."""


def read_recording(path: str) -> Recording:
    """
    Read a bag's /clock and its robots' topics.

    ``path`` is the bag's folder, or one of its files: its ``metadata.yaml`` (the folder is
    read) or a storage file that rosbags reads alone (``.mcap``).  A message the page cannot
    draw (bytes that do not deserialize, another type than its topic's, a pose or joints
    that are not finite) is left out and counted in `Recording.skipped`.

    Raises
    ------
    BagError
        A missing or unreadable bag, or one without any robot's odom.

    """
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import get_typestore, Stores
    bag = Path(path)
    if not bag.exists():
        raise BagError(f'no bag at {path}')
    if bag.is_file() and bag.name == 'metadata.yaml':
        bag = bag.parent
    rows = []
    try:
        with AnyReader([bag], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
            wanted = [c for c in reader.connections
                      if c.topic == '/clock' or robot_of(c.topic) is not None]
            start = reader.start_time
            for connection, stamp_ns, raw in reader.messages(connections=wanted):
                rows.append(((stamp_ns - start) * 1e-9, connection.topic, connection.msgtype,
                             bytes(raw)))
    except Exception as err:  # noqa: B902 - rosbags' errors have no common base
        gist = ' '.join(str(err).split(':\n')[0].split()) or type(err).__name__
        raise BagError(f'cannot read the bag {path}: {gist}') from None
    rows.sort(key=lambda row: row[0])
    rows, skipped = _drawable(rows)
    descriptions = {}
    for _, topic, type_name, data in rows:
        found = robot_of(topic)
        if found is not None and found[1] == 'robot_description':
            descriptions[found[0]] = string_data(data)
    rows = [row for row in rows
            if row[1] == '/clock' or robot_of(row[1])[1] != 'robot_description']
    robots = sorted({robot_of(topic)[0] for _, topic, type_name, _ in rows
                     if robot_of(topic) is not None and robot_of(topic)[1] == 'odom'})
    if not robots:
        raise BagError(f'the bag {path} has no odom (nav_msgs/Odometry) of any robot'
                       + (' that can be drawn' if skipped else '') +
                       ': record odom (record --topics ... /odom, or ros2 bag record -a)')
    return Recording(tuple(row[0] for row in rows), tuple(row[1:] for row in rows),
                     rows[-1][0], tuple(robots), descriptions, skipped)


def _drawable(rows):
    """Return the rows the page can draw, and the others by topic: (count, the first's why)."""
    scratch, kept, skipped = ViewState(), [], {}
    for row in rows:
        when, topic, type_name, data = row
        try:
            feed(scratch, topic, type_name, data, when)
        except MessageError as err:
            count, why = skipped.get(topic, (0, f'at {when:.3f} s: {err}'))
            skipped[topic] = (count + 1, why)
        else:
            kept.append(row)
    return kept, skipped


def skipped_lines(recording: Recording) -> Tuple[str, ...]:
    """Return one line per topic of the messages left out of a recording, with the reason."""
    return tuple(f'skipped {count} message{"s" if count > 1 else ""} of {topic} that the '
                 f'page cannot draw (the first {why})'
                 for topic, (count, why) in sorted(recording.skipped.items()))


class Player:
    """
    Where a replay is: its time, playing or not, its speed; the state it shows.

    Parameters
    ----------
    recording : Recording
        The bag.
    descriptions : dict
        URDF by robot for the robots whose robot_description the bag lacks.

    """

    def __init__(self, recording: Recording, descriptions: Optional[dict] = None):
        self.recording = recording
        self.descriptions = dict(descriptions or {}, **recording.descriptions)
        self.position = 0.0
        self.playing = False
        self.speed = 1.0
        self.state = ViewState()
        self._next = 0                # index of the first message not fed yet
        self.seek(0.0)

    def seek(self, position: float) -> None:
        """Show bag time ``position`` (s): the `WINDOW` before it fed into a fresh state."""
        recording = self.recording
        position = min(max(position, 0.0), recording.duration)
        self.state = ViewState()
        for name, urdf in self.descriptions.items():
            self.state.robot(name).description = urdf
        end = bisect.bisect_right(recording.times, position)
        first = bisect.bisect_left(recording.times, position - WINDOW)
        for index in range(first, end):
            self._feed(*recording.messages[index], recording.times[index])
        self.position, self._next = position, end

    def advance(self, wall_seconds: float) -> None:
        """Play on for ``wall_seconds`` at the speed (nothing while paused)."""
        if not self.playing:
            return
        recording = self.recording
        position = min(self.position + wall_seconds * self.speed, recording.duration)
        end = bisect.bisect_right(recording.times, position)
        for index in range(self._next, end):
            self._feed(*recording.messages[index], recording.times[index])
        self.position, self._next = position, end
        if position >= recording.duration:
            self.playing = False

    def _feed(self, topic, type_name, data, when):
        feed(self.state, topic, type_name, data, when)


def speed_of(label: str) -> float:
    """Return the factor of a `SPEEDS` label ('x0.25' -> 0.25)."""
    return float(label[1:])


def params_descriptions(files: Sequence[str], robots: Sequence[str]) -> dict:
    """Return the URDF of each robot from the simulator's parameter files (`urdf`'s way)."""
    from ..core.simulator.simulation import description_for
    from ..core.config_files import read_parameters
    values = read_parameters(*files)
    return {robot: description_for(values, robot) for robot in robots}
