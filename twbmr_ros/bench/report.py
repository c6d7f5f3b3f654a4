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
           'cpu_total': ('<=', 25.0), 'gym_vector_env': ('ratio >=', 100.0),
           'view_rtf_ratio': ('ratio >=', 0.8), 'view_cpu': ('<=', 15.0),
           'view_page_fps': ('>=', 20.0)}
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
        self.skipped = {}
        """Figure -> why it was not measured here (a missing optional part)."""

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

    def skip(self, keys, reason):
        """Record and print that figures were not measured here, and why."""
        for key in keys:
            self.skipped[key] = reason
        print(f'[{time.monotonic() - self.started:5.1f} s] {", ".join(keys)}: skipped: '
              f'{reason}', flush=True)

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
    for key, reason in report.skipped.items():
        print(f'SKIPPED {key}: {reason}')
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


# --------------------------------------------------------------------------------------------
# Two runs side by side (``benchmark --compare BEFORE.json AFTER.json``)
# --------------------------------------------------------------------------------------------

LOWER_IS_BETTER_UNITS = ('s', 'ms', 'us', 'us/msg', '%', '/min')
"""Units of figures that are costs (times, CPU shares, overruns): smaller is better."""


def higher_is_better(key: str, figure: dict) -> bool:
    """Return whether a larger value of a figure is better (rates, ratios) or worse (costs)."""
    if key in TARGETS:
        return TARGETS[key][0].endswith('>=')
    return figure.get('unit') not in LOWER_IS_BETTER_UNITS


def compare(before: dict, after: dict, tolerance: float = 0.05) -> list:
    """
    Return the figures of two ``benchmark --json`` documents side by side.

    Parameters
    ----------
    before, after : dict
        The documents (their ``'figures'``).
    tolerance : float
        The fraction by which a figure may be worse before it is marked ``'worse'``.

    Returns
    -------
    list of dict
        Per figure in either, in the order of ``after`` then ``before``: ``key``, ``unit``,
        ``before`` and ``after`` (None where missing), ``change`` (after / before, None
        where either is missing or zero) and ``verdict``: ``'better'``, ``'worse'`` (by more
        than ``tolerance``, in the figure's own direction: `higher_is_better`), ``'same'``
        or ``'missing'``.

    """
    old, new = before.get('figures', {}), after.get('figures', {})
    rows = []
    for key in list(new) + [k for k in old if k not in new]:
        first, second = old.get(key, {}), new.get(key, {})
        a, b = first.get('value'), second.get('value')
        change = b / a if a and b is not None else None
        verdict = 'missing'
        if change is not None:
            gain = change if higher_is_better(key, second or first) else (
                1.0 / change if change else math.inf)
            verdict = 'worse' if gain < 1.0 - tolerance else (
                'better' if gain > 1.0 + tolerance else 'same')
        rows.append({'key': key, 'unit': second.get('unit', first.get('unit', '')),
                     'before': a, 'after': b, 'change': change, 'verdict': verdict})
    return rows


def print_comparison(rows, tolerance: float) -> int:
    """Print `compare`'s rows as a table; return how many are worse."""
    print(f'{"figure":34s} {"before":>12s} {"after":>12s}  {"after/before":>12s}  unit')
    for row in rows:
        change = '-' if row['change'] is None else f'{row["change"]:.3f}'
        print(f'{row["key"]:34s} {fmt(row["before"]):>12s} {fmt(row["after"]):>12s}  '
              f'{change:>12s}  {row["unit"]}  {row["verdict"]}')
    worse = [row['key'] for row in rows if row['verdict'] == 'worse']
    print(f'{len(worse)} of {len(rows)} figures worse by more than {100 * tolerance:g} %'
          + (f': {", ".join(worse)}' if worse else ''))
    return len(worse)
