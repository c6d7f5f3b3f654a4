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

"""The docs document every parameter, executable and config file the package has."""

import glob
import itertools
import os
import re
import sys

from twbmr_ros.core.controller.supervisor import CONTROLLER_NODE_SETTINGS
from twbmr_ros.core.simulator.simulation import SIMULATOR_SETTINGS

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
DOC = os.path.join(ROOT, 'doc')
sys.path.insert(0, os.path.join(DOC, '_ext'))

import twbmr_tables  # noqa: E402


def read(*parts):
    with open(os.path.join(ROOT, *parts)) as handle:
        return handle.read()


def pages():
    """Return the doc pages: path relative to doc/ -> text."""
    return {os.path.relpath(path, DOC): read(path)
            for path in sorted(glob.glob(os.path.join(DOC, '*.md'))
                               + glob.glob(os.path.join(DOC, '*.rst')))}


def test_every_parameter_is_in_exactly_one_generated_table():
    """The parameter tables rendered at build time hold each node's every setting once."""
    groups = twbmr_tables.parameter_groups()
    for settings, node in ((SIMULATOR_SETTINGS, ('robot', 'simulator', 'realism')),
                           (CONTROLLER_NODE_SETTINGS, ('robot', 'controller', 'estimator'))):
        for setting in settings:
            holding = [g for g in node if setting.name in {s.name for s in groups[g]}]
            assert len(holding) == 1, (setting.name, holding)
    directives = re.findall(r'^```\{parameter-table\} (\w+)$', ''.join(pages().values()), re.M)
    assert sorted(directives) == sorted(groups)
    for group in groups:
        for row in twbmr_tables.parameter_rows(group):
            assert len(row) == len(twbmr_tables.PARAMETER_HEADER) and all(
                isinstance(cell, str) for cell in row), row


def test_an_unknown_parameter_table_names_the_known_ones():
    try:
        twbmr_tables.parameter_rows('simulater')
    except KeyError as err:
        assert 'simulater' in err.args[0] and 'simulator' in err.args[0]
    else:
        raise AssertionError('no error for an unknown group')


def test_the_performance_tables_come_from_the_committed_benchmark():
    """doc/benchmark.json is a benchmark --json document with its machine and date."""
    document = twbmr_tables.read_benchmark(os.path.join(DOC, 'benchmark.json'))
    assert document['started_utc'] and document['machine']['cpu_model']
    assert document['figures'] and twbmr_tables.benchmark_rows(document)
    for name in re.findall(r'^```\{benchmark-table\} (\S+)$', read('doc', 'performance.md'),
                           re.M):
        assert os.path.exists(os.path.join(DOC, name)), name
    conditions = twbmr_tables.benchmark_conditions(document)
    assert document['machine']['cpu_model'] in conditions


def test_every_executable_is_in_the_readme():
    readme = read('README.md')
    scripts = re.findall(r"'(\w+) = twbmr_ros\.", read('setup.py'))
    assert {'simulator', 'controller', 'drive'} <= set(scripts)
    for name in scripts:
        assert f'`{name}`' in readme, name


def test_the_links_of_the_readme_and_the_pages_resolve():
    """Every relative link and picture of README.md and doc/ names a file that exists."""
    documents = {'README.md': read('README.md')}
    documents.update({os.path.join('doc', name): text for name, text in pages().items()})
    for name, text in documents.items():
        for target in re.findall(r'\]\(([^)\s]+)\)', text):
            if re.match(r'[a-z]+://', target) or target.startswith('#'):
                continue
            path = os.path.join(ROOT, os.path.dirname(name), target.split('#')[0])
            assert os.path.exists(path), f'{name}: {target}'


def test_every_page_is_in_the_toctree_and_the_readme_is_short():
    index = read('doc', 'index.md')
    listed = set(re.findall(r'^(\w+)$', index, re.M))
    for name in pages():
        if name != 'index.md':
            assert os.path.splitext(name)[0] in listed, name
    assert len(read('README.md').splitlines()) <= 200


