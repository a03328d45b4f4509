"""calibrate_camera: write the pixel -> tank calibration YAML that tracker_node loads.

    # the four corner ArUco markers (DICT_4X4_50 ids 1-4 on brackets at rim height) and the
    # camera's intrinsics (camera_info YAML from camera_calibration, or render_camera's)
    calibrate_camera --image calibration_frame.png --aruco --camera-info camera_info.yaml --out calibration.yaml

    # four points clicked in an image: the tank's inner corners at the water line, in the order
    # (0, 0), (L, 0), (L, L), (0, L) (counter-clockwise seen from above), on the marker plane
    calibrate_camera --image frame.png --corners "63,441 583,418 566,44 70,47" --out calibration.yaml

The frame can come from --image, --video (its first frame, or --frame N) or --camera N.
--plane-height is the height of the robot's marker above the tank floor (m). Corner points at
another height (--corner-height) or the corner markers (on the rim) need --camera-info.
--check IMAGE draws the calibrated tank outline and a 100 mm grid on the frame to look at.
Exit status 0 on success, 2 with a one-line reason otherwise.
"""

import sys

import cv2
import numpy as np

from fish_core import startup

from . import calibration as calib
from .camera_model import CameraParamsError, load_intrinsics
from .markers import DEFAULT_CORNER_MARKERS, DEFAULT_DICTIONARY
from .sources import SourceError, open_source, quiet_opencv

DEFAULT_PLANE_HEIGHT_M = 0.105


def parse_args(argv):
    p = startup.ArgumentParser(prog='calibrate_camera', description=__doc__.split('\n\n')[0])
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument('--image', help='image file')
    src.add_argument('--video', help='video file (first frame, or --frame)')
    src.add_argument('--camera', help='camera device index or /dev/videoN')
    p.add_argument('--frame', type=startup.number(int, lo=0), default=0, help='--video: frame index to use')
    how = p.add_mutually_exclusive_group(required=True)
    how.add_argument('--aruco', action='store_true', help='use the corner ArUco markers')
    how.add_argument('--corners', help='pixels "u,v u,v u,v u,v" of the tank corners (0,0) (L,0) (L,L) (0,L)')
    p.add_argument('--layout', help='corner-marker layout YAML (default: ids 1-4, 30 mm, on the rim; docs/tracker.md)')
    p.add_argument('--camera-info', help='camera intrinsics (ROS camera_info YAML or OpenCV FileStorage)')
    p.add_argument('--plane-height', type=startup.number(lo=0.0), default=DEFAULT_PLANE_HEIGHT_M,
                   help=f'height of the robot marker above the tank floor (m, default {DEFAULT_PLANE_HEIGHT_M})')
    p.add_argument('--corner-height', type=startup.number(), help='--corners: height of the points (m, default: '
                   'the plane)')
    p.add_argument('--tank-size', type=startup.number(above=0.0), default=0.6, help='inner side of the square tank (m)')
    p.add_argument('--out', required=True, type=startup.writable_file, help='calibration YAML to write')
    p.add_argument('--check', type=startup.writable_file,
                   help='write the frame with the calibrated tank outline and grid drawn on it')
    args = p.parse_args(argv)
    for option in ('image', 'camera_info', 'layout'):
        problem = getattr(args, option) and startup.file_problem(getattr(args, option))
        if problem:
            p.error(f'--{option.replace("_", "-")} {getattr(args, option)!r}: {problem}')
    if args.check and not cv2.haveImageWriter(args.check):
        p.error(f'--check {args.check!r}: not an image file name OpenCV can write (.png, .jpg, ...)')
    return args


def grab_frame(args):
    if args.image:
        with quiet_opencv():
            image = cv2.imread(args.image, cv2.IMREAD_COLOR)
        if image is None:
            raise SourceError(f'image {args.image!r} cannot be read (missing, corrupt or not an image)')
        return image
    source = open_source(args.video if args.video else (args.camera if args.camera.startswith('/dev/')
                                                        else f'camera:{args.camera}'))
    try:
        for _ in range(args.frame + 1):
            frame = source.read()
            if frame is None:
                raise SourceError(f'{source.description} has no frame {args.frame}')
        return frame.image
    finally:
        source.close()


def parse_corners(text):
    try:
        pts = np.array([[float(v) for v in p.split(',')] for p in text.replace(';', ' ').split()])
    except ValueError:
        pts = None
    if pts is None or pts.shape != (4, 2):
        raise calib.CalibrationError(f'--corners needs four "u,v" pixel pairs, got {text!r}')
    return pts


def draw_check(image, cal, size):
    out = image.copy()
    for g in np.arange(0.0, size + 1e-9, 0.1):
        for line in (np.column_stack([np.full(61, g), np.linspace(0, size, 61)]),
                     np.column_stack([np.linspace(0, size, 61), np.full(61, g)])):
            px = cal.tank_to_pixels(line)
            colour = (0, 200, 255) if g in (0.0, size) else (0, 160, 0)
            cv2.polylines(out, [np.round(px * 4).astype(np.int32)], False, colour, 1, cv2.LINE_AA, shift=2)
    if cal.reference_pixels is not None:
        for u, v in cal.reference_pixels:
            cv2.circle(out, (int(round(u * 4)), int(round(v * 4))), 8, (0, 0, 255), 1, cv2.LINE_AA, shift=2)
    return out


def main(argv=None):
    args = parse_args(sys.argv[1:] if argv is None else argv)
    try:
        intrinsics = load_intrinsics(args.camera_info) if args.camera_info else None
        image = grab_frame(args)
        size = (image.shape[1], image.shape[0])
        if intrinsics is not None and (intrinsics.width, intrinsics.height) != size:
            raise calib.CalibrationError(f'camera parameters are for {intrinsics.width}x{intrinsics.height}, the '
                                         f'frame is {size[0]}x{size[1]}')
        if args.aruco:
            layout, dictionary = (calib.load_layout(args.layout) if args.layout
                                  else (DEFAULT_CORNER_MARKERS, DEFAULT_DICTIONARY))
            cal = calib.from_aruco(image, args.plane_height, intrinsics, layout, dictionary, args.tank_size)
        else:
            z = args.plane_height if args.corner_height is None else args.corner_height
            s = args.tank_size
            tank = np.array([[0.0, 0.0, z], [s, 0.0, z], [s, s, z], [0.0, s, z]])
            cal = calib.from_points(parse_corners(args.corners), tank, args.plane_height, size, intrinsics,
                                    'corners', args.tank_size)
    except (calib.CalibrationError, CameraParamsError, SourceError) as e:
        return startup.fatal(f'calibrate_camera: {e}')
    cal.save(args.out)
    corners = cal.tank_to_pixels(np.array([[0, 0], [args.tank_size, 0], [args.tank_size, args.tank_size],
                                           [0, args.tank_size]], dtype=float))
    print(f'wrote {args.out}: {cal.method}, {len(cal.reference_pixels)} points, reprojection RMS '
          f'{cal.reprojection_rms_px:.3f} px, plane z = {cal.plane_height_m:g} m')
    print('tank corners on the marker plane at pixels ' + ' '.join(f'({u:.1f}, {v:.1f})' for u, v in corners))
    for k, v in cal.notes.items():
        print(f'  {k}: {v}')
    if args.check:
        cv2.imwrite(args.check, draw_check(image, cal, args.tank_size))
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
