"""render_camera's live pacing (frame_due), without ROS: the frame for the current capture time, skips counted."""

import math

import pytest

from fish_emulation.camera_run import frame_due
from fish_emulation.render_camera import parse_args

FPS = 30.0


def test_on_time_it_waits_for_the_next_capture_time():
    assert frame_due(0.0, FPS, -1) == (0, 0, 0.0)
    index, skipped, wait = frame_due(0.010, FPS, 0)
    assert (index, skipped) == (1, 0) and math.isclose(wait, 1 / FPS - 0.010)
    assert frame_due(1 / FPS, FPS, 0) == (1, 0, 0.0)          # due exactly now
    assert frame_due(2 / FPS, FPS, 1)[:2] == (2, 0)


def test_late_it_renders_the_newest_due_frame_and_counts_the_others():
    assert frame_due(0.2, FPS, 0) == (6, 5, 0.0)              # frames 1-5 are skipped
    assert frame_due(0.2 - 1e-6, FPS, 0) == (5, 4, 0.0)
    assert frame_due(0.05, FPS, 0) == (1, 0, 0.0)            # one frame late: nothing to skip


@pytest.mark.parametrize('render_s', [0.004, 0.050, 0.120])
def test_a_slow_renderer_keeps_to_the_clock(render_s):
    """A simulated clock and a renderer that takes render_s a frame: every capture time is either
    rendered or counted as skipped, once; frames are rendered in order; a frame is published at most
    one frame period + one render time after its capture time (the stamps never drift behind)."""
    now, last, rendered, skipped_total, worst_lag = 0.0, -1, [], 0, 0.0
    while now < 10.0:
        index, skipped, wait = frame_due(now, FPS, last)
        if wait > 0:
            now += wait
            continue
        now += render_s                                        # render and publish
        worst_lag = max(worst_lag, now - index / FPS)
        rendered.append(index)
        skipped_total += skipped
        last = index
    assert rendered == sorted(set(rendered))
    assert len(rendered) + skipped_total == rendered[-1] + 1
    assert worst_lag <= 1 / FPS + render_s + 1e-9
    if render_s < 1 / FPS:
        assert skipped_total == 0
    else:
        assert skipped_total > 0 and len(rendered) == pytest.approx(10.0 / render_s, rel=0.05)


def test_rate_must_not_be_negative(capsys):
    assert parse_args(['--topic', '--rate', '0']).rate == 0.0
    with pytest.raises(SystemExit):
        parse_args(['--topic', '--rate', '-1'])
