"""render_camera: the synthetic overhead camera along a plant trajectory, to files or live on a topic.

    render_camera --out run/ --seconds 20 --seed 0              # run/video.avi + ground truth
    render_camera --out run/ --seconds 5 --format images        # run/frames/000000.png ...
    render_camera --topic --seconds 0 --seed 3                  # live: image_raw + fish/ground_truth

Writes into --out: the frames (video.avi, FFV1 lossless by default, or MJPG like a USB camera;
or frames/*.png), ground_truth.csv (the plant's true pose at each frame's capture time, frame k at
t = k / fps, and what hid the marker), camera_info.yaml (the camera's intrinsics, as
camera_calibration would write them), calibration_frame.png (the empty tank, for
calibrate_camera) and scene.yaml (every setting of the rendering).

With --topic it publishes sensor_msgs/Image (bgr8, frame_id camera, reliable) on image_raw and
the true pose on fish/ground_truth (nav_msgs/Odometry), paced on the wall clock at --rate times
real time (fish_emulation.live_camera): it renders the frame of the newest capture time that has
come, skipping (and counting, with a warning) capture times it had no time for, so a frame's stamp
is the time it shows (the node clock at the start + t) and never falls behind the clock.
--wait-subscribers holds the first frame until the tracker (and --wait-truth-subscribers a
ground-truth recorder) has connected, so none is lost. Ctrl-C (SIGINT) or SIGTERM stops it with
status 0.
"""

import argparse
import dataclasses
import math
import os
import sys

import cv2
import yaml
from tqdm import tqdm

from .synthetic import EffectsConfig, SceneConfig, SyntheticCamera, plant_samples, truth_row, write_truth


def parse_args(argv):
    p = argparse.ArgumentParser(prog='render_camera', description=__doc__.split('\n\n')[0])
    p.add_argument('--out', help='output folder (required unless --topic)')
    p.add_argument('--seconds', type=float, default=20.0, help='length of the run (s); 0 with --topic: forever')
    p.add_argument('--seed', type=int, default=0, help='seed of the trajectory, the noise and the events')
    p.add_argument('--fps', type=float, default=30.0, help='frame rate (Hz)')
    p.add_argument('--format', choices=('video', 'images'), default='video')
    p.add_argument('--codec', choices=('FFV1', 'MJPG'), default='FFV1', help='video codec: FFV1 lossless, MJPG lossy')
    p.add_argument('--start', help='start pose x,y,yaw (m, m, rad); default: seeded random near the centre')
    p.add_argument('--clean', action='store_true', help='an ideal camera: no blur, noise, lighting or occlusions')
    p.add_argument('--no-occlusions', action='store_true', help='no hand or shadow passes')
    p.add_argument('--topic', action='store_true', help='publish live on image_raw instead of writing files')
    p.add_argument('--rate', type=float, default=1.0, help='--topic: pace at this multiple of real time '
                   '(0: unpaced, every frame as fast as it renders)')
    p.add_argument('--wait-subscribers', type=int, default=0, metavar='N',
                   help='--topic: before the first frame, wait (up to 30 s) for N subscribers on image_raw')
    p.add_argument('--wait-truth-subscribers', type=int, default=0, metavar='N',
                   help='--topic: ... and for N subscribers on fish/ground_truth')
    a = p.parse_args(argv)
    if not a.topic and not a.out:
        p.error('--out is required (or --topic)')
    if not (a.fps > 0 and math.isfinite(a.fps)):
        p.error('--fps must be positive')
    if not (a.rate >= 0 and math.isfinite(a.rate)):
        p.error('--rate must be 0 or positive')
    if a.seconds < 0 or (a.seconds == 0 and not a.topic):
        p.error('--seconds must be positive (0 only with --topic)')
    if a.start:
        try:
            a.start = tuple(float(v) for v in a.start.split(','))
            assert len(a.start) == 3 and all(math.isfinite(v) for v in a.start)
        except (ValueError, AssertionError):
            p.error(f'--start must be x,y,yaw, got {a.start!r}')
    return a


def make_camera(args):
    effects = EffectsConfig()
    if args.clean:
        effects = effects.clean()
    elif args.no_occlusions:
        effects = effects.without_occlusions()
    return SyntheticCamera(SceneConfig(), effects, seed=args.seed)


