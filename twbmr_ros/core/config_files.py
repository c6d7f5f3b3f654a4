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
Reading ROS parameter files (the format of ``config/*.yaml``) outside a node, and checking them.

A parameter that no node of the package has (a misspelled ``max_sped``) is not applied; it is
said once, with the closest known name (`unknown_parameters`): as an
`UnknownParameterWarning` where a file is read here (``sweep``, ``gym``'s ``params_files``),
in the log by the nodes.
"""

import difflib
import os
import re
from typing import Iterable, Optional, Sequence, Tuple
import warnings

from .physics.robot import robot_params_from_mapping, RobotParams


class ConfigFileError(ValueError):
    """A parameter file that cannot be found or read; the message names the file."""


class UnknownParameterWarning(UserWarning):
    """A parameter file names a parameter that no node of the package has: it is not applied."""


ROS_PARAMETERS = ('use_sim_time', 'start_type_description_service')
"""The parameters rclpy declares on every node (known to every node)."""
ROS_PREFIXES = ('qos_overrides.',)
"""rclpy's own families of parameters (QoS overrides of publishers and subscriptions)."""
_ROBOT_NAME = re.compile(r'[A-Za-z_][A-Za-z0-9_]*$')
_WARNED = {}
"""The warnings registry of `read_parameters` (what it has shown, as `warnings` keeps it)."""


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


def _load(path: str):
    """Return the YAML document of a file, or raise `ConfigFileError` saying why not."""
    import yaml
    try:
        with open(path) as handle:
            # libyaml's safe loader where PyYAML has it (the same YAML, ten times faster)
            data = yaml.load(handle, Loader=getattr(yaml, 'CSafeLoader', yaml.SafeLoader))
    except OSError as error:
        raise ConfigFileError(f'cannot read parameters from {path}: '
                              f'{error.strerror or error}') from None
    except yaml.YAMLError as error:
        text = ' '.join(str(error).split())
        raise ConfigFileError(f'cannot read parameters from {path}: not valid YAML: '
                              f'{text}') from None
    if not isinstance(data, dict):
        raise ConfigFileError(
            f'{path} is not a ROS parameter file: it holds '
            f'{"nothing" if data is None else type(data).__name__ + " " + repr(data)[:40]}, '
            'not a mapping of node names (or /**) to {ros__parameters: {name: value}}')
    return data


def _line_of(path: str, name: str) -> int:
    """Return the line of a parameter file that names ``name``'s last part (1 if none)."""
    leaf = name.rpartition('.')[2]
    with open(path) as handle:
        for number, line in enumerate(handle, 1):
            if line.strip().startswith((f'{leaf}:', f'{name}:')):
                return number
    return 1


def check_parameter_file(path: str) -> None:
    """
    Check a ``--params-file`` of a node as far as rcl leaves it unchecked; raise if it is bad.

    rcl refuses a file it cannot parse with a traceback, and accepts an empty one, or one that
    is a plain string, in silence: both apply nothing.

    Raises
    ------
    ConfigFileError
        If the file cannot be read, is not YAML, not a mapping, or has no
        ``ros__parameters`` section (under a node name, ``/**`` or a namespace).

    """
    if next(_sections(_load(path)), None) is None:
        raise ConfigFileError(f'{path} has no ros__parameters section: write '
                              '"/**:" (or the node\'s name), then "  ros__parameters:", then '
                              'the parameters indented under it')


def read_parameters(*paths: str) -> dict:
    """
    Return the parameters of ROS parameter files by name, as a node would see them.

    Every section's ``ros__parameters`` counts (``/**``, a node name...), later files and
    sections win; nested mappings become dotted names (``robot: {body_mass: 41.0}`` is
    ``robot.body_mass``).  A name that no node of the package has is warned about once
    (`UnknownParameterWarning`, with the closest known name): it is not applied.

    Raises
    ------
    ConfigFileError
        If a file cannot be read or has no ``ros__parameters`` section.

    """
    values = {}
    for path in paths:
        data = _load(path)
        sections = [section['ros__parameters'] for section in data.values()
                    if isinstance(section, dict)
                    and isinstance(section.get('ros__parameters'), dict)]
        if not sections:
            raise ConfigFileError(f'{path} has no ros__parameters section')
        given = {}
        for section in sections:
            given.update(_flatten(section))
        for name, closest in unknown_parameters(given):
            # At the file's line, as a compiler says it; shown once per file, line and text
            # (the default warnings filter, with this module's registry).
            warnings.warn_explicit(unknown_parameter_text(name, closest),
                                   UnknownParameterWarning, path, _line_of(path, name),
                                   module=__name__, registry=_WARNED)
        values.update(given)
    return values


def package_parameters() -> frozenset:
    """Return the name of every parameter of the package's nodes (simulator, controller)."""
    from .controller.supervisor import CONTROLLER_NODE_SETTINGS
    from .simulator.simulation import SIMULATOR_SETTINGS
    return frozenset(spec.name for spec in SIMULATOR_SETTINGS + CONTROLLER_NODE_SETTINGS)


def _robot_settings() -> frozenset:
    from .simulator.simulation import ROBOT_SETTINGS
    return frozenset(spec.name for spec in ROBOT_SETTINGS)


def unknown_parameters(names: Iterable[str], known: Optional[Iterable[str]] = None,
                       robots: Optional[Sequence[str]] = None) -> Tuple[Tuple[str, str], ...]:
    """
    Return each of ``names`` that is not a known parameter, with the closest known name.

    Parameters
    ----------
    names : iterable of str
        The parameters given (a file's, a node's overrides).
    known : iterable of str, optional
        The known names (a node's own); default: every parameter of the package's nodes
        (`package_parameters`).  rclpy's own (`ROS_PARAMETERS`, `ROS_PREFIXES`) are known.
    robots : sequence of str, optional
        The simulated robots: a robot's own ``<name>.<setting>`` is known for these.  None:
        for any robot name (a file read for both nodes, or by the controller).

    Returns
    -------
    tuple of (str, str)
        ``(name, closest)`` in the order given; ``closest`` is '' where nothing is close.

    """
    known = set(package_parameters() if known is None else known) | set(ROS_PARAMETERS)
    per_robot = _robot_settings()
    if robots is not None:
        known |= {f'{robot}.{name}' for robot in robots for name in per_robot}

    def is_known(name):
        if name in known or name.startswith(ROS_PREFIXES):
            return True
        robot, _, rest = name.partition('.')
        return robots is None and rest in per_robot and bool(_ROBOT_NAME.match(robot))

    candidates = sorted(known)
    return tuple((name, next(iter(difflib.get_close_matches(name, candidates, 1)), ''))
                 for name in names if not is_known(name))


def unknown_parameter_text(name: str, closest: str, owner: str = '', robots=None) -> str:
    """
    Return the warning about an unknown parameter (`unknown_parameters`).

    ``owner``: the node that has no such parameter ('': no node of the package has it);
    ``robots`` as given to `unknown_parameters`.
    """
    robot, _, rest = name.partition('.')
    if robots is not None and rest in _robot_settings() and _ROBOT_NAME.match(robot):
        hint = (f"{robot} is not one of robots (a robot's own <name>.{rest} needs its "
                'name in robots)')
    elif closest:
        hint = f'did you mean {closest}?'
    elif owner and name in package_parameters():
        hint = 'it is a parameter of the other node of twbmr_ros: give it to that one'
    else:
        hint = "the docs' ROS interface page, Parameters section, lists every parameter"
    who = f'{owner} has no such parameter' if owner else 'no node of twbmr_ros has it'
    return f'unknown parameter {name} ignored ({who}): {hint}'


def _node_pattern(name: str):
    """Return the regular expression of a section's node name (``/**``, ``/*/node``...)."""
    tokens = [token for token in name.split('/') if token]
    return re.compile(''.join('(/[^/]+)*' if token == '**' else '/[^/]+' if token == '*'
                              else '/' + re.escape(token) for token in tokens) + '$')


def _sections(data, prefix=''):
    """Yield ``(node name, ros__parameters)`` of a parameter file's document (namespaces)."""
    for key, value in data.items():
        if isinstance(value, dict) and key != 'ros__parameters':
            name = f'{prefix}/{key}'
            if isinstance(value.get('ros__parameters'), dict):
                yield name, value['ros__parameters']
            yield from _sections(value, name)


