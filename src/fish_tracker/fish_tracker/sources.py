"""Where frames come from: a camera device, a video file or a folder of images (OpenCV).

No ROS here (the sensor_msgs/Image topic is handled in tracker_node through image_conv). Every
source is opened and its first frame read when it is created, so a missing or corrupt file or an
unreadable camera fails at once with a SourceError that says what is wrong.

    source = open_source('camera:0')            # or '0', '/dev/video0', 'run.avi', 'frames/'
    frame = source.read()                       # Frame or None at the end of a file or folder
    for image, stamp_ns in stamped_frames(source, stop, clock_ns, playback_rate=1.0): ...
    reader = FrameReader(source, clock_ns, on_frame, on_end).start()     # the same, on a thread of its own
"""

import contextlib
import glob
import os
import re
import threading
import time
from dataclasses import dataclass

import cv2

from fish_core.schema import Param, Schema

# FFmpeg's own decoder messages ("slice count 0 is invalid", ...) would reach stderr past OpenCV's
# logging; our SourceError and warnings say what happened (set the variable to see them again)
os.environ.setdefault('OPENCV_FFMPEG_LOGLEVEL', '-8')

IMAGE_EXTENSIONS = ('.png', '.jpg', '.jpeg', '.bmp', '.tif', '.tiff', '.pgm', '.ppm')
RELIABILITIES = ('reliable', 'best_effort')     # QoS of an image topic (fish_tracker.image_qos)

SOURCE = Schema('frame source', [
    Param('source', 'topic', "where frames come from: 'topic' (sensor_msgs/Image on image_raw), 'camera:N', 'N' or "
          "'/dev/videoN', a video file, or a folder of images", read_only=True),
    Param('fps', 30.0, 'frame rate of a folder of images; requested from a camera; for a video whose file has none',
          unit='Hz', lo=1.0, hi=240.0, read_only=True),
    Param('playback_rate', 1.0, 'files and folders: recording seconds per wall second; 0 = as fast as frames are '
          'processed', lo=0.0, hi=100.0, read_only=True),
    Param('stamp_origin', -1.0, 'files and folders: a frame is stamped origin + its time in the recording; '
          'negative: origin = the node clock at the first frame', unit='s', lo=-1.0, hi=1.0e10, read_only=True),
    Param('min_subscribers', 0, 'files and folders: start reading once this many subscribers listen on fish/odom',
          lo=0, hi=100, read_only=True),
    Param('exit_at_end', True, 'files and folders: shut the node down (status 0) at the end', read_only=True),
    Param('camera_latency', 0.0, 'cameras: exposure-to-grab delay subtracted from the grab time', unit='s',
          lo=0.0, hi=1.0, read_only=True),
    Param('image_reliability', 'reliable', "source topic: QoS of the image_raw subscription (KEEP_LAST 1: the "
          "newest frame): 'reliable' (no transport drops; the project's camera publishers) or 'best_effort' (for a "
          "driver that publishes best effort; large images may be dropped by the transport, counted on "
          "/diagnostics)", choices=RELIABILITIES, read_only=True),
])


class SourceError(RuntimeError):
    """A source that cannot be opened or read."""


@dataclass
class Frame:
    image: object               # numpy array, BGR or grey
    index: int                  # 0, 1, ... in reading order
    media_time_s: float         # files and folders: time in the recording; cameras: nan
    capture_ns: int = None      # cameras: wall-clock time the frame was grabbed (time.time_ns)


@contextlib.contextmanager
def quiet_opencv():
    """Silence OpenCV's own warnings (we raise our own, clearer errors)."""
    level = cv2.utils.logging.getLogLevel()
    cv2.utils.logging.setLogLevel(cv2.utils.logging.LOG_LEVEL_SILENT)
    try:
        yield
    finally:
        cv2.utils.logging.setLogLevel(level)


