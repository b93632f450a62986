"""The demonstrations file: a plain ``.npz`` of arrays plus a JSON metadata string.

Keys (``T`` transitions, ``E`` episodes):

- ``observations``: float32 ``(T, *obs_shape)``, the state each action was taken in;
- ``actions``: float32 ``(T, act_dim)`` for Box actions (as executed, i.e. clipped to the
  bounds), int64 ``(T,)`` for Discrete ones;
- ``episode_lengths``: int64 ``(E,)``, each >= 1, summing to ``T``; episode ``i`` is the
  slice after the first ``sum(lengths[:i])`` rows;
- ``episode_returns``: float64 ``(E,)``, the environment return of each episode;
- ``episode_terminated``: bool ``(E,)``, True if the episode ended by termination rather
  than by the time limit;
- ``metadata``: a 0-d unicode array holding JSON with ``format`` ("bcgail.demos"),
  ``version`` (1), ``env_id``, ``observation_space`` / ``action_space`` (``{"type": "Box",
  "shape": [...]}`` or ``{"type": "Discrete", "n": k}``), ``source`` (how it was made),
  and optionally ``expert_return`` / ``random_return`` (``{"mean", "std", "episodes"}``),
  the anchors of the expert-normalised score, and ``random_gaussian_return`` (same
  shape), the untrained Gaussian policy that the paper's Random row measures.

Pixel envs whose observation is a stack of the last ``k`` uint8 frames (CarRacingFast-v0:
``(4, 96, 96)``) store one frame per transition instead: metadata ``frame_stack`` is
``k`` and ``observations`` is uint8 ``(T, H, W)``, the newest frame of each observation.
Loading rebuilds the uint8 stacks ``(T, k, H, W)`` episode by episode, the slots before an
episode's first frame zero, as the env stacks them (:func:`stack_frames`); in memory the
observations are those stacks.

Files are read with ``allow_pickle=False``: loading one can never run code.
"""

from __future__ import annotations

import json
import sys
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from bcgail.utils.atomic import write_atomic
from bcgail.errors import UserError

FORMAT = "bcgail.demos"
VERSION = 1
ARRAY_KEYS = ("observations", "actions", "episode_lengths", "episode_returns",
              "episode_terminated")


def _as_float32(array: np.ndarray, name: str) -> np.ndarray:
    """``array`` as float32 where it is float64, saying so once (a 64-bit copy would
    double the memory, and the nets train in float32 anyway)."""
    if array.dtype == np.float64:
        print(f"note: {name} are float64; cast to float32", file=sys.stderr)
        return array.astype(np.float32)
    return array


def describe_space(space: gym.Space) -> dict[str, Any]:
    """A JSON description of a Box or Discrete space, as stored in the metadata."""
    if isinstance(space, gym.spaces.Discrete):
        return {"type": "Discrete", "n": int(space.n)}
    if isinstance(space, gym.spaces.Box):
        return {"type": "Box", "shape": list(space.shape)}
    raise UserError(f"unsupported space {space}; demonstrations need Box or Discrete spaces")


