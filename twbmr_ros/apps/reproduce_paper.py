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
``reproduce_paper --output DIR``: the two numerical experiments of Kim & Kwon (2015), sec. 5.

Both run in-process on the nodes' core (`twbmr_ros.core.simulator.scenario.simulate`: the
simulator's `physics_step` at 1 kHz, the controller's `supervise` and `law` at 200 Hz with one
physics step of delay, torques clipped to 20 N m) with the LQR the controller node designs from
each robot's parameters.  Deterministic; a few seconds.

* Fig. 4 (sec. 5.1): spinning on the spot at 180 deg/s, an impulse of 10 N m on both wheels
  at 5 s for 10 ms (added to the motor torques, unknown to the controller); Case 1
  (config/paper_case1.yaml, I3 > I1 + m_B l^2), Case 2 (config/paper_case2.yaml, I3 < I1) and
  Case 3, the model ``inertia_neglected`` with both inertia sets.
* Fig. 5 (sec. 5.2): from rest, at 1 s the command (v, 1 rad/s) with v = 1 m/s (Case 4) and
  2 m/s (Case 5), with the exact model and with ``no_yaw_coriolis`` (Case 6); robot.yaml.

DIR receives fig4.png, fig5.png, fig4.csv, fig5.csv (200 Hz samples), summary.csv and
summary.json (the paper's qualitative comparisons as numbers).  The exit status is 0 when all
of the paper's claims come out, 1 otherwise.
"""

import argparse
import csv
import json
import math
import os
import sys
from typing import Dict, Optional, Sequence

import numpy as np

from ..core.config_files import config_path, ConfigFileError, load_robot
from ..core.controller.config import ControllerConfig
from ..core.physics.model import coefficients
from ..core.physics.robot import ParameterError, RobotParams
from ..core.simulator.scenario import Manoeuvre, simulate, spin_impulse, Trace
from ..core.simulator.simulation import SimulatorConfig
from ..studies.runs import stop_on_signals, write_all

SPIN_RATE = math.pi
"""Fig. 4: yaw rate of the spin on the spot, 180 deg/s (rad/s)."""
IMPULSE_TORQUE = 10.0
"""Fig. 4: disturbance on each wheel (N m)."""
IMPULSE_TIME = 5.0
"""Fig. 4: start of the disturbance (s)."""
IMPULSE_DURATION = SimulatorConfig.disturbance_duration
"""Fig. 4: length of the disturbance (s), the simulator's default disturbance_duration."""
FIG4_DURATION = 10.0
"""Fig. 4: simulated time (s); the fluctuation is measured from the impulse to the end."""

TURN_START = 1.0
"""Fig. 5: time of the command (s)."""
TURN_YAW_RATE = 1.0
"""Fig. 5: yaw-rate command (rad/s)."""
TURN_SPEEDS = (1.0, 2.0)
"""Fig. 5: speed commands of Case 4 and Case 5 (m/s)."""
FIG5_DURATION = 9.0
"""Fig. 5: simulated time (s)."""
SPEED_FIRST_TURN = 10.0
"""Check of Fig. 5: the speed is commanded from 0 s, the yaw rate from this time (s)."""
SPEED_FIRST_DURATION = 14.0
"""Check of Fig. 5: simulated time (s)."""

SAME_RESPONSE_TOLERANCE = 1e-4
"""Case 3 counts as 'the same' for both inertia sets when ``max_t |pitch_1 - pitch_2|`` is at
most this fraction of the pitch peak.  In Case 3 the sets differ only in the yaw inertia,
which a symmetric impulse excites only in second order through the yaw rate; we find
about 2e-6 of the peak, against about 0.37 between Case 1 and Case 2."""
CORIOLIS_NEGLIGIBLE = 0.1
"""Case 6 counts as 'no difference' between 1 and 2 m/s when its largest yaw-rate difference
is below this fraction of the exact model's (and below 0.5 % of the 1 rad/s command)."""
CORIOLIS_SUBSTANTIAL = 0.05
"""The exact model's yaw-rate difference counts as 'big' above this (rad/s): 5 % of the
1 rad/s command."""
CSV_EVERY = 5
"""Physics steps between rows of fig4.csv and fig5.csv (5: the 200 Hz controller samples)."""


# --------------------------------------------------------------------------------------------
# Metrics
# --------------------------------------------------------------------------------------------

def _window(trace: Trace, start: float, stop: float) -> np.ndarray:
    rate = 1.0 / (trace.t[1] - trace.t[0])
    return np.arange(int(round(start * rate)), min(int(round(stop * rate)), len(trace.t) - 1)
                     + 1)


def fluctuation(trace: Trace, start: float, stop: float) -> Dict[str, float]:
    """
    Measure the pitch fluctuation of a run between two times.

    Parameters
    ----------
    trace : Trace
        The run.
    start, stop : float
        The window (s); ``start`` is the impulse.

    Returns
    -------
    dict
        ``rms`` (rad): RMS of pitch about its mean over the window; ``peak`` (rad): largest
        ``|pitch - mean|``; ``peak_to_peak`` (rad); ``first_swing`` (rad): largest
        ``|pitch - pitch(start)|``; ``rebound`` (rad): the largest deviation of the opposite
        sign to the first swing (the overshoot); ``settling_time`` (s): from ``start`` until
        ``|pitch - pitch(start)|`` stays within 5 % of ``first_swing``.

    """
    index = _window(trace, start, stop)
    pitch = trace.column('pitch')[index]
    mean = float(np.mean(pitch))
    deviation = pitch - pitch[0]
    extreme = int(np.argmax(np.abs(deviation)))
    first = float(abs(deviation[extreme]))
    sign = math.copysign(1.0, deviation[extreme])
    outside = np.nonzero(np.abs(deviation) > 0.05 * first)[0]
    settling = float(trace.t[index[outside[-1]]] - start) if outside.size else 0.0
    return {'rms': float(np.sqrt(np.mean((pitch - mean) ** 2))),
            'peak': float(np.max(np.abs(pitch - mean))),
            'peak_to_peak': float(np.max(pitch) - np.min(pitch)),
            'first_swing': first,
            'rebound': float(max(0.0, np.max(-sign * deviation))),
            'settling_time': settling}


def yaw_rate_difference(trace_a: Trace, trace_b: Trace, start: float,
                        stop: float) -> Dict[str, float]:
    """
    Compare the yaw rates of two runs between two times.

    Returns
    -------
    dict
        ``max`` (rad/s): ``max |psi'_b - psi'_a|``; ``rms`` (rad/s); ``at`` (s): when the
        largest difference occurs.

    """
    index = _window(trace_a, start, stop)
    difference = trace_b.column('yaw_rate')[index] - trace_a.column('yaw_rate')[index]
    worst = int(np.argmax(np.abs(difference)))
    return {'max': float(np.max(np.abs(difference))),
            'rms': float(np.sqrt(np.mean(difference ** 2))),
            'at': float(trace_a.t[index[worst]])}


def pitch_coupling(params: RobotParams, variant: str = 'exact') -> Dict[str, float]:
    """
    Return ``I3 - I1 - m_B l^2`` and C23 of eq. (45) at theta = 0 as the model uses them.

    For ``inertia_neglected`` (Case 3) I1 = I3 = 0 in both.
    """
    co = coefficients(params, variant)
    return {'k': co.k23, 'c23': co.mbl ** 2 + co.k23 * co.a11}


# --------------------------------------------------------------------------------------------
# The experiments
# --------------------------------------------------------------------------------------------

FIG4_CASES = (
    ('case1', 'case1', 'exact', 'Case 1: I3 > I1 + m_B l^2 (exact)'),
    ('case2', 'case2', 'exact', 'Case 2: I3 < I1 (exact)'),
    ('case3_set1', 'case1', 'inertia_neglected', 'Case 3: I1, I3 neglected, inertia of Case 1'),
    ('case3_set2', 'case2', 'inertia_neglected', 'Case 3: I1, I3 neglected, inertia of Case 2'),
)
"""``(key, inertia set, model variant, label)`` of the runs of Fig. 4."""

FIG5_CASES = (
    ('case4', 'exact', TURN_SPEEDS[0], 'Case 4: 1 m/s (exact)'),
    ('case5', 'exact', TURN_SPEEDS[1], 'Case 5: 2 m/s (exact)'),
    ('case6_1', 'no_yaw_coriolis', TURN_SPEEDS[0], "Case 6: 1 m/s (x' psi' neglected)"),
    ('case6_2', 'no_yaw_coriolis', TURN_SPEEDS[1], "Case 6: 2 m/s (x' psi' neglected)"),
)
"""``(key, model variant, speed, label)`` of the runs of Fig. 5."""


def fig4_manoeuvre(duration: float = FIG4_DURATION, impulse_time: float = IMPULSE_TIME,
                   impulse_duration: float = IMPULSE_DURATION) -> Manoeuvre:
    """Return the spin at 180 deg/s from t = 0 with the wheel impulse of Fig. 4."""
    return spin_impulse(SPIN_RATE, impulse_time, duration, IMPULSE_TORQUE, impulse_duration)


def fig5_manoeuvre(speed: float, duration: float = FIG5_DURATION,
                   start: float = TURN_START) -> Manoeuvre:
    """Return Fig. 5's manoeuvre: at rest, then from ``start`` the command (speed, 1 rad/s)."""
    return Manoeuvre(duration=duration, commands=((0.0, 0.0, 0.0),
                                                  (start, speed, TURN_YAW_RATE)))


def run_fig4(robots: Optional[Dict[str, RobotParams]] = None,
             config: Optional[ControllerConfig] = None, duration: float = FIG4_DURATION,
             impulse_time: float = IMPULSE_TIME,
             impulse_duration: float = IMPULSE_DURATION) -> dict:
    """
    Run the experiment of Fig. 4 and compare the cases.

    Parameters
    ----------
    robots : dict, optional
        ``{'case1': RobotParams, 'case2': RobotParams}``; default from
        config/paper_case1.yaml and config/paper_case2.yaml.
    config : ControllerConfig, optional
        Controller settings (default: the node's defaults).
    duration, impulse_time, impulse_duration : float
        Simulated time, start and length of the impulse (s).

    Returns
    -------
    dict
        ``traces`` {key: Trace}, ``metrics`` {key: `fluctuation` + ``k``, ``c23``},
        ``claims`` (the paper's statements as numbers and booleans), ``robots``, ``labels``.

    """
    robots = robots or {name: load_robot(config_path(f'paper_{name}.yaml'))
                        for name in ('case1', 'case2')}
    manoeuvre = fig4_manoeuvre(duration, impulse_time, impulse_duration)
    traces, metrics, labels = {}, {}, {}
    for key, inertia, variant, label in FIG4_CASES:
        trace = simulate(robots[inertia], manoeuvre, variant, config=config)
        traces[key], labels[key] = trace, label
        metrics[key] = dict(fluctuation(trace, impulse_time, duration),
                            **pitch_coupling(robots[inertia], variant),
                            fell=bool(trace.fallen), model=variant,
                            body_inertia=list(robots[inertia].body_inertia))
    index = _window(traces['case1'], impulse_time, duration)
    same = float(np.max(np.abs(traces['case3_set1'].column('pitch')[index]
                               - traces['case3_set2'].column('pitch')[index])))
    exact_gap = float(np.max(np.abs(traces['case1'].column('pitch')[index]
                                    - traces['case2'].column('pitch')[index])))
    peak = metrics['case3_set1']['first_swing']
    m1, m2 = metrics['case1'], metrics['case2']
    claims = {
        'case2_over_case1_rms': m2['rms'] / m1['rms'],
        'case2_over_case1_rebound': m2['rebound'] / m1['rebound'],
        'case2_fluctuates_more_than_case1': bool(m2['rms'] > m1['rms']
                                                 and m2['rebound'] > m1['rebound']),
        'case3_max_pitch_difference': same,
        'case3_max_pitch_difference_relative': same / peak,
        'case3_rms_relative_difference': abs(metrics['case3_set1']['rms']
                                             - metrics['case3_set2']['rms'])
        / metrics['case3_set1']['rms'],
        'case1_case2_max_pitch_difference': exact_gap,
        'case1_case2_max_pitch_difference_relative': exact_gap / m1['first_swing'],
        'case3_same_tolerance_relative': SAME_RESPONSE_TOLERANCE,
        'case3_same_for_both_sets': bool(same <= SAME_RESPONSE_TOLERANCE * peak),
        'no_fall': not any(m['fell'] for m in metrics.values()),
    }
    return {'traces': traces, 'metrics': metrics, 'claims': claims, 'robots': robots,
            'labels': labels, 'window': (impulse_time, duration)}


def run_fig5(robot: Optional[RobotParams] = None, config: Optional[ControllerConfig] = None,
             duration: float = FIG5_DURATION, start: float = TURN_START,
             speed_first: bool = True) -> dict:
    """
    Run the experiment of Fig. 5 and compare the yaw-rate responses.

    Parameters
    ----------
    robot : RobotParams, optional
        Default: config/robot.yaml.
    config : ControllerConfig, optional
        Controller settings (default: the node's defaults).
    duration, start : float
        Simulated time and time of the command (s).
    speed_first : bool
        Also run the check where the speed is commanded at 0 s and the yaw rate only at
        `SPEED_FIRST_TURN` (keys ``speed_first_*``): there the Coriolis term has nothing to
        act on, because the pitch is zero when cruising.

    Returns
    -------
    dict
        ``traces``, ``metrics`` (`yaw_rate_difference` per model), ``claims``, ``labels``.

    """
    robot = robot or load_robot(config_path('robot.yaml'))
    traces, labels = {}, {}
    for key, variant, speed, label in FIG5_CASES:
        traces[key] = simulate(robot, fig5_manoeuvre(speed, duration, start), variant,
                               config=config)
        labels[key] = label
    metrics = {'exact': yaw_rate_difference(traces['case4'], traces['case5'], start, duration),
               'no_yaw_coriolis': yaw_rate_difference(traces['case6_1'], traces['case6_2'],
                                                      start, duration)}
    if speed_first:
        for variant in ('exact', 'no_yaw_coriolis'):
            pair = [simulate(robot, Manoeuvre(duration=SPEED_FIRST_DURATION, commands=(
                (0.0, speed, 0.0), (SPEED_FIRST_TURN, speed, TURN_YAW_RATE))), variant,
                config=config) for speed in TURN_SPEEDS]
            metrics['speed_first_' + variant] = yaw_rate_difference(
                pair[0], pair[1], SPEED_FIRST_TURN, SPEED_FIRST_DURATION)
    exact, neglected = metrics['exact']['max'], metrics['no_yaw_coriolis']['max']
    claims = {
        'exact_max_yaw_rate_difference': exact,
        'case6_max_yaw_rate_difference': neglected,
        'exact_over_case6': exact / max(neglected, 1e-300),
        'exact_differs_between_1_and_2_m_s': bool(exact >= CORIOLIS_SUBSTANTIAL),
        'case6_same_for_1_and_2_m_s': bool(neglected <= CORIOLIS_NEGLIGIBLE * exact
                                           and neglected <= 0.005 * TURN_YAW_RATE),
        'no_fall': not any(trace.fallen for trace in traces.values()),
    }
    return {'traces': traces, 'metrics': metrics, 'claims': claims, 'labels': labels,
            'robot': robot, 'window': (start, duration)}


def claims_hold(fig4: dict, fig5: dict) -> bool:
    """Return True when every qualitative statement of the paper's sec. 5 came out."""
    c4, c5 = fig4['claims'], fig5['claims']
    return all((c4['case2_fluctuates_more_than_case1'], c4['case3_same_for_both_sets'],
                c4['no_fall'], c5['exact_differs_between_1_and_2_m_s'],
                c5['case6_same_for_1_and_2_m_s'], c5['no_fall']))


# --------------------------------------------------------------------------------------------
# Output
# --------------------------------------------------------------------------------------------

def write_traces(path: str, traces: Dict[str, Trace], every: int = CSV_EVERY) -> None:
    """Write pitch, speed, yaw rate and motor torques of several runs to one CSV file."""
    keys = list(traces)
    first = traces[keys[0]]
    rows = range(0, len(first.t), every)
    header = ['t']
    for key in keys:
        header += [f'{key}_pitch', f'{key}_velocity', f'{key}_yaw_rate', f'{key}_torque_left',
                   f'{key}_torque_right']
    with open(path, 'w', newline='') as handle:
        writer = csv.writer(handle)
        writer.writerow(header)
        for i in rows:
            row = [f'{first.t[i]:.3f}']
            for key in keys:
                trace = traces[key]
                row += [f'{trace.states[i, 3]:.9g}', f'{trace.states[i, 5]:.9g}',
                        f'{trace.states[i, 7]:.9g}', f'{trace.motor[i, 0]:.6g}',
                        f'{trace.motor[i, 1]:.6g}']
            writer.writerow(row)


def summary(fig4: dict, fig5: dict) -> dict:
    """Return the numbers of both experiments as a JSON-ready dict."""
    return {
        'fig4': {'spin_rate_rad_s': SPIN_RATE, 'impulse_torque_n_m': IMPULSE_TORQUE,
                 'impulse_time_s': fig4['window'][0],
                 'impulse_duration_s': IMPULSE_DURATION, 'window_s': list(fig4['window']),
                 'cases': fig4['metrics'], 'claims': fig4['claims']},
        'fig5': {'yaw_rate_command_rad_s': TURN_YAW_RATE, 'speeds_m_s': list(TURN_SPEEDS),
                 'command_time_s': fig5['window'][0], 'window_s': list(fig5['window']),
                 'body_inertia': list(fig5['robot'].body_inertia),
                 'differences': fig5['metrics'], 'claims': fig5['claims']},
        'all_claims_hold': claims_hold(fig4, fig5),
    }


def write_summary_csv(path: str, data: dict) -> None:
    """Write the summary as rows ``experiment, case, quantity, value``."""
    with open(path, 'w', newline='') as handle:
        writer = csv.writer(handle)
        writer.writerow(['experiment', 'case', 'quantity', 'value'])
        for experiment, group in (('fig4', 'cases'), ('fig5', 'differences')):
            for case, values in data[experiment][group].items():
                for name, value in values.items():
                    if isinstance(value, (int, float)) and not isinstance(value, bool):
                        writer.writerow([experiment, case, name, f'{value:.9g}'])
                    else:
                        writer.writerow([experiment, case, name, value])
            for name, value in data[experiment]['claims'].items():
                writer.writerow([experiment, 'claim', name, value if isinstance(value, bool)
                                 else f'{value:.9g}'])
        writer.writerow(['all', 'claim', 'all_claims_hold', data['all_claims_hold']])


def plot_fig4(path: str, fig4: dict) -> None:
    """Draw pitch and yaw rate of the Fig. 4 runs to a PNG file."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    traces, labels = fig4['traces'], fig4['labels']
    styles = {'case1': ('tab:blue', '-'), 'case2': ('tab:red', '-'),
              'case3_set1': ('tab:green', '-'), 'case3_set2': ('k', ':')}
    start, stop = fig4['window']
    fig, axes = plt.subplots(3, 1, figsize=(8.0, 9.0))
    for key, trace in traces.items():
        colour, line = styles[key]
        for axis in axes[:2]:
            axis.plot(trace.t, np.degrees(trace.column('pitch')), line, color=colour,
                      label=labels[key], lw=1.4)
        axes[2].plot(trace.t, np.degrees(trace.column('yaw_rate')), line, color=colour,
                     label=labels[key], lw=1.4)
    axes[0].set_title('Fig. 4: spin at 180 deg/s, 10 N m on both wheels for '
                      f'{IMPULSE_DURATION * 1e3:.0f} ms at {start:g} s')
    axes[0].set_ylabel('pitch (deg)')
    axes[1].set_xlim(start - 0.1, min(stop, start + 2.5))
    axes[1].set_ylabel('pitch (deg), zoom')
    axes[2].set_ylabel('yaw rate (deg/s)')
    axes[2].set_xlabel('time (s)')
    m = fig4['metrics']
    text = '\n'.join(f'{labels[key].split(":")[0]}{" set " + key[-1] if "set" in key else ""}: '
                     f'RMS {np.degrees(m[key]["rms"]):.3f} deg, rebound '
                     f'{np.degrees(m[key]["rebound"]):.3f} deg' for key in traces)
    axes[1].text(0.98, 0.04, text, transform=axes[1].transAxes, ha='right', va='bottom',
                 fontsize=8, bbox={'facecolor': 'white', 'alpha': 0.8})
    for axis in axes:
        axis.grid(True, alpha=0.4)
    axes[0].legend(fontsize=8, loc='upper left')
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def plot_fig5(path: str, fig5: dict) -> None:
    """Draw yaw rate, its difference between the speeds, speed and pitch of Fig. 5."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    traces, labels = fig5['traces'], fig5['labels']
    styles = {'case4': ('tab:blue', '-'), 'case5': ('tab:red', '-'),
              'case6_1': ('tab:cyan', '--'), 'case6_2': ('tab:orange', '--')}
    start, _ = fig5['window']
    fig, axes = plt.subplots(4, 1, figsize=(8.0, 11.0), sharex=True)
    for key, trace in traces.items():
        colour, line = styles[key]
        axes[0].plot(trace.t, trace.column('yaw_rate'), line, color=colour, label=labels[key])
        axes[2].plot(trace.t, trace.column('velocity'), line, color=colour, label=labels[key])
        axes[3].plot(trace.t, np.degrees(trace.column('pitch')), line, color=colour,
                     label=labels[key])
    for (a, b, colour, label) in (('case4', 'case5', 'tab:purple', 'exact'),
                                  ('case6_1', 'case6_2', 'tab:gray', 'Case 6')):
        axes[1].plot(traces[a].t, traces[b].column('yaw_rate') - traces[a].column('yaw_rate'),
                     color=colour, label=f'{label}: 2 m/s minus 1 m/s')
    m = fig5['metrics']
    axes[0].set_title(f'Fig. 5: command (v, {TURN_YAW_RATE:g} rad/s) at {start:g} s, '
                      'v = 1 m/s and 2 m/s')
    axes[0].set_ylabel('yaw rate (rad/s)')
    axes[1].set_ylabel('yaw-rate difference (rad/s)')
    axes[1].text(0.02, 0.95, f'max |difference|: exact {m["exact"]["max"]:.4f} rad/s, '
                 f'Case 6 {m["no_yaw_coriolis"]["max"]:.4f} rad/s', transform=axes[1].transAxes,
                 fontsize=8, va='top', bbox={'facecolor': 'white', 'alpha': 0.8})
    axes[2].set_ylabel('speed (m/s)')
    axes[3].set_ylabel('pitch (deg)')
    axes[3].set_xlabel('time (s)')
    for axis in axes:
        axis.grid(True, alpha=0.4)
        axis.legend(fontsize=8, loc='upper right')
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def report(data: dict) -> str:
    """Return the comparisons as lines of text."""
    f4, f5 = data['fig4'], data['fig5']
    c, k = f4['cases'], f4['claims']
    lines = [f'Fig. 4: spin at 180 deg/s, 10 N m on both wheels for '
             f'{f4["impulse_duration_s"] * 1e3:.0f} ms at {f4["impulse_time_s"]:g} s; pitch '
             f'from the impulse to {f4["window_s"][1]:g} s:']
    for key in ('case1', 'case2', 'case3_set1', 'case3_set2'):
        m = c[key]
        lines.append(f'  {key:11s} {m["model"]:18s} I = {m["body_inertia"]}  C23 '
                     f'{m["c23"]:+7.2f}  RMS {m["rms"] * 1e3:.4f} mrad  rebound '
                     f'{m["rebound"] * 1e3:.4f} mrad  first swing {m["first_swing"] * 1e3:.4f} '
                     f'mrad  settling {m["settling_time"]:.2f} s')
    lines.append(f'  Case 2 / Case 1: RMS x{k["case2_over_case1_rms"]:.3f}, rebound '
                 f'x{k["case2_over_case1_rebound"]:.3f} -> Case 2 fluctuates more: '
                 f'{k["case2_fluctuates_more_than_case1"]}')
    lines.append(f'  Case 3 set 1 vs set 2: max |pitch difference| '
                 f'{k["case3_max_pitch_difference"]:.3g} rad = '
                 f'{k["case3_max_pitch_difference_relative"]:.2g} of the peak (Case 1 vs Case 2: '
                 f'{k["case1_case2_max_pitch_difference_relative"]:.2f}) -> the same: '
                 f'{k["case3_same_for_both_sets"]}')
    d, k = f5['differences'], f5['claims']
    lines.append(f'Fig. 5: command (v, {f5["yaw_rate_command_rad_s"]:g} rad/s) at '
                 f'{f5["command_time_s"]:g} s; max |yaw rate(2 m/s) - yaw rate(1 m/s)|:')
    for key in d:
        lines.append(f'  {key:27s} {d[key]["max"]:.3g} rad/s (at {d[key]["at"]:.2f} s), RMS '
                     f'{d[key]["rms"]:.3g} rad/s')
    lines.append(f'  exact / Case 6: x{k["exact_over_case6"]:.1f} -> exact differs: '
                 f'{k["exact_differs_between_1_and_2_m_s"]}, Case 6 does not: '
                 f'{k["case6_same_for_1_and_2_m_s"]}')
    lines.append(f'All of the paper\'s claims hold: {data["all_claims_hold"]}')
    return '\n'.join(lines)


def reproduce(output: str, config: Optional[ControllerConfig] = None) -> dict:
    """
    Run both experiments and write figures, data and summary into ``output``.

    The files are written once both experiments have run (`write_all`): an error or an
    interrupt before then, or while they are written, leaves no partial file, and the files
    of an earlier run as they were.

    Returns
    -------
    dict
        The summary (see `summary`), plus ``files``: the paths written, and ``runs``: the
        results of `run_fig4` and `run_fig5` (keys ``fig4`` and ``fig5``).

    """
    fig4 = run_fig4(config=config)
    fig5 = run_fig5(config=config)
    data = summary(fig4, fig5)

    def write_json(path):
        with open(path, 'w') as handle:
            json.dump(data, handle, indent=2)
    writers = {'fig4.png': lambda path: plot_fig4(path, fig4),
               'fig5.png': lambda path: plot_fig5(path, fig5),
               'fig4.csv': lambda path: write_traces(path, fig4['traces']),
               'fig5.csv': lambda path: write_traces(path, fig5['traces']),
               'summary.csv': lambda path: write_summary_csv(path, data),
               'summary.json': write_json}
    write_all(output, writers)
    data['files'] = {name: os.path.join(output, name) for name in writers}
    data['runs'] = {'fig4': fig4, 'fig5': fig5}
    return data


def main(argv: Optional[Sequence[str]] = None) -> int:
    """Run the reproduction; exit status 0 when the paper's claims hold."""
    parser = argparse.ArgumentParser(prog='reproduce_paper',
                                     description=__doc__.strip().splitlines()[0])
    parser.add_argument('--output', default='paper_output',
                        help='folder for the PNG figures, CSV data and summary')
    options = parser.parse_args(argv)
    try:
        with stop_on_signals():
            print('reproduce_paper: running the experiments of Fig. 4 and Fig. 5',
                  file=sys.stderr, flush=True)
            data = reproduce(options.output)
    except KeyboardInterrupt:
        print(f'reproduce_paper: interrupted; nothing written to {options.output}',
              file=sys.stderr)
        return 0
    except (ConfigFileError, ParameterError) as error:
        print(f'reproduce_paper: {error}', file=sys.stderr)
        return 2
    print(report(data))
    print('wrote ' + ', '.join(sorted(data['files'].values())))
    return 0 if data['all_claims_hold'] else 1


if __name__ == '__main__':
    sys.exit(main())
