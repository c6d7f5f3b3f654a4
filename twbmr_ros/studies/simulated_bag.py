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
A rosbag2 of the two nodes' run made in-process: what ``record`` would write, without DDS.

The simulator's engine and the controller core run in lockstep (`_run_nodes`); at each sample
the messages the simulator publishes (its own `SensorEncoder`: joint_states, imu, odom,
wheel_odom) are written to an mcap bag, stamped with the simulation time as ``record``
stamps them.  A bag of a known robot, for ``identify`` and its checks.

The imu's orientation is what a real robot's attitude filter publishes (`filtered_imu`): the
controller's own estimate of the pitch (``estimator: filter``, from the gyro, the
accelerometer and the encoders, as realistic.yaml has it), not the simulator's exact one.
"""

import math

from ..core.config_files import node_configs
from ..core.drive_script import parse_steps, stamped_script
from ..core.physics.sensor_models import imu_covariances
from ..core.physics.terrain import quaternion_product
from ..core.simulator.closed_loop import _run_nodes
from ..ros.conversions import SensorEncoder

TOPICS = {'/joint_states': 'sensor_msgs/msg/JointState', '/imu': 'sensor_msgs/msg/Imu',
          '/odom': 'nav_msgs/msg/Odometry', '/wheel_odom': 'nav_msgs/msg/Odometry'}
"""The topics written, with their types."""


def filtered_imu(imu, controller, stamp_ns: int):
    """
    Return an IMU sample with the orientation of the robot's attitude filter, or None.

    Parameters
    ----------
    imu : ImuMeasured
        The simulator's sample (its exact orientation ``Rz(psi) Ry(theta)``).
    controller : ControllerNodeState
        The controller after it took that sample: its estimator's pitch replaces theta
        (the heading kept).
    stamp_ns : int
        The sample's stamp.

    Returns
    -------
    ImuMeasured or None
        None while the estimator has not taken this sample (it starts at the first).

    """
    from ..core.physics.ideal_sensors import measurement_from_imu
    estimator = controller.estimator
    if estimator is None or controller.estimated_ns != stamp_ns or imu.orientation is None:
        return None
    half = 0.5 * measurement_from_imu(imu.orientation, imu.angular_velocity).pitch
    heading = quaternion_product(imu.orientation, (0.0, -math.sin(half), 0.0, math.cos(half)))
    half = 0.5 * estimator.pitch
    return imu._replace(orientation=quaternion_product(
        heading, (0.0, math.sin(half), 0.0, math.cos(half))))


def robot_overrides(robot) -> dict:
    """Return the simulator's ``robot.*`` parameters of a `RobotParams`."""
    from ..core.physics.robot import ROBOT_PARAMETERS
    values = {}
    for spec in ROBOT_PARAMETERS:
        value = getattr(robot, spec.name[len('robot.'):])
        values[spec.name] = list(value) if isinstance(value, tuple) else value
    return values


def write_simulated_bag(path, steps, seconds: float, files=(), simulator=None,
                        topics=tuple(TOPICS)) -> bool:
    """
    Run the two nodes in-process on a drive script and write what the simulator publishes.

    Parameters
    ----------
    path : str or path
        The bag directory to create.
    steps : list
        A drive script's steps (`twbmr_ros.core.drive_script.parse_steps` reads them), sent
        stamped ahead as ``drive --stamped --lookahead`` sends them.
    seconds : float
        Simulation time to run (s).
    files : sequence of str
        Parameter files given to both nodes after their own (e.g. ``['realistic.yaml']``).
    simulator : dict, optional
        The simulator's ``-p`` overrides (``robot.*`` of the simulated robot: the
        controller keeps its own files' robot); lockstep is always on, and so is
        ``publish_orientation``.
    topics : sequence of str
        The topics to write (of `TOPICS`).

    Returns
    -------
    bool
        Whether the robot fell.

    Notes
    -----
    With the controller's ``estimator: filter`` the imu's orientation is its estimate
    (`filtered_imu`; the first samples, before it starts, are not written); with
    ``direct`` the exact one.

    """
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import get_typestore, Stores
    engine, controllers = node_configs(list(files), simulator=dict(
        simulator or {}, lockstep=True, publish_orientation=True),
                                       controller={'cmd_vel_stamped': True})
    config = engine.configs[0]
    encoder = SensorEncoder(config.frames, imu_covariances(
        config.sensors.imu, config.physics_rate / config.steps_per_imu))
    commands = [(stamp_ns, v, w) for stamp_ns, _, v, w in
                stamped_script(parse_steps(steps), 0, 50_000_000)]
    writer = Writer(str(path), version=9, storage_plugin=StoragePlugin.MCAP)
    writer.open()
    store = get_typestore(Stores.ROS2_JAZZY)
    connections = {topic: writer.add_connection(topic, TOPICS[topic], typestore=store)
                   for topic in topics}
    stamp = engine.config.step_nanoseconds

    def observe(step):
        now = stamp(step.sample.step)
        messages = []
        if step.sample.full:
            wheels = step.sample.wheels[0]
            at = stamp(wheels.step)
            messages += [('/odom', encoder.odom(wheels.truth, at)),
                         ('/joint_states', encoder.joint_states_measured(wheels, at)),
                         ('/wheel_odom', encoder.wheel_odom(wheels, at))]
        imu = step.sample.imu[0]
        at = stamp(imu.step)
        if controllers[0].estimation.estimator == 'filter':
            imu = filtered_imu(imu, step.controllers[0], at)
        if imu is not None:
            messages.append(('/imu', encoder.imu_measured(imu, at)))
        for topic, data in messages:
            if topic in connections:
                writer.write(connections[topic], now, data)

    try:
        state, _ = _run_nodes(engine, controllers,
                              int(round(seconds * engine.config.physics_rate)),
                              commands=commands, observe=observe)
    finally:
        writer.close()
    return bool(state.robots[0].sim.fallen)
