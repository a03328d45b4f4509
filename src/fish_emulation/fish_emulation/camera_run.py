"""What render_camera does without ROS: the camera of its options, the files it writes, the live pacing.

render_camera.py parses the options and, with --topic, starts live_camera's node; everything else is here.
"""

import dataclasses
import math
import os
import sys

import cv2
import yaml
from tqdm import tqdm

from .synthetic import EffectsConfig, SceneConfig, SyntheticCamera, plant_samples, truth_row, write_truth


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


def _plain(v):
    if isinstance(v, dict):
        return {k: _plain(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_plain(x) for x in v]
    if hasattr(v, 'item'):
        return v.item()
    return v
