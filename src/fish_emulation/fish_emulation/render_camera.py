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

import math
import os
import sys

from fish_core import startup
from fish_core.tank import TANK_SIZE_M

from .camera_run import make_camera, render_files, write_side_files
from .synthetic import write_truth


def parse_args(argv):
    p = startup.ArgumentParser(prog='render_camera', description=__doc__.split('\n\n')[0])
    p.add_argument('--out', type=startup.writable_dir, help='output folder (required unless --topic)')
    p.add_argument('--seconds', type=startup.number(lo=0.0), default=20.0,
                   help='length of the run (s); 0 with --topic: forever')
    p.add_argument('--seed', type=startup.number(int, lo=0), default=0,
                   help='seed of the trajectory, the noise and the events')
    p.add_argument('--fps', type=startup.number(above=0.0), default=30.0, help='frame rate (Hz)')
    p.add_argument('--format', choices=('video', 'images'), default='video')
    p.add_argument('--codec', choices=('FFV1', 'MJPG'), default='FFV1', help='video codec: FFV1 lossless, MJPG lossy')
    p.add_argument('--start', help='start pose x,y,yaw (m, m, rad); default: seeded random near the centre')
    p.add_argument('--clean', action='store_true', help='an ideal camera: no blur, noise, lighting or occlusions')
    p.add_argument('--no-occlusions', action='store_true', help='no hand or shadow passes')
    p.add_argument('--topic', action='store_true', help='publish live on image_raw instead of writing files')
    p.add_argument('--rate', type=startup.number(lo=0.0), default=1.0, help='--topic: pace at this multiple of '
                   'real time (0: unpaced, every frame as fast as it renders)')
    p.add_argument('--wait-subscribers', type=startup.number(int, lo=0), default=0, metavar='N',
                   help='--topic: before the first frame, wait (up to 30 s) for N subscribers on image_raw')
    p.add_argument('--wait-truth-subscribers', type=startup.number(int, lo=0), default=0, metavar='N',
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
        if not all(0.0 < v < TANK_SIZE_M for v in a.start[:2]):
            p.error(f'--start {a.start[0]:g},{a.start[1]:g}: outside the {TANK_SIZE_M:g} m tank (x and y in m)')
    return a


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

    status = run(factory, [sys.argv[0]], exit_now=False)
    if nodes:
        node = nodes[0]
        if args.out:
            write_truth(os.path.join(args.out, 'ground_truth.csv'), node.rows)
        print(f'published {node.counts["frames"]} frames on image_raw, skipped {node.counts["skipped"]}',
              file=sys.stderr)
    return status


def main(argv=None):
    args = parse_args(sys.argv[1:] if argv is None else argv)
    try:
        return publish_live(args) if args.topic else render_files(args)
    except OSError as e:
        print(f'[fatal] {e}', file=sys.stderr)
        return 1


if __name__ == '__main__':
    raise SystemExit(main())
