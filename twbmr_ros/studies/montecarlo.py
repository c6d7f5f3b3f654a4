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
Monte Carlo studies of `sweep`: parameter distributions, their draws and the report.

``--vary NAME=normal:MEAN:STD`` or ``NAME=uniform:LOW:HIGH`` (NAME a sweep axis, or the nodes'
name ``robot.<field>``); `draw` gives sample i of axis NAME as the i-th draw of a stream of its
own, seeded by ``(seed, NAME)``: a sample depends on the seed, its index and its parameter's
distribution only, never on the number of samples, the other parameters or the chunks.
`summary` gives the fall probability with its Wilson interval, the percentiles of each metric
and the parameter that matters most; `plot_fall_probability` draws the fall probability
against that parameter.
"""

import math
from typing import Dict, Mapping, NamedTuple, Sequence, Tuple
import zlib

import numpy as np

DISTRIBUTIONS = {'normal': ('MEAN', 'STD'), 'uniform': ('LOW', 'HIGH')}
"""Distribution kinds and their two numbers."""

PERCENTILES = (1, 5, 25, 50, 75, 95, 99)
"""Percentiles of each metric in the report."""


class DistributionError(ValueError):
    """A ``--vary`` that cannot be parsed; the message names it and the expected syntax."""


class Distribution(NamedTuple):
    """One parameter's distribution: ``normal`` (a = mean, b = std) or ``uniform`` [a, b]."""

    kind: str
    a: float
    b: float

    def sample(self, rng: np.random.Generator, count: int) -> np.ndarray:
        """Return ``count`` draws from ``rng`` (the first k the same for any count >= k)."""
        if self.kind == 'normal':
            return rng.normal(self.a, self.b, count)
        return rng.uniform(self.a, self.b, count)


def parse_vary(text: str, axes: Sequence[str], aliases: Mapping[str, str] = None
               ) -> Tuple[str, Distribution]:
    """
    Return ``(axis, Distribution)`` of ``NAME=normal:MEAN:STD`` or ``NAME=uniform:LOW:HIGH``.

    Parameters
    ----------
    text : str
        The ``--vary`` value.
    axes : sequence of str
        The names NAME may be.
    aliases : mapping of str to str, optional
        Other spellings of the names (e.g. ``robot.body_mass`` for ``body_mass``).

    Raises
    ------
    DistributionError
        An unknown NAME, an unknown kind, numbers that are missing, not finite, a negative
        STD or LOW > HIGH.

    """
    aliases = aliases or {}
    syntax = 'NAME=normal:MEAN:STD or NAME=uniform:LOW:HIGH'
    name, equals, spec = text.partition('=')
    name = name.strip()
    if not equals or not name:
        raise DistributionError(f'--vary {text!r}: expected {syntax}')
    axis = aliases.get(name, name)
    if axis not in axes:
        raise DistributionError(f'--vary {text!r}: unknown parameter {name!r}; parameters are '
                                f'{", ".join(axes)} (robot.<name> for the robot\'s)')
    kind, *numbers = spec.split(':')
    if kind not in DISTRIBUTIONS:
        raise DistributionError(f'--vary {text!r}: unknown distribution {kind!r}; expected '
                                f'{syntax}')
    first, second = DISTRIBUTIONS[kind]
    try:
        a, b = (float(value) for value in numbers)
    except ValueError:
        raise DistributionError(f'--vary {text!r}: {kind} needs two numbers, {kind}:{first}:'
                                f'{second}') from None
    if not (math.isfinite(a) and math.isfinite(b)):
        raise DistributionError(f'--vary {text!r}: {first} and {second} must be finite')
    if kind == 'normal' and b < 0.0:
        raise DistributionError(f'--vary {text!r}: STD must be >= 0, got {b:g}')
    if kind == 'uniform' and a > b:
        raise DistributionError(f'--vary {text!r}: LOW must be <= HIGH, got {a:g} > {b:g}')
    return axis, Distribution(kind, a, b)


