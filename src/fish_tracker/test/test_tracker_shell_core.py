"""What tracker_node hands to the core: the Tracker from its parameters, the frame thread (FrameReader), and
the texts it logs (track events, the source's end, the start line, an incompatible image QoS)."""

import threading

import numpy as np
import pytest

from fish_emulation.synthetic import SceneConfig
from fish_tracker import calibration as calib
from fish_tracker.sources import Frame, FrameReader, SourceError
from fish_tracker.track_status import TrackStatus, event_text, incompatible_qos_text, startup_text
from fish_tracker.tracking import LOST, TRACKER, TRACKING, TrackResult, tracker_from

CORNERS = np.array([[0.0, 0.0], [0.6, 0.0], [0.6, 0.6], [0.0, 0.6]])
PLANE = 0.105


def corner_calibration():
    cam = SceneConfig().camera()
    corners = np.column_stack([CORNERS, np.full(4, PLANE)])
    return calib.from_points(cam.project(corners), corners, PLANE, (640, 480))


@pytest.fixture
def calibration_file(tmp_path):
    path = tmp_path / 'calibration.yaml'
    corner_calibration().save(path)
    return path


def test_the_tracker_comes_from_the_parameters_and_their_calibration_file(calibration_file, tmp_path):
    tracker = tracker_from(TRACKER.check({'calibration_file': str(calibration_file), 'marker_size': 0.03}))
    assert tracker.config.marker_size_m == 0.03
    assert (tracker.calibration.image_width, tracker.calibration.image_height) == (640, 480)
    with pytest.raises(ValueError, match='calibration_file is required'):
        tracker_from(TRACKER.check({}))
    with pytest.raises(calib.CalibrationError, match='run calibrate_camera'):
        tracker_from(TRACKER.check({'calibration_file': str(tmp_path / 'none.yaml')}))


class FakeSource:
    """n frames of a 10 fps file; fail_at: raise SourceError instead of frame fail_at."""

    live = False

    def __init__(self, n, fail_at=None, warning=''):
        self.n, self.fail_at, self.warning, self.index, self.closed = n, fail_at, warning, 0, False

    def read(self):
        if self.index == self.fail_at:
            raise SourceError(f'gone after {self.index}')
        if self.index >= self.n:
            return None
        self.index += 1
        return Frame(np.zeros((2, 2)), self.index - 1, (self.index - 1) / 10.0)

    def close(self):
        self.closed = True


class Ends:
    def __init__(self):
        self.frames, self.ends, self.done = [], [], threading.Event()

    def on_frame(self, image, stamp_ns):
        self.frames.append(stamp_ns)

    def on_end(self, error, warning, stopped):
        self.ends.append((error, warning, stopped))
        self.done.set()


def test_the_frame_thread_waits_until_ready_reads_to_the_end_and_says_how_it_ended():
    ready, seen = threading.Event(), Ends()
    reader = FrameReader(FakeSource(3, warning='1 unreadable image(s) skipped'), lambda: 7, seen.on_frame,
                         seen.on_end, playback_rate=0.0, stamp_origin=1.0, ready=ready.is_set, poll_s=0.01).start()
    assert not seen.done.wait(0.2) and seen.frames == []             # not ready: nothing read
    ready.set()
    assert seen.done.wait(30)
    assert seen.frames == [1_000_000_000, 1_100_000_000, 1_200_000_000]
    assert seen.ends == [(None, '1 unreadable image(s) skipped', False)]
    reader.close()
    assert reader.source.closed and not reader.thread.is_alive()


def test_a_failing_source_ends_with_its_error_and_close_stops_a_waiting_reader():
    seen = Ends()
    FrameReader(FakeSource(5, fail_at=2), lambda: 0, seen.on_frame, seen.on_end, playback_rate=0.0).start()
    assert seen.done.wait(30)
    (error, warning, stopped), = seen.ends
    assert isinstance(error, SourceError) and str(error) == 'gone after 2' and not stopped and len(seen.frames) == 2
    waiting = Ends()
    reader = FrameReader(FakeSource(5), lambda: 0, waiting.on_frame, waiting.on_end, ready=lambda: False,
                         poll_s=0.01).start()
    reader.close()
    assert waiting.ends == [(None, '', True)] and waiting.frames == [] and reader.source.closed
    never_started = FrameReader(FakeSource(1), lambda: 0, waiting.on_frame, waiting.on_end)
    never_started.close()                                            # a node closed before it started reading
    assert never_started.source.closed


def test_the_end_of_a_source_is_logged_with_its_counts_unless_the_node_stopped_it():
    status = TrackStatus('video x.avi')
    status.record(TrackResult(10, TRACKING, publish=True, search='frame', event='acquired'), 1.0, 0.0)
    status.record(TrackResult(20, LOST, event='lost'), 1.0, 0.1)
    assert status.source_ended() == ('', 'end of video x.avi: 2 frames, 1 published, 1 times lost')
    assert not status.summary()[1].endswith('end of stream')      # the node says finished once it has logged
    assert status.source_ended('video ended after 2 of 9 frames', stopped=True) == \
        ('video ended after 2 of 9 frames', '')
    status.finished = True
    assert status.summary()[:2] == ('ERROR', 'video ended after 2 of 9 frames')   # the warning is the problem


def test_track_events_start_line_and_qos_texts():
    seen = TrackResult(1_500_000_000, TRACKING, publish=True, pose=np.array([0.1234, 0.4567, 0.0]), event='acquired')
    assert event_text(seen) == 'acquired at stamp 1.500 s: 0.123, 0.457 m'
    assert event_text(TrackResult(2_000_000_000, LOST, event='lost')) == 'lost at stamp 2.000 s'
    assert event_text(TrackResult(2_100_000_000, LOST)) == ''
    assert event_text(TrackResult(2_200_000_000, TRACKING, publish=True, pose=np.zeros(3))) == ''
    values = TRACKER.check({'calibration_file': 'cal.yaml', 'marker_id': 3, 'marker_size': 0.02})
    text = startup_text(values, corner_calibration(), 'video run.avi (30 fps)')
    assert text == ('tracking marker 3 (DICT_4X4_50, 20 mm) from video run.avi (30 fps); calibration cal.yaml '
                    '(points, plane 0.105 m)')
    assert 'topic /image_raw (reliable)' in incompatible_qos_text('topic /image_raw (reliable)')
