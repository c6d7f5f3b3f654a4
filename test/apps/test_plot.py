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

"""The demo plot's slip intervals, from the simulator's /diagnostics statuses."""

from twbmr_ros.apps.plot import slip_intervals, summary


def series(times, counts, now):
    """Return a bag's series with only the simulator's slip statuses (and no motion)."""
    return {'t_diag': times, 'wheel_slips': counts, 'wheel_slipping': now, 'pitch': [0.0],
            't_odom': [], 'x': [], 'y': []}


def test_the_seconds_a_slip_began_or_went_on_in_are_marked_and_joined():
    # slips begin between 1 and 2 s, go on at 3 s; one more begins and ends in 5 to 6 s
    got = series([0.0, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0], [0, 0, 2, 2, 2, 2, 3],
                 [False, False, True, True, False, False, False])
    assert slip_intervals(got) == [(1.0, 3.0), (5.0, 6.0)]
    assert summary(got)['wheel_slips'] == 3


def test_a_ground_that_grips_marks_nothing():
    assert slip_intervals(series([0.0, 1.0, 2.0], [0, 0, 0], [False] * 3)) == []
    assert summary(series([], [], []))['wheel_slips'] is None
