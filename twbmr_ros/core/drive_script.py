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
A drive script: timed (duration, v, w) cmd_vel steps, read, validated and scheduled.

`load_script` reads a YAML file (``steps:``, see config/demo_drive.yaml), `parse_steps`
validates a list of steps, `command_at` is the step in force at a time, and `stamped_script`
every command on a grid of stamps.  Played by ``drive`` (twbmr_ros.apps.drive) over ROS, and
in-process by the studies that simulate a script (twbmr_ros.studies.simulated_bag).
"""

import math


class ScriptError(ValueError):
    """A drive script that cannot be played; the text says what is wrong."""


def parse_steps(raw_steps):
    """
    Validate a list of steps.

    Parameters
    ----------
    raw_steps : list
        Each item a mapping ``{duration: s, linear: m/s, angular: rad/s, label: str}``
        (``linear``/``angular`` default 0) or a sequence ``(duration, linear, angular)``.

    Returns
    -------
    tuple
        ``((duration, linear, angular, label), ...)`` with floats.

    Raises
    ------
    ScriptError
        Empty script, a non-finite number, a duration <= 0, or an unknown field.

    """
    if not raw_steps:
        raise ScriptError('the drive script has no steps')
    steps = []
    for index, raw in enumerate(raw_steps):
        where = f'step {index + 1}'
        if isinstance(raw, dict):
            unknown = set(raw) - {'duration', 'linear', 'angular', 'label'}
            if unknown:
                raise ScriptError(f'{where}: unknown field(s) {sorted(unknown)}; expected '
                                  'duration, linear, angular, label')
            if 'duration' not in raw:
                raise ScriptError(f'{where}: duration is missing')
            values = (raw['duration'], raw.get('linear', 0.0), raw.get('angular', 0.0))
            label = str(raw.get('label', where))
        else:
            values = tuple(raw)
            if len(values) != 3:
                raise ScriptError(f'{where}: expected (duration, linear, angular), got {raw!r}')
            label = where
        try:
            duration, linear, angular = (float(v) for v in values)
        except (TypeError, ValueError):
            raise ScriptError(f'{where}: duration, linear and angular must be numbers, '
                              f'got {values!r}') from None
        if not all(math.isfinite(v) for v in (duration, linear, angular)):
            raise ScriptError(f'{where}: values must be finite, got {values!r}')
        if duration <= 0.0:
            raise ScriptError(f'{where}: duration must be > 0 s, got {duration}')
        steps.append((duration, linear, angular, label))
    return tuple(steps)


def load_script(path):
    """Read the steps of a YAML drive script (a ``steps:`` list); see `parse_steps`."""
    import yaml
    try:
        with open(path) as handle:
            data = yaml.safe_load(handle)
    except OSError as err:
        raise ScriptError(f'cannot read drive script {path}: {err}') from None
    except yaml.YAMLError as err:
        raise ScriptError(f'drive script {path} is not valid YAML: {err}') from None
    if not isinstance(data, dict) or 'steps' not in data:
        raise ScriptError(f'drive script {path} must be a mapping with a "steps" list')
    return parse_steps(data['steps'])


def command_at(steps, elapsed):
    """
    Return the step in force ``elapsed`` seconds after the start, or None when done.

    Returns
    -------
    tuple or None
        ``(index, duration, linear, angular, label)``.

    """
    start = 0.0
    for index, (duration, linear, angular, label) in enumerate(steps):
        if elapsed < start + duration:
            return (index, duration, linear, angular, label)
        start += duration
    return None


STOPS = 5
"""Zero commands sent after the script (a lost one does not leave the robot driving)."""


def stamped_script(steps, start_ns: int, period_ns: int) -> tuple:
    """
    Return every command of a script on its grid of stamps, as ``--lookahead`` sends them.

    Returns
    -------
    tuple
        ``((stamp [ns], index, v [m/s], w [rad/s]), ...)`` every ``period_ns`` from
        ``start_ns``; after the last step `STOPS` stops with index None.

    """
    commands, stamp_ns, stops = [], start_ns, 0
    while stops < STOPS:
        step = command_at(steps, (stamp_ns - start_ns) * 1e-9)
        if step is None:
            commands.append((stamp_ns, None, 0.0, 0.0))
            stops += 1
        else:
            commands.append((stamp_ns, step[0], step[2], step[3]))
        stamp_ns += period_ns
    return tuple(commands)
