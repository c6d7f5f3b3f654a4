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


"""The tables the docs render at build time: parameters from the Specs, figures from a benchmark.

Pure (no Sphinx): ``twbmr_docs`` turns these rows into tables, test/test_docs.py checks that
the groups cover every parameter of both nodes.
"""

import json

from twbmr_ros.bench.report import fmt
from twbmr_ros.core.controller.estimation import ESTIMATOR_SETTINGS
from twbmr_ros.core.controller.supervisor import CONTROLLER_NODE_SETTINGS
from twbmr_ros.core.physics.actuators import MOTOR_SETTINGS
from twbmr_ros.core.physics.sensor_models import SENSING_SETTINGS
from twbmr_ros.core.simulator.simulation import SIMULATOR_SETTINGS

PARAMETER_HEADER = ('parameter', 'default', 'unit', 'meaning', 'rule', 'change at run time')
"""The columns of a parameter table."""

BENCHMARK_HEADER = ('figure', 'what', 'value', 'reference', 'ratio', 'target')
"""The columns of a benchmark table."""


def parameter_groups() -> dict:
    """
    Return the parameter tables of the docs: group name -> tuple of Specs.

    Returns
    -------
    dict
        ``robot`` (the ``robot.*`` settings both nodes read), ``simulator``, ``realism`` (the
        simulator's sensor and motor models), ``controller`` and ``estimator``.

    """
    realism = {s.name for s in SENSING_SETTINGS + MOTOR_SETTINGS}
    estimator = {s.name for s in ESTIMATOR_SETTINGS}

    def robot(spec):
        return spec.name.startswith('robot.')
    return {
        'robot': tuple(s for s in SIMULATOR_SETTINGS if robot(s)),
        'simulator': tuple(s for s in SIMULATOR_SETTINGS
                           if not robot(s) and s.name not in realism),
        'realism': tuple(s for s in SIMULATOR_SETTINGS if s.name in realism),
        'controller': tuple(s for s in CONTROLLER_NODE_SETTINGS
                            if not robot(s) and s.name not in estimator),
        'estimator': tuple(s for s in CONTROLLER_NODE_SETTINGS if s.name in estimator)}


def parameter_rows(group: str) -> list:
    """
    Return the rows of one parameter table, one tuple of strings per setting.

    Parameters
    ----------
    group : str
        A key of `parameter_groups`.

    Returns
    -------
    list of tuple of str
        Name, default, unit, meaning, rule, and whether it can change at run time.

    Raises
    ------
    KeyError
        For an unknown group, naming the known ones.

    """
    groups = parameter_groups()
    if group not in groups:
        raise KeyError(f'no parameter group {group!r}; known: {", ".join(groups)}')
    return [(s.name, _default(s.default), s.unit, s.description, s.rule.text,
             'no' if s.read_only else 'yes') for s in groups[group]]


def _default(value) -> str:
    """Return a default as a parameter file writes it."""
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if value is None:
        return 'unset'
    if isinstance(value, (list, tuple)):
        return '[' + ', '.join(_default(v) for v in value) + ']'
    return str(value)


def read_benchmark(path: str) -> dict:
    """
    Return a ``benchmark --json`` document.

    Parameters
    ----------
    path : str
        The file.

    Returns
    -------
    dict
        The document.

    Raises
    ------
    ValueError
        When the file is not a benchmark document (no figures or no machine).

    """
    with open(path) as handle:
        document = json.load(handle)
    if not isinstance(document, dict) or 'figures' not in document \
            or 'machine' not in document:
        raise ValueError(f'{path} is not a benchmark --json file (no figures or no machine)')
    return document


def benchmark_conditions(document: dict) -> str:
    """Return one sentence: when, on what machine and under what load the figures were taken."""
    machine = document['machine']
    load = ', '.join(f'{v:.2f}' for v in machine.get('load_average', ()))
    text = (f'Measured by the benchmark command ({document.get("mode", "full")}) on '
            f'{document.get("started_utc", "an unknown date")[:16].replace("T", " ")} UTC '
            f'in {fmt(document.get("wall_seconds"))} s: {machine.get("cpu_model")}, '
            f'{machine.get("cores_usable")} of {machine.get("cores")} cores usable, load '
            f'average {load} at the start, Python {machine.get("python")}, numpy '
            f'{machine.get("numpy")}, rclpy {machine.get("rclpy")}, '
            f'{machine.get("rmw_implementation")}.')
    if load and machine['load_average'][0] > (machine.get('cores_usable') or 1):
        text += (' The machine was shared with other work (its load above its usable cores),'
                 ' so the rates are lower and the times longer than on an idle one.')
    if document.get('skipped'):
        text += ' Not measured on that machine: ' + '; '.join(
            f'{key} ({why})' for key, why in document['skipped'].items()) + '.'
    if document.get('errors'):
        text += ' Groups that failed (their figures are missing): ' \
            + '; '.join(document['errors']) + '.'
    return text