def draw(distributions: Mapping[str, Distribution], count: int, seed: int = 0
         ) -> Dict[str, np.ndarray]:
    """
    Return ``count`` samples of each parameter, reproducible by seed.

    Parameter NAME draws from numpy's default generator seeded with
    ``SeedSequence((seed, crc32(NAME)))``: sample i is the i-th draw of that stream.

    Returns
    -------
    dict of str to ndarray, each shape (count,)

    Raises
    ------
    DistributionError
        For a ``seed`` < 0.

    """
    if int(seed) < 0:
        raise DistributionError(f'the seed must be an integer >= 0, got {seed}')
    return {name: distribution.sample(np.random.default_rng(np.random.SeedSequence(
        (int(seed), zlib.crc32(name.encode())))), int(count))
        for name, distribution in distributions.items()}


def wilson_interval(successes: int, trials: int,
                    confidence: float = 0.95) -> Tuple[float, float]:
    """
    Return the Wilson score interval of a binomial proportion (95 % by default).

    scipy's ``binomtest(successes, trials).proportion_ci(confidence, method='wilson')``;
    (nan, nan) for no trials.  Unlike the normal approximation it stays in [0, 1] and is not
    empty at 0 or n successes.
    """
    if trials <= 0:
        return math.nan, math.nan
    from scipy.stats import binomtest
    interval = binomtest(int(successes), int(trials)).proportion_ci(confidence, method='wilson')
    return float(interval.low), float(interval.high)


def importance(points: Mapping[str, np.ndarray], valid, fell, rms) -> Tuple[str, Dict]:
    """
    Return the parameter that matters most and every parameter's score.

    The score is ``|Spearman rank correlation|`` over the valid samples between the parameter
    and the fall (0 or 1) when some but not all robots fell, else between the parameter and the
    RMS pitch deviation: how monotonically the outcome follows the parameter, whatever its
    units.  A parameter that does not vary scores 0.
    """
    from scipy.stats import spearmanr
    outcome = fell[valid].astype(float)
    against = 'fall'
    if outcome.size == 0 or outcome.min() == outcome.max():
        outcome, against = rms[valid], 'rms_deviation'
    measured = np.isfinite(outcome)         # no RMS of a robot down before the impulse
    outcome = outcome[measured]
    scores = {}
    for name, values in points.items():
        x = values[valid][measured]
        if x.size < 3 or np.ptp(x) == 0.0 or np.ptp(outcome) == 0.0:
            scores[name] = 0.0
            continue
        rho = spearmanr(x, outcome).statistic
        scores[name] = 0.0 if not math.isfinite(rho) else abs(float(rho))
    best = max(scores, key=lambda name: scores[name])
    return best, {'scores': scores, 'against': against}


def summary(result, metrics: Sequence[str]) -> dict:
    """
    Return the Monte Carlo report of a `SweepResult` as plain data (SI units).

    Keys: ``samples``, ``valid``, ``invalid`` (the reasons counted), ``fell``,
    ``fall_probability`` (over the valid samples), ``confidence_interval`` (95 % Wilson),
    ``percentiles`` (``metric -> {percentile: value}`` over the valid samples that stayed up,
    rad; ``fall_time`` over the fallen ones, s), ``most_important`` and ``importance``.
    """
    valid, fell = result.valid, result.fell & result.valid
    n, k = int(valid.sum()), int(fell.sum())
    reasons: Dict[str, int] = {}
    for reason, ok in zip(result.reason, valid):
        if not ok:
            reasons[reason] = reasons.get(reason, 0) + 1
    upright = valid & ~fell
    percentiles = {}
    for name in metrics:
        values = getattr(result, name)[upright]
        percentiles[name] = {str(p): float(np.percentile(values, p)) if values.size else None
                             for p in PERCENTILES}
    fall_times = result.fall_time[fell]
    percentiles['fall_time'] = {str(p): float(np.percentile(fall_times, p))
                                if fall_times.size else None for p in PERCENTILES}
    best, scores = importance(result.points, valid, fell, result.rms_deviation)
    low, high = wilson_interval(k, n)
    return {'samples': int(valid.size), 'valid': n, 'invalid': reasons, 'fell': k,
            'fall_probability': k / n if n else None, 'confidence': 0.95,
            'confidence_interval': [low, high] if n else None, 'percentiles': percentiles,
            'most_important': best, 'importance': scores}


