"""Parameter schema: one declaration per parameter, shared by YAML loading and every node.

Each configurable value is a dataclass field whose metadata (made by :func:`spec`) carries the
description, unit and allowed range.  The same metadata drives three things: validation of a
YAML file in core (tools and tests), ``ParameterDescriptor`` creation in the nodes, and the error
text a user sees when a value is wrong.  Keys are flat, dot-separated ROS parameter names such as
``plant.m2`` (a nested YAML mapping ``plant: {m2: ...}`` flattens to that).
"""
from __future__ import annotations

import dataclasses
import difflib
import math
from dataclasses import dataclass
from typing import Any, Callable, Iterable, Mapping, Sequence


class ConfigError(ValueError):
    """A parameter file or value is invalid; the message names the key and what is allowed."""


@dataclass(frozen=True)
class ParamSpec:
    """Description of one parameter.

    Attributes
    ----------
    name : str
        Full dotted name (``section.field``).
    default : Any
        Value when the file does not set it.
    description : str
        One line for humans, shown in descriptors and errors.
    unit : str
        SI unit, or '' for dimensionless.
    low, high : float or None
        Inclusive numeric range (applies to every element of a list).
    choices : tuple of str
        Allowed values of a string parameter (empty: any).
    length : int or None
        Required length of a list parameter (None: any length).
    read_only : bool
        Physics and ports: fixed after start.
    """

    name: str
    default: Any
    description: str
    unit: str = ''
    low: float | None = None
    high: float | None = None
    choices: tuple[str, ...] = ()
    length: int | None = None
    read_only: bool = True

    def range_text(self) -> str:
        """Human-readable statement of what is allowed."""
        if self.choices:
            return 'one of ' + ', '.join(repr(c) for c in self.choices)
        if isinstance(self.default, bool):
            return 'true or false'
        if self.low is None and self.high is None:
            return f'a {type_name(self.default)}'
        unit = f' {self.unit}' if self.unit else ''
        return f'[{self.low}, {self.high}]{unit}'

    def check(self, value: Any) -> Any:
        """Return ``value`` converted to the declared type, or raise ConfigError naming the key."""
        value = self._coerce(value)
        items = value if isinstance(value, list) else [value]
        if self.length is not None and isinstance(value, list) and len(value) != self.length:
            raise ConfigError(f'parameter {self.name!r}: needs {self.length} values, '
                              f'got {len(value)} ({self.description})')
        for item in items:
            self._check_scalar(item)
        return value

    def _coerce(self, value: Any) -> Any:
        want = self.default
        expected = _TYPE_NAMES.get(type(want), type(want).__name__)
        allowed = self.range_text()
        within = f' {allowed}' if allowed.startswith('[') else (
            f' ({allowed})' if allowed and allowed != expected else '')
        bad = ConfigError(f'parameter {self.name!r}: {value!r} is {_type_name(value)}, '
                          f'expected {expected}{within} ({self.description})')
        if isinstance(want, bool):
            if not isinstance(value, bool):
                raise bad
            return value
        if isinstance(want, int):
            if isinstance(value, bool) or not isinstance(value, int):
                raise bad
            return value
        if isinstance(want, float):
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise bad
            return float(value)
        if isinstance(want, str):
            if not isinstance(value, str):
                raise bad
            return value
        if isinstance(want, list):
            if not isinstance(value, (list, tuple)):
                raise bad
            if any(isinstance(v, bool) or not isinstance(v, (int, float)) for v in value):
                raise bad
            return [float(v) for v in value]
        raise TypeError(f'unsupported parameter type for {self.name}')

    def _check_scalar(self, item: Any) -> None:
        if isinstance(item, str):
            if self.choices and item not in self.choices:
                raise ConfigError(f'parameter {self.name!r}: {item!r} is not '
                                  f'{self.range_text()} ({self.description})')
            return
        if isinstance(item, bool):
            return
        if not math.isfinite(item):
            raise ConfigError(f'parameter {self.name!r}: {item!r} is not finite')
        if (self.low is not None and item < self.low) or (
                self.high is not None and item > self.high):
            raise ConfigError(f'parameter {self.name!r}: {item!r} is out of range '
                              f'{self.range_text()} ({self.description})')


def type_name(value: Any) -> str:
    """Name of a parameter's type as a YAML user would say it."""
    return {bool: 'boolean', int: 'integer', float: 'number', str: 'string',
            list: 'list of numbers'}[type(value)]


def spec(description: str, unit: str = '', low: float | None = None,
         high: float | None = None, choices: Sequence[str] = (), length: int | None = None,
         read_only: bool = True) -> dict[str, Any]:
    """Field metadata for a schema dataclass (see module docstring)."""
    return {'schema': dict(description=description, unit=unit, low=low, high=high,
                           choices=tuple(choices), length=length, read_only=read_only)}


