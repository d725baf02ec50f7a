"""logger.video_every (unified/loggers/video.py): an mp4 of a greedy episode in RUN/videos/, read back
with imageio-ffmpeg; a pixel env and a MuJoCo env; learning unchanged; TensorBoard gets it too; an env
that draws no picture is refused in one line; a resume drops the videos after its checkpoint."""

from __future__ import annotations

import csv

import numpy as np
import pytest

from unified.common.errors import UserError

from conftest import TINY, run_config

imageio_ffmpeg = pytest.importorskip(
    "imageio_ffmpeg", reason="imageio-ffmpeg is not installed: pip install 'unified[video]' (the test extra has it)"
)

TIMING = {"seconds", "fps"}


def frames_of(path) -> np.ndarray:
    reader = imageio_ffmpeg.read_frames(str(path))
    meta = next(reader)
    width, height = meta["size"]
    return np.stack([np.frombuffer(f, np.uint8).reshape(height, width, 3) for f in reader])


def rows(path) -> list[dict]:
    with open(path) as fh:
        return [{k: v for k, v in row.items() if k not in TIMING} for row in csv.DictReader(fh)]


def test_a_pixel_env_gets_videos_that_change_nothing_it_learns(tmp_path):
    base = ["env=catch", "algo=dqn", "algo.learning_starts=128", *TINY]
    run_config([*base, "logger.video_every=256"], tmp_path / "with")
    run_config(base, tmp_path / "without")
    videos = sorted((tmp_path / "with" / "videos").glob("*.mp4"))
    assert [p.name for p in videos] == ["256.mp4", "512.mp4"]
    video = frames_of(videos[-1])
    assert len(video) > 1 and min(video.shape[1:3]) >= 128 and video.std() > 0  # Catch's board, scaled up, moving
    for name in ("metrics.csv", "eval.csv", "updates.csv"):  # outside the training clock, RNG states put back
        assert rows(tmp_path / "with" / name) == rows(tmp_path / "without" / name), name
    assert not (tmp_path / "without" / "videos").exists()


def test_a_mujoco_env_is_rendered_offscreen_and_tensorboard_gets_the_video(tmp_path):
    pytest.importorskip("tensorboard", reason="tensorboard is not installed: pip install 'unified[tensorboard]'")
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    run_config(
        ["env=ballbalance", "algo=ppo", "logger=tensorboard", "logger.video_every=512", *TINY, "eval.steps=20"],
        tmp_path / "run",
    )
    video = frames_of(tmp_path / "run" / "videos" / "512.mp4")
    assert (
        video.shape[1] == 240 and video.shape[3] == 3 and len(video) >= 2
    )  # 240 high (at most 320 wide: the model's offscreen buffer)
    assert video.std() > 10  # a rendered scene, not a blank frame
    events = EventAccumulator(str(tmp_path / "run" / "tensorboard"), size_guidance={"images": 0})
    events.Reload()
    [image] = events.Images("eval/video")
    assert image.step == 512 and image.encoded_image_string.startswith(b"GIF8")  # an animated GIF, as add_video writes


def test_an_env_that_draws_no_picture_is_refused_in_one_line(tmp_path):
    with pytest.raises(UserError, match="env=cartpole_seed draws no picture") as err:
        run_config(["env=cartpole_seed", "logger.video_every=64", *TINY], tmp_path / "run")
    assert "\n" not in str(err.value)
    assert (
        not (tmp_path / "run" / "updates.csv").exists() or rows(tmp_path / "run" / "updates.csv") == []
    )  # before any training


def test_a_resume_drops_the_videos_written_after_its_checkpoint(tmp_path):
    from unified.loggers.video import VideoLogger

    folder = tmp_path / "videos"
    folder.mkdir()
    for frames in (64, 128, 192):
        (folder / f"{frames}.mp4").write_bytes(b"")
    logger = VideoLogger(tmp_path)
    logger.rewind({"frames": 128})
    assert sorted(p.name for p in folder.iterdir()) == ["128.mp4", "64.mp4"]
    logger.rewind({})  # a restart: all of them
    assert list(folder.iterdir()) == []