@dataclass
class Demonstrations:
    """Expert transitions grouped into whole episodes."""

    observations: np.ndarray
    actions: np.ndarray
    episode_lengths: np.ndarray
    episode_returns: np.ndarray
    episode_terminated: np.ndarray
    metadata: dict[str, Any] = field(default_factory=dict)

    @classmethod
    def from_arrays(cls, observations: Any, actions: Any, episode_lengths: Any = None,
                    *, env_id: str | None = None, episode_returns: Any = None,
                    episode_terminated: Any = None, observation_space: gym.Space | None = None,
                    action_space: gym.Space | None = None,
                    source: dict[str, Any] | None = None,
                    expert_return: float | None = None,
                    random_return: float | None = None) -> Demonstrations:
        """Demonstrations from plain arrays (your own data).

        ``observations`` ``(T, ...)`` and ``actions`` ``(T, act_dim)`` (or ``(T,)`` integer
        actions for a Discrete space); ``episode_lengths`` splits the ``T`` rows into
        episodes (default: one episode). float64 arrays are cast to float32 (one note on
        stderr). ``env_id`` names the env they fit (``bcgail.train`` fills it in for an
        env factory); the spaces default to what the arrays show, a Discrete space of
        ``max(actions) + 1`` actions for integer actions. ``episode_returns`` default to
        zeros when unknown; ``expert_return`` / ``random_return`` (means) anchor
        the expert-normalised score. Raises :class:`UserError` for inconsistent arrays.
        """
        obs, act = _as_float32(np.asarray(observations), "observations"), np.asarray(actions)
        discrete = np.issubdtype(act.dtype, np.integer) and act.ndim == 1
        act = act.astype(np.int64) if discrete else _as_float32(act, "actions")
        if not discrete and act.ndim == 1:
            act = act[:, None]
        lengths = (np.array([len(obs)], np.int64) if episode_lengths is None
                   else np.asarray(episode_lengths, dtype=np.int64).reshape(-1))
        returns = (np.zeros(len(lengths)) if episode_returns is None
                   else np.asarray(episode_returns, dtype=np.float64).reshape(-1))
        terminated = (np.zeros(len(lengths), bool) if episode_terminated is None
                      else np.asarray(episode_terminated, dtype=bool).reshape(-1))
        if observation_space is None:
            observation_space = gym.spaces.Box(-np.inf, np.inf, obs.shape[1:], obs.dtype)
        if action_space is None:
            action_space = (gym.spaces.Discrete(int(act.max()) + 1 if len(act) else 1)
                            if discrete else gym.spaces.Box(-np.inf, np.inf, act.shape[1:],
                                                            np.float32))
        meta: dict[str, Any] = {
            "format": FORMAT, "version": VERSION, "env_id": env_id or "",
            "observation_space": describe_space(observation_space),
            "action_space": describe_space(action_space),
            "source": source or {"kind": "arrays"}}
        for key, value in (("expert_return", expert_return), ("random_return", random_return)):
            if value is not None:
                meta[key] = {"mean": float(value), "std": 0.0, "episodes": 0}
        demos = cls(obs, act, lengths, returns, terminated, meta)
        validate(demos, "Demonstrations.from_arrays", fix="check the arrays")
        return demos

    @classmethod
    def load(cls, path: str | Path) -> Demonstrations:
        """Read a demonstrations ``.npz`` (:func:`load_demos`)."""
        return load_demos(path)

    def save(self, path: str | Path) -> None:
        """Write these demonstrations to ``path`` (:func:`save_demos`)."""
        save_demos(self, path)

    @property
    def n_episodes(self) -> int:
        """Number of episodes."""
        return int(len(self.episode_lengths))

    @property
    def starts(self) -> np.ndarray:
        """Index of each episode's first row."""
        return np.concatenate([[0], np.cumsum(self.episode_lengths)[:-1]]).astype(np.int64)

    @property
    def discrete(self) -> bool:
        """Whether the actions are discrete."""
        return self.metadata.get("action_space", {}).get("type") == "Discrete"

    def episodes(self, indices: list[int] | np.ndarray) -> Demonstrations:
        """A new :class:`Demonstrations` with only the episodes ``indices``, in that order."""
        starts, lengths = self.starts, self.episode_lengths
        rows = np.concatenate([np.arange(starts[i], starts[i] + lengths[i]) for i in indices]
                              ) if len(indices) else np.zeros(0, np.int64)
        idx = np.asarray(indices, dtype=np.int64)
        return Demonstrations(self.observations[rows], self.actions[rows],
                              self.episode_lengths[idx], self.episode_returns[idx],
                              self.episode_terminated[idx], dict(self.metadata))

    def first(self, n: int) -> Demonstrations:
        """The first ``n`` episodes; :class:`UserError` if the file holds fewer."""
        if n < 1:
            raise UserError(f"--n-demos must be at least 1, got {n}")
        if n > self.n_episodes:
            raise UserError(
                f"asked for {n} demonstration episodes but the file holds only "
                f"{self.n_episodes}; lower --n-demos or collect more episodes")
        return self.episodes(list(range(n)))

    def summary(self) -> dict[str, Any]:
        """What the file holds, as plain values (for ``bcgail demos info``)."""
        r = self.episode_returns
        return {
            "env_id": self.metadata.get("env_id"),
            "episodes": self.n_episodes,
            "transitions": int(len(self.observations)),
            "observation_shape": list(self.observations.shape[1:]),
            "action": self.metadata.get("action_space"),
            "episode_length": {"mean": float(self.episode_lengths.mean()),
                               "min": int(self.episode_lengths.min()),
                               "max": int(self.episode_lengths.max())},
            "return": {"mean": float(r.mean()), "std": float(r.std()),
                       "min": float(r.min()), "max": float(r.max())},
            "terminated_episodes": int(self.episode_terminated.sum()),
            "expert_return": self.metadata.get("expert_return"),
            "expert_return_sampled": self.metadata.get("expert_return_sampled"),
            "random_return": self.metadata.get("random_return"),
            "random_gaussian_return": self.metadata.get("random_gaussian_return"),
            "source": self.metadata.get("source"),
        }