def specs_of(cls: type, section: str) -> list[ParamSpec]:
    """The ParamSpecs of a schema dataclass, names prefixed with ``section.``."""
    out = []
    for f in dataclasses.fields(cls):
        if 'schema' not in f.metadata:
            continue
        default = list(f.default) if isinstance(f.default, tuple) else f.default
        out.append(ParamSpec(name=f'{section}.{f.name}', default=default, **f.metadata['schema']))
    return out


def build(cls: type, section: str, values: Mapping[str, Any]) -> Any:
    """Instantiate a schema dataclass from flat validated values (missing keys: defaults)."""
    kwargs = {}
    for f in dataclasses.fields(cls):
        name = f'{section}.{f.name}'
        if 'schema' in f.metadata and name in values:
            value = values[name]
            kwargs[f.name] = tuple(value) if isinstance(f.default, tuple) else value
    return cls(**kwargs)


def flatten(tree: Mapping[str, Any], prefix: str = '') -> dict[str, Any]:
    """Flatten a nested mapping to dotted keys, the way ROS params files are read."""
    flat: dict[str, Any] = {}
    for key, value in tree.items():
        name = f'{prefix}{key}'
        if isinstance(value, Mapping):
            flat.update(flatten(value, name + '.'))
        else:
            flat[name] = value
    return flat


def validate(values: Mapping[str, Any], specs: Iterable[ParamSpec],
             ignored_prefixes: Sequence[str] = ()) -> dict[str, Any]:
    """Check every key and value; return a complete flat dict (defaults filled in).

    Raises
    ------
    ConfigError
        For the first unknown key (with the closest known names) or invalid value.
    """
    by_name = {s.name: s for s in specs}
    out = {name: s.default for name, s in by_name.items()}
    for key in sorted(values):
        if any(key == p or key.startswith(p + '.') for p in ignored_prefixes):
            continue
        if key not in by_name:
            raise ConfigError(f'unknown parameter {key!r}{closest_key_hint(key, by_name)}')
        out[key] = by_name[key].check(values[key])
    return out


def closest_key_hint(key: str, known: Iterable[str]) -> str:
    """'; did you mean ...?' for a misspelt ``key`` (difflib's closest known names, the whole
    key and its last part compared), then the section's keys; '' if nothing is near."""
    known = sorted(known)
    leaf = {name: name.rsplit('.', 1)[-1] for name in known}
    close = difflib.get_close_matches(key, known, n=3, cutoff=0.75)
    close += [name for name in known if name not in close and name.split('.')[0] ==
              key.split('.')[0] and leaf[name] in difflib.get_close_matches(
                  key.rsplit('.', 1)[-1], [leaf[name]], n=1, cutoff=0.75)]
    section = key.split('.')[0] + '.'
    near = [n for n in known if n.startswith(section)]
    hint = f'; did you mean {" or ".join(repr(n) for n in close[:3])}?' if close else ''
    return hint + (f'; known keys in {section[:-1]!r}: ' + ', '.join(near) if near else '')


def _always(values: Mapping[str, Any]) -> bool:
    return True


#: the schema's types as a user's message names them
_TYPE_NAMES = {bool: 'true or false', int: 'an integer', float: 'a number', str: 'a string',
               list: 'a list of numbers'}


def _type_name(value: Any) -> str:
    """'a string', 'an integer', ... for the message about a value of the wrong type."""
    if isinstance(value, (list, tuple)):
        return 'a list' + ('' if all(isinstance(v, (int, float)) and not isinstance(v, bool)
                                     for v in value) else ' with a non-number in it')
    return _TYPE_NAMES.get(type(value), f'a {type(value).__name__}')


@dataclass(frozen=True)
class CrossRule:
    """A constraint between two parameters that each pass their own range check.

    Attributes
    ----------
    first, second : str
        The two keys (the message names both, with their values).
    holds : callable
        ``holds(value_of_first, value_of_second)``: True when the pair is consistent.
    requirement : str
        What must hold, with ``{first}`` and ``{second}`` for the quoted key names.
    reason : str
        What goes wrong otherwise, for the user.
    applies : callable
        ``applies(values)``: False where the pair does not matter (default: always).
    """

    first: str
    second: str
    holds: Callable[[Any, Any], bool]
    requirement: str
    reason: str
    applies: Callable[[Mapping[str, Any]], bool] = _always

    def problem(self, values: Mapping[str, Any]) -> str:
        """'' if the rule holds (or does not apply) for the flat ``values``, else the message."""
        a, b = values[self.first], values[self.second]
        if not self.applies(values) or self.holds(a, b):
            return ''
        first, second = repr(self.first), repr(self.second)
        need = self.requirement.format(first=first, second=second)
        return f'parameters {first} = {a!r} and {second} = {b!r}: {need} ({self.reason})'


def check_cross_rules(values: Mapping[str, Any], rules: Iterable[CrossRule]) -> None:
    """Check validated flat ``values`` against every rule whose keys they hold.

    Raises
    ------
    ConfigError
        For the first rule broken; the message names both keys and their values.
    """
    for rule in rules:
        if rule.first in values and rule.second in values:
            problem = rule.problem(values)
            if problem:
                raise ConfigError(problem)