def given_parameters(argv: Sequence[str], node: str) -> Tuple[Tuple[str, object, str], ...]:
    """
    Return every value a ROS command line gives the node ``node`` (its fully qualified name).

    Parameters
    ----------
    argv : sequence of str
        The command line (`ros_arguments`); its files were checked (`check_parameter_file`).
    node : str
        ``/namespace/name`` of the node.

    Returns
    -------
    tuple of (str, object, str)
        ``(name, value, source)`` in the order given: the values of every section of a
        ``--params-file`` whose node name matches (``/**``, ``/**/name``, ``name``...), and of
        every ``-p [node:]name:=value`` for it, as YAML reads them; ``source`` is
        ``--params-file PATH`` or ``-p``.  rcl merges them into one value per name, and of
        two values of different types it drops one without a word, so this is how a node
        sees each.

    """
    import yaml
    found = []
    for flag, text in ros_arguments(argv):
        if flag == '--params-file':
            for name, section in _sections(_load(text)):
                if _node_pattern(name).match(node):
                    found += [(key, value, f'--params-file {text}')
                              for key, value in _flatten(section).items()]
            continue
        rule, _, value = text.partition(':=')
        target, _, key = rule.rpartition(':')
        if target and not _node_pattern(target).match(node):
            continue
        try:
            found.append((key, yaml.safe_load(value), '-p'))
        except yaml.YAMLError:
            found.append((key, value, '-p'))
    return tuple(found)


