"""An agent = actor-critic + its observation filter; saved as weights only."""

from __future__ import annotations

from pathlib import Path

import gymnasium as gym
import numpy as np
import torch

from bcgail.checkpoint import save_torch_atomic
from bcgail.config import GRID_ENCODERS
from bcgail.errors import UserError
from bcgail.nets.normalizer import ObservationNormalizer
from bcgail.nets.policy import (ActorCritic, NetFactory, grid_shape, image_shape,
                                obs_categories, space_dims)


class Agent:
    """What a trained policy needs to act: the nets and the observation normaliser.

    ``action_bounds``: the (low, high) of a Box action space, which actions are clipped
    to before they reach the env; None for discrete actions (or a policy saved before
    the bounds were recorded).
    """

    def __init__(self, policy: ActorCritic, normalizer: ObservationNormalizer,
                 obs_shape: tuple[int, ...],
                 action_bounds: tuple[np.ndarray, np.ndarray] | None = None) -> None:
        self.policy, self.normalizer, self.obs_shape = policy, normalizer, obs_shape
        self.action_bounds = action_bounds

    @classmethod
    def for_spaces(cls, observation_space: gym.Space, action_space: gym.Space,
                   shared: bool = False, encoder: str = "mlp", cnn: str = "small",
                   hidden: tuple[int, ...] = (64, 64), activation: str = "tanh",
                   net: NetFactory | None = None) -> Agent:
        """A freshly initialised agent for these spaces (``encoder``: "mlp" or "conv", the
        latter for 2-D grids of object ids only; uint8 images always get the CNN of size
        ``cnn``, "small" or "authors"); ``hidden`` and ``activation`` shape the MLPs and
        ``net`` replaces them with the user's own (:data:`NetFactory`)."""
        obs_dim, act_dim, discrete = space_dims(observation_space, action_space)
        categories = obs_categories(observation_space)
        image = image_shape(observation_space)
        # The config and training.prepare refuse a bad --encoder before anything is built.
        grid = grid_shape(observation_space)
        policy = ActorCritic(obs_dim, act_dim, discrete, shared=shared, categories=categories,
                             encoder=encoder, grid=grid, image=image, cnn=cnn,
                             hidden=tuple(hidden), activation=activation, net=net)
        bounds = None
        if isinstance(action_space, gym.spaces.Box):
            bounds = (np.asarray(action_space.low, np.float32),
                      np.asarray(action_space.high, np.float32))
        # Grids of object ids are one-hot encoded by the nets and images scaled to [0, 1]
        # by them: neither is normalised (images also stay uint8, a quarter of the memory).
        return cls(policy, ObservationNormalizer(observation_space.shape,
                                                 enabled=categories is None and image is None),
                   tuple(observation_space.shape), bounds)

    def normalize_flat(self, obs: np.ndarray) -> np.ndarray:
        """Normalised observations flattened to ``(batch, obs_dim)``."""
        return self.normalizer(obs).reshape(len(obs), -1)

    def state_dict(self) -> dict:
        """Weights and filter statistics as tensors and plain values (weights_only-safe)."""
        norm = self.normalizer.state_dict()
        return {
            "policy": self.policy.state_dict(),
            "obs_norm": {"mean": torch.as_tensor(norm["mean"]), "var": torch.as_tensor(norm["var"]),
                         "count": float(norm["count"]), "frozen": bool(norm["frozen"]),
                         "enabled": bool(norm["enabled"])},
            "spec": {"obs_shape": list(self.obs_shape), "obs_dim": self.policy.obs_dim,
                     "act_dim": self.policy.act_dim, "discrete": self.policy.discrete,
                     "shared": self.policy.shared, "categories": self.policy.categories or 0,
                     "encoder": self.policy.encoder, "cnn": self.policy.cnn or "",
                     "hidden": list(self.policy.hidden), "activation": self.policy.activation,
                     "custom_net": self.policy.custom_net,
                     **({} if self.action_bounds is None else {
                         "action_low": self.action_bounds[0].tolist(),
                         "action_high": self.action_bounds[1].tolist()})},
        }

    def save(self, path: str | Path) -> None:
        """Write the agent's weights to ``path`` atomically."""
        save_torch_atomic(path, self.state_dict())  # a full disk: one error line

    def load_state_dict(self, state: dict) -> None:
        """Restore weights and filter statistics from :meth:`state_dict` output."""
        self.policy.load_state_dict(state["policy"])
        on = state["obs_norm"]
        self.normalizer.load_state_dict({
            "mean": np.asarray(on["mean"]), "var": np.asarray(on["var"]),
            "count": np.array(on["count"]), "frozen": on["frozen"], "enabled": on["enabled"]})

    @classmethod
    def from_state_dict(cls, state: dict, net: NetFactory | None = None) -> Agent:
        """A new agent built and filled from :meth:`state_dict` output (``net``: the
        factory of a policy trained with the user's own network)."""
        spec = state["spec"]
        if spec.get("custom_net") and net is None:
            raise UserError("this policy was trained with a custom network; load it with "
                            "bcgail.load_policy(run_dir, net=FACTORY), the same factory "
                            "as in training")
        obs_shape = tuple(spec["obs_shape"])
        encoder = spec.get("encoder", "mlp")
        policy = ActorCritic(spec["obs_dim"], spec["act_dim"], spec["discrete"],
                             shared=spec["shared"], categories=spec.get("categories") or None,
                             encoder=encoder,
                             grid=obs_shape if encoder in GRID_ENCODERS else None,  # type: ignore[arg-type]
                             image=obs_shape if encoder == "cnn" else None,  # type: ignore[arg-type]
                             cnn=spec.get("cnn") or "small",
                             hidden=tuple(spec.get("hidden", (64, 64))),
                             activation=spec.get("activation", "tanh"),
                             net=net if spec.get("custom_net") else None)
        bounds = None
        if "action_low" in spec:
            bounds = (np.asarray(spec["action_low"], np.float32),
                      np.asarray(spec["action_high"], np.float32))
        agent = cls(policy, ObservationNormalizer(tuple(spec["obs_shape"])),
                    tuple(spec["obs_shape"]), bounds)
        agent.load_state_dict(state)
        return agent

    @classmethod
    def load(cls, path: str | Path, net: NetFactory | None = None) -> Agent:
        """Load an agent saved by :meth:`save`; never unpickles arbitrary objects."""
        path = Path(path)
        if not path.is_file():
            raise UserError(f"no policy file at {path}; pass a run or expert directory "
                            "written by `bcgail train` or `bcgail expert train`")
        try:
            state = torch.load(path, map_location="cpu", weights_only=True)
            return cls.from_state_dict(state, net)
        except UserError:
            raise
        except Exception as exc:  # noqa: BLE001 - any corrupt or hostile file ends here
            first = str(exc).splitlines()[0] if str(exc) else ""
            raise UserError(f"cannot load policy {path} ({type(exc).__name__}: {first}); "
                            "re-create it with `bcgail train`") from None
