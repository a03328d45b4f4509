"""Frame sources: files and folders read with their times; bad input fails with a clear SourceError."""

import os

import cv2
import numpy as np
import pytest

from fish_tracker.sources import SourceError, open_source


def frames(n, w=64, h=48):
    return [np.full((h, w, 3), 20 * k, np.uint8) for k in range(n)]


@pytest.fixture
def video(tmp_path):
    path = str(tmp_path / 'clip.avi')
    writer = cv2.VideoWriter(path, cv2.VideoWriter_fourcc(*'FFV1'), 25.0, (64, 48))
    for f in frames(8):
        writer.write(f)
    writer.release()
    return path


def test_video_frames_and_times(video):
    src = open_source(video, fps=30.0)
    got = []
    while (f := src.read()) is not None:
        got.append(f)
    src.close()
    assert [f.index for f in got] == list(range(8))
    np.testing.assert_allclose([f.media_time_s for f in got], np.arange(8) / 25.0)   # the file's own rate
    assert [int(f.image.mean()) for f in got] == [20 * k for k in range(8)]        # lossless, in order
    assert src.warning == '' and not src.live


def test_truncated_video_is_reported(tmp_path):
    path = str(tmp_path / 'long.avi')
    writer = cv2.VideoWriter(path, cv2.VideoWriter_fourcc(*'FFV1'), 30.0, (64, 48))
    rng = np.random.default_rng(1)
    for _ in range(30):
        writer.write(rng.integers(0, 256, (48, 64, 3), dtype=np.uint8))
    writer.release()
    data = open(path, 'rb').read()
    cut = str(tmp_path / 'cut.avi')
    open(cut, 'wb').write(data[: len(data) // 2])
    src = open_source(cut)
    n = 0
    while src.read() is not None:
        n += 1
    assert 0 < n < 30 and 'truncated or corrupt' in src.warning


def test_folder_in_name_order_with_unreadable_images_skipped(tmp_path):
    for k, f in enumerate(frames(4)):
        cv2.imwrite(str(tmp_path / f'{k:03d}.png'), f)
    (tmp_path / '002b.png').write_bytes(b'not a png')
    (tmp_path / 'notes.txt').write_text('ignored')
    src = open_source(str(tmp_path), fps=10.0)
    got = []
    while (f := src.read()) is not None:
        got.append(f)
    assert [int(f.image.mean()) for f in got] == [0, 20, 40, 60]
    np.testing.assert_allclose([f.media_time_s for f in got], [0.0, 0.1, 0.2, 0.4])  # slot of the bad one stays empty
    assert src.skipped == [str(tmp_path / '002b.png')] and '1 unreadable' in src.warning


@pytest.mark.parametrize('spec, message', [
    ('missing.avi', 'no such file or folder'),
    ('corrupt.avi', 'cannot be read'),
    ('empty.avi', 'empty'),
    ('emptydir', 'has no images'),
    ('camera:99', 'cannot be opened'),
    ('camera:front', 'expected camera:N'),
])
def test_bad_sources_fail_clearly(tmp_path, spec, message):
    (tmp_path / 'corrupt.avi').write_bytes(np.random.default_rng(0).bytes(4000))
    (tmp_path / 'empty.avi').write_bytes(b'')
    (tmp_path / 'emptydir').mkdir()
    path = spec if spec.startswith('camera:') else str(tmp_path / spec)
    with pytest.raises(SourceError, match=message):
        open_source(path)
    assert not os.path.exists(str(tmp_path / 'missing.avi'))
