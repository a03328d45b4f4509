#!/usr/bin/env python3
"""Tracker benchmark on the synthetic overhead camera (issue 5): accuracy, frame rate, re-acquisition.

    .venv/bin/python bench/tracker.py --json bench/results/tracker.json
    .venv/bin/python bench/tracker.py --quick      # seed 1 alone (the full run's first half): the same rows and timings

What it does (bench/README.md, "## tracker"):

1. Lens: renders 15 views of a 9 x 6 checkerboard held under the camera and calibrates the
   intrinsics from them (cv2.findChessboardCornersSB, cv2.calibrateCamera with k3 fixed, as ROS
   camera_calibration does by default). The tracker never sees the renderer's true lens.
2. Per seed: renders the empty tank, calibrates pixel -> tank from the four corner markers with
   those intrinsics and a marker-plane height measured 1 mm wrong (a ruler's accuracy); then
   drives the reference plant with random on-times for --seconds, renders every frame at 30 Hz
   (perspective, distortion, motion and lens blur, noise, lighting changes, hand and shadow
   occlusions) and tracks it (fish_tracker.tracking.Tracker, the core of tracker_node).
3. Accuracy against the plant's true pose at each frame's capture time, over every published
   frame: position, heading, body velocity, yaw rate. Re-acquisition: for every time a hand hid
   the marker completely, the frames from the first frame it is fully visible again to the first
   published pose (0 = that very frame). Also: the same frames through MJPEG (q 90, a USB
   camera's compression), and with ideal knowledge (true lens and plane height).
4. Frame rate on one core (process pinned to one CPU, cv2.setNumThreads(1)): tracker time per
   frame on a stored 300-frame stretch that includes a hand occlusion, median of 5 passes.
5. Renderer time on the same core (JSON `render`): SyntheticCamera.render per frame over every
   frame of the runs (every effect, hands and shadows included), and over 300 frames with
   camera_emulator's effects (no random occlusions): median, p95, max (ms), frames per second.
"""

import math
import os
import statistics
import sys
import time

os.environ.setdefault('OMP_NUM_THREADS', '1')       # one core: set before NumPy and OpenCV load
os.environ.setdefault('OPENBLAS_NUM_THREADS', '1')
os.environ.setdefault('MKL_NUM_THREADS', '1')

import _bench
import cv2
import numpy as np
from tqdm import tqdm

from fish_emulation.lens import calibrate_lens
from fish_emulation.synthetic import EffectsConfig, SceneConfig, SyntheticCamera, plant_samples
from fish_tracker import calibration
from fish_tracker.tracking import Tracker, TrackerConfig, angle_error

TARGETS = {'position_rmse_mm': 1.0, 'heading_rmse_deg': 1.0, 'fps': 60.0, 'reacquire_frames': 3}
FPS = 30.0
PLANE_HEIGHT_ERROR_M = 0.001
JPEG_QUALITY = 90
VISIBLE = 0.02          # hand opacity below this everywhere on the marker: fully visible
HIDDEN = 0.98           # mean hand opacity above this over the marker: fully hidden


class Run:
    """One tracker over one stream of frames, with its errors against the truth."""

    def __init__(self, name, cal):
        self.name = name
        self.tracker = Tracker(cal, TrackerConfig())
        self.rows = []          # per frame: published, errors..., visible/hidden flags
        self.times = []

    def step(self, image, stamp_ns, pose, twist, info):
        t0 = time.perf_counter()
        r = self.tracker.process(image, stamp_ns)
        self.times.append(time.perf_counter() - t0)
        row = {'publish': r.publish, 'visible': info.hand_cover_max < VISIBLE, 'hidden': info.hand_cover > HIDDEN,
               'event': r.event, 'search': r.search}
        if r.publish:
            row['pos'] = float(np.hypot(*(r.pose[:2] - pose[:2])))
            row['yaw'] = float(angle_error(r.pose[2], pose[2]))
            row['vel'] = float(np.hypot(*(r.twist[:2] - twist[:2])))
            row['rate'] = float(r.twist[2] - twist[2])
            row['meas_pos'] = float(np.hypot(*(r.measurement[:2] - pose[:2])))
            row['meas_yaw'] = float(angle_error(r.measurement[2], pose[2]))
            row['pos_std'] = float(np.hypot(*r.pose_std[:2]))
        self.rows.append(row)


