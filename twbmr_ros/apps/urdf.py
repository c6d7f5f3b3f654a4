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
``urdf --params-file FILE [--params-file FILE ...]``: print the robot's URDF.

The description is built from the same parameters the simulator integrates
(`twbmr_ros.core.physics.description`), so it can never disagree with the dynamics.  Give the
files the simulator gets: the ``robot.*`` parameters, and optionally the frame names
(``frame_prefix``, ``base_frame``, ``imu_frame``) and ``max_wheel_torque``; ``--robot NAME``
takes a named robot's ``NAME.<parameter>`` overrides and its ``NAME/`` frame prefix.  For
example, with robot_state_publisher::

    ros2 run robot_state_publisher robot_state_publisher --ros-args -p \
      robot_description:="$(ros2 run twbmr_ros urdf --params-file config/robot.yaml)"
"""

import argparse
import sys

from ..core.config_files import ConfigFileError, read_parameters
from ..core.physics.description import DescriptionError
from ..core.settings import ParameterError
from ..core.simulator.simulation import description_for


def main(args=None):
    """Print the URDF; exit 2 for an unreadable file or an invalid parameter."""
    parser = argparse.ArgumentParser(prog='urdf', description=__doc__.strip().splitlines()[0])
    parser.add_argument('--params-file', action='append', required=True, metavar='FILE',
                        help='ROS parameter file (repeatable; later files win)')
    parser.add_argument('--robot', default='', metavar='NAME',
                        help='a named robot of the robots parameter')
    options = parser.parse_args(args)
    try:
        text = description_for(read_parameters(*options.params_file), options.robot)
    except (ConfigFileError, ParameterError, DescriptionError) as error:
        print(f'urdf: {error}', file=sys.stderr)
        return 2
    sys.stdout.write(text)
    return 0


if __name__ == '__main__':
    sys.exit(main())
