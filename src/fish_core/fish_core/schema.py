"""Parameter schemas: one place for each parameter's default, unit, range, description and read-only flag.

ROS-free. A component (a controller, the tracker's filter, the bridge...) writes its parameters once,
in SI units, as a Schema; its node declares them from it (fish_ros.params.declare_schema), the core
derives its own configuration from the checked values, and docs/interfaces.md is checked against it
(tests/test_interfaces_doc.py). Nothing else writes a default.

    GMPC = Schema('gmpc', [
        Param('horizon', 10, 'prediction horizon H', unit='steps', lo=1, hi=100, read_only=True),
        Param('mode', 'fast', 'solver', choices=('fast', 'faithful')),
        ...])
    values = GMPC.check({'horizon': 12})     # defaults filled in, types, ranges and the schema's rules checked
    values = GMPC.check({'lookahead': 0.03}, base=values)    # a change: only it and the rules are checked

Checked once: check() returns Values, which a schema hands back as they are (no second check), and a
component's part of a node's checked values is taken with part(), not checked again. A node checks its
parameters when they are declared and when they change; the core builds its config from Values and
trusts it.
"""

import math
from dataclasses import dataclass


@dataclass(frozen=True)
class Param:
    name: str
    default: object            # SI; its type is the parameter's type (bool, int, float, str, or a list of one)
    description: str
    unit: str = ''             # SI unit as written in the docs: m, s, rad, m/s, m^2/rad^2, ... ('' for none)
    lo: float | None = None    # inclusive range (numbers, and every element of a number list)
    hi: float | None = None
    read_only: bool = False    # set at start only (a params file or -p), not at run time
    choices: tuple = ()        # allowed values of a string parameter
    items: str = ''            # lists: the element type when the default is empty ('str', 'float', ...)
    any_length: bool = False   # lists: any number of elements (else as many as the default has)

    @property
    def kind(self):
        """'bool', 'int', 'float', 'str', or a list of one of them ('float[]' ...)."""
        if isinstance(self.default, (list, tuple)):
            items = {type(v).__name__ for v in self.default} or {self.items or 'float'}
            return ('float' if items == {'int', 'float'} else items.pop()) + '[]'
        return type(self.default).__name__

    def check(self, value):
        """`value` as this parameter's type, or ValueError saying what is wrong with it."""
        kind = self.kind
        if kind.endswith('[]'):
            if not isinstance(value, (list, tuple)):
                raise ValueError(f'{self.name} must be a list of {kind[:-2]}, got {value!r}')
            if self.default and not self.any_length and len(value) != len(self.default):
                raise ValueError(f'{self.name} must have {len(self.default)} elements, got {len(value)}')
            return [self._scalar(v, kind[:-2]) for v in value]
        return self._scalar(value, kind)

    def _scalar(self, value, kind):
        if kind == 'bool':
            if not isinstance(value, bool):
                raise ValueError(f'{self.name} must be true or false, got {value!r}')
            return value
        if kind == 'str':
            if not isinstance(value, str):
                raise ValueError(f'{self.name} must be a string, got {value!r}')
            if self.choices and value not in self.choices:
                raise ValueError(f'{self.name} must be one of {", ".join(self.choices)}, got {value!r}')
            return value
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ValueError(f'{self.name} must be a number, got {value!r}')
        if kind == 'int':
            if float(value) != int(value):
                raise ValueError(f'{self.name} must be an integer, got {value!r}')
            value = int(value)
        else:
            value = float(value)
            if not math.isfinite(value):
                raise ValueError(f'{self.name} must be finite, got {value!r}')
        if (self.lo is not None and value < self.lo) or (self.hi is not None and value > self.hi):
            raise ValueError(f'{self.name} must be in {self.range_text()}{" " + self.unit if self.unit else ""}'
                             f', got {value!r}')
        return value

    def range_text(self):
        """The range as the docs write it: '[lo, hi]', 'a | b' for choices, '-' for none."""
        if self.choices:
            return ' | '.join(self.choices)
        if self.lo is None and self.hi is None:
            return '-'
        if self.hi is None:
            return f'>= {_fmt(self.lo)}'
        if self.lo is None:
            return f'<= {_fmt(self.hi)}'
        return f'[{_fmt(self.lo)}, {_fmt(self.hi)}]'


def _fmt(v):
    if v is None:
        return ''
    if isinstance(v, bool):
        return str(v).lower()
    if isinstance(v, float):
        return f'{v:g}'
    if isinstance(v, (list, tuple)):
        return '[' + ', '.join(_fmt(x) for x in v) + ']'
    if isinstance(v, str):
        return f"'{v}'" if v else "''"
    return str(v)


def format_value(v):
    """A default as the docs write it (YAML-like): 0.05, true, 'fast', [5, 5, 1]."""
    return _fmt(v)


class Values(dict):
    """Parameter values by name that `schema` checked: every parameter, each value and the schema's rules."""

    def __init__(self, schema, values):
        super().__init__(values)
        self.schema = schema


class Schema:
    """The parameters of one component, in order, and its rules: checks of several values together (each a
    function of the full values by name that raises ValueError saying why, e.g. an empty on-time range)."""

    def __init__(self, component, params, rules=()):
        self.component = component
        self.params = tuple(params)
        self.rules = tuple(rules)
        names = [p.name for p in self.params]
        if len(set(names)) != len(names):
            raise ValueError(f'{component}: parameter names repeat: {names}')
        self._by_name = {p.name: p for p in self.params}

    def __iter__(self):
        return iter(self.params)

    def __getitem__(self, name):
        return self._by_name[name]

    def __contains__(self, name):
        return name in self._by_name

    def __add__(self, other):
        return Schema(f'{self.component}+{other.component}', self.params + other.params, self.rules + other.rules)

    def names(self):
        return [p.name for p in self.params]

    def defaults(self):
        return {p.name: (list(p.default) if isinstance(p.default, (list, tuple)) else p.default) for p in self.params}

    def check(self, values=None, base=None):
        """Values: `base` (checked Values of this schema; default: the defaults) updated with `values`, each
        given value checked, then the rules on the whole; ValueError for an unknown name, a bad value or a
        broken rule. Values this schema checked come back as they are."""
        if isinstance(values, Values) and values.schema is self and base is None:
            return values
        values = dict(values or {})
        unknown = sorted(set(values) - set(self._by_name))
        if unknown:
            raise ValueError(f'{self.component}: unknown parameter(s) {", ".join(unknown)}; '
                             f'known: {", ".join(self.names())}')
        out = Values(self, self.defaults() if base is None else base)
        for name, value in values.items():
            out[name] = self._by_name[name].check(value)
        for rule in self.rules:
            rule(out)
        return out

    def part(self, values):
        """This schema's part of `values`: without a second check when they are Values of a schema that has
        every parameter and rule of this one (a node's whole schema, of which this is a component), else
        check()."""
        if isinstance(values, Values) and set(self.names()) <= set(values.schema.names()) \
                and set(self.rules) <= set(values.schema.rules):
            return Values(self, {name: values[name] for name in self.names()})
        return self.check({name: values[name] for name in self.names() if name in values})

    def subset(self, names, component=None):
        """A schema of just these parameters (e.g. the ones a wrapper forwards), without the rules."""
        return Schema(component or self.component, [self._by_name[n] for n in names])
