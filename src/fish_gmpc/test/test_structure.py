"""The solver's shape (issue 23): inputs as a few named structures, never a long argument list."""

import ast
import dataclasses
import glob
import os

import pytest

PACKAGE = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), 'fish_gmpc')
MAX_PARAMETERS = 12       # of any kind, self counted


def parameters(node):
    a = node.args
    return len(a.posonlyargs) + len(a.args) + len(a.kwonlyargs) + (a.vararg is not None) + (a.kwarg is not None)


def is_dataclass(node):
    return any('dataclass' in ast.unparse(d) for d in node.decorator_list)


def signatures():
    """(where, number of parameters) of every function, and of every dataclass's generated __init__ (self + fields)."""
    for filename in sorted(glob.glob(os.path.join(PACKAGE, '*.py'))):
        tree = ast.parse(open(filename).read())
        for node in ast.walk(tree):
            where = f'{os.path.basename(filename)}:{getattr(node, "lineno", 0)} {getattr(node, "name", "")}'
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda)):
                yield where, parameters(node)
            elif isinstance(node, ast.ClassDef) and is_dataclass(node):
                fields = [n for n in node.body if isinstance(n, ast.AnnAssign) and 'ClassVar' not in ast.unparse(n)]
                yield where + ' (dataclass __init__)', 1 + len(fields)


def test_no_function_in_fish_gmpc_takes_more_than_12_parameters():
    found = list(signatures())
    assert len(found) > 40                        # the walk saw the package
    assert [(w, n) for w, n in found if n > MAX_PARAMETERS] == []


def test_the_counter_counts_every_kind_of_parameter():
    f = ast.parse('def f(a, /, b, *c, d, **e): pass').body[0]
    assert parameters(f) == 5


@pytest.mark.parametrize('name', ['GmpcConfig'])
def test_the_configuration_is_small(name):
    from fish_gmpc import gmpc
    assert 1 + len(dataclasses.fields(getattr(gmpc, name))) <= MAX_PARAMETERS
