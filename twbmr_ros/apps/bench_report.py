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
The benchmark's figures and their output.

Each figure with its reference, their ratio, its target (PASS or MISS) and its conditions;
the table, the machine it ran on and the JSON document.
"""

import math
import os
import platform
import sys
import time

import numpy as np

TARGETS = {'free_rtf_recorder': ('>=', 30.0), 'lockstep_rtf_recorder': ('>=', 5.0),
           'cpu_total': ('<=', 25.0), 'gym_vector_env': ('ratio >=', 100.0)}
"""The targets the benchmark checks, by figure (a miss is reported, not an error): on its
value, or with ``ratio`` on its ratio to its reference."""


# --------------------------------------------------------------------------------------------
# Figures
# --------------------------------------------------------------------------------------------

def finite_or_none(value):
    """Return ``value`` as a float, or None when it is missing or not finite."""
    if value is None:
        return None
    value = float(value)
    return value if math.isfinite(value) else None


class Report:
    """The figures measured so far, printed as they come."""

    def __init__(self, started: float):
        self.started = started
        self.figures = {}
        self.setups = {}
        self.errors = []

    def setup(self, name, conditions):
        """Record the conditions several figures share (a run of processes, say)."""
        self.setups[name] = conditions
        return name

    def add(self, key, title, value, unit, conditions, reference=None, extra=None,
            setup=None):
        """
        Record and print one figure.

        Parameters
        ----------
        key : str
            Identifier in the JSON output.
        title : str
            What it is, in words.
        value : float
            The figure.
        unit : str
            Its unit.
        conditions : dict
            How it was measured (subscribers, rates, durations, ...), besides ``setup``'s.
        reference : tuple, optional
            ``(label, value, unit, description)`` of what it is compared with; the ratio
            is value / reference value.
        extra : dict, optional
            Further numbers measured with it.
        setup : str, optional
            The shared conditions (`setup`) it was measured under.

        """
        figure = {'title': title, 'value': finite_or_none(value), 'unit': unit,
                  'conditions': dict(self.setups.get(setup, {}), **conditions),
                  'specific_conditions': conditions, 'setup': setup, 'extra': extra or {}}
        if reference is not None:
            label, ref_value, ref_unit, description = reference
            figure['reference'] = {'label': label, 'value': finite_or_none(ref_value),
                                   'unit': ref_unit, 'description': description}
            if figure['value'] is not None and figure['reference']['value']:
                figure['ratio'] = figure['value'] / figure['reference']['value']
        if key in TARGETS:
            op, bound = TARGETS[key]
            checked = figure.get('ratio') if op.startswith('ratio') else figure['value']
            met = checked is not None and (
                checked >= bound if op.endswith('>=') else checked <= bound)
            figure['target'] = {'op': op, 'value': bound}
            figure['verdict'] = 'PASS' if met else 'MISS'
        self.figures[key] = figure
        text = f'{fmt(value)} {unit}'
        if reference is not None:
            text += f'; {reference[0]}: {fmt(reference[1])} {reference[2]}'
            if 'ratio' in figure:
                text += f', ratio {fmt(figure["ratio"])}'
        if 'verdict' in figure:
            op, bound = TARGETS[key]
            text += f'; target {op} {fmt(bound)}: {figure["verdict"]}'
        print(f'[{time.monotonic() - self.started:5.1f} s] {key}: {text}', flush=True)
        return figure

    def fail(self, group, err):
        """Record that a group broke (its figures are missing)."""
        self.errors.append(f'{group}: {err}')
        print(f'[{time.monotonic() - self.started:5.1f} s] {group}: FAILED: {err}',
              file=sys.stderr, flush=True)


def fmt(value) -> str:
    """Return a number with about three significant digits (thousands separated)."""
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return 'n/a'
    magnitude = abs(value)
    if magnitude >= 1000.0:
        return f'{value:,.0f}'
    if magnitude >= 100.0:
        return f'{value:.0f}'
    if magnitude >= 10.0:
        return f'{value:.1f}'
    if magnitude >= 1.0:
        return f'{value:.2f}'
    if magnitude == 0.0:
        return '0'
    return f'{value:.3g}'


def percentile(values, fraction):
    """Return the ``fraction`` quantile of ``values`` (nearest rank)."""
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, max(0, int(math.ceil(fraction * len(ordered))) - 1))]


# --------------------------------------------------------------------------------------------
# Output
# --------------------------------------------------------------------------------------------

def machine_info() -> dict:
    """Return what the figures depend on: CPU, cores, load, Python, numpy, rclpy, RMW."""
    cpu = platform.processor() or 'unknown'
    try:
        with open('/proc/cpuinfo') as handle:
            for line in handle:
                if line.startswith('model name'):
                    cpu = line.split(':', 1)[1].strip()
                    break
    except OSError:
        pass
    info = {'cpu_model': cpu, 'cores': os.cpu_count(),
            'cores_usable': len(os.sched_getaffinity(0)), 'load_average': os.getloadavg(),
            'kernel': platform.release(), 'python': platform.python_version(),
            'numpy': np.__version__}
    from importlib import metadata
    for name in ('ros-jazzy-rclpy', 'rclpy'):
        try:
            info['rclpy'] = metadata.version(name)
            break
        except metadata.PackageNotFoundError:
            continue
    try:
        from rclpy.utilities import get_rmw_implementation_identifier
        info['rmw_implementation'] = get_rmw_implementation_identifier()
    except ImportError:
        info['rmw_implementation'] = None
    info['ros_distro'] = os.environ.get('ROS_DISTRO', 'jazzy (PyPI wheels)')
    return info


def print_table(report, machine, total):
    """Print every figure beside its reference, then the conditions of each."""
    rows = [('figure', 'value', 'unit', 'reference', 'ref. unit', 'reference is', 'ratio',
             'target', 'result')]
    for key, figure in report.figures.items():
        reference = figure.get('reference') or {}
        target = figure.get('target')
        rows.append((key, fmt(figure['value']), figure['unit'], fmt(reference.get('value')),
                     reference.get('unit', ''), reference.get('label', ''),
                     fmt(figure['ratio']) if 'ratio' in figure else '',
                     '' if target is None else f'{target["op"]} {fmt(target["value"])}',
                     figure.get('verdict', '')))
    widths = [max(len(row[i]) for row in rows) for i in range(len(rows[0]))]
    right = (1, 3, 6)
    print()
    print(f'twbmr_ros benchmark, {total:.0f} s: {machine["cpu_model"]}, {machine["cores"]} '
          f'cores (load {machine["load_average"][0]:.2f} at the start), Python '
          f'{machine["python"]}, numpy {machine["numpy"]}, rclpy {machine.get("rclpy")}, '
          f'{machine.get("rmw_implementation")}')
    for n, row in enumerate(rows):
        print('  '.join(cell.rjust(w) if i in right else cell.ljust(w)
                        for i, (cell, w) in enumerate(zip(row, widths))).rstrip())
        if n == 0:
            print('  '.join('-' * w for w in widths))
    print()
    print('Set-ups:')
    for name, conditions in report.setups.items():
        print(f'  [{name}]')
        for item, value in conditions.items():
            print(f'      {item}: {value}')
    print('Figures (ratio = value / reference):')
    for key, figure in report.figures.items():
        setup = f' [{figure["setup"]}]' if figure['setup'] else ''
        print(f'  {key}{setup}: {figure["title"]}')
        reference = figure.get('reference')
        if reference is not None:
            print(f'      reference: {reference["description"]}')
        for item, value in figure['specific_conditions'].items():
            print(f'      {item}: {round_all(value)}')
        for item, value in figure['extra'].items():
            print(f'      measured {item}: {round_all(value)}')
    for error in report.errors:
        print(f'ERROR {error}')


def round_all(value):
    """Return ``value`` with its floats rounded for printing."""
    if isinstance(value, float):
        return float(f'{value:.4g}')
    if isinstance(value, dict):
        return {k: round_all(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [round_all(v) for v in value]
    return value


def clean(value):
    """Return ``value`` with non-finite floats as None (for strict JSON)."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {str(k): clean(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [clean(v) for v in value]
    return value
