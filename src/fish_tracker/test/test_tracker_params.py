"""tracker_node's parameters (SOURCE, TRACKER, STATUS) and its ROS-free pieces: the configs derived from
them, the stamping and pacing of file frames, the /diagnostics summary."""

import threading

import numpy as np
import pytest

from fish_tracker.pose_filter import FILTER, FilterConfig
from fish_tracker.sources import SOURCE, Frame, stamped_frames
from fish_tracker.track_status import TrackStatus
from fish_tracker.tracking import COASTING, TRACKER, TRACKING, TrackResult, tracker_config


def test_defaults_are_the_schemas_and_values_reach_the_config():
    assert FilterConfig().position_std_m == FILTER['position_noise'].default
    c = tracker_config(TRACKER.check({'marker_size': 0.03, 'position_noise': 1e-4, 'template_blur': 1.5,
                                      'marker_id': 7, 'lost_timeout': 0.5}))
    assert (c.marker_size_m, c.filter.position_std_m, c.detector.blur_px, c.detector.marker_id, c.lost_after_s) == \
        (0.03, 1e-4, 1.5, 7, 0.5)
    with pytest.raises(ValueError, match='image_reliability must be one of reliable, best_effort'):
        SOURCE.check({'image_reliability': 'sometimes'})


class FakeSource:
    def __init__(self, n, live=False, fps=10.0):
        self.live, self.frames = live, [Frame(np.zeros((2, 2)), k, k / fps, 1000 + k) for k in range(n)]

    def read(self):
        return self.frames.pop(0) if self.frames else None


def test_file_frames_are_stamped_from_the_origin_and_camera_frames_from_their_grab_time():
    stop = threading.Event()
    files = [s for _, s in stamped_frames(FakeSource(3), stop, lambda: 5, playback_rate=0.0, stamp_origin=2.0)]
    assert files == [2_000_000_000, 2_100_000_000, 2_200_000_000]
    from_clock = [s for _, s in stamped_frames(FakeSource(2), stop, lambda: 5, playback_rate=0.0)]
    assert from_clock == [5, 5 + 100_000_000]
    camera = [s for _, s in stamped_frames(FakeSource(2, live=True), stop, lambda: 0, latency_s=1e-7)]
    assert camera == [1000 - 100, 1001 - 100]
    stop.set()
    assert list(stamped_frames(FakeSource(2), stop, lambda: 0)) == []


def test_the_summary_follows_the_track_and_a_problem_wins():
    status = TrackStatus('video x.avi')
    level, message, values = status.summary()
    assert level == 'WARN' and message.startswith('searching') and values['frames'] == 0
    seen = TrackResult(10, TRACKING, publish=True, search='window', event='acquired')
    assert status.record(seen, 2.0, 0.0) is True
    assert status.record(TrackResult(20, COASTING), 3.0, 0.1) is True
    level, message, values = status.summary()
    assert (level, values['frames'], values['published'], values['found_in_window']) == ('OK', 2, 1, 1)
    assert values['input_rate_hz'] == '10.0' and values['processing_ms_median'] == '2.50'
    assert status.report_problem('wrong_size', 'frame is 10x10') is True
    assert status.report_problem('wrong_size', 'frame is 10x10') is False
    level, message, values = status.summary()
    assert (level, message, values['dropped_wrong_size']) == ('ERROR', 'frame is 10x10', 2)