def write_side_files(out, cam, args):
    os.makedirs(out, exist_ok=True)
    with open(os.path.join(out, 'camera_info.yaml'), 'w') as f:
        yaml.safe_dump(cam.intrinsics.to_camera_info(), f, sort_keys=False, default_flow_style=None)
    scene = {'scene': _plain(dataclasses.asdict(cam.scene)), 'effects': _plain(dataclasses.asdict(cam.effects)),
             'seed': args.seed, 'fps': args.fps, 'seconds': args.seconds, 'start': args.start,
             'camera_centre_m': [float(v) for v in cam.camera.centre],
             'events': [dataclasses.asdict(e) for e in cam.events_between(0.0, max(args.seconds, 0.0))]}
    with open(os.path.join(out, 'scene.yaml'), 'w') as f:
        yaml.safe_dump(_plain(scene), f, sort_keys=False, default_flow_style=None)
    image, _ = cam.render(0.0, None)
    cv2.imwrite(os.path.join(out, 'calibration_frame.png'), image)


def render_files(args):
    cam = make_camera(args)
    out = args.out
    write_side_files(out, cam, args)
    n = int(math.floor(args.seconds * args.fps + 1e-9)) + 1
    w, h = cam.scene.width, cam.scene.height
    writer = None
    if args.format == 'video':
        path = os.path.join(out, 'video.avi')
        writer = cv2.VideoWriter(path, cv2.VideoWriter_fourcc(*args.codec), args.fps, (w, h))
        if not writer.isOpened():
            print(f'[fatal] cannot write {path} with codec {args.codec}', file=sys.stderr)
            return 1
    else:
        os.makedirs(os.path.join(out, 'frames'), exist_ok=True)
    rows = []
    samples = plant_samples(args.fps, args.seed, args.start)
    for k in tqdm(range(n), desc='rendering', unit='frame', disable=not sys.stderr.isatty()):
        t, pose, twist = next(samples)
        image, info = cam.render(t, pose, twist)
        if writer is not None:
            writer.write(image)
        else:
            cv2.imwrite(os.path.join(out, 'frames', f'{k:06d}.png'), image)
        rows.append(truth_row(k, t, pose, twist, info))
    if writer is not None:
        writer.release()
    write_truth(os.path.join(out, 'ground_truth.csv'), rows)
    print(f'wrote {n} frames ({args.seconds:g} s at {args.fps:g} Hz) and ground_truth.csv to {out}')
    return 0


def frame_due(elapsed_s, fps, last_index):
    """Pacing of a live camera: which frame to render next, `elapsed_s` after frame 0's capture time.

    Frame k is captured at k / fps; last_index is the last frame rendered (-1: none yet). Returns
    (index, skipped, wait_s): while frame last_index + 1 is not due, that frame, 0 and the time until
    it is; once it is due, the newest frame that is due, the frames before it that will not be
    rendered, and 0.
    """
    following = last_index + 1
    newest = math.floor(elapsed_s * fps + 1e-9)
    if newest <= following:
        return following, 0, max(0.0, following / fps - elapsed_s)
    return newest, newest - following, 0.0


def publish_live(args):
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    from fish_ros.ros_node import run

    from .live_camera import LiveCameraNode

    cam = make_camera(args)
    if args.out:
        write_side_files(args.out, cam, args)
    nodes = []

    def factory():
        nodes.append(LiveCameraNode(args, cam))
        return nodes[-1]

    status = run(factory, [sys.argv[0]])
    if nodes:
        node = nodes[0]
        if args.out:
            write_truth(os.path.join(args.out, 'ground_truth.csv'), node.rows)
        print(f'published {node.counts["frames"]} frames on image_raw, skipped {node.counts["skipped"]}',
              file=sys.stderr)
    return status


def _plain(v):
    if isinstance(v, dict):
        return {k: _plain(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_plain(x) for x in v]
    if hasattr(v, 'item'):
        return v.item()
    return v


def main(argv=None):
    args = parse_args(sys.argv[1:] if argv is None else argv)
    try:
        return publish_live(args) if args.topic else render_files(args)
    except OSError as e:
        print(f'[fatal] {e}', file=sys.stderr)
        return 1


if __name__ == '__main__':
    raise SystemExit(main())
