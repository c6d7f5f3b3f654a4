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
``identify``: estimate a robot's parameters from rosbag2 recordings of it driving.

``identify --bag DIR [--bag DIR ...] [--params-file robot.yaml] [--free NAME ...] --output
fitted.yaml [--report report.json] [--plot validation.png]`` reads joint_states (the wheel
rates, the applied efforts) and imu (the pitch of its orientation, an attitude filter's, and
its rate of the y gyro; ``--pitch joint``: the simulator's exact body_pitch_joint), fits the
parameters (`twbmr_ros.core.identification`) on the first part of each bag and checks the
fit on the rest (``--holdout``), prints a readable report and writes the parameter file in
the nodes' own format.  ``--joint-states``, ``--imu`` and ``--odom`` name other topics (a robot's
namespace: ``--joint-states /robot1/joint_states``).  ``identify --excitation FILE`` writes
a `drive` script that excites every parameter.  Bad input (a topic missing, a bag too
short, a parameter the data do not see) exits 2 with the reason and writes nothing.
"""

import argparse
import json
import math
import os
from pathlib import Path
import sys
from typing import NamedTuple

import numpy as np

from ..core import identification as ident
from ..core.config_files import (config_path, ConfigFileError, read_parameters,
                                 unknown_parameters)
from ..core.physics.model import MODEL_VARIANTS
from ..core.physics.robot import ROBOT_PARAMETERS, robot_params_from_mapping, RobotParams
from ..core.settings import ParameterError
from ..studies.runs import stop_on_signals, write_all

HORIZON = 0.25
"""s: each held-out prediction's length (the robot is unstable open loop)."""
EVERY = 0.1
"""s: a held-out prediction starts every this."""


NUISANCE_DESCRIPTIONS = {ident.LAG: ('effort lag (fraction of a sample)', '1'),
                         ident.OFFSET: ('measured pitch - model pitch', 'rad')}
"""The nuisance parameters fitted with the rest, in words and units."""


class BagError(ValueError):
    """A bag that cannot be used; the text names the topic or the field."""


def _topic_names(name: str):
    name = name.strip('/')
    return {name, '/' + name}


class BagRecord(NamedTuple):
    """One bag's signals and where they came from."""

    record: ident.Record
    """At the joint_states stamps."""
    sources: str
    """Which topic and field gave the pitch and the wheel rates, in words."""


