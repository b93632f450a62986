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
from bcgail.nets.policy import ActorCritic, grid_shape, image_shape, obs_categories, space_dims


class Agent:
    """What a trained policy needs to act: the nets and the observation normaliser."""

    def __init__(self, policy: ActorCritic, normalizer: ObservationNormalizer,
                 obs_shape: tuple[int, ...]) -> None:
        self.policy, self.normalizer, self.obs_shape = policy, normalizer, obs_shape

    @classmethod
    def for_spaces(cls, observation_space: gym.Space, action_space: gym.Space,
                   shared: bool = False, encoder: str = "mlp", cnn: str = "small") -> Agent:
        """A freshly initialised agent for these spaces (``encoder``: "mlp" or "conv", the
        latter for 2-D grids of object ids only; uint8 images always get the CNN of size
        ``cnn``, "small" or "authors")."""
        obs_dim, act_dim, discrete = space_dims(observation_space, action_space)
        categories = obs_categories(observation_space)
        image = image_shape(observation_space)
        # The config and training.prepare refuse a bad --encoder before anything is built.
        grid = grid_shape(observation_space)
        policy = ActorCritic(obs_dim, act_dim, discrete, shared=shared, categories=categories,
                             encoder=encoder, grid=grid, image=image, cnn=cnn)
        # Grids of object ids are one-hot encoded by the nets and images scaled to [0, 1]
        # by them: neither is normalised (images also stay uint8, a quarter of the memory).
        return cls(policy, ObservationNormalizer(observation_space.shape,
                                                 enabled=categories is None and image is None),
                   tuple(observation_space.shape))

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
                     "encoder": self.policy.encoder, "cnn": self.policy.cnn or ""},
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
    def from_state_dict(cls, state: dict) -> Agent:
        """A new agent built and filled from :meth:`state_dict` output."""
        spec = state["spec"]
        obs_shape = tuple(spec["obs_shape"])
        encoder = spec.get("encoder", "mlp")
        policy = ActorCritic(spec["obs_dim"], spec["act_dim"], spec["discrete"],
                             shared=spec["shared"], categories=spec.get("categories") or None,
                             encoder=encoder,
                             grid=obs_shape if encoder in GRID_ENCODERS else None,  # type: ignore[arg-type]
                             image=obs_shape if encoder == "cnn" else None,  # type: ignore[arg-type]
                             cnn=spec.get("cnn") or "small")
        agent = cls(policy, ObservationNormalizer(tuple(spec["obs_shape"])),
                    tuple(spec["obs_shape"]))
        agent.load_state_dict(state)
        return agent

    @classmethod
    def load(cls, path: str | Path) -> Agent:
        """Load an agent saved by :meth:`save`; never unpickles arbitrary objects."""
        path = Path(path)
        if not path.is_file():
            raise UserError(f"no policy file at {path}; pass a run or expert directory "
                            "written by `bcgail train` or `bcgail expert train`")
        try:
            state = torch.load(path, map_location="cpu", weights_only=True)
            return cls.from_state_dict(state)
        except Exception as exc:  # noqa: BLE001 - any corrupt or hostile file ends here
            first = str(exc).splitlines()[0] if str(exc) else ""
            raise UserError(f"cannot load policy {path} ({type(exc).__name__}: {first}); "
                            "re-create it with `bcgail train`") from None
