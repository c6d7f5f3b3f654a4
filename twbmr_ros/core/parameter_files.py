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

"""Reading ROS parameter files (the format of config/*.yaml) outside a node."""

import os

from .physics.robot_params import robot_params_from_mapping, RobotParams


class ConfigFileError(ValueError):
    """A parameter file that cannot be found or read; the message names the file."""


def config_path(name: str) -> str:
    """
    Return the path of a file of the package's config folder.

    The source tree's ``config/`` next to the package when it is there (running with
    ``python3 -m`` from the source tree), else the installed ``share/twbmr_ros/config``.

    Raises
    ------
    ConfigFileError
        If neither exists.

    """
    package = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    here = os.path.join(os.path.dirname(package), 'config', name)
    if os.path.isfile(here):
        return here
    try:
        from ament_index_python.packages import get_package_share_directory
        installed = os.path.join(get_package_share_directory('twbmr_ros'), 'config', name)
    except (ImportError, LookupError, OSError, ValueError):
        installed = None
    if installed and os.path.isfile(installed):
        return installed
    raise ConfigFileError(f'config file {name} found neither at {here} nor in the installed '
                          'share/twbmr_ros/config')


def parameter_file(name: str) -> str:
    """
    Return the path of a parameter file named as ``--params-file`` takes it.

    A path to a file from the working directory (or an absolute path) as it is; else a name
    in the package's share folder, ``config/realistic.yaml`` (as the README writes it from
    the repository, so that it works from any folder), or in its config folder,
    ``realistic.yaml``: the source tree's where it runs from it, else the installed one.

    Raises
    ------
    ConfigFileError
        If it is none of these; the message says where it was looked for.

    """
    if os.path.isabs(name) or os.path.isfile(name):
        return name
    package = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    roots = [os.path.dirname(package)]
    try:
        from ament_index_python.packages import get_package_share_directory
        roots.append(get_package_share_directory('twbmr_ros'))
    except (ImportError, LookupError, OSError, ValueError):
        pass
    for relative in (name, os.path.join('config', name)):
        for root in roots:
            if os.path.isfile(os.path.join(root, relative)):
                return os.path.join(root, relative)
    raise ConfigFileError(f'parameter file {name} found neither in {os.getcwd()} nor in the '
                          f"package's folders or their config/ ({', '.join(roots)})")


def _flatten(values, prefix=''):
    flat = {}
    for key, value in values.items():
        if isinstance(value, dict):
            flat.update(_flatten(value, f'{prefix}{key}.'))
        else:
            flat[f'{prefix}{key}'] = value
    return flat


def read_parameters(*paths: str) -> dict:
    """
    Return the parameters of ROS parameter files by name, as a node would see them.

    Every section's ``ros__parameters`` counts (``/**``, a node name...), later files and
    sections win; nested mappings become dotted names (``robot: {body_mass: 41.0}`` is
    ``robot.body_mass``).

    Raises
    ------
    ConfigFileError
        If a file cannot be read or has no ``ros__parameters`` section.

    """
    import yaml
    values = {}
    for path in paths:
        try:
            with open(path) as handle:
                # libyaml's safe loader where PyYAML has it (the same YAML, ten times faster)
                data = yaml.load(handle, Loader=getattr(yaml, 'CSafeLoader', yaml.SafeLoader))
        except (OSError, yaml.YAMLError) as error:
            raise ConfigFileError(f'cannot read parameters from {path}: {error}') from None
        sections = [section['ros__parameters'] for section in (data or {}).values()
                    if isinstance(section, dict)
                    and isinstance(section.get('ros__parameters'), dict)]
        if not sections:
            raise ConfigFileError(f'{path} has no ros__parameters section')
        for section in sections:
            values.update(_flatten(section))
    return values


def load_robot(path: str) -> RobotParams:
    """
    Read the ``robot.*`` parameters of a ROS parameter file (the format of robot.yaml).

    Parameters
    ----------
    path : str
        A YAML parameter file; other parameters are ignored.

    Returns
    -------
    RobotParams
        Validated; missing parameters take their defaults.

    Raises
    ------
    ConfigFileError
        If the file cannot be read or has no ``robot.*`` entries.
    ParameterError
        If a value breaks its rule.

    """
    values = {key: value for key, value in read_parameters(path).items()
              if key.startswith('robot.')}
    if not values:
        raise ConfigFileError(f'{path} has no robot.* entries under ros__parameters')
    return robot_params_from_mapping(values)


NODE_FILES = {'simulator': ('robot.yaml', 'simulator.yaml'),
              'controller': ('robot.yaml', 'controller.yaml')}
"""The parameter files each node is started with (README: Running the nodes)."""


def node_parameters(node: str, files=(), overrides=None) -> dict:
    """
    Return the parameters that ``node`` ('simulator' or 'controller') sees, by name.

    As the README starts it: its own files, then ``files`` (paths, or names in the
    package's share folder or config/: `parameter_file`; later files win), then
    ``overrides`` (``-p name:=value``).
    """
    paths = [config_path(name) for name in NODE_FILES[node]]
    paths += [parameter_file(name) for name in files]
    values = read_parameters(*paths)
    values.update(overrides or {})
    return values


def node_configs(files=(), simulator=None, controller=None):
    """
    Return the engine and the controllers' configurations of the two nodes, in-process.

    Parameters
    ----------
    files : sequence of str
        Parameter files given to both nodes after their own (e.g. ``['realistic.yaml']``).
    simulator, controller : dict, optional
        Each node's ``-p`` overrides.

    Returns
    -------
    engine : Engine
        The simulator's engine (one robot per name in ``robots``).
    configs : tuple of ControllerNodeConfig
        The controller of each robot (the same parameters for every robot).

    Raises
    ------
    ConfigFileError, ParameterError
        A file that cannot be read, a value a node would refuse.

    """
    return configs_from_parameters(node_parameters('simulator', files, simulator),
                                   node_parameters('controller', files, controller))


def configs_from_parameters(simulator: dict, controller: dict):
    """
    Return `node_configs` of the two nodes' parameters by name (files already read).

    Raises
    ------
    ParameterError
        A value a node would refuse.

    """
    from .control.supervisor import ControllerNodeConfig
    from .engine import Engine
    from .physics.simulation import robot_configs, simulator_config_from_mapping
    from .settings import build
    config = simulator_config_from_mapping(simulator)
    robots = robot_configs(config, simulator)
    control = build(ControllerNodeConfig, controller)
    return Engine(config, robots), (control,) * len(robots)