def fits_kind(value, kind: str) -> bool:
    """
    Return whether a value from YAML has the ROS parameter type ``kind`` (`Spec.kind`).

    As rcl reads YAML where it differs from PyYAML: a plain ``1e3`` is a number, ``y`` a
    bool, ``~`` (None here) a string.  An empty list fits a list of any type.
    """
    if value is None:
        return kind == 'string'
    if isinstance(value, str) and kind == 'bool':
        return value in ('y', 'Y', 'n', 'N')    # rcl's bools that PyYAML leaves strings
    if isinstance(value, (list, tuple)):
        return kind.endswith('_array') and all(fits_kind(item, kind[:-6]) for item in value)
    if isinstance(value, str) and kind in ('integer', 'double'):
        try:
            int(value)
            return kind == 'integer'
        except ValueError:
            pass
        try:
            float(value)
            return kind == 'double'
        except ValueError:
            return False
    names = {bool: 'bool', int: 'integer', float: 'double', str: 'string'}
    return names.get(type(value)) == kind


def ros_arguments(argv: Sequence[str]) -> Tuple[Tuple[str, str], ...]:
    """
    Return the ``--params-file`` and ``-p`` arguments of a ROS command line, in order.

    ``(('--params-file', path), ('-p', 'name:=value'), ...)``: those between ``--ros-args``
    and ``--`` (or the end), as rcl reads them.
    """
    found, inside, args = [], False, list(argv)
    for index, arg in enumerate(args):
        if arg == '--ros-args':
            inside = True
        elif arg == '--':
            inside = False
        elif inside and arg in ('--params-file', '-p', '--param') and index + 1 < len(args):
            found.append(('-p' if arg == '--param' else arg, args[index + 1]))
    return tuple(found)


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
    Return the engine and the controllers of the two nodes, in-process.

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
    controllers : tuple of Controller
        The controller of each robot, built (`build_controller`; the same parameters for
        every robot).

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
    from .controller.supervisor import build_controller, ControllerNodeConfig
    from .settings import build
    from .simulator.engine import Engine
    from .simulator.simulation import robot_configs, simulator_config_from_mapping
    config = simulator_config_from_mapping(simulator)
    robots = robot_configs(config, simulator)
    control = build_controller(build(ControllerNodeConfig, controller))
    return Engine(config, robots), (control,) * len(robots)
