"""path_publisher's path, checked before it is built (fish_core.path.path_from with the node's rules): the
CSV's size, text and rows, the waypoints inside the tank (+ margin, with the millimetres hint), the pose
count once densified, then the path by the controllers' rules. Both sides of every threshold; ROS-free.
The node itself ends with [fatal] and exit 2 on each refusal: tests/test_startup_errors.py."""

import os

import pytest

from fish_core.path import MAX_ROW_BYTES, PATH, PathError, path_from
from fish_core.tank import TANK_SIZE_M
from fish_core.validation import Refusal
from fish_gmpc.path_publisher import RULES

MARGIN = RULES['tank_margin'].default
SMALL = 10                   # max_path_poses in these cases
LIMIT = MAX_ROW_BYTES * (SMALL + 1) + 4096       # the file size a path of SMALL rows may have


def rows(*points):
    return 'x,y\n' + ''.join(f'{x!r},{y!r}\n' for x, y in points)


def straight(n, length, y=0.3):
    """n waypoints on a line of `length` m from x = 0.1."""
    return [(0.1 + length * i / (n - 1), y) for i in range(n)]


def padded(text, size):
    """`text` with a comment line that brings the file to exactly `size` bytes."""
    pad = size - len(text.encode()) - 2
    return text + '#' + 'p' * pad + '\n'


# (id, file content (str or bytes), rules changed from the defaults, spacing, expected: an int (poses) or
#  (exception, fragment of its message))
CASES = [
    ('metres', rows((0.05, 0.40), (0.35, 0.40), (0.50, 0.10)), {}, 0.001, 636),
    ('millimetres', rows((50.0, 400.0), (350.0, 400.0), (500.0, 100.0)), {}, 0.001, (Refusal, 'millimetres')),
    ('outside, not mm', rows((0.1, 0.1), (0.9, 0.1)), {}, 0.001, (Refusal, 'waypoint 2')),
    ('x at the far wall + margin', rows((0.1, 0.3), (TANK_SIZE_M + MARGIN, 0.3)), {}, 0.005, 111),
    ('x just beyond it', rows((0.1, 0.3), (TANK_SIZE_M + MARGIN + 1e-3, 0.3)), {}, 0.005, (Refusal, 'outside')),
    ('y at the near wall - margin', rows((0.3, -MARGIN), (0.3, 0.3)), {}, 0.005, 71),
    ('y just beyond it', rows((0.3, -MARGIN - 1e-3), (0.3, 0.3)), {}, 0.005, (Refusal, 'outside')),
    ('max_path_poses rows', rows(*straight(SMALL, 0.005)), {'max_path_poses': SMALL}, 0.001, 6),
    ('one row more', rows(*straight(SMALL + 1, 0.005)), {'max_path_poses': SMALL}, 0.001,
     (PathError, 'more than max_path_poses 10')),
    ('densified to max_path_poses', rows((0.1, 0.3), (0.109, 0.3)), {'max_path_poses': SMALL}, 0.001, SMALL),
    ('densified to one more', rows((0.1, 0.3), (0.110, 0.3)), {'max_path_poses': SMALL}, 0.001,
     (Refusal, 'raise spacing or max_path_poses')),
    ('file at the size limit', padded(rows((0.1, 0.3), (0.105, 0.3)), LIMIT), {'max_path_poses': SMALL}, 0.001, 6),
    ('one byte over', padded(rows((0.1, 0.3), (0.105, 0.3)), LIMIT + 1), {'max_path_poses': SMALL}, 0.001,
     (PathError, 'larger than')),
    ('spacing within max_path_spacing', rows((0.1, 0.3), (0.5, 0.3)), {'max_path_spacing': 0.0101}, 0.01, 41),
    ('spacing above it', rows((0.1, 0.3), (0.5, 0.3)), {'max_path_spacing': 0.0099}, 0.01,
     (Refusal, 'max_path_spacing')),
    ('binary (NUL)', bytes(range(256)) * 4, {}, 0.001, (PathError, 'a binary file')),
    ('not UTF-8', b'x,y\n0.1,0.1\n0.2,0.2\xe9\n', {}, 0.001, (PathError, 'not a text CSV')),
    ('UTF-8 with BOM', '\ufeffx,y\n0.1,0.1\n0.2,0.1\n'.encode(), {}, 0.001, 101),
    ('empty', '', {}, 0.001, (PathError, 'empty')),
    ('blank lines only', '\n \n\n', {}, 0.001, (PathError, 'empty')),
    ('header only', 'x,y\n', {}, 0.001, (PathError, 'at least two x,y rows, it has 0')),
    ('one row', rows((0.1, 0.1)), {}, 0.001, (PathError, 'it has 1')),
    ('three columns', 'x,y\n0.1,0.1,0\n0.2,0.2,0\n', {}, 0.001, (PathError, 'row 2')),
    ('one column', 'x,y\n0.1\n0.2\n', {}, 0.001, (PathError, 'row 2')),
    ('trailing comma', 'x,y\n0.1,0.1,\n0.2,0.1,\n', {}, 0.001, 101),
    ('a word in a row', 'x,y\n0.1,0.1\nnot,a number\n', {}, 0.001, (PathError, 'row 3')),
    ('a header with units', 'x [m],y [m]\n0.1,0.1\n0.2,0.1\n', {}, 0.001, 101),
    ('a typo in the first row, no header', 'O.1,0.1\n0.2,0.1\n0.3,0.1\n', {}, 0.001,
     (PathError, "row 1 is not \"x,y\" in metres: ['O.1', '0.1'] (a header row has no digits)")),
    ('nan', 'x,y\n0.1,0.1\nnan,0.2\n', {}, 0.001, (PathError, 'row 3 is not finite')),
    ('inf', 'x,y\n0.1,0.1\n0.2,inf\n', {}, 0.001, (PathError, 'not finite')),
    ('all on one spot', rows((0.1, 0.1), (0.1, 0.1)), {}, 0.001, (Refusal, 'one spot')),
]


@pytest.mark.parametrize('content, rules, spacing, expected', [c[1:] for c in CASES], ids=[c[0] for c in CASES])
def test_path_file_rules(tmp_path, content, rules, spacing, expected):
    f = tmp_path / 'path.csv'
    f.write_bytes(content if isinstance(content, bytes) else content.encode())
    values = PATH.check({'path_file': str(f), 'spacing': spacing})
    checked = RULES.check(rules)
    if isinstance(expected, int):
        assert len(path_from(values, checked)) == expected
    else:
        kind, fragment = expected
        with pytest.raises(kind) as e:
            path_from(values, checked)
        assert fragment in str(e.value)


@pytest.mark.parametrize('name, expected', [('missing.csv', 'cannot read it'), ('', 'a directory')])
def test_a_path_file_that_is_not_a_file(tmp_path, name, expected):
    with pytest.raises(PathError, match=expected):
        path_from(PATH.check({'path_file': str(tmp_path / name) if name else str(tmp_path)}), RULES.check({}))


def test_a_fifo_is_refused_before_anything_opens_it(tmp_path):
    fifo = tmp_path / 'path.csv'
    os.mkfifo(fifo)                     # open() of a FIFO with no writer would block for ever
    with pytest.raises(PathError, match='not a regular file'):
        path_from(PATH.check({'path_file': str(fifo)}), RULES.check({}))


def test_the_bezier_turn_is_checked_too():
    assert len(path_from(PATH.check({}), RULES.check({}))) == 629
    with pytest.raises(Refusal, match='max_path_poses'):
        path_from(PATH.check({'spacing': 1e-4}), RULES.check({}))     # 6284 poses > 5000