def validate(demos: Demonstrations, where: str = "demonstrations",
             fix: str = "re-create the file with `bcgail demos collect`") -> None:
    """Raise :class:`UserError` unless every array and the metadata are consistent;
    ``fix`` ends the message (how to mend it)."""
    def bad(msg: str) -> UserError:
        return UserError(f"{where}: {msg}; {fix}")

    obs, act, lengths = demos.observations, demos.actions, demos.episode_lengths
    meta = demos.metadata
    if meta.get("format") != FORMAT:
        raise bad(f"metadata format is {meta.get('format')!r}, expected {FORMAT!r}")
    if meta.get("version") != VERSION:
        raise bad(f"format version {meta.get('version')!r} is not supported (expected {VERSION})")
    if not isinstance(meta.get("env_id"), str):
        raise bad("metadata has no env_id")
    stack = meta.get("frame_stack")
    if stack is not None:
        if (not isinstance(stack, int) or isinstance(stack, bool) or obs.dtype != np.uint8
                or obs.ndim != 4 or obs.shape[1] != stack):
            raise bad(f"frame-stacked observations must be uint8 (T, {stack}, H, W), got "
                      f"{obs.dtype} {obs.shape}")
    elif obs.dtype != np.float32 or obs.ndim < 2:
        raise bad(f"observations must be float32 with shape (T, ...), got {obs.dtype} {obs.shape}")
    discrete = demos.discrete
    if discrete:
        if act.dtype != np.int64 or act.ndim != 1:
            raise bad(f"discrete actions must be int64 with shape (T,), got {act.dtype} "
                      f"{act.shape}")
    elif act.dtype != np.float32 or act.ndim != 2:
        raise bad(f"actions must be float32 with shape (T, act_dim), got {act.dtype} {act.shape}")
    if len(obs) != len(act):
        raise bad(f"{len(obs)} observations but {len(act)} actions")
    if len(obs) == 0:
        raise bad("no transitions")
    if lengths.dtype != np.int64 or lengths.ndim != 1 or len(lengths) == 0:
        raise bad(f"episode_lengths must be a non-empty int64 vector, got {lengths.dtype} "
                  f"{lengths.shape}")
    if (lengths < 1).any() or int(lengths.sum()) != len(obs):
        raise bad(f"episode_lengths (sum {int(lengths.sum())}, min {int(lengths.min())}) do "
                  f"not split the {len(obs)} transitions into non-empty episodes")
    for key, dtype in (("episode_returns", np.float64), ("episode_terminated", np.bool_)):
        arr = getattr(demos, key)
        if arr.dtype != dtype or arr.shape != lengths.shape:
            raise bad(f"{key} must be {np.dtype(dtype).name} with shape {lengths.shape}, "
                      f"got {arr.dtype} {arr.shape}")
    for key in ("observations", "actions", "episode_returns"):
        arr = getattr(demos, key)
        if arr.dtype.kind == "f" and not np.isfinite(arr).all():  # integers are finite
            raise bad(f"{key} contains NaN or infinite values")
    obs_space, act_space = meta.get("observation_space", {}), meta.get("action_space", {})
    if obs_space.get("type") != "Box" or list(obs_space.get("shape", [])) != list(obs.shape[1:]):
        raise bad(f"observation_space {obs_space} does not match observations {obs.shape[1:]}")
    if discrete:
        n = act_space.get("n")
        if not isinstance(n, int) or act.min() < 0 or act.max() >= n:
            raise bad(f"discrete actions outside [0, {n})")
    elif act_space.get("type") != "Box" or list(act_space.get("shape", [])) != list(act.shape[1:]):
        raise bad(f"action_space {act_space} does not match actions {act.shape[1:]}")