def open_source(spec, fps=30.0, width=0, height=0):
    """A source from its description: 'camera:N' or 'N' or '/dev/videoN', a video file, or a folder."""
    spec = str(spec).strip()
    m = re.fullmatch(r'(?:camera:)?(\d+)', spec)
    if m:
        return CameraSource(int(m.group(1)), width, height, fps)
    if spec.startswith('/dev/video'):
        return CameraSource(spec, width, height, fps)
    if spec.startswith('camera:'):
        raise SourceError(f'camera source {spec!r}: expected camera:N with a device index N')
    if os.path.isdir(spec):
        return FolderSource(spec, fps)
    if os.path.isfile(spec):
        return VideoSource(spec, fps)
    raise SourceError(f'source {spec!r}: no such file or folder (and not a camera: use camera:N or /dev/videoN)')


def stamped_frames(source, stop, clock_ns, playback_rate=1.0, stamp_origin=-1.0, latency_s=0.0):
    """(image, capture stamp in ns) for each frame of `source` until its end or until `stop` (an Event) is set.

    A camera's frame is stamped with its grab time minus latency_s. A file's or folder's frame k is stamped
    origin + its time in the recording, origin = stamp_origin (s) or, when negative, clock_ns() at the
    first frame; it is paced on the monotonic clock at playback_rate recording seconds per wall second
    (0: not paced). SourceError from the source passes through.
    """
    latency_ns = int(latency_s * 1e9)
    wall0, origin_ns = None, None
    while not stop.is_set():
        frame = source.read()
        if frame is None:
            return
        if source.live:
            yield frame.image, frame.capture_ns - latency_ns
            continue
        if wall0 is None:
            wall0 = time.monotonic()
            origin_ns = clock_ns() if stamp_origin < 0 else int(round(stamp_origin * 1e9))
        if playback_rate > 0:
            delay = wall0 + frame.media_time_s / playback_rate - time.monotonic()
            if delay > 0 and stop.wait(delay):
                return
        yield frame.image, origin_ns + int(round(frame.media_time_s * 1e9))


class VideoSource:
    kind = 'video'
    live = False

    def __init__(self, path, fps=30.0):
        self.path = path
        if os.path.getsize(path) == 0:
            raise SourceError(f'video {path!r} is empty (0 bytes)')
        with quiet_opencv():
            self.cap = cv2.VideoCapture(path, cv2.CAP_FFMPEG)
            ok = self.cap.isOpened()
            first = self.cap.read()[1] if ok else None
        if first is None:
            self.cap.release()
            raise SourceError(f'video {path!r} cannot be read: not a video OpenCV/FFmpeg can decode, or corrupt')
        rate = self.cap.get(cv2.CAP_PROP_FPS)
        self.fps = rate if rate and rate > 0 and rate < 1000 else float(fps)
        count = self.cap.get(cv2.CAP_PROP_FRAME_COUNT)
        self.frame_count = int(count) if count and count > 0 else None
        self._pending = first
        self.index = 0
        self.description = f'video {path} ({self.fps:g} fps' + (f', {self.frame_count} frames)' if self.frame_count
                                                                 else ')')
        self.warning = ''

    def read(self):
        if self._pending is not None:
            image, self._pending = self._pending, None
        else:
            with quiet_opencv():
                ok, image = self.cap.read()
            if not ok or image is None:
                if self.frame_count is not None and self.index < self.frame_count - 1:
                    self.warning = (f'video {self.path!r} ended after {self.index} of {self.frame_count} frames '
                                    '(truncated or corrupt)')
                return None
        frame = Frame(image, self.index, self.index / self.fps)
        self.index += 1
        return frame

    def close(self):
        self.cap.release()


class FolderSource:
    kind = 'folder'
    live = False

    def __init__(self, path, fps=30.0):
        self.path = path
        self.files = sorted(f for f in glob.glob(os.path.join(path, '*')) if f.lower().endswith(IMAGE_EXTENSIONS))
        if not self.files:
            raise SourceError(f'folder {path!r} has no images ({", ".join(IMAGE_EXTENSIONS)})')
        if not fps > 0:
            raise SourceError(f'folder {path!r}: frame rate must be positive, got {fps}')
        self.fps = float(fps)
        self.position = 0
        self.skipped = []
        with quiet_opencv():
            first = cv2.imread(self.files[0], cv2.IMREAD_UNCHANGED)
        if first is None:
            raise SourceError(f'image {self.files[0]!r} cannot be read (corrupt or not an image)')
        self.description = f'folder {path} ({len(self.files)} images at {self.fps:g} fps)'
        self.warning = ''

    def read(self):
        """Next image; an unreadable one is skipped (listed in `skipped`), its time slot stays empty."""
        while self.position < len(self.files):
            i = self.position
            self.position += 1
            with quiet_opencv():
                image = cv2.imread(self.files[i], cv2.IMREAD_UNCHANGED)
            if image is None:
                self.skipped.append(self.files[i])
                self.warning = f'{len(self.skipped)} unreadable image(s) skipped, last {self.files[i]!r}'
                continue
            if image.ndim == 3 and image.shape[2] == 4:
                image = cv2.cvtColor(image, cv2.COLOR_BGRA2BGR)
            return Frame(image, i, i / self.fps)
        return None

    def close(self):
        pass