CONFIG_FILES = {'robot.yaml': ('simulator', 'controller'),
                'simulator.yaml': ('simulator',),
                'controller.yaml': ('controller',),
                'realistic.yaml': ('simulator', 'controller'),
                'paper_case1.yaml': ('simulator', 'controller'),
                'paper_case2.yaml': ('simulator', 'controller'),
                'slope.yaml': ('simulator', 'controller'),
                'ice.yaml': ('simulator', 'controller')}
"""The parameter files of config/ and the nodes that read them (doc/ros_interface.md)."""

NODE_SETTINGS = {'simulator': SIMULATOR_SETTINGS, 'controller': CONTROLLER_NODE_SETTINGS}

ROS_DEFAULTS = {'use_sim_time': False}
"""Parameters every ROS node has that a config file may set, with their ROS defaults."""

OVERRIDE = '# override:'
"""Marks a value in a config file that differs from its default, and says why."""

OVERRIDE_ALL = '# override-all:'
"""Starts a line of a config file's header: every value of the file is a deliberate override."""


def _is(value, default) -> bool:
    """Return whether a parameter value is ``default``, in value and in ROS type."""
    if isinstance(default, tuple):
        default = list(default)
    if isinstance(default, list):
        return (isinstance(value, list) and len(value) == len(default)
                and all(_is(v, d) for v, d in zip(value, default)))
    return value == default and type(value) is type(default)


def _defaults(name, nodes):
    """Return the defaults of parameter ``name`` in each of ``nodes`` that has it."""
    found = [spec.default for node in nodes for spec in NODE_SETTINGS[node]
             if spec.name == name]
    return found or ([ROS_DEFAULTS[name]] if name in ROS_DEFAULTS else [])


def test_every_config_value_is_its_default_or_a_marked_override():
    """
    A config file shows a value the nodes take anyway, or a deliberate override, marked so.

    simulator.yaml, controller.yaml and robot.yaml (and the paper cases) show settings a user
    looks for at their `Spec` defaults; a value there that is not the default of every node
    reading the file is marked on its line with `OVERRIDE` and a reason.  A file whose header
    has an `OVERRIDE_ALL` line (realistic.yaml) holds only overrides: no value of it may be
    the default of every node that reads it.  Every name is a parameter of such a node.
    """
    from twbmr_ros.core.config_files import read_parameters
    for config, nodes in CONFIG_FILES.items():
        lines = read('config', config).splitlines()
        header = itertools.takewhile(lambda line: not line.strip() or line.startswith('#'),
                                     lines)
        whole_file = any(line.startswith(OVERRIDE_ALL) for line in header)
        values = read_parameters(os.path.join(ROOT, 'config', config))
        assert values, config
        for name, value in values.items():
            defaults = _defaults(name, nodes)
            assert defaults, f'{config}: {name} is not a parameter of the {" or ".join(nodes)}'
            default = all(_is(value, d) for d in defaults)
            if whole_file:
                assert not default, (f'{config} holds overrides ({OVERRIDE_ALL}), but {name}: '
                                     f'{value!r} is the default')
                continue
            line = next(line for line in lines if re.match(
                rf'^\s+({re.escape(name)}|{re.escape(name.split(".")[-1])}):', line))
            marked = re.search(rf'{OVERRIDE}\s*(\S?)', line)
            shown = defaults[0] if all(d == defaults[0] for d in defaults) else defaults
            problem = f'{config}: {name}: {value!r} (default {shown!r})'
            if default:
                assert marked is None, f'{problem} is marked as an override'
            else:
                assert marked and marked.group(1), f'{problem} needs "{OVERRIDE} <why>"'


def test_the_config_files_leave_the_nodes_at_their_defaults():
    """robot.yaml with simulator.yaml or controller.yaml configure what no file would."""
    from twbmr_ros.core.config_files import node_parameters
    from twbmr_ros.core.controller.supervisor import ControllerNodeConfig
    from twbmr_ros.core.settings import build
    from twbmr_ros.core.simulator.simulation import simulator_config_from_mapping
    assert simulator_config_from_mapping(node_parameters('simulator')) \
        == simulator_config_from_mapping({})
    controller = node_parameters('controller')
    assert controller.pop('use_sim_time') is True
    assert build(ControllerNodeConfig, controller) == build(ControllerNodeConfig, {})