def benchmark_rows(document: dict, prefixes=()) -> list:
    """
    Return the rows of a benchmark table, one tuple of strings per figure.

    Parameters
    ----------
    document : dict
        A `read_benchmark` document.
    prefixes : sequence of str
        Only the figures whose key starts with one of them (all when empty).

    Returns
    -------
    list of tuple of str
        Key, title, value with unit, reference, ratio, and target with its verdict.

    """
    rows = []
    for key, figure in document['figures'].items():
        if prefixes and not key.startswith(tuple(prefixes)):
            continue
        reference = figure.get('reference')
        target = figure.get('target')
        rows.append((
            key, figure['title'], f'{fmt(figure["value"])} {figure["unit"]}',
            '' if reference is None else
            f'{reference["label"]}: {fmt(reference["value"])} {reference["unit"]}',
            fmt(figure['ratio']) if 'ratio' in figure else '',
            '' if target is None else
            f'{target["op"]} {fmt(target["value"])}: {figure.get("verdict", "")}'))
    return rows


IDENTIFICATION_HEADER = ('value', 'true', 'estimate', 'error', 'standard error',
                         'error / s.e.')


def identification_rows(path: str) -> list:
    """
    Return the rows of the identification table of ``tools/identification_run.py``'s JSON.

    One row per parameter and per combination: its true value, the estimate, the relative
    error, the standard error and the error in standard errors; "not determined" where the
    data do not determine it.

    Raises
    ------
    ValueError
        When the file is not such a document.

    """
    with open(path) as handle:
        document = json.load(handle)
    if not isinstance(document, dict) or 'truth' not in document:
        raise ValueError(f'{path} is not an identification run (no truth)')
    rows = []
    for entry in document['parameters'] + document['combinations']:
        true = document['truth'].get(entry['name'])
        if true is None:
            continue
        if not entry['identifiable']:
            rows.append((entry['name'], f'{true:.6g}', 'not determined', '', '', ''))
            continue
        error = entry['estimate'] - true
        rows.append((entry['name'], f'{true:.6g}', f'{entry["estimate"]:.6g}',
                     f'{100.0 * error / true:+.2f} %', f'{entry["standard_error"]:.2g}',
                     f'{error / entry["standard_error"]:+.2f}'))
    return rows


def identification_conditions(path: str) -> str:
    """Return one sentence: the run's bag, the held-out check and identify's wall time."""
    with open(path) as handle:
        document = json.load(handle)
    validation = document['validation']
    return (f'{document["bag_seconds"]:g} s bag, realistic.yaml; identify took '
            f'{document["identify_seconds"]:.1f} s of wall time on it (on the machine that '
            'ran make docs-figures); held-out pitch, '
            f'{validation["horizon_s"]:g} s predictions from the measured states: RMS error '
            f'{validation["pitch_rms_fitted_rad"]:.3g} rad with the fitted model, '
            f'{validation["pitch_rms_prior_rad"]:.3g} rad with robot.yaml.')


def variant_rows(path: str) -> tuple:
    """
    Return the header and rows of the erroneous models' table of an identification run.

    One row per model: its equation errors (pitch and yaw) over the exact model's, and each
    parameter's error (%) and error in standard errors, or "not determined".
    """
    with open(path) as handle:
        document = json.load(handle)
    variants = document.get('variants')
    if not variants or 'exact' not in variants:
        raise ValueError(f'{path} has no fits of the model variants')
    names = [entry['name'] for entry in variants['exact']['parameters']]
    exact = variants['exact']['residual_rms']
    header = ('model', 'pitch eq. error', 'yaw eq. error') + tuple(names)
    rows = []
    for variant, fitted in variants.items():
        cells = [variant, f'{fitted["residual_rms"][1] / exact[1]:.3g} x',
                 f'{fitted["residual_rms"][2] / exact[2]:.3g} x']
        for entry in fitted['parameters']:
            true = document['truth'][entry['name']]
            if not entry['identifiable']:
                cells.append('not determined')
                continue
            error = entry['estimate'] - true
            cells.append(f'{100.0 * error / true:+.3g} % ({error / entry["standard_error"]:+.3g}'
                         ' s.e.)')
        rows.append(tuple(cells))
    return header, rows
