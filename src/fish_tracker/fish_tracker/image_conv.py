"""sensor_msgs/Image <-> numpy, without cv_bridge. Imports no rclpy (message types only).

image_to_array() reads any object with the Image fields (height, width, encoding, is_bigendian,
step, data), honours the row stride (`step`, rows may be padded) and returns BGR uint8 (colour
and Bayer encodings) or grey uint8 (mono8, mono16 scaled to 8 bits).
Encodings (REP 104 / sensor_msgs image_encodings names): mono8, mono16, bgr8, rgb8, bgra8, rgba8,
yuv422 (UYVY), yuv422_yuy2 (YUYV), bayer_rggb8, bayer_bggr8, bayer_gbrg8, bayer_grbg8.
"""

import array

import cv2
import numpy as np

from fish_core.frames import CAMERA_FRAME

_CHANNELS = {'mono8': (1, np.uint8), 'mono16': (1, np.uint16), 'bgr8': (3, np.uint8), 'rgb8': (3, np.uint8),
             'bgra8': (4, np.uint8), 'rgba8': (4, np.uint8), 'yuv422': (2, np.uint8), 'uyvy': (2, np.uint8),
             'yuv422_yuy2': (2, np.uint8), 'yuyv': (2, np.uint8),
             'bayer_rggb8': (1, np.uint8), 'bayer_bggr8': (1, np.uint8), 'bayer_gbrg8': (1, np.uint8),
             'bayer_grbg8': (1, np.uint8)}
_TO_BGR = {'rgb8': cv2.COLOR_RGB2BGR, 'bgra8': cv2.COLOR_BGRA2BGR, 'rgba8': cv2.COLOR_RGBA2BGR,
           'yuv422': cv2.COLOR_YUV2BGR_UYVY, 'uyvy': cv2.COLOR_YUV2BGR_UYVY,
           'yuv422_yuy2': cv2.COLOR_YUV2BGR_YUY2, 'yuyv': cv2.COLOR_YUV2BGR_YUY2,
           # OpenCV names Bayer patterns by the second row's first two pixels
           'bayer_rggb8': cv2.COLOR_BayerBG2BGR, 'bayer_bggr8': cv2.COLOR_BayerRG2BGR,
           'bayer_gbrg8': cv2.COLOR_BayerGR2BGR, 'bayer_grbg8': cv2.COLOR_BayerGB2BGR}
ENCODINGS = tuple(_CHANNELS)


class ImageError(ValueError):
    """An Image message that cannot be turned into an array."""


def image_to_array(msg):
    """Image message -> (H, W, 3) BGR or (H, W) grey uint8 array (a copy)."""
    enc = str(msg.encoding).lower()
    if enc not in _CHANNELS:
        raise ImageError(f'image encoding {msg.encoding!r} is not supported ({", ".join(ENCODINGS)})')
    channels, dtype = _CHANNELS[enc]
    h, w, step = int(msg.height), int(msg.width), int(msg.step)
    itemsize = np.dtype(dtype).itemsize
    row = w * channels * itemsize
    if h <= 0 or w <= 0:
        raise ImageError(f'image has no pixels ({w}x{h})')
    if step < row:
        raise ImageError(f'image step {step} is smaller than a row of {w} {enc} pixels ({row} bytes)')
    buf = np.frombuffer(memoryview(msg.data).cast('B') if not isinstance(msg.data, (bytes, bytearray))
                        else msg.data, dtype=np.uint8)
    if buf.size < step * (h - 1) + row:
        raise ImageError(f'image data has {buf.size} bytes, {w}x{h} {enc} with step {step} needs {step * h}')
    rows = np.lib.stride_tricks.as_strided(buf, shape=(h, row), strides=(step, 1))
    arr = np.ascontiguousarray(rows).view(dtype)
    if itemsize > 1 and bool(msg.is_bigendian) != (np.little_endian is False):
        arr = arr.byteswap()
    arr = arr.reshape(h, w, channels) if channels > 1 else arr.reshape(h, w)
    if enc == 'mono16':
        return (arr >> 8).astype(np.uint8)
    if enc in _TO_BGR:
        return cv2.cvtColor(arr, _TO_BGR[enc])
    return arr


def array_to_image(pixels, stamp_ns=0, frame_id=CAMERA_FRAME, encoding=None):
    """(H, W, 3) BGR or (H, W) grey uint8 array -> sensor_msgs/Image (bgr8 or mono8)."""
    from sensor_msgs.msg import Image

    from fish_ros.msg_conv import ns_to_stamp

    a = np.ascontiguousarray(pixels)
    if a.dtype != np.uint8 or a.ndim not in (2, 3) or (a.ndim == 3 and a.shape[2] != 3):
        raise ImageError(f'expected an (H, W, 3) BGR or (H, W) uint8 array, got {a.dtype} {a.shape}')
    msg = Image()
    msg.header.stamp = ns_to_stamp(stamp_ns)
    msg.header.frame_id = frame_id
    msg.height, msg.width = a.shape[:2]
    msg.encoding = encoding or ('bgr8' if a.ndim == 3 else 'mono8')
    msg.is_bigendian = 0
    msg.step = a.shape[1] * (3 if a.ndim == 3 else 1)
    msg.data = array.array('B', a.tobytes())     # rclpy takes array('B') as is; bytes are copied slowly
    return msg


def single_threaded_opencv():
    """One OpenCV thread per node: a frame's work is a few small ROIs, and on a machine where the
    graph's other processes want the cores too, OpenCV's thread pool costs more than it saves."""
    cv2.setNumThreads(1)
