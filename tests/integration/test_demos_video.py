"""`bcgail demos video`: pixel and grid demonstrations drawn as they were recorded."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from bcgail.shipped import data_dir
from tests.conftest import assert_clean_error, bcgail


def test_carracing_demos_play_as_their_newest_frames(tmp_path: Path) -> None:
    import imageio.v3 as iio

    from bcgail.data.demonstrations import load_demos, save_demos
    from tests.unit.test_carracing_demos import pixel_demos

    # Random frames in two episodes, stored as the pixel env's demos are (one frame per
    # transition, stacked on load); the shipped laps are built from a recipe on first use.
    demos_file = tmp_path / "pixels.npz"
    save_demos(pixel_demos(lengths=(4, 9)), demos_file)
    out = tmp_path / "expert.gif"
    proc = bcgail("demos", "video", str(demos_file), "--out", str(out), "--episode", "1",
                  "--max-frames", "6")
    assert proc.returncode == 0, proc.stderr
    assert "episode 1, 6 frames" in proc.stdout
    frames = iio.imread(out)
    demos = load_demos(demos_file)
    start = int(demos.episode_lengths[0])
    newest = demos.observations[start:start + 6, -1]
    assert frames.shape == (6, 96, 96, 3)
    # GIF keeps grey levels exactly (one palette entry per level in use).
    assert np.array_equal(frames[..., 0], newest)


def test_grid_demos_play_and_state_demos_are_refused(tmp_path: Path) -> None:
    out = tmp_path / "kd.gif"
    proc = bcgail("demos", "video", str(data_dir() / "KeyDoor-8x8-v0" / "demos.npz"),
                  "--out", str(out))
    assert proc.returncode == 0, proc.stderr
    assert out.stat().st_size > 1000
    assert_clean_error(bcgail("demos", "video", str(data_dir() / "Hopper-v5" / "demos.npz"),
                              "--out", str(tmp_path / "h.gif")), "not pictures")
    assert not (tmp_path / "h.gif").exists()


@pytest.mark.parametrize("args,fragment", [
    (["--episode", "200"], "holds episodes 0 to 199"),
    (["--max-frames", "0"], "--max-frames must be positive"),
    (["--fps", "-1"], "--fps must be positive"),
])
def test_bad_video_arguments(tmp_path: Path, args: list[str], fragment: str) -> None:
    out = tmp_path / "kd.gif"
    assert_clean_error(bcgail("demos", "video", str(data_dir() / "KeyDoor-8x8-v0" /
                                                   "demos.npz"), "--out", str(out), *args),
                       fragment)
    assert not out.exists()