def check_fits_env(demos: Demonstrations, env_id: str, observation_space: gym.Space,
                   action_space: gym.Space) -> None:
    """Raise :class:`UserError` unless the demonstrations were made for this environment."""
    if demos.metadata["env_id"] != env_id:
        raise UserError(f"the demonstrations are for {demos.metadata['env_id']}, not {env_id}; "
                        f"pass --env {demos.metadata['env_id']} or demos made for {env_id}")
    want_obs, want_act = describe_space(observation_space), describe_space(action_space)
    pixels = np.dtype(getattr(observation_space, "dtype", None) or np.float32) == np.uint8
    if pixels != (demos.observations.dtype == np.uint8):
        raise UserError(f"demonstration observations are {demos.observations.dtype} but "
                        f"{env_id} observes {observation_space.dtype}; use demos collected "
                        f"on {env_id}")
    if demos.metadata["observation_space"] != want_obs:
        raise UserError(f"demonstration observations {demos.metadata['observation_space']} do "
                        f"not fit {env_id}'s {want_obs}; use demos collected on {env_id}")
    if demos.metadata["action_space"] != want_act:
        raise UserError(f"demonstration actions {demos.metadata['action_space']} do not fit "
                        f"{env_id}'s {want_act}; use demos collected on {env_id}")


def save_demos(demos: Demonstrations, path: str | Path) -> None:
    """Validate and write ``demos`` to ``path`` (atomically, compressed)."""
    meta = {"format": FORMAT, "version": VERSION, **demos.metadata}
    demos = Demonstrations(demos.observations, demos.actions, demos.episode_lengths,
                           demos.episode_returns, demos.episode_terminated, meta)
    validate(demos, str(path))
    arrays = {k: getattr(demos, k) for k in ARRAY_KEYS}
    if meta.get("frame_stack") is not None:
        arrays["observations"] = newest_frames(demos, str(path))

    def write(tmp: Path) -> None:
        with open(tmp, "wb") as f:
            np.savez_compressed(f, **arrays,
                                metadata=np.array(json.dumps(meta, sort_keys=True)))

    write_atomic(path, write)


def load_demos(path: str | Path) -> Demonstrations:
    """Read and validate a demonstrations file; :class:`UserError` on anything wrong."""
    path = Path(path)
    if not path.exists():
        raise UserError(f"demonstrations file {path} does not exist; check the path")
    if not path.is_file():
        raise UserError(f"{path} is not a file; pass a .npz demonstrations file")
    with open(path, "rb") as f:
        magic = f.read(4)
    if not magic:
        raise UserError(f"{path} is empty; pass a demonstrations .npz made by "
                        "`bcgail demos collect`")
    if magic != b"PK\x03\x04":
        raise UserError(f"{path} is not an .npz (zip) file; pass a demonstrations .npz made "
                        "by `bcgail demos collect`")
    try:
        with np.load(path, allow_pickle=False) as npz:
            missing = [k for k in (*ARRAY_KEYS, "metadata") if k not in npz.files]
            if missing:
                raise UserError(f"{path}: missing keys {missing}; re-create the file with "
                                "`bcgail demos collect`")
            arrays = {k: npz[k] for k in ARRAY_KEYS}
            meta_arr = npz["metadata"]
    except UserError:
        raise
    except Exception as exc:  # noqa: BLE001
        # A corrupt zip can fail in many ways (BadZipFile, zlib.error, "encrypted",
        # "compression method not supported", ...); object arrays refused by
        # allow_pickle=False raise ValueError. All mean the same to the user.
        raise UserError(f"{path} is not a readable demonstrations .npz ({exc}); "
                        "check the file or re-create it with `bcgail demos collect`") from None
    if meta_arr.dtype.kind != "U" or meta_arr.shape != ():
        raise UserError(f"{path}: metadata must be a JSON string; re-create the file")
    try:
        meta = json.loads(str(meta_arr))
    except json.JSONDecodeError as exc:
        raise UserError(f"{path}: metadata is not valid JSON ({exc}); re-create the file") from None
    if not isinstance(meta, dict):
        raise UserError(f"{path}: metadata must be a JSON object; re-create the file")
    if meta.get("frame_stack") is not None:
        arrays["observations"] = _stacks_from_file(arrays, meta["frame_stack"], path)
    for key in ("observations", "actions"):
        arrays[key] = _as_float32(arrays[key], f"{path}: {key}")
    demos = Demonstrations(**arrays, metadata=meta)
    validate(demos, str(path))
    return demos


