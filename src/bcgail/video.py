"""Videos of evaluation episodes: MuJoCo frames rendered offscreen, Key-Door grids drawn
from the observation, written as MP4 (imageio's ffmpeg plugin) or GIF (Pillow)."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np

from bcgail.errors import UserError, install_hint

# Key-Door object ids (see bcgail.envs.keydoor.env) -> RGB: empty, wall, locked door, open
# door, key, goal, agent, agent with key, agent on the key.
GRID_COLOURS = np.array([[235, 235, 235], [60, 60, 60], [150, 75, 0], [230, 180, 120],
                         [240, 200, 0], [40, 170, 60], [30, 90, 220], [120, 60, 220],
                         [30, 160, 220]], dtype=np.uint8)
FORMATS = (".mp4", ".gif")


def check_video_path(path: str | Path) -> Path:
    """``path`` if it ends in .mp4 or .gif and can be created; else :class:`UserError`."""
    path = Path(path)
    if path.suffix.lower() not in FORMATS:
        raise UserError(f"--video {path}: name an .mp4 or a .gif file")
    if path.exists():
        raise UserError(f"--video {path} already exists; pass a new file name or delete it")
    if not path.parent.is_dir():
        raise UserError(f"--video {path}: the folder {path.parent} does not exist")
    if path.suffix.lower() == ".mp4":
        try:
            import imageio_ffmpeg  # noqa: F401  (the ffmpeg binary for MP4)
        except ImportError:
            raise UserError(f"--video .mp4 needs imageio-ffmpeg: {install_hint('video')}, "
                            "or pass a .gif") from None
    return path


def grid_frame(obs: np.ndarray, cell: int = 24) -> np.ndarray:
    """An RGB picture of a Key-Door observation (an ``(N, N)`` grid of object ids)."""
    ids = np.clip(np.asarray(obs, dtype=np.int64), 0, len(GRID_COLOURS) - 1)
    image = GRID_COLOURS[ids]
    return np.repeat(np.repeat(image, cell, axis=0), cell, axis=1)


def render_env(env_id: str, width: int, height: int) -> Any:
    """``env_id`` made to render RGB frames offscreen; MuJoCo gets EGL unless ``MUJOCO_GL``
    names another backend (EGL needs no display; GLFW, MuJoCo's default, needs one)."""
    import gymnasium as gym

    from bcgail.envs import make_env
    from bcgail.envs.keydoor.env import keydoor_size

    if keydoor_size(env_id) is not None:
        return _GridPicture(make_env(env_id))
    os.environ.setdefault("MUJOCO_GL", "egl")
    # The locomotion models have a "track" camera that follows the body; the default
    # free camera stays put and the walker leaves the picture.
    for kwargs in ({"camera_name": "track", "width": width, "height": height},
                   {"width": width, "height": height}, {}):
        try:
            return gym.make(env_id, render_mode="rgb_array", **kwargs)
        except (TypeError, ValueError, KeyError):  # no such camera / no size arguments
            continue
    raise UserError(f"{env_id} cannot render RGB frames; drop --video")


class _GridPicture:
    """A Key-Door env whose ``render()`` draws the latest observation (the env itself
    renders text only). Everything else is passed through unchanged."""

    def __init__(self, env: Any) -> None:
        self.env, self.spec, self.metadata = env, env.spec, {"render_fps": 4}
        self.observation_space, self.action_space = env.observation_space, env.action_space
        self._obs: np.ndarray | None = None

    def reset(self, **kwargs: Any) -> tuple[np.ndarray, dict[str, Any]]:
        self._obs, info = self.env.reset(**kwargs)
        return self._obs, info

    def step(self, action: Any) -> tuple[Any, ...]:
        out = self.env.step(action)
        self._obs = out[0]
        return out

    def render(self) -> np.ndarray | None:
        return None if self._obs is None else grid_frame(self._obs)

    def close(self) -> None:
        self.env.close()


def first_frame_or_error(env: Any) -> None:
    """Render once after a reset, turning a missing GL backend into one clear error."""
    env.reset(seed=0)
    try:
        frame = env.render()
    except Exception as exc:  # noqa: BLE001 - the GL backends fail with many exception types
        backend = os.environ.get("MUJOCO_GL", "(unset)")
        raise UserError(f"cannot render {env.spec.id if env.spec else 'the env'} offscreen "
                        f"with MUJOCO_GL={backend} ({type(exc).__name__}); try MUJOCO_GL=egl "
                        "or MUJOCO_GL=osmesa (needs libosmesa6), or drop --video") from None
    if frame is None:
        raise UserError("this env renders no RGB frames; drop --video")


def write_video(path: Path, frames: list[np.ndarray], fps: float) -> None:
    """Write ``frames`` (``(H, W, 3)`` uint8) as an MP4 or GIF."""
    import imageio.v3 as iio

    if not frames:
        raise UserError("no frames were recorded; drop --video")
    stack = np.stack(frames)
    tmp = path.with_name(path.name + ".tmp" + path.suffix)  # the suffix tells the format
    if path.suffix.lower() == ".gif":
        iio.imwrite(tmp, stack, duration=1000.0 / fps, loop=0)
    else:
        # libx264 wants even sizes; the MuJoCo frames are 480 x 360, grids multiples of 24.
        iio.imwrite(tmp, stack, fps=fps, codec="libx264", macro_block_size=8)
    os.replace(tmp, path)


def demo_frames(observations: np.ndarray, scale: int = 1) -> list[np.ndarray]:
    """RGB pictures of one episode's stored observations, for ``bcgail demos video``.

    Frame stacks ``(T, C, H, W)`` of uint8 grey images (CarRacingFast-v0) show their last,
    newest frame, grey to RGB, enlarged ``scale`` times; Key-Door grids ``(T, N, N)`` of
    object ids are drawn as :func:`grid_frame` does. Other observations (state vectors)
    hold no picture: :class:`UserError`.
    """
    obs = np.asarray(observations)
    if obs.ndim == 4 and obs.dtype == np.uint8:
        grey = obs[:, -1]
        big = np.repeat(np.repeat(grey, scale, axis=1), scale, axis=2)
        return list(np.repeat(big[..., None], 3, axis=-1))
    # Grid demos may store the object ids as floats; ids are whole numbers either way.
    if obs.ndim == 3 and np.array_equal(obs, np.round(obs)) and obs.min() >= 0:
        return [grid_frame(o) for o in obs]
    raise UserError(f"observations of shape {obs.shape[1:]} are not pictures; `demos video` "
                    "draws pixel and grid demos only (for MuJoCo, record a run with "
                    "`bcgail eval RUN --video FILE`)")
