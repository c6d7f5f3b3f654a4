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
Every configurable value of the package, declared once: the `Spec` and its one validator.

A setting is a field of a frozen configuration dataclass, declared with `setting`: its ROS
parameter name, default, unit, rule, description and whether it may change at run time live
there and nowhere else.  From these fields come

* `specs` (the table the nodes declare their ROS parameters from, with descriptors and
  numeric ranges, and the docs' parameter tables are generated from),
* `build` (a configuration object from ROS parameter values by name) and
* `validate_fields` (what every configuration's ``__post_init__`` calls).

`Spec.check` is the single place where a value is checked against its type and rule; the
checks that involve several settings (for example the triangle inequality of the body
inertia) are in the ``__post_init__`` of the configuration they belong to.  Errors are
`ParameterError` subclasses whose text names the setting and the rule.
"""

from dataclasses import dataclass, field, fields, replace
import math
from typing import Callable, NamedTuple, Optional, Sequence, Tuple


class ParameterError(ValueError):
    """A parameter value breaks a rule; the message names the parameter and the rule."""


class NonFiniteParameterError(ParameterError):
    """A parameter is NaN or infinite."""


class OutOfRangeParameterError(ParameterError):
    """A parameter lies outside its allowed range."""


class InconsistentParametersError(ParameterError):
    """A combination of parameters is impossible (for example body inertias)."""


def steps_between(name: str, rate: float, physics_rate: float) -> int:
    """
    Return how many physics steps lie between two events at ``rate`` (Hz).

    Raises
    ------
    InconsistentParametersError
        Naming ``name`` if ``rate`` does not divide ``physics_rate`` a whole number of times.

    """
    ratio = physics_rate / rate
    if abs(ratio - round(ratio)) > 1e-9 * ratio or round(ratio) < 1:
        raise InconsistentParametersError(
            f'{name} ({rate} Hz) must divide physics_rate ({physics_rate} Hz) a whole number '
            f'of times (and not exceed it); physics_rate / {name} = {ratio:g}')
    return int(round(ratio))


class ErrorFamily(NamedTuple):
    """The exception classes a configuration raises: wrong type, not finite, out of range."""

    invalid: type = ParameterError
    non_finite: type = NonFiniteParameterError
    out_of_range: type = OutOfRangeParameterError


PARAMETER_ERRORS = ErrorFamily()
"""The default error classes."""


@dataclass(frozen=True)
class Rule:
    """
    The allowed values of one setting: text for people, a predicate for the code.

    ``low``/``high`` are the inclusive numeric bounds published in the ROS parameter
    descriptor (``FloatingPointRange``/``IntegerRange``) where the rule has them; an open
    bound such as ``> 0`` is published as its closed neighbour, and the predicate decides.
    ``infinite`` lets ``+inf`` through (a value meaning "unbounded", such as no slip); NaN
    and ``-inf`` are refused always.
    """

    text: str
    accepts: Callable[[object], bool]
    low: Optional[float] = None
    high: Optional[float] = None
    infinite: bool = False


ANY_FINITE = Rule('finite', lambda value: True)
POSITIVE = Rule('> 0', lambda value: value > 0.0, low=0.0)
NON_NEGATIVE = Rule('>= 0', lambda value: value >= 0.0, low=0.0)
ANYTHING = Rule('', lambda value: True)


def between(low: float, high: float, text: str = '', low_open: bool = False,
            high_open: bool = False) -> Rule:
    """Return the rule ``low <(=) value <(=) high``."""
    def accepts(value):
        above = value > low if low_open else value >= low
        below = value < high if high_open else value <= high
        return above and below
    if not text:
        text = (f'{">" if low_open else ">="} {low:g} and {"<" if high_open else "<="} '
                f'{high:g}')
    return Rule(text, accepts, low=low, high=high)


def at_least(low: float) -> Rule:
    """Return the rule ``value >= low``."""
    return Rule(f'>= {low:g}', lambda value: value >= low, low=low)


def one_of(choices: Sequence[str]) -> Rule:
    """Return the rule ``value in choices``."""
    choices = tuple(choices)
    return Rule('one of ' + ', '.join(choices), lambda value: value in choices)


def _kind(default) -> str:
    if isinstance(default, bool):
        return 'bool'
    if isinstance(default, int):
        return 'integer'
    if isinstance(default, float):
        return 'double'
    if isinstance(default, str):
        return 'string'
    if isinstance(default, (list, tuple)):
        if default and all(isinstance(v, str) for v in default):
            return 'string_array'
        return 'double_array'
    raise TypeError(f'no parameter type for a default of {default!r}')


@dataclass(frozen=True)
class Spec:
    """
    One setting: the single place its name, default, unit, rule and description live.

    Attributes
    ----------
    name : str
        ROS parameter name (``robot.wheel_radius``, ``sample_period``).
    default : object
        Default value; its type is the parameter's type (float, int, bool, str, list of
        float, list of str).
    unit : str
        SI unit, '' for none.
    description : str
        What it does, for descriptors and the README.
    rule : Rule
        The allowed values (of each element, for a list).
    read_only : bool
        Whether a change at run time makes no sense (e.g. a rate the node is built around).
    field : str
        The attribute of the configuration object that holds it.
    length : int or None
        For a list: the required number of elements (None: any).
    element_names : tuple of str
        For a list: names of the elements used in messages (``I1``, ``I2``, ``I3``).
    per_robot : bool
        A property of one simulated robot, which each named robot may override
        (``robot2.initial_state.y``); otherwise a property of the whole simulation.
    array_of : str
        ``'string'`` or ``'double'``: the element type of a list whose default is empty.
    unset_kind : str
        The type (``'integer'``, ``'double'``...) of a setting whose default is None: the
        parameter is declared with that type and no value, and None means "not given" (the
        rule applies to given values only).

    """

    name: str
    default: object
    unit: str = ''
    description: str = ''
    rule: Rule = ANYTHING
    read_only: bool = False
    field: str = ''
    length: Optional[int] = None
    element_names: Tuple[str, ...] = ()
    per_robot: bool = False
    array_of: str = ''
    unset_kind: str = ''

    @property
    def kind(self) -> str:
        """Return the parameter type: bool, integer, double, string, double_array..."""
        if self.default is None:
            return self.unset_kind
        if self.array_of:
            return f'{self.array_of}_array'
        return _kind(self.default)

    @property
    def label(self) -> str:
        """Return the name messages use when the object is built directly in Python."""
        return self.name if self.name.endswith(self.field) else self.field

    def with_prefix(self, prefix: str, default=None, read_only=None) -> 'Spec':
        """Return this spec under ``prefix + name``, optionally with another default."""
        return replace(self, name=prefix + self.name,
                       default=self.default if default is None else default,
                       read_only=self.read_only if read_only is None else read_only)

    def check(self, value, label: str = '', errors: ErrorFamily = PARAMETER_ERRORS):
        """
        Return ``value`` converted to the setting's type if it obeys the type and the rule.

        Parameters
        ----------
        value : object
            The proposed value.
        label : str
            The name to use in messages (default: the ROS name).
        errors : ErrorFamily
            The exception classes to raise.

        Returns
        -------
        object
            float, int, bool, str, or a tuple for lists.

        Raises
        ------
        ParameterError
            (``errors.invalid``) for a wrong type or length,
            ``errors.non_finite`` for NaN or infinity, ``errors.out_of_range`` for a value
            that breaks the rule.

        """
        label = label or self.name
        kind = self.kind
        if value is None and self.default is None:
            return None                 # not given: the setting's documented meaning
        if kind in ('double_array', 'string_array'):
            return self._check_list(value, label, errors)
        return self._check_one(value, label, errors, kind, self.rule.text)

    def _check_one(self, value, label, errors, kind, rule_text):
        if kind == 'bool':
            if not isinstance(value, bool):
                raise errors.invalid(f'{label} must be true or false, got {value!r}')
            return value
        if kind == 'string':
            if not isinstance(value, str):
                raise errors.invalid(f'{label} must be a string, got {value!r}')
            if not self.rule.accepts(value):
                raise errors.out_of_range(f'{label} must be {rule_text}, got {value!r}')
            return value
        if kind == 'integer':
            if isinstance(value, bool) or not isinstance(value, int):
                raise errors.invalid(f'{label} must be an integer, got {value!r}')
        else:
            if isinstance(value, bool):
                raise errors.invalid(f'{label} must be a number, got {value!r}')
            try:
                value = float(value)
            except (TypeError, ValueError):
                raise errors.invalid(f'{label} must be a number, got {value!r}') from None
            if not math.isfinite(value) and not (self.rule.infinite and value == math.inf):
                must = rule_text if self.rule.infinite else 'finite'
                raise errors.non_finite(f'{label} must be {must}, got {value}')
        if not self.rule.accepts(value):
            raise errors.out_of_range(f'{label} must be {rule_text}, got {value}')
        return value

    def _check_list(self, value, label, errors):
        element = 'string' if self.kind == 'string_array' else 'double'
        what = 'strings' if element == 'string' else 'numbers'
        if isinstance(value, (str, bytes)) or not hasattr(value, '__iter__'):
            count = f'{self.length} ' if self.length else ''
            names = f' [{", ".join(self.element_names)}]' if self.element_names else ''
            raise errors.invalid(f'{label} must be a list of {count}{what}{names}, '
                                 f'got {value!r}')
        items = list(value)
        if self.length is not None and len(items) != self.length:
            names = f' [{", ".join(self.element_names)}]' if self.element_names else ''
            raise errors.invalid(f'{label} must have {self.length} elements{names}, got '
                                 f'{len(items)}')
        checked = []
        for index, item in enumerate(items):
            name = f'{label}[{index}]'
            if index < len(self.element_names):
                name += f' ({self.element_names[index]})'
            checked.append(self._check_one(item, name, errors, element, self.rule.text))
        return tuple(checked)


def setting(default, unit: str = '', description: str = '', rule: Rule = ANYTHING,
            read_only: bool = False, name: str = '', length: Optional[int] = None,
            element_names: Tuple[str, ...] = (), per_robot: bool = False, array_of: str = '',
            unset_kind: str = ''):
    """
    Return a dataclass field that is a setting; ``name`` defaults to the field's name.

    Lists are stored as tuples (immutable); give the default as a tuple or list.
    """
    if isinstance(default, list):
        default = tuple(default)
    spec = Spec(name=name, default=default, unit=unit, description=description, rule=rule,
                read_only=read_only, length=length, element_names=element_names,
                per_robot=per_robot, array_of=array_of, unset_kind=unset_kind)
    return field(default=default, metadata={'spec': spec})


def nested(cls, read_only: Optional[bool] = None, per_robot: bool = False):
    """
    Declare a dataclass field holding another configuration (its settings are included).

    ``read_only`` forces the nested settings read-only (True) or changeable (False);
    ``per_robot`` marks them all as properties of one robot (see `Spec`).
    """
    return field(default_factory=cls, metadata={'nested': read_only, 'class': cls,
                                                'per_robot': per_robot})


def _field_spec(f) -> Spec:
    spec = f.metadata['spec']
    default = list(spec.default) if isinstance(spec.default, tuple) else spec.default
    return replace(spec, name=spec.name or f.name, field=f.name, default=default)


def specs(cls, read_only: Optional[bool] = None) -> Tuple[Spec, ...]:
    """
    Return the `Spec` of every setting of a configuration class, nested ones included.

    Parameters
    ----------
    cls : type
        A dataclass declared with `setting` / `nested` fields.
    read_only : bool, optional
        Force every returned spec read-only (True) or changeable (False).

    Returns
    -------
    tuple of Spec
        In field order; list defaults as lists (what a ROS parameter holds).

    """
    result = []
    for f in fields(cls):
        if 'spec' in f.metadata:
            spec = _field_spec(f)
            if read_only is not None:
                spec = replace(spec, read_only=read_only)
            result.append(spec)
        elif 'nested' in f.metadata:
            inner = f.metadata['nested'] if read_only is None else read_only
            nested_specs = specs(f.metadata['class'], inner)
            if f.metadata['per_robot']:
                nested_specs = tuple(replace(spec, per_robot=True) for spec in nested_specs)
            result.extend(nested_specs)
    return tuple(result)


def build(cls, values, prefix: str = '', defaults=None):
    """
    Build a configuration object from ROS parameter values by name.

    Parameters
    ----------
    cls : type
        The configuration dataclass.
    values : Mapping[str, object]
        ROS parameter name (``prefix + spec.name``) to value; missing names take the value
        of ``defaults`` (if given) or the spec's default.
    prefix : str
        Prepended to every name looked up (a robot's namespace, ``robot2.``).
    defaults : Mapping[str, object], optional
        Values by unprefixed name used where ``prefix + name`` is missing.

    Returns
    -------
    object
        The validated instance.

    Raises
    ------
    ParameterError
        A subclass naming the ROS parameter (with its prefix) and the rule.

    """
    errors = getattr(cls, 'errors', PARAMETER_ERRORS)
    kwargs = {}
    for f in fields(cls):
        if 'spec' in f.metadata:
            spec = _field_spec(f)
            name = prefix + spec.name
            if name in values:
                value = values[name]
            elif defaults is not None and spec.name in defaults:
                value = defaults[spec.name]
            else:
                continue
            kwargs[f.name] = spec.check(value, name, errors)
        elif 'nested' in f.metadata:
            kwargs[f.name] = build(f.metadata['class'], values, prefix, defaults)
    try:
        return cls(**kwargs)
    except ParameterError as error:
        # A combination rule of __post_init__: say under which prefix it was given.
        if prefix and prefix not in str(error):
            raise type(error)(f'{prefix.rstrip(".")}: {error}') from None
        raise


def validate_fields(instance) -> None:
    """
    Check and convert every setting of a configuration (call from ``__post_init__``).

    Nested configurations validate themselves.  Messages name the value as the caller named
    it (see `Spec.label`).
    """
    errors = getattr(type(instance), 'errors', PARAMETER_ERRORS)
    for f in fields(instance):
        if 'spec' in f.metadata:
            spec = _field_spec(f)
            value = spec.check(getattr(instance, f.name), spec.label, errors)
            object.__setattr__(instance, f.name, value)
        elif 'nested' in f.metadata:
            value = getattr(instance, f.name)
            expected = f.metadata['class']
            if not isinstance(value, expected):
                raise errors.invalid(f'{f.name} must be a {expected.__name__}, got {value!r}')


def values_of(instance, prefix: str = '') -> dict:
    """Return the settings of a configuration as ROS parameter values by name."""
    result = {}
    for f in fields(instance):
        if 'spec' in f.metadata:
            value = getattr(instance, f.name)
            result[prefix + _field_spec(f).name] = list(value) if isinstance(
                value, tuple) else value
        elif 'nested' in f.metadata:
            result.update(values_of(getattr(instance, f.name), prefix))
    return result
