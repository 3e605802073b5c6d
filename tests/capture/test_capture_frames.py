"""Video frames: sharpness, frame selection (hand-computed), decoding with PyAV."""

from __future__ import annotations

import numpy as np
import pytest
from PIL import Image, ImageFilter

from heritage_nerf.capture.frames import encode_video, extract_frames, laplacian_variance, select_frames
from heritage_nerf.capture.options import CaptureError

from capture_helpers import texture


def test_laplacian_variance_hand_computed():
    g = np.zeros((3, 4))
    g[1, 1] = 1.0
    # interior pixels (1,1): 0+0+0+0-4*1 = -4 and (1,2): 0+0+1+0-0 = 1 -> var([-4, 1]) = 6.25
    assert laplacian_variance(g) == pytest.approx(6.25)
    assert laplacian_variance(np.full((10, 10), 7.0)) == 0.0
    assert laplacian_variance(np.zeros((2, 5))) == 0.0  # no interior pixel


def test_sharp_beats_blurred():
    sharp = texture(128, 96).convert("L")
    blurred = sharp.filter(ImageFilter.GaussianBlur(2))
    s, b = laplacian_variance(np.asarray(sharp)), laplacian_variance(np.asarray(blurred))
    assert s > 10 * b > 0


def test_select_frames_equal_scores_are_the_even_targets():
    # m=10, n=4: targets 0, 3, 6, 9 -> windows [0,1], [2,4], [5,7], [8,9]
    assert select_frames([1.0] * 10, 4) == [0, 3, 6, 9]
    assert select_frames([1.0] * 7, 3) == [0, 3, 6]


def test_select_frames_sharpest_per_window():
    scores = [1, 5, 1, 1, 1, 7, 1, 1, 2, 3]
    # [0,1] -> 1 (5); [2,4] all 1 -> nearest the target 3; [5,7] -> 5 (7); [8,9] -> 9 (3)
    assert select_frames(scores, 4) == [1, 3, 5, 9]


def test_select_frames_last_frame_kept_when_sharpest_of_its_window():
    scores = [5.0] * 20
    scores[-1] = 9.0
    chosen = select_frames(scores, 5)
    assert chosen[-1] == 19 and chosen[0] == 0
    assert len(set(chosen)) == 5


def test_select_frames_edge_cases():
    assert select_frames([3, 1, 2], 5) == [0, 1, 2]
    assert select_frames([3, 1, 7, 2], 1) == [2]
    assert select_frames([], 3) == []


def test_video_last_frame_is_decoded_and_chosen(tmp_path):
    base = texture(96, 64, seed=1)
    frames = [base.filter(ImageFilter.GaussianBlur(3))] * 6 + [base]  # only the last frame is sharp
    path = encode_video(frames, tmp_path / "v.mp4", fps=5, width=None)
    vf = extract_frames(path, 3, max_size=1600)
    assert vf.num_frames == 7
    assert vf.indices == [0, 3, 6]  # windows [0,1], [2,4], [5,6]: the sharp last frame wins its window
    assert vf.sharpness[-1] > 2 * vf.sharpness[1]
    assert vf.images[-1].size == (96, 64)


def test_video_rotation_and_downscale(tmp_path):
    frames = [texture(96, 64, seed=i) for i in range(4)]
    path = encode_video(frames, tmp_path / "r.mp4", fps=5, width=None, rotation=90)
    vf = extract_frames(path, 2, max_size=48)
    assert vf.images[0].size == (32, 48)  # displayed upright (portrait), longest side 48


@pytest.mark.parametrize("content", [b"", b"not a video at all" * 100, bytes(range(256)) * 64])
def test_undecodable_video(tmp_path, content):
    bad = tmp_path / "bad.mp4"
    bad.write_bytes(content)
    with pytest.raises(CaptureError, match="decode|no video stream"):
        extract_frames(bad, 5, 1600)


def test_still_image_is_too_short_a_video(tmp_path):
    from heritage_nerf.capture import process_video

    p = tmp_path / "still.mp4"
    Image.new("RGB", (8, 8)).save(p, format="PNG")  # FFmpeg reads it as a one-frame video
    with pytest.raises(CaptureError, match="only 1 decodable frame"):
        process_video(p, tmp_path / "scene")
    assert not (tmp_path / "scene").exists()