def rms(values):
    return float(math.sqrt(statistics.fmean(v * v for v in values))) if values else float('nan')


def summarise(rows):
    pub = [r for r in rows if r['publish']]
    # velocity excluding the first 10 frames of each track (velocity unknown when a track starts)
    since, settled = 10 ** 9, []
    for r in rows:
        since = 0 if r['event'] in ('acquired', 'reacquired', 'restarted') else since + 1
        if r['publish'] and since >= 10:
            settled.append(r['vel'])
    reacq, k = [], 0
    while k < len(rows):
        if rows[k]['hidden']:
            j = k
            while j < len(rows) and not rows[j]['visible']:
                j += 1
            m = next((m for m in range(j, len(rows)) if rows[m]['publish']), None)
            if j < len(rows):
                reacq.append(m - j if m is not None else None)
            k = j
        k += 1
    visible = [r for r in rows if r['visible']]
    return {
        'frames': len(rows), 'published': len(pub),
        'visible_frames': len(visible), 'visible_published': sum(r['publish'] for r in visible),
        'hidden_frames': sum(r['hidden'] for r in rows),
        'published_while_hidden': sum(r['publish'] and r['hidden'] for r in rows),
        'position_rmse_mm': rms([r['pos'] for r in pub]) * 1000,
        'position_max_mm': max((r['pos'] for r in pub), default=float('nan')) * 1000,
        'heading_rmse_deg': math.degrees(rms([r['yaw'] for r in pub])),
        'heading_max_deg': math.degrees(max((abs(r['yaw']) for r in pub), default=float('nan'))),
        'velocity_rmse_mm_s': rms([r['vel'] for r in pub]) * 1000,
        'velocity_rmse_settled_mm_s': rms(settled) * 1000,
        'yaw_rate_rmse_deg_s': math.degrees(rms([r['rate'] for r in pub])),
        'measurement_position_rmse_mm': rms([r['meas_pos'] for r in pub]) * 1000,
        'measurement_heading_rmse_deg': math.degrees(rms([r['meas_yaw'] for r in pub])),
        'reported_position_std_mm_median': statistics.median(r['pos_std'] for r in pub) * 1000 if pub else None,
        'occlusions': len(reacq), 'reacquire_frames_each': reacq,
        'reacquire_frames_max': max((v for v in reacq if v is not None), default=None),
        'never_reacquired': sum(v is None for v in reacq),
    }


def time_tracker(cal, frames, stamps, passes=5):
    """Frames per second of Tracker.process on stored frames: median over passes (one core)."""
    rates, per_frame = [], []
    for _ in range(passes):
        tr = Tracker(cal, TrackerConfig())
        ts = []
        for img, st in zip(frames, stamps):
            t0 = time.perf_counter()
            tr.process(img, st)
            ts.append(time.perf_counter() - t0)
        rates.append(len(ts) / sum(ts))
        per_frame += ts
    return {'fps_median_of_passes': statistics.median(rates), 'passes': passes, 'frames_per_pass': len(frames),
            'frame_ms_median': statistics.median(per_frame) * 1e3,
            'frame_ms_p99': float(np.percentile(per_frame, 99)) * 1e3, 'frame_ms_max': max(per_frame) * 1e3}


def render_stats(seconds):
    """Per-frame render times (s) -> median, p95, max in ms and frames per second (frames / total time)."""
    return {'frames': len(seconds), 'render_ms_median': statistics.median(seconds) * 1e3,
            'render_ms_p95': float(np.percentile(seconds, 95)) * 1e3, 'render_ms_max': max(seconds) * 1e3,
            'fps': len(seconds) / sum(seconds)}


def time_renderer(effects, seed, frames=300):
    """SyntheticCamera.render time per frame along the plant's trajectory at 30 Hz (one core)."""
    cam = SyntheticCamera(SceneConfig(), effects, seed=seed)
    samples = [s for _, s in zip(range(frames), plant_samples(FPS, seed))]
    cam.render(*samples[0])
    times = []
    for t, pose, twist in samples:
        t0 = time.perf_counter()
        cam.render(t, pose, twist)
        times.append(time.perf_counter() - t0)
    return render_stats(times)


