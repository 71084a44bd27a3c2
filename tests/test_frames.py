"""Frames of bimanual/Pong-v0 (bimanual.envs.frames): rgb_array, human, RecordVideo."""

from __future__ import annotations

import numpy as np
import pytest

gym = pytest.importorskip("gymnasium")

import bimanual.envs  # noqa: E402  (registers bimanual/Pong-v0)
from bimanual.envs import TwoLayerPolicy  # noqa: E402
from bimanual.envs.frames import FRAME_SIZE  # noqa: E402

ID = bimanual.envs.ENV_ID
COLOURS = {"left": (31, 119, 180), "right": (230, 115, 0)}


def has_colour(frame: np.ndarray, rgb: tuple[int, int, int]) -> bool:
    return bool(np.any(np.all(frame == np.array(rgb, dtype=np.uint8), axis=-1)))


def test_metadata_and_render_mode_through_make():
    env = gym.make(ID, render_mode="rgb_array")
    assert env.metadata["render_modes"] == ["rgb_array", "human"]
    assert env.metadata["render_fps"] == 10
    assert env.unwrapped.render_mode == "rgb_array"
    att = gym.make(ID, action_mode="attention")  # one frame per flight of N = 10 steps
    assert att.metadata["render_fps"] == pytest.approx(1.0)
    assert gym.make(ID, render_mode=None).render_mode is None


@pytest.mark.parametrize("mode", ["control", "attention"])
def test_rgb_array_frames_follow_the_rally(mode):
    env = gym.make(ID, scenario="strong-coordination", action_mode=mode,
                   render_mode="rgb_array")
    policy = TwoLayerPolicy(env)
    obs, info = env.reset(seed=0)
    first = env.render()
    assert first.shape == (FRAME_SIZE[1], FRAME_SIZE[0], 3) and first.dtype == np.uint8
    assert has_colour(first, COLOURS["left"]) and has_colour(first, COLOURS["right"])
    frames = [first]
    for _ in range(3):
        obs, *_, info = env.step(policy(obs, info))
        frames.append(env.render())
    assert all(not np.array_equal(a, b) for a, b in zip(frames, frames[1:], strict=False))
    if mode == "attention":  # the flight's attention: red shades on the ball's path and bars
        red = (frames[1][..., 0] > 200) & (frames[1][..., 1] < 120) & (frames[1][..., 2] < 120)
        assert red.sum() > 100
    env.close()


def test_miss_is_marked():
    env = gym.make(ID, scenario="strong-coordination", action_mode="attention",
                   render_mode="rgb_array")
    env.reset()
    before = env.render()
    *_, info = env.step(-np.ones(10))
    assert info["event"] == "miss"
    frame = env.render()
    red = (frame[..., 0] > 180) & (frame[..., 1] < 60) & (frame[..., 2] < 60)
    red_before = (before[..., 0] > 180) & (before[..., 1] < 60) & (before[..., 2] < 60)
    assert red[:30].sum() > red_before[:30].sum() + 20  # "MISS |E| = ..." in the header


def test_human_mode_without_a_display_does_not_fail(monkeypatch):
    import matplotlib

    monkeypatch.setattr(matplotlib, "get_backend", lambda: "agg")
    env = gym.make(ID, render_mode="human")
    obs, info = env.reset()
    assert env.render() is None
    env.step(np.zeros(2))
    env.close()


def test_render_without_a_mode_returns_none():
    env = gym.make(ID)
    env.reset()
    with pytest.warns(UserWarning, match="render_mode"):
        assert env.unwrapped.render() is None


def test_record_video_writes_a_video(tmp_path):
    pytest.importorskip("moviepy")
    from gymnasium.wrappers import RecordVideo

    env = gym.make(ID, scenario="strong-coordination", action_mode="control", collisions=2,
                   render_mode="rgb_array")
    folder = tmp_path / "videos"
    env = RecordVideo(env, str(folder), episode_trigger=lambda e: True, disable_logger=True)
    policy = TwoLayerPolicy(env)
    obs, info = env.reset(seed=0)
    first = env.render()
    steps = 0
    while True:
        obs, _, term, trunc, info = env.step(policy(obs, info))
        steps += 1
        if term or trunc:
            break
    env.close()
    videos = list(folder.glob("*.mp4"))
    assert len(videos) == 1 and videos[0].stat().st_size > 1000
    import imageio  # moviepy's own dependency, with imageio-ffmpeg

    with imageio.get_reader(videos[0]) as reader:
        assert reader.count_frames() == steps + 1  # the reset frame and one per step
        assert reader.get_data(0).shape == first.shape