class CameraSource:
    kind = 'camera'
    live = True

    def __init__(self, device, width=0, height=0, fps=30.0, first_frame_timeout_s=5.0):
        self.device = device
        name = device if isinstance(device, str) else f'/dev/video{device}'
        with quiet_opencv():
            self.cap = cv2.VideoCapture(device, cv2.CAP_V4L2)
            ok = self.cap.isOpened()
            if ok:
                if width and height:
                    self.cap.set(cv2.CAP_PROP_FRAME_WIDTH, width)
                    self.cap.set(cv2.CAP_PROP_FRAME_HEIGHT, height)
                if fps:
                    self.cap.set(cv2.CAP_PROP_FPS, fps)
        if not ok:
            self.cap.release()
            raise SourceError(f'camera {name} cannot be opened: no such device, no permission, or in use')
        deadline = time.monotonic() + first_frame_timeout_s
        first = None
        while first is None and time.monotonic() < deadline:
            with quiet_opencv():
                ok, first = self.cap.read()
            if not ok:
                first = None
                time.sleep(0.05)
        if first is None:
            self.cap.release()
            raise SourceError(f'camera {name} opened but gave no frame within {first_frame_timeout_s:g} s')
        self._pending = (first, time.time_ns())
        self.index = 0
        h, w = first.shape[:2]
        self.description = f'camera {name} ({w}x{h} at {self.cap.get(cv2.CAP_PROP_FPS):g} fps requested {fps:g})'
        self.warning = ''

    def read(self):
        """Next frame, stamped with the wall-clock time it was grabbed; SourceError if the camera fails."""
        if self._pending is not None:
            (image, stamp), self._pending = self._pending, None
        else:
            with quiet_opencv():
                ok, image = self.cap.read()
            stamp = time.time_ns()
            if not ok or image is None:
                raise SourceError(f'camera {self.device} stopped delivering frames after {self.index}')
        frame = Frame(image, self.index, float('nan'), stamp)
        self.index += 1
        return frame

    def close(self):
        self.cap.release()


class FrameReader:
    """stamped_frames on a thread of its own: waits until ready() (e.g. enough subscribers), then gives each
    frame to on_frame(image, stamp_ns) until the source ends, fails or close() is called; then on_end(error,
    warning, stopped): the SourceError or None, the source's warning, whether close() stopped it."""

    def __init__(self, source, clock_ns, on_frame, on_end, playback_rate=1.0, stamp_origin=-1.0, latency_s=0.0,
                 ready=lambda: True, poll_s=0.05):
        self.source, self.clock_ns, self.on_frame, self.on_end, self.ready = source, clock_ns, on_frame, on_end, ready
        self.pacing, self.poll_s = (playback_rate, stamp_origin, latency_s), poll_s
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self._run, name='frames', daemon=True)

    def start(self):
        self.thread.start()
        return self

    def _run(self):
        error = None
        try:
            while not self.stop.is_set() and not self.ready():
                self.stop.wait(self.poll_s)
            for image, stamp_ns in stamped_frames(self.source, self.stop, self.clock_ns, *self.pacing):
                self.on_frame(image, stamp_ns)
        except SourceError as e:
            error = e
        finally:
            self.on_end(error, self.source.warning, self.stop.is_set())

    def close(self, timeout_s=5.0):
        """Stop reading, wait for the thread (at most timeout_s), close the source."""
        self.stop.set()
        if self.thread.ident is not None:
            self.thread.join(timeout=timeout_s)
        self.source.close()