def parser():
    p = _bench.parser(__doc__, 'seed 1 alone, the first of the full run\'s two 60 s runs (the same rows: '
                               'synthetic, MJPEG, ideal knowledge; the same timings)')
    p.add_argument('--seconds', type=float, default=60.0, help='length of each synthetic run (s)')
    p.add_argument('--seeds', default=None, help='comma-separated seeds of the runs (1,2; --quick 1)')
    return p


def main(argv=None):
    a = parser().parse_args(argv)
    session = _bench.Session('tracker', a, argv)
    seeds = [int(s) for s in (a.seeds or ('1' if a.quick else '1,2')).split(',')]
    cv2.setNumThreads(1)
    cpu = min(os.sched_getaffinity(0))
    os.sched_setaffinity(0, {cpu})
    print('calibrating the lens from rendered checkerboard views ...', file=sys.stderr)
    lens, lens_info = calibrate_lens(seeds[0])
    runs = {'synthetic': [], 'mjpeg_q90': [], 'ideal_knowledge': []}
    timing_frames, timing_stamps, timing_cal, cal_info, render_times = None, None, None, [], []
    n = int(math.floor(a.seconds * FPS + 1e-9)) + 1
    for seed in seeds:
        cam = SyntheticCamera(SceneConfig(), EffectsConfig(), seed=seed)
        empty, _ = cam.render(0.0, None)
        true_h = cam.scene.robot_top_m
        cal = calibration.from_aruco(empty, true_h + PLANE_HEIGHT_ERROR_M, lens)
        ideal = calibration.from_aruco(empty, true_h, cam.intrinsics)
        cal_info.append({'seed': seed, 'reprojection_rms_px': cal.reprojection_rms_px,
                         'markers_found': cal.notes.get('markers_found'),
                         'plane_error_rmse_mm': _plane_error(cam, cal) * 1000,
                         'ideal_plane_error_rmse_mm': _plane_error(cam, ideal) * 1000})
        hand = [e for e in cam.events_between(0.0, a.seconds) if e.kind == 'hand']
        first = max(0, int(hand[0].t0 * FPS) - 150) if hand else 0
        window = (first, first + 300)
        main_run, jpeg_run, ideal_run = Run('synthetic', cal), Run('mjpeg_q90', cal), Run('ideal', ideal)
        stored = []
        samples = plant_samples(FPS, seed)
        for k in tqdm(range(n), desc=f'seed {seed}', unit='frame', file=sys.stderr, mininterval=2.0):
            t, pose, twist = next(samples)
            t0 = time.perf_counter()
            image, info = cam.render(t, pose, twist)
            render_times.append(time.perf_counter() - t0)
            stamp = int(round(t * 1e9))
            main_run.step(image, stamp, pose, twist, info)
            ideal_run.step(image, stamp, pose, twist, info)
            ok, jpg = cv2.imencode('.jpg', image, [cv2.IMWRITE_JPEG_QUALITY, JPEG_QUALITY])
            jpeg_run.step(cv2.imdecode(jpg, cv2.IMREAD_COLOR), stamp, pose, twist, info)
            if timing_frames is None and window[0] <= k < window[1]:
                stored.append((image, stamp))
        if timing_frames is None:
            timing_frames, timing_stamps, timing_cal = [f for f, _ in stored], [s for _, s in stored], cal
        runs['synthetic'].append(main_run)
        runs['mjpeg_q90'].append(jpeg_run)
        runs['ideal_knowledge'].append(ideal_run)
    print('timing on one core ...', file=sys.stderr)
    timing = time_tracker(timing_cal, timing_frames, timing_stamps)
    inline = [t for r in runs['synthetic'] for t in r.times]
    timing['inline_frame_ms_median_all_frames'] = statistics.median(inline) * 1e3
    timing['inline_fps_all_frames'] = len(inline) / sum(inline)
    empty_frames = timing_frames[:100]
    det = Tracker(timing_cal, TrackerConfig()).detector
    full = []
    for img in empty_frames:
        t0 = time.perf_counter()
        det.detect(img, expected_side_px=14.0)
        full.append(time.perf_counter() - t0)
    timing['whole_frame_search_ms_median'] = statistics.median(full) * 1e3
    render = {'all_effects': render_stats(render_times),
              'no_occlusions': time_renderer(EffectsConfig(occlusion_rate_hz=0.0), seeds[0]),
              'definition': 'SyntheticCamera.render (640 x 480, BGR uint8 and FrameInfo) per frame on one pinned '
                            'core, cv2.setNumThreads(1): all_effects over every frame of the runs (hands and '
                            'shadows included), no_occlusions over 300 frames with camera_emulator\'s effects'}

    summary = {name: summarise([row for r in rs for row in r.rows]) for name, rs in runs.items()}
    per_seed = {name: [dict(seed=s, **summarise(r.rows)) for s, r in zip(seeds, rs)] for name, rs in runs.items()}
    main_s = summary['synthetic']
    result = {
        'position_rmse_mm': main_s['position_rmse_mm'],
        'heading_rmse_deg': main_s['heading_rmse_deg'],
        'velocity_rmse_mm_s': main_s['velocity_rmse_mm_s'],
        'fps': timing['fps_median_of_passes'],
        'reacquire_frames': main_s['reacquire_frames_max'],
        'targets': TARGETS,
        'meets_targets': {
            'position_rmse_mm': main_s['position_rmse_mm'] <= TARGETS['position_rmse_mm'],
            'heading_rmse_deg': main_s['heading_rmse_deg'] <= TARGETS['heading_rmse_deg'],
            'fps': timing['fps_median_of_passes'] >= TARGETS['fps'],
            'reacquire_frames': (main_s['reacquire_frames_max'] is not None and main_s['never_reacquired'] == 0
                                 and main_s['reacquire_frames_max'] <= TARGETS['reacquire_frames'])},
        'definitions': {
            'position_rmse_mm': 'RMS over every published frame of |filtered position - true position|',
            'heading_rmse_deg': 'RMS of the wrapped heading error over every published frame',
            'velocity_rmse_mm_s': 'RMS of |filtered body velocity (v_x, v_y) - true|, every published frame, '
                                  'including the first frames of each (re)started track',
            'fps': 'frames / tracker time (Tracker.process) on one pinned core, 640x480, a 300-frame stretch with a '
                   'hand occlusion, median of 5 passes',
            'reacquire_frames': 'worst case over all full hand occlusions: frames from the first frame the marker '
                                'is fully visible again to the first published pose (0 = that frame)'},
        'summary': summary,
        'per_seed': per_seed,
        'timing': timing,
        'render': render,
        'lens_calibration': lens_info,
        'tank_calibration': cal_info,
        'setup': {'seeds': seeds, 'seconds_per_seed': a.seconds, 'fps_camera': FPS,
                  'plane_height_error_m': PLANE_HEIGHT_ERROR_M, 'jpeg_quality': JPEG_QUALITY,
                  'image_size': [640, 480], 'marker_size_m': SceneConfig().marker_size_m,
                  'visible_below': VISIBLE, 'hidden_above': HIDDEN},
        'runtime': {'opencv': cv2.__version__, 'numpy': np.__version__, 'pinned_cpu': cpu,
                    'cv2_threads': cv2.getNumThreads()},
    }
    s = main_s
    print(f"position RMSE {s['position_rmse_mm']:.3f} mm (target <= 1), heading RMSE {s['heading_rmse_deg']:.3f} deg "
          f"(<= 1), velocity RMSE {s['velocity_rmse_mm_s']:.2f} mm/s, {timing['fps_median_of_passes']:.0f} fps on one "
          f"core (>= 60), re-acquired within {s['reacquire_frames_max']} frames (<= 3) over {s['occlusions']} "
          f"occlusions; {s['published']}/{s['frames']} frames published; {session.elapsed():.0f} s")
    for name, r in render.items():
        if isinstance(r, dict):
            print(f"render ({name}): {r['render_ms_median']:.2f} ms median, {r['render_ms_p95']:.2f} ms p95 per frame, "
                  f"{r['fps']:.0f} fps on one core", file=sys.stderr)
    session.write(a.json, result)
    return 0


def _plane_error(cam, cal):
    """RMS error (m) of the calibration over a grid on the true marker plane."""
    g = np.stack(np.meshgrid(np.linspace(0.03, 0.57, 12), np.linspace(0.03, 0.57, 12)), -1).reshape(-1, 2)
    px = cam.camera.project(np.column_stack([g, np.full(len(g), cam.scene.robot_top_m)]))
    return float(np.sqrt(np.mean(np.sum((cal.pixels_to_tank(px) - g) ** 2, axis=1))))


if __name__ == '__main__':
    raise SystemExit(main())
