"""What tracker_node reports: counts of frames and problems, the track status, the /diagnostics summary.

No ROS here (tracker_node turns a summary into a DiagnosticArray). Thread-safe: frames are counted
from the frame thread or the executor, the summary is built on a timer.

    status = TrackStatus('video run.avi')
    changed = status.record(result, processing_ms, time.monotonic())    # a TrackResult of Tracker.process
    level, message, values = status.summary()                          # level 'OK' | 'WARN' | 'ERROR'
"""

import collections
import statistics
import threading

from fish_core.schema import Param, Schema

from .tracking import COASTING, LOST, TRACKING

STATUS = Schema('tracker status', [
    Param('diagnostics_period', 1.0, 'period of /diagnostics; also sent on every change of track status',
          unit='s', lo=0.1, hi=60.0, read_only=True),
])

EVENTS = ('acquired', 'reacquired', 'restarted', 'lost')      # the TrackResult events that are logged

# /diagnostics value -> counter
_COUNTED = (('frames', 'frames'), ('published', 'published'), ('found_in_window', 'found_in_window'),
            ('found_in_frame', 'found_in_frame'), ('lost', 'lost'), ('reacquired', 'reacquired'),
            ('rejected', 'rejected'), ('dropped_out_of_order', 'out_of_order'), ('dropped_bad_image', 'bad_image'),
            ('dropped_wrong_size', 'wrong_size'), ('images_lost_in_transport', 'images_lost'))


class TrackStatus:
    def __init__(self, source_name):
        self.source_name = source_name
        self.lock = threading.Lock()
        self.counts = collections.Counter()
        self.proc_ms = collections.deque(maxlen=100)
        self.arrivals = collections.deque(maxlen=60)
        self.status = LOST
        self.last_seen_ns = None
        self.last_stamp_ns = None
        self.problem = ''            # an ERROR for /diagnostics (source failure, wrong image size)
        self.finished = False

    def count(self, key, n=1):
        """Count n of `key`; returns the count before."""
        with self.lock:
            before = self.counts[key]
            self.counts[key] += n
        return before

    def report_problem(self, key, message):
        """Count a problem and make it the ERROR of the summary; True the first time `key` happens."""
        with self.lock:
            first = not self.counts[key]
            self.counts[key] += 1
            self.problem = message
        return first

    def note(self, message):
        """A problem that does not replace an earlier one (e.g. a source's warning at its end)."""
        with self.lock:
            self.problem = self.problem or message

    def record(self, r, processing_ms, arrival_s):
        """Count one tracked frame (TrackResult r); True when the track status changed."""
        with self.lock:
            self.proc_ms.append(processing_ms)
            self.arrivals.append(arrival_s)
            c = self.counts
            c['frames'] += 1
            c['published'] += r.publish
            if r.publish:
                c['found_in_' + r.search] += 1
                self.last_seen_ns = r.stamp_ns
            if r.rejected:
                c['rejected'] += 1
            if r.event:
                c[r.event] += 1
            self.last_stamp_ns = r.stamp_ns
            changed = r.status != self.status
            self.status = r.status
        return changed

    def summary(self):
        """(level, message, values) of the tracker's /diagnostics status."""
        with self.lock:
            c = dict(self.counts)
            status, problem, last_seen, last_stamp = self.status, self.problem, self.last_seen_ns, self.last_stamp_ns
            ms = statistics.median(self.proc_ms) if self.proc_ms else float('nan')
            arr = list(self.arrivals)
        rate = (len(arr) - 1) / (arr[-1] - arr[0]) if len(arr) > 1 and arr[-1] > arr[0] else 0.0
        if problem:
            level, message = 'ERROR', problem
        elif status == TRACKING:
            level, message = 'OK', 'tracking'
        elif status == COASTING:
            level, message = 'OK', 'tracking (marker not seen in the last frame)'
        elif last_seen is None:
            level, message = 'WARN', 'searching: robot not detected yet, no odometry published'
        else:
            gone = (last_stamp - last_seen) * 1e-9 if last_stamp is not None else float('nan')
            level, message = 'WARN', f'lost: robot not seen for {gone:.2f} s, no odometry published'
        if self.finished and not problem:
            message += '; end of stream'
        values = {'status': status, 'source': self.source_name,
                  **{name: c.get(key, 0) for name, key in _COUNTED},
                  'input_rate_hz': f'{rate:.1f}', 'processing_ms_median': f'{ms:.2f}',
                  'last_stamp_ns': last_stamp if last_stamp is not None else '', 'end_of_stream': self.finished}
        return level, message, values

    def source_ended(self, warning='', stopped=False):
        """The frame source ended (stopped: the node closed it); returns what to log, (warning, info): the
        source's warning (also the summary's problem unless there is one) and, unless stopped, the end's
        counts. The caller sets `finished` once it has logged them."""
        if warning:
            self.note(warning)
        c = self.counts
        end = '' if stopped else (f'end of {self.source_name}: {c["frames"]} frames, {c["published"]} published, '
                                  f'{c["lost"]} times lost')
        return warning, end


def event_text(r):
    """The log line of TrackResult r when its event is one of EVENTS, else ''."""
    if r.event not in EVENTS:
        return ''
    where = f': {r.pose[0]:.3f}, {r.pose[1]:.3f} m' if r.publish else ''
    return f'{r.event} at stamp {r.stamp_ns * 1e-9:.3f} s{where}'


def startup_text(values, calibration, source_name):
    """tracker_node's start-up log line for checked parameter values, the calibration and the source."""
    return (f'tracking marker {values["marker_id"]} ({values["dictionary"]}, {values["marker_size"] * 1000:g} mm) '
            f'from {source_name}; calibration {values["calibration_file"]} ({calibration.method}, plane '
            f'{calibration.plane_height_m:g} m)')


def incompatible_qos_text(source_name):
    """The ERROR of an image_raw publisher whose QoS this subscription cannot match."""
    return (f'an image_raw publisher has QoS incompatible with this subscription ({source_name}): its images do '
            'not arrive; for a best-effort publisher set image_reliability to best_effort')