def read_metadata(path: str | Path) -> dict[str, Any] | None:
    """The metadata of a demonstrations file without loading its arrays, or None where the
    file is missing or unreadable (a report reads the anchors of many runs' demos)."""
    try:
        with np.load(path, allow_pickle=False) as npz:
            meta = json.loads(str(npz["metadata"]))
    except (OSError, KeyError, ValueError, zipfile.BadZipFile):
        return None
    return meta if isinstance(meta, dict) else None


def stack_frames(frames: np.ndarray, lengths: np.ndarray, k: int) -> np.ndarray:
    """The ``k``-frame stacks ``(T, k, H, W)`` of single frames ``(T, H, W)`` split into
    episodes of ``lengths``: row ``t`` holds frames ``t - k + 1 .. t`` of its episode,
    oldest first, zero where they would fall before the episode's start."""
    out = np.zeros((len(frames), k, *frames.shape[1:]), frames.dtype)
    start = 0
    for n in lengths:
        ep = frames[start:start + n]
        for slot in range(k):
            lag = k - 1 - slot  # slot k - 1 is the newest frame
            out[start + lag:start + n, slot] = ep[:n - lag] if lag < n else ep[:0]
        start += n
    return out


def newest_frames(demos: Demonstrations, where: str = "demonstrations") -> np.ndarray:
    """The newest frame of each frame-stacked observation, ``(T, H, W)``, after checking
    that the stacks are exactly what :func:`stack_frames` rebuilds from them (so that a
    saved file loads back as it was)."""
    frames = np.ascontiguousarray(demos.observations[:, -1])
    k = demos.observations.shape[1]
    if not np.array_equal(stack_frames(frames, demos.episode_lengths, k), demos.observations):
        raise UserError(f"{where}: the observations are not stacks of consecutive frames "
                        f"of their episodes (zero before each episode's start); record them "
                        f"from the env with `bcgail demos collect`")
    return frames


def _stacks_from_file(arrays: dict[str, np.ndarray], stack: Any, path: Path) -> np.ndarray:
    """The stacks of a file's stored frames; :class:`UserError` when they cannot be built."""
    frames, lengths = arrays["observations"], arrays["episode_lengths"]
    if not isinstance(stack, int) or isinstance(stack, bool) or not 1 <= stack <= 64:
        raise UserError(f"{path}: frame_stack must be an integer from 1 to 64, got {stack!r}; "
                        "re-create the file with `bcgail demos collect`")
    if frames.dtype != np.uint8 or frames.ndim != 3:
        raise UserError(f"{path}: frame-stacked demos must store uint8 frames (T, H, W), got "
                        f"{frames.dtype} {frames.shape}; re-create the file with "
                        "`bcgail demos collect`")
    if (lengths.dtype != np.int64 or lengths.ndim != 1 or (lengths < 1).any()
            or int(lengths.sum()) != len(frames)):
        raise UserError(f"{path}: episode_lengths do not split the {len(frames)} frames into "
                        "episodes; re-create the file with `bcgail demos collect`")
    return stack_frames(frames, lengths, stack)
