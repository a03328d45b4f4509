"""fish_core.schema: defaults, type and range checks, and the messages a user reads."""

import pytest

from fish_core.schema import Param, Schema, format_value

S = Schema('demo', [
    Param('horizon', 10, 'H', unit='steps', lo=1, hi=100, read_only=True),
    Param('lookahead', 0.05, 'L', unit='m', lo=1e-3, hi=1.0),
    Param('mode', 'fast', 'solver', choices=('fast', 'faithful')),
    Param('warm_start', True, 'warm start'),
    Param('weights', [5.0, 5.0, 1.0], 'diag(W)', lo=0.0, hi=1e6),
])


def test_defaults_fill_in_what_is_not_given():
    assert S.check({'horizon': 12}) == {'horizon': 12, 'lookahead': 0.05, 'mode': 'fast', 'warm_start': True,
                                        'weights': [5.0, 5.0, 1.0]}
    base = S.check({'horizon': 12})
    assert S.check({'lookahead': 1}, base=base) == {**base, 'lookahead': 1.0} and base['lookahead'] == 0.05


def test_values_are_checked_once_and_rules_see_the_whole():
    calls = []

    def rule(v):
        calls.append(dict(v))
        if v['mode'] == 'faithful' and v['horizon'] > 50:
            raise ValueError('faithful with horizon > 50 is too slow')

    s = Schema('ruled', list(S), rules=[rule])
    values = s.check({'horizon': 60})
    assert s.check(values) is values and len(calls) == 1        # checked Values come back unchecked
    with pytest.raises(ValueError, match='too slow'):
        s.check({'mode': 'faithful'}, base=values)              # the change alone is fine, the whole is not
    node = s + Schema('node', [Param('file', '', 'f')])
    whole = node.check({'horizon': 12})
    assert len(calls) == 3                                      # the node's schema has the component's rules
    part = s.part(whole)
    assert part.schema is s and s.check(part) is part and len(calls) == 3     # taken as they are
    assert part == {k: v for k, v in whole.items() if k != 'file'}
    assert s.part({'horizon': 13})['horizon'] == 13 and len(calls) == 4       # a plain dict is checked


@pytest.mark.parametrize('values, words', [
    ({'horizon': 0}, 'horizon must be in [1, 100] steps'),
    ({'horizon': 2.5}, 'must be an integer'),
    ({'lookahead': float('nan')}, 'must be finite'),
    ({'lookahead': 'far'}, 'must be a number'),
    ({'mode': 'quick'}, 'one of fast, faithful'),
    ({'warm_start': 1}, 'true or false'),
    ({'weights': [1.0, 2.0]}, 'must have 3 elements'),
    ({'weights': [1.0, -2.0, 1.0]}, 'weights must be in [0, 1e+06]'),
    ({'horizn': 3}, 'unknown parameter(s) horizn'),
])
def test_bad_values_are_refused_with_a_reason(values, words):
    with pytest.raises(ValueError, match=None) as e:
        S.check(values)
    assert words in str(e.value)


def test_kinds_ranges_and_doc_values():
    assert [p.kind for p in S] == ['int', 'float', 'str', 'bool', 'float[]']
    assert S['horizon'].range_text() == '[1, 100]' and S['mode'].range_text() == 'fast | faithful'
    assert format_value(S['weights'].default) == '[5, 5, 1]' and format_value('') == "''"
    with pytest.raises(ValueError, match='repeat'):
        Schema('twice', [Param('a', 1, ''), Param('a', 2, '')])


def test_lists_of_any_length_empty_defaults_and_one_sided_ranges():
    s = Schema('lists', [
        Param('topics', [], 'topics', items='str', any_length=True),
        Param('exclude', ['/rosout', '/parameter_events'], 'never', any_length=True),
        Param('seed', 0, 'seed', lo=0),
    ])
    assert [p.kind for p in s] == ['str[]', 'str[]', 'int']
    assert s.check({'topics': ['/a', '/b', '/c'], 'exclude': []})['topics'] == ['/a', '/b', '/c']
    with pytest.raises(ValueError, match='topics must be a string'):
        s.check({'topics': [1.0]})
    assert s['seed'].range_text() == '>= 0'
    with pytest.raises(ValueError, match=r'seed must be in >= 0, got -1'):
        s.check({'seed': -1})