def read_record(path: str, params: RobotParams, joint_states='joint_states', imu='imu',
                odom='odom', pitch='imu') -> BagRecord:
    """
    Read one bag into an identification `Record` (at the joint_states stamps).

    The wheel rates and efforts come from joint_states (``left_wheel_joint``,
    ``right_wheel_joint``), the wheel rates from odom's twist where joint_states has no
    velocities.  The pitch and its rate (``pitch``): ``'imu'``, what a real robot records,
    the imu's orientation (an attitude filter's) and its y gyro, interpolated at the
    joint_states stamps; ``'joint'``, the ``body_pitch_joint`` of joint_states that this
    simulator publishes for RViz (the exact pitch: a check of the method without the IMU).

    Raises
    ------
    BagError
        A bag that cannot be read, or without a topic or a field needed.

    """
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import get_typestore, Stores

    from ..ros.conversions import (BODY_PITCH_JOINT, imu_sample, joint_state_sample,
                                   odometry_sample, WHEEL_JOINTS)
    joints, imus, odoms = [], [], []
    wanted = {'joints': _topic_names(joint_states), 'imu': _topic_names(imu),
              'odom': _topic_names(odom)}
    try:
        with AnyReader([Path(path)],
                       default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
            topics = sorted(reader.topics)
            for connection, _, raw in reader.messages():
                topic = connection.topic
                if topic in wanted['joints']:
                    joints.append(joint_state_sample(raw))
                elif topic in wanted['imu']:
                    imus.append(imu_sample(raw))
                elif topic in wanted['odom']:
                    odoms.append(odometry_sample(raw))
    except Exception as error:    # noqa: B902 - rosbags raises many kinds; say which bag
        if isinstance(error, BagError):
            raise
        raise BagError(f'{path}: cannot read the bag: {error}') from None
    if not joints:
        raise BagError(f'{path}: no {joint_states} messages (the wheel efforts are needed; '
                       f'topics: {", ".join(topics) or "none"}; name another with '
                       '--joint-states)')
    first = joints[0]
    missing = [name for name in WHEEL_JOINTS if name not in first.names]
    if missing or len(first.efforts) != len(first.names):
        raise BagError(f'{path}: {joint_states} has no efforts of {", ".join(WHEEL_JOINTS)} '
                       f'(names {list(first.names)}): the applied wheel torques are needed')
    index = [first.names.index(name) for name in WHEEL_JOINTS]
    t = np.array([sample.stamp_ns * 1e-9 for sample in joints])
    efforts = np.array([[sample.efforts[i] for i in index] for sample in joints])
    has_rates = len(first.velocities) == len(first.names)
    if has_rates:
        rates = np.array([[sample.velocities[i] for i in index] for sample in joints])
        sources = [f'wheel rates and efforts from {joint_states}']
    elif odoms:
        sources = [f'efforts from {joint_states}, wheel rates from the twist of {odom}']
        t_odom = np.array([sample.stamp_ns * 1e-9 for sample in odoms])
        v = np.interp(t, t_odom, [sample.velocity for sample in odoms])
        w = np.interp(t, t_odom, [sample.yaw_rate for sample in odoms])
        r, half_d = params.wheel_radius, 0.5 * params.wheel_distance
        rates = np.column_stack(((v - half_d * w) / r, (v + half_d * w) / r))
    else:
        raise BagError(f'{path}: {joint_states} has no wheel velocities and there is no '
                       f'{odom} (name it with --odom: odom or wheel_odom)')
    if pitch == 'joint':
        if BODY_PITCH_JOINT not in first.names or not has_rates:
            raise BagError(f'{path}: --pitch joint needs the {BODY_PITCH_JOINT} of '
                           f'{joint_states} with its velocity (names {list(first.names)}): '
                           'this simulator publishes it, a real robot has none; use --pitch '
                           'imu')
        k = first.names.index(BODY_PITCH_JOINT)
        pitch_values = np.array([sample.positions[k] for sample in joints])
        pitch_rate = np.array([sample.velocities[k] for sample in joints])
        sources.append(f'pitch from its {BODY_PITCH_JOINT} (the exact pitch of the '
                       'simulator, no sensor)')
        record = ident.record_from_wheels(params, t, rates, pitch_values, pitch_rate, efforts)
        return BagRecord(record, '; '.join(sources))
    oriented = [sample for sample in imus if sample.orientation_known]
    if not oriented:
        raise BagError(
            f'{path}: the pitch is needed: '
            + (f'{imu} publishes no orientation (orientation_covariance[0] is -1): record the '
               'output of an attitude filter (e.g. imu_filter_madgwick) as imu, or on this '
               'simulator set publish_orientation: true'
               if imus else f'there is no {imu} (name it with --imu)'))
    t_imu = np.array([sample.stamp_ns * 1e-9 for sample in oriented])
    order = np.argsort(t_imu, kind='stable')
    sources.append(f'pitch from the orientation of {imu}, its rate from its y gyro')
    try:
        record = ident.record_from_imu(
            params, t, rates, efforts, t_imu[order],
            np.array([sample.measurement[0] for sample in oriented])[order],
            np.array([sample.angular_velocity[1] for sample in oriented])[order])
    except ident.IdentificationError as error:
        raise BagError(f'{path}: {error}') from None
    return BagRecord(record, '; '.join(sources))


def _split_all(records, holdout):
    pairs = [ident.split(record, holdout) for record in records]
    return [fitted for fitted, _ in pairs], [held for _, held in pairs]


def pitch_rms(params, records, variant='exact'):
    """Return the held-out pitch RMS error (rad) of a model, and its predictions."""
    errors, runs = [], []
    dt = [float(np.median(np.diff(record.t))) for record in records]
    usable = [record for record, step in zip(records, dt) if len(record.t) * step > 2 * HORIZON]
    if not usable:
        raise ident.IdentificationError(
            f'the held-out data are shorter than {2 * HORIZON:g} s: give a longer bag or a '
            'larger --holdout')
    for record in usable:
        starts, predicted = ident.predict_pitch(params, record, HORIZON, EVERY, variant)
        measured = np.array([record.pitch[starts + k] for k in range(predicted.shape[1])]).T
        errors.append((predicted - measured).ravel())
        runs.append((record, starts, predicted))
    error = np.concatenate(errors)
    return float(np.sqrt(np.mean(error * error))), runs


def _number(value):
    return None if value is None else float(value)


def _estimates_json(estimates):
    return [{'name': e.name, 'estimate': _number(e.estimate),
             'standard_error': _number(e.standard_error), 'identifiable': e.identifiable,
             'prior': _number(e.prior)} for e in estimates]


def build_report(found, combos, prior_rms, fitted_rms, bags, variant, samples_held):
    """Return the report as a JSON-ready dict."""
    names = [e.name for e in found.fit.estimates]
    descriptions = dict(NUISANCE_DESCRIPTIONS, **{name: (what, unit)
                                                  for name, what, unit in ident.BASE})
    combinations = _estimates_json(combos.estimates)
    for entry in combinations:
        what, unit = descriptions[entry['name']]
        entry['combination'], entry['unit'] = what, unit
    return {
        'bags': list(bags), 'model': variant,
        'parameters': _estimates_json(found.fit.estimates) + _estimates_json(found.dropped),
        'combinations': combinations,
        'not_determined_directions': [dict(direction) for direction in
                                      combos.null_directions],
        'correlations': {'names': names,
                         'matrix': [[float(v) for v in row]
                                    for row in found.fit.correlation]},
        'residual_rms': {'forward_N': found.fit.residual_rms[0],
                         'pitch_Nm': found.fit.residual_rms[1],
                         'yaw_Nm': found.fit.residual_rms[2]},
        'samples': found.fit.samples,
        'validation': {'horizon_s': HORIZON, 'samples': samples_held,
                       'pitch_rms_fitted_rad': fitted_rms, 'pitch_rms_prior_rad': prior_rms},
    }


def readable(report) -> str:
    """Return the report as text: estimates, correlations, residuals, validation."""
    lines = ['identify: model ' + report['model'] + ', bags ' + ', '.join(report['bags']),
             '', 'parameters (estimate +- standard error; prior):']
    for entry in report['parameters']:
        if entry['identifiable']:
            lines.append(f"  {entry['name']:<28} {entry['estimate']:.6g} +- "
                         f"{entry['standard_error']:.2g}  (prior {entry['prior']:.6g})")
        elif entry['name'] in ident.NUISANCES:
            lines.append(f"  {entry['name']:<28} fitted (a nuisance), not determined by the "
                         'data')
        else:
            lines.append(f"  {entry['name']:<28} not determined by the data: kept at "
                         f"{entry['prior']:.6g}")
    lines += ['', 'combinations the data determine (exact model):']
    for entry in report['combinations']:
        text = (f"{entry['estimate']:.6g} +- {entry['standard_error']:.2g} {entry['unit']}"
                if entry['identifiable'] else 'not determined')
        lines.append(f"  {entry['name']:<12} = {entry['combination']:<36} {text}")
    for direction in report['not_determined_directions']:
        lines.append('  not seen: ' + ' '.join(f'{w:+.2f} {n}' for n, w in direction.items()))
    names = report['correlations']['names']
    lines += ['', 'correlations:', '  ' + ' '.join(f'{i:>6}' for i in range(len(names)))]
    for i, (name, row) in enumerate(zip(names, report['correlations']['matrix'])):
        lines.append('  ' + ' '.join(f'{v:6.2f}' for v in row) + f'  {i} {name}')
    residual = report['residual_rms']
    validation = report['validation']
    lines += ['', f"equation errors (RMS): forward {residual['forward_N']:.3g} N, pitch "
              f"{residual['pitch_Nm']:.3g} N m, yaw {residual['yaw_Nm']:.3g} N m "
              f"({report['samples']} samples)",
              f"held-out pitch, {validation['horizon_s']:g} s predictions: RMS error "
              f"{validation['pitch_rms_fitted_rad']:.3g} rad fitted, "
              f"{validation['pitch_rms_prior_rad']:.3g} rad with the prior"]
    return '\n'.join(lines) + '\n'


def parameter_file_text(params: RobotParams, found, bags) -> str:
    """Return the fitted robot as a ROS parameter file (the format of robot.yaml)."""
    estimated = {e.name: e for e in found.fit.estimates if e.identifiable}
    lines = [f'# Identified by identify from {", ".join(bags)} (equation error of eqs. '
             '25-27).', '# Estimates say "+- standard error"; the other values are the '
             'given ones.', '/**:', '  ros__parameters:']
    for spec in ROBOT_PARAMETERS:
        value = getattr(params, spec.name[len('robot.'):])
        if isinstance(value, tuple):
            text = '[' + ', '.join(repr(float(v)) for v in value) + ']'
            notes = [f'{e.name[len("robot.body_inertia"):]} +- {e.standard_error:.2g}'
                     for name, e in estimated.items() if name.startswith(spec.name + '[')]
        else:
            text = repr(float(value))
            notes = ([f'+- {estimated[spec.name].standard_error:.2g}']
                     if spec.name in estimated else [])
        comment = f'  # {", ".join(notes)}' if notes else ''
        lines.append(f'    {spec.name}: {text}{comment}')
    return '\n'.join(lines) + '\n'


def plot_validation(runs, png_path, labels):
    """Write a PNG: the held-out pitch, measured and predicted, and the prediction errors."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    record = runs[0][0][0]
    figure, (top, bottom) = plt.subplots(2, 1, figsize=(11, 6), sharex=True,
                                         gridspec_kw={'height_ratios': (2, 1)})
    for (run, color), label in reversed(list(zip(zip(runs, ('tab:green', 'tab:red')),
                                                 labels))):
        _, starts, predicted = run[0]
        span = predicted.shape[1]
        for n, start in enumerate(starts):
            times = record.t[start:start + span]
            top.plot(times, predicted[n], color=color, lw=0.8,
                     label=label if n == 0 else None)
            bottom.plot(times, predicted[n] - record.pitch[start:start + span], color=color,
                        lw=0.8, label=label if n == 0 else None)
    top.plot(record.t, record.pitch, color='black', lw=0.8, ls='--', label='measured')
    top.set_ylabel('pitch (rad)')
    top.set_title(f'held-out data: {HORIZON:g} s predictions from the measured states, with '
                  'the measured torques')
    bottom.set_ylabel('predicted - measured (rad)')
    bottom.set_xlabel('time (s)')
    for axis in (top, bottom):
        axis.legend(loc='upper right', fontsize=8)
        axis.grid(True, alpha=0.3)
    figure.tight_layout()
    figure.savefig(png_path, dpi=100)
    plt.close(figure)


def _free_names(names):
    """Return --free names as `ESTIMABLE` ones (robot.body_inertia: its three elements)."""
    if names is None:
        return None
    out = []
    for name in names:
        full = name if name.startswith('robot.') else 'robot.' + name
        if full == 'robot.body_inertia':
            out += [f'robot.body_inertia[{i}]' for i in range(3)]
        else:
            out.append(full)
    return out


def run(options) -> int:
    """Identify from the bags of ``options``; return the exit code."""
    try:
        prior = ident_prior(options.params_file)
    except (ConfigFileError, ParameterError) as error:
        print(f'identify: {error}', file=sys.stderr)
        return 2
    try:
        records, notes = [], []
        for bag in options.bag:
            print(f'identify: reading {bag}', flush=True)
            read = read_record(bag, prior, options.joint_states, options.imu, options.odom,
                               options.pitch)
            print(f'identify: {bag}: {read.sources}', flush=True)
            parts, said = ident.segments(read.record)
            records += parts
            notes += [f'{bag}: {line}' for line in said]
        for line in notes:
            print(f'identify: {line}', file=sys.stderr)
        if not records:
            raise BagError('no piece of the bags is long enough to fit (see above)')
        fitted, held = _split_all(records, options.holdout)
        found = ident.identify(fitted, prior, _free_names(options.free), options.model)
        combos = ident.combinations(fitted, prior)
        fitted_rms, fitted_runs = pitch_rms(found.fit.params, held, options.model)
        prior_rms, prior_runs = pitch_rms(prior, held, options.model)
    except (BagError, ident.IdentificationError) as error:
        print(f'identify: {error}', file=sys.stderr)
        return 2
    except ParameterError as error:
        print(f'identify: the fitted values are not a robot ({error}): the data do not fit '
              'the model; check the bag and --free', file=sys.stderr)
        return 2
    report = build_report(found, combos, prior_rms, fitted_rms, options.bag, options.model,
                          int(sum(len(record.t) for record in held)))
    outputs = {options.output: lambda path: _write_text(
        path, parameter_file_text(found.fit.params, found, options.bag))}
    if options.report:
        outputs[options.report] = lambda path: _write_text(
            path, json.dumps(report, indent=2) + '\n')
    if options.plot:
        outputs[options.plot] = lambda path: plot_validation(
            [fitted_runs, prior_runs], path, ('fitted', 'prior (--params-file)'))
    _write_outputs(outputs)
    sys.stdout.write(readable(report))
    for estimate in found.dropped:
        print(f'identify: {estimate.name} is not determined by the data; kept at '
              f'{estimate.prior:g} (drive the excitation script, or record longer)',
              file=sys.stderr)
    return 0


def ident_prior(paths) -> RobotParams:
    """
    Return the robot of parameter files (later files win; other parameters ignored).

    Raises
    ------
    ConfigFileError
        A file that cannot be read, or a robot.* name that is no parameter (with the
        closest one).
    ParameterError
        A value that breaks its rule.

    """
    values = {key: value for key, value in read_parameters(*paths).items()
              if key.startswith('robot.')}
    for name, closest in unknown_parameters(values, [spec.name for spec in ROBOT_PARAMETERS]):
        hint = f' (did you mean {closest}?)' if closest else ''
        raise ConfigFileError(f'{", ".join(paths)}: {name} is not a robot parameter{hint}')
    return robot_params_from_mapping(values)


def _write_text(path, text):
    with open(path, 'w', encoding='utf-8') as stream:
        stream.write(text)


def _write_outputs(outputs):
    """Write every output whole or not at all (by folder, `write_all`)."""
    folders = {}
    for path, writer in outputs.items():
        folder, name = os.path.split(os.path.abspath(path))
        folders.setdefault(folder, {})[name] = writer
    for folder, files in folders.items():
        write_all(folder, files)


def write_excitation(options) -> int:
    """Write the excitation drive script; return the exit code."""
    import yaml
    from ..core.controller.config import ControllerConfig
    try:
        files = options.params_file or [config_path('controller.yaml')]
        given = read_parameters(*files)
        for name, value in (('max_speed', options.max_speed),
                            ('max_yaw_rate', options.max_yaw_rate)):
            limit = float(given.get(name, getattr(ControllerConfig(), name)))
            if abs(value) > limit:
                raise ValueError(f'--{name.replace("_", "-")} {value:g} is beyond the '
                                 f"controller's {name} {limit:g} ({', '.join(files)}): the "
                                 'controller would clip it')
        steps = ident.excitation_steps(options.duration, options.max_speed,
                                       options.max_yaw_rate)
    except (ValueError, ConfigFileError) as error:
        print(f'identify: {error}', file=sys.stderr)
        return 2
    header = (f'# Excitation for identify: {options.duration:g} s, speed chirp 0.1-1 Hz of '
              f'+-{options.max_speed:g} m/s, yaw steps of +-{options.max_yaw_rate:g} rad/s.\n'
              '# Play it with: ros2 run twbmr_ros drive --script THIS_FILE (--wall-time on '
              'a real robot)\n')
    _write_outputs({options.excitation: lambda path: _write_text(
        path, header + yaml.safe_dump({'steps': steps}, sort_keys=False,
                                      default_flow_style=None))})
    print(f'identify: wrote {options.excitation} ({len(steps)} steps, '
          f'{sum(step["duration"] for step in steps):.1f} s)')
    return 0


def build_parser():
    """Return the command line's parser."""
    parser = argparse.ArgumentParser(prog='identify', description=__doc__.strip().splitlines()[0])
    parser.add_argument('--bag', action='append', metavar='DIR', help='rosbag2 directory '
                        '(mcap or sqlite3; repeatable)')
    parser.add_argument('--params-file', action='append', metavar='FILE',
                        help='the known values and the starting guesses (robot.* of a ROS '
                        "parameter file; repeatable, later files win; default: the package's "
                        "robot.yaml); with --excitation the controller's files, whose "
                        "max_speed and max_yaw_rate bound the script (default: the package's "
                        'controller.yaml)')
    parser.add_argument('--free', nargs='+', metavar='NAME',
                        help='the parameters to estimate (' + ', '.join(ident.ESTIMABLE)
                        + '; default: every one of the first six that the data determine)')
    parser.add_argument('--output', metavar='FILE', help='the fitted parameter file to write')
    parser.add_argument('--report', metavar='FILE', help='the report as JSON')
    parser.add_argument('--plot', metavar='PNG',
                        help='measured against predicted pitch on the held-out data')
    parser.add_argument('--model', default='exact', choices=MODEL_VARIANTS,
                        help="the model to fit (the paper's erroneous ones show their bias)")
    parser.add_argument('--holdout', type=float, default=0.25,
                        help='the fraction at the end of each bag kept out of the fit and '
                        'used to check it (default 0.25)')
    parser.add_argument('--joint-states', default='joint_states', metavar='TOPIC')
    parser.add_argument('--imu', default='imu', metavar='TOPIC')
    parser.add_argument('--pitch', default='imu', choices=('imu', 'joint'),
                        help="the pitch and its rate: imu, the imu's orientation (an attitude "
                        "filter's) and y gyro (default); joint, the simulator's exact "
                        'body_pitch_joint of joint_states (no sensor: a check of the method)')
    parser.add_argument('--odom', default='odom', metavar='TOPIC',
                        help='odom or wheel_odom: the wheel rates where joint_states has none')
    parser.add_argument('--excitation', metavar='FILE',
                        help='write an excitation drive script instead of identifying')
    parser.add_argument('--duration', type=float, default=60.0,
                        help="s: the excitation script's length (default 60)")
    parser.add_argument('--max-speed', type=float, default=1.0,
                        help="m/s: the excitation's speed amplitude (default 1.0)")
    parser.add_argument('--max-yaw-rate', type=float, default=1.5,
                        help="rad/s: the excitation's yaw steps (default 1.5)")
    return parser


def main(args=None):
    """Identify (or write the excitation script); exit 2 on bad input, 0 on SIGINT."""
    parser = build_parser()
    options = parser.parse_args(args)
    if options.excitation:
        return write_excitation(options)
    if not options.bag or not options.output:
        print('identify: give --bag DIR and --output FILE (or --excitation FILE)',
              file=sys.stderr)
        return 2
    if not (0.05 <= options.holdout <= 0.5) or not math.isfinite(options.holdout):
        print(f'identify: --holdout must be between 0.05 and 0.5, got {options.holdout}',
              file=sys.stderr)
        return 2
    options.params_file = options.params_file or [config_path('robot.yaml')]
    try:
        with stop_on_signals():
            return run(options)
    except KeyboardInterrupt:
        print('identify: interrupted; nothing written', file=sys.stderr)
        return 0


if __name__ == '__main__':
    sys.exit(main())
