"""sensor_msgs/Image <-> numpy without cv_bridge: encodings, row padding, byte order, refusals."""

import cv2
import numpy as np
import pytest
from sensor_msgs.msg import Image

from fish_ros.msg_conv import stamp_to_ns
from fish_tracker.image_conv import ImageError, array_to_image, image_to_array

RNG = np.random.default_rng(0)
BGR = RNG.integers(0, 256, (6, 10, 3), dtype=np.uint8)


def message(data, h, w, encoding, step, bigendian=0):
    return Image(height=h, width=w, encoding=encoding, step=step, is_bigendian=bigendian, data=bytes(data))


def test_bgr_round_trip_keeps_stamp_and_frame():
    msg = array_to_image(BGR, 1_234_567_890_123, 'camera')
    assert (msg.encoding, msg.step, msg.header.frame_id) == ('bgr8', 30, 'camera')
    assert stamp_to_ns(msg.header.stamp) == 1_234_567_890_123
    np.testing.assert_array_equal(image_to_array(msg), BGR)
    grey = BGR[..., 0].copy()
    np.testing.assert_array_equal(image_to_array(array_to_image(grey)), grey)


def test_colour_orders_and_padding():
    rgb = BGR[..., ::-1]
    padded = np.zeros((6, 36), np.uint8)            # rows padded to 36 bytes
    padded[:, :30] = rgb.reshape(6, 30)
    np.testing.assert_array_equal(image_to_array(message(padded.tobytes(), 6, 10, 'rgb8', 36)), BGR)
    rgba = np.dstack([rgb, np.full((6, 10), 255, np.uint8)])
    np.testing.assert_array_equal(image_to_array(message(rgba.tobytes(), 6, 10, 'rgba8', 40)), BGR)


def test_mono16_both_byte_orders():
    img = RNG.integers(0, 65536, (4, 5), dtype=np.uint16)
    little = message(img.astype('<u2').tobytes(), 4, 5, 'mono16', 10, 0)
    big = message(img.astype('>u2').tobytes(), 4, 5, 'mono16', 10, 1)
    np.testing.assert_array_equal(image_to_array(little), (img >> 8).astype(np.uint8))
    np.testing.assert_array_equal(image_to_array(big), (img >> 8).astype(np.uint8))


def test_yuyv_as_a_usb_camera_sends_it():
    yuyv = RNG.integers(16, 236, (4, 8, 2), dtype=np.uint8)
    got = image_to_array(message(yuyv.tobytes(), 4, 8, 'yuv422_yuy2', 16))
    np.testing.assert_array_equal(got, cv2.cvtColor(yuyv, cv2.COLOR_YUV2BGR_YUY2))


@pytest.mark.parametrize('kwargs, match', [
    (dict(encoding='32FC1'), 'not supported'),
    (dict(step=20), 'smaller than a row'),
    (dict(data=b'\0' * 100), 'needs'),
    (dict(height=0), 'no pixels'),
])
def test_unusable_images_are_refused(kwargs, match):
    fields = dict(data=BGR.tobytes(), h=6, w=10, encoding='bgr8', step=30)
    if 'height' in kwargs:
        fields['h'] = kwargs.pop('height')
    fields.update(kwargs)
    with pytest.raises(ImageError, match=match):
        image_to_array(message(fields['data'], fields['h'], fields['w'], fields['encoding'], fields['step']))