def describe(report: dict) -> str:
    """Return the report as text (angles in degrees)."""
    lines = [f'Monte Carlo: {report["samples"]} samples, {report["valid"]} valid, '
             f'{report["fell"]} fell']
    for reason, count in report['invalid'].items():
        lines.append(f'  {count} invalid: {reason}')
    if report['valid']:
        low, high = report['confidence_interval']
        lines.append(f'  fall probability {report["fall_probability"]:.4f} (95 % Wilson '
                     f'interval {low:.4f} .. {high:.4f})')
    lines.append('  percentiles of the robots that stayed up: '
                 + ' '.join(f'p{p}' for p in PERCENTILES))
    for name, values in report['percentiles'].items():
        scale, unit = (1.0, 's') if name == 'fall_time' else (180.0 / math.pi, 'deg')
        shown = ' '.join('-' if v is None else f'{v * scale:.4g}' for v in values.values())
        lines.append(f'    {name} ({unit}{", the fallen" if name == "fall_time" else ""}): '
                     f'{shown}')
    scores = report['importance']
    lines.append(f'  the parameter that matters most: {report["most_important"]} (|Spearman '
                 f'rank correlation| with the {scores["against"]}: '
                 + ', '.join(f'{n} {s:.3f}' for n, s in scores['scores'].items()) + ')')
    return '\n'.join(lines)


def plot_fall_probability(path: str, result, report: dict, bins: int = 10) -> None:
    """
    Draw the fall probability (95 % Wilson bars) against the parameter that matters most.

    The valid samples are binned by that parameter into up to ``bins`` bins of equal counts;
    the median RMS pitch deviation of the robots that stayed up is on the right axis.
    """
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    name = report['most_important']
    valid = result.valid
    x = result.points[name][valid]
    fell = result.fell[valid]
    rms = np.degrees(result.rms_deviation[valid])
    order = np.argsort(x, kind='stable')
    groups = [group for group in np.array_split(order, max(1, min(bins, x.size))) if group.size]
    centres, probability, low, high, median = [], [], [], [], []
    for group in groups:
        k, n = int(fell[group].sum()), group.size
        lo, hi = wilson_interval(k, n)
        centres.append(float(np.mean(x[group])))
        probability.append(k / n)
        low.append(max(0.0, k / n - lo))        # >= 0 through the rounding at 0 and n
        high.append(max(0.0, hi - k / n))
        up = rms[group][~fell[group]]
        median.append(float(np.median(up)) if up.size else math.nan)
    fig, axis = plt.subplots(figsize=(7.5, 5.0))
    axis.errorbar(centres, probability, yerr=[low, high], fmt='o-', color='tab:red',
                  capsize=3, label='fall probability (95 % Wilson interval)')
    if report['valid']:
        overall_low, overall_high = report['confidence_interval']
        axis.axhspan(overall_low, overall_high, color='tab:red', alpha=0.12,
                     label=f'all samples: {report["fall_probability"]:.3f}')
    axis.set_ylim(-0.02, 1.02)
    axis.set_xlabel(f'{name} (the parameter that matters most)')
    axis.set_ylabel('fall probability')
    right = axis.twinx()
    right.plot(centres, median, 's--', color='tab:blue', ms=4,
               label='median RMS pitch deviation (upright)')
    right.set_ylabel('RMS pitch deviation after the impulse (deg)', color='tab:blue')
    handles = axis.get_legend_handles_labels()
    more = right.get_legend_handles_labels()
    axis.legend(handles[0] + more[0], handles[1] + more[1], fontsize=8, loc='upper right')
    axis.set_title(f'Monte Carlo: {report["samples"]} samples, {report["fell"]} fell')
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
