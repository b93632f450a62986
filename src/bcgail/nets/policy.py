"""The actor-critic: a Gaussian (Box) or categorical (Discrete) policy and a value net.

Default is two separate 64-64 tanh MLPs, as in the authors' code; ``shared=True`` gives
the shared trunk with two heads that the paper's text describes.
"""

from __future__ import annotations

import copy
import math
from collections.abc import Callable
from dataclasses import dataclass

import gymnasium as gym
import numpy as np
import torch
from torch import nn
from torch.distributions import Categorical, Normal

from bcgail.config import ENCODERS
from bcgail.nets import lookup_mlp
from bcgail.nets.cnn import CNN_SIZES, ImageEncoder
from bcgail.nets.grid import GridConv, PairedGridConv
from bcgail.nets.lookup import EgoFeatures, IndexedGrids
from bcgail.nets.lookup_mlp import LookupNet
from bcgail.nets.mlp import (ACTIVATIONS, OneHot, mlp, numpy_forward, numpy_layers,
                             one_hot_numpy)

LOG_2PI = math.log(2 * math.pi)

# A user's own network for the policy and the value: ``net(in_dim, out_dim)`` returns an
# ``nn.Module`` from ``(batch, in_dim)`` to ``(batch, out_dim)`` (bcgail.train(net=...)).
NetFactory = Callable[[int, int], nn.Module]


def image_shape(observation_space: gym.Space) -> tuple[int, int, int] | None:
    """``(C, H, W)`` when observations are uint8 images (stacked frames), else None.

    The nets read them with a CNN (:mod:`bcgail.nets.cnn`), scaled to [0, 1]; they never
    go through the running mean / std filter.
    """
    if (isinstance(observation_space, gym.spaces.Box) and observation_space.dtype == np.uint8
            and len(observation_space.shape) == 3):
        c, h, w = observation_space.shape
        return int(c), int(h), int(w)
    return None


def obs_categories(observation_space: gym.Space) -> int | None:
    """Number of object ids when observations are a grid of small non-negative integers
    (the nets one-hot them instead of normalising), else None (images included: their
    uint8 pixels are intensities, not ids)."""
    if image_shape(observation_space) is not None:
        return None
    if (isinstance(observation_space, gym.spaces.Box)
            and np.issubdtype(observation_space.dtype, np.integer)
            and np.all(observation_space.low == 0)):
        return int(np.max(observation_space.high)) + 1
    return None


def grid_shape(observation_space: gym.Space) -> tuple[int, int] | None:
    """``(H, W)`` when observations are a 2-D grid of object ids, else None."""
    if obs_categories(observation_space) is not None and len(observation_space.shape) == 2:
        return int(observation_space.shape[0]), int(observation_space.shape[1])
    return None


def space_dims(observation_space: gym.Space, action_space: gym.Space) -> tuple[int, int, bool]:
    """Flat observation size, action size (or number of actions) and whether it is discrete."""
    obs_dim = int(np.prod(observation_space.shape))
    if isinstance(action_space, gym.spaces.Discrete):
        return obs_dim, int(action_space.n), True
    if isinstance(action_space, gym.spaces.Box) and len(action_space.shape) == 1:
        return obs_dim, int(action_space.shape[0]), False
    raise ValueError(f"unsupported action space {action_space}; use Box (1-D) or Discrete")


class ActorCritic(nn.Module):
    """Policy and value function over flat, already-normalised observations.

    Args:
        obs_dim: flat observation size.
        act_dim: action size (Box) or number of actions (Discrete).
        discrete: categorical head instead of a Gaussian one.
        hidden: hidden layer sizes.
        shared: one trunk for both heads instead of two separate nets.
        categories: observations are ``obs_dim`` integer ids in ``[0, categories)``,
            one-hot encoded before the first layer.
        encoder: "mlp" (the inputs, one-hot if categorical, go straight to the MLPs),
            "conv" or "ego" (a :class:`GridConv` over the one-hot grid or its egocentric
            view before each net; one shared by both when ``shared``), or "ego-mlp" (the
            MLPs read the egocentric view, their first layer an :class:`EgoFeatures`
            lookup).
        grid: the grid's ``(H, W)``; needed by the grid encoders.
        image: one uint8 image observation's ``(C, H, W)``: the "cnn" encoder (set by
            itself here; ``encoder`` must be "mlp" or "cnn").
        cnn: the CNN's size for images, "small" or "authors" (:mod:`bcgail.nets.cnn`).
        activation: the MLPs' activation between layers, a key of
            :data:`bcgail.nets.mlp.ACTIVATIONS`.
        net: the user's own policy and value networks in place of the MLPs
            (:data:`NetFactory`; flat observations only, separate nets): rollouts then
            run them in torch.

    With an image, policy and value share one :class:`ImageEncoder` and each has a linear
    head on its features, as the authors' CNNBase (pytorch-a2c-ppo-acktr); ``hidden`` and
    ``shared`` do not apply.
    """

    def __init__(self, obs_dim: int, act_dim: int, discrete: bool = False,
                 hidden: tuple[int, ...] = (64, 64), shared: bool = False,
                 categories: int | None = None, encoder: str = "mlp",
                 grid: tuple[int, int] | None = None,
                 image: tuple[int, int, int] | None = None, cnn: str = "small",
                 activation: str = "tanh", net: NetFactory | None = None) -> None:
        super().__init__()
        if net is not None and (encoder != "mlp" or shared or image is not None):
            raise ValueError("a custom net reads flat observations with separate policy and "
                             "value nets: use encoder 'mlp', no shared trunk, no images")
        if image is not None:
            if encoder not in ("mlp", "cnn"):
                raise ValueError(f"image observations take the cnn encoder, not {encoder!r}")
            if cnn not in CNN_SIZES:
                raise ValueError(f"unknown cnn {cnn!r}; choose one of {CNN_SIZES}")
            encoder = "cnn"
        self.obs_dim, self.act_dim, self.discrete, self.shared = obs_dim, act_dim, discrete, shared
        self.categories, self.encoder, self.grid = categories, encoder, grid
        self.image, self.cnn = image, (cnn if image is not None else None)
        self.hidden, self.activation, self.custom_net = tuple(hidden), activation, net is not None
        act = ACTIVATIONS[activation]
        if encoder == "cnn":
            if image is None or image[0] * image[1] * image[2] != obs_dim:
                raise ValueError("the cnn encoder needs uint8 image observations (C, H, W)")
            encode = ImageEncoder(image, cnn)
            self.encode = self.value_encode = encode
            self.actor = mlp([encode.out_dim, act_dim], out_gain=0.01)
            self.critic = mlp([encode.out_dim, 1], out_gain=1.0)
        elif encoder in ("conv", "ego"):
            if categories is None or grid is None or grid[0] * grid[1] != obs_dim:
                raise ValueError(f"the {encoder} encoder needs a 2-D grid of object ids")
            ego = encoder == "ego"
            conv = GridConv(grid, categories, egocentric=ego)
            self.encode: nn.Module = conv
            # Separate by default: value regression on noisy Monte-Carlo returns through
            # a shared encoder held in-framework BC on 8x8 at 4 % success.
            self.value_encode: nn.Module = conv if shared else GridConv(grid, categories,
                                                                          egocentric=ego)
            sizes = [conv.out_dim, *hidden]
        elif encoder == "ego-mlp":
            if categories is None or grid is None or grid[0] * grid[1] != obs_dim:
                raise ValueError("the ego-mlp encoder needs a 2-D grid of object ids")
            features = EgoFeatures(grid, categories, hidden[0])
            self.encode = features
            self.value_encode = features if shared else EgoFeatures(grid, categories,
                                                                    hidden[0])
            sizes = list(hidden)  # the lookup is the first hidden layer
        elif encoder == "mlp":
            self.encode = OneHot(categories) if categories else nn.Identity()
            self.value_encode = self.encode  # stateless: nothing to share or separate
            sizes = [obs_dim * (categories or 1), *hidden]
        else:
            raise ValueError(f"unknown encoder {encoder!r}; choose one of {ENCODERS}")
        if encoder == "cnn":
            pass  # heads built above
        elif net is not None:
            self.actor, self.critic = net(sizes[0], act_dim), net(sizes[0], 1)
        elif shared:
            trunk = nn.Sequential(*mlp(sizes, act), act())
            self.actor = nn.Sequential(trunk, mlp([hidden[-1], act_dim], out_gain=0.01))
            self.critic = nn.Sequential(trunk, mlp([hidden[-1], 1], out_gain=1.0))
        else:
            self.actor = mlp([*sizes, act_dim], act, out_gain=0.01)
            self.critic = mlp([*sizes, 1], act, out_gain=1.0)
        if not discrete:
            self.log_std = nn.Parameter(torch.zeros(act_dim))
        # The written-out path's view of the nets, found once: the modules never change
        # after construction, and evaluate() and the rollouts ask for it every call.
        self._lookup_nets = self._find_lookup_nets()

    def distribution(self, obs: torch.Tensor) -> Normal | Categorical:
        """The action distribution at ``obs``."""
        return self._distribution_at(self.encode(obs))

    def evaluate(self, obs: torch.Tensor, actions: torch.Tensor
                 ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """(log-probability of ``actions``, entropy, value) per row, what
        :meth:`log_prob_entropy` and :meth:`value` give; the shared CNN of image nets
        runs once for both (it is most of a minibatch's cost), and so do the lookups'
        row indices (through :mod:`bcgail.nets.lookup_mlp` where :meth:`lookup_nets`
        gives the nets)."""
        nets = self.lookup_nets()
        if nets is not None:
            rows = self.encode.lookup.rows_of(obs)  # type: ignore[union-attr]
            logp, entropy = lookup_mlp.log_prob_entropy(nets[0], rows, actions)
            return logp, entropy, lookup_mlp.value(nets[1], rows)
        if self.encoder == "ego-mlp":
            features, value_features = self.ego_features(obs)
            logp, entropy = self._log_prob_entropy_of(self._distribution_at(features),
                                                      actions)
            return logp, entropy, self.critic(value_features).squeeze(-1)
        if self.encoder != "cnn":
            return (*self.log_prob_entropy(obs, actions), self.value(obs))
        features = self.encode(obs)
        logp, entropy = self._log_prob_entropy_of(self._distribution_at(features), actions)
        return logp, entropy, self.critic(features).squeeze(-1)

    def lookup_nets(self) -> tuple[LookupNet, LookupNet] | None:
        """(policy, value) as :class:`LookupNet` for a discrete ``ego-mlp`` net with
        separate policy and value nets (the grid world's default), else None.

        :meth:`evaluate`, :meth:`log_prob_entropy` and :meth:`value` then compute through
        :mod:`bcgail.nets.lookup_mlp` (each net one autograd node, 1.3-1.6x faster per
        minibatch); :meth:`distribution` keeps the autograd ops, the same values up to
        float32 rounding.
        """
        return self._lookup_nets

    def _find_lookup_nets(self) -> tuple[LookupNet, LookupNet] | None:
        if self.encoder != "ego-mlp" or self.shared or not self.discrete:
            return None
        assert isinstance(self.encode, EgoFeatures) and isinstance(self.value_encode,
                                                                    EgoFeatures)
        return LookupNet.of(self.encode, self.actor), LookupNet.of(self.value_encode,
                                                                    self.critic)

    def ego_features(self, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(policy features, value features) of an ``ego-mlp`` net: both lookups read the
        same table rows, found once."""
        encode, value_encode = self.encode, self.value_encode
        assert isinstance(encode, EgoFeatures) and isinstance(value_encode, EgoFeatures)
        rows = encode.lookup.rows_of(obs)
        features = encode.from_indices(rows)
        if value_encode is encode:  # shared
            return features, features
        return features, value_encode.from_indices(rows)

    def indexed(self, obs: torch.Tensor) -> torch.Tensor | IndexedGrids:
        """``obs`` as the nets read it minibatch after minibatch: an ``ego-mlp`` net's
        grids with their lookup rows found once (:class:`IndexedGrids`; the same values
        as from ``obs`` itself), any other net's ``obs`` unchanged."""
        if self.encoder != "ego-mlp":
            return obs
        assert isinstance(self.encode, EgoFeatures)
        return IndexedGrids.of(obs, self.encode.lookup)

    def _distribution_at(self, features: torch.Tensor) -> Normal | Categorical:
        out = self.actor(features)
        # No argument validation: it costs time on every minibatch, and non-finite values
        # are caught once per iteration by the loop, which stops the run cleanly.
        if self.discrete:
            return Categorical(logits=out, validate_args=False)
        return Normal(out, self.log_std.exp().expand_as(out), validate_args=False)

    def log_prob_entropy(self, obs: torch.Tensor, actions: torch.Tensor
                         ) -> tuple[torch.Tensor, torch.Tensor]:
        """Log-probability of ``actions`` and the entropy, one value per row."""
        nets = self.lookup_nets()
        if nets is not None:
            rows = self.encode.lookup.rows_of(obs)  # type: ignore[union-attr]
            return lookup_mlp.log_prob_entropy(nets[0], rows, actions)
        return self._log_prob_entropy_of(self.distribution(obs), actions)

    def _log_prob_entropy_of(self, dist: Normal | Categorical, actions: torch.Tensor
                             ) -> tuple[torch.Tensor, torch.Tensor]:
        if self.discrete:
            return dist.log_prob(actions.long().reshape(-1)), dist.entropy()
        return dist.log_prob(actions).sum(-1), dist.entropy().sum(-1)

    def value(self, obs: torch.Tensor) -> torch.Tensor:
        """State value, one per row."""
        nets = self.lookup_nets()
        if nets is not None:
            return lookup_mlp.value(nets[1], self.encode.lookup.rows_of(obs))  # type: ignore[union-attr]
        return self.critic(self.value_encode(obs)).squeeze(-1)

    def snapshot(self, reuse: NumpyPolicy | TorchPolicy | None = None
                 ) -> NumpyPolicy | TorchPolicy:
        """A frozen copy of the current weights for rollouts: NumPy for MLPs (several
        times cheaper per call than torch at these sizes), torch for convolutions.

        ``reuse``: an earlier snapshot of this policy that nothing else holds (the
        loop's last rollout's), given the current weights in place, the same numbers as
        a new copy. For a 12x12 lookup net that is about 0.3 ms against 3.4 ms for the
        deep copy, in every iteration.
        """
        log_std = (None if self.discrete
                   else self.log_std.detach().cpu().numpy().astype(np.float32))
        # (Not one with a paired convolution: it holds the two encoders' weights joined.)
        if (isinstance(reuse, TorchPolicy) and type(reuse.net) is type(self)
                and reuse.paired is None):
            target = dict(reuse.net.named_parameters())
            if target.keys() == dict(self.named_parameters()).keys():
                with torch.no_grad():
                    for name, param in self.named_parameters():
                        target[name].copy_(param)
                    for mine, theirs in zip(reuse.net.buffers(), self.buffers(), strict=True):
                        mine.copy_(theirs)
                reuse.log_std = log_std
                return reuse
        if self.encoder in ("cnn", "ego-mlp") or self.custom_net:
            # A shared CNN, or lookups: TorchPolicy computes both heads' features once; a
            # user's own net may hold anything, so it runs as it is.
            return TorchPolicy(copy.deepcopy(self).requires_grad_(False), log_std,
                               self.discrete, None)
        if self.encoder in ("conv", "ego"):
            net = copy.deepcopy(self).requires_grad_(False)
            # Separate encoders: both run as one convolution per layer in rollouts.
            paired = None if self.shared else PairedGridConv(net.encode, net.value_encode)
            return TorchPolicy(net, log_std, self.discrete, paired)
        return NumpyPolicy(numpy_layers(self.actor), numpy_layers(self.critic),
                           log_std, self.discrete, self.categories)


def sample_actions(out: np.ndarray, log_std: np.ndarray | None, discrete: bool,
                   rng: np.random.Generator, deterministic: bool
                   ) -> tuple[np.ndarray, np.ndarray]:
    """Actions and their log-probabilities from the actor's output (logits or means)."""
    if discrete:
        logits = out - out.max(axis=-1, keepdims=True)
        logp_all = logits - np.log(np.exp(logits).sum(axis=-1, keepdims=True))
        if deterministic:
            action = logp_all.argmax(axis=-1)
        else:
            # Gumbel-max: one vectorised draw instead of a per-row choice.
            action = (logp_all + rng.gumbel(size=logp_all.shape)).argmax(axis=-1)
        logp = np.take_along_axis(logp_all, action[:, None], axis=-1)[:, 0]
        return action, logp.astype(np.float32)
    assert log_std is not None
    if deterministic:
        return out, np.zeros(out.shape[0], dtype=np.float32)
    noise = rng.standard_normal(out.shape, dtype=np.float32)
    action = out + np.exp(log_std) * noise
    logp = -0.5 * (noise**2).sum(-1) - log_std.sum() - 0.5 * out.shape[-1] * LOG_2PI
    return action, logp.astype(np.float32)


@dataclass
class NumpyPolicy:
    """Frozen NumPy copy of an :class:`ActorCritic`, evaluated once per env step."""

    actor_layers: list
    critic_layers: list
    log_std: np.ndarray | None
    discrete: bool
    categories: int | None = None

    def _encode(self, obs: np.ndarray) -> np.ndarray:
        return one_hot_numpy(obs, self.categories) if self.categories else obs

    def act(self, obs: np.ndarray, rng: np.random.Generator, deterministic: bool = False
            ) -> tuple[np.ndarray, np.ndarray]:
        """Sample actions for a batch of normalised observations; return (action, logp)."""
        out = numpy_forward(self.actor_layers, self._encode(obs))
        return sample_actions(out, self.log_std, self.discrete, rng, deterministic)

    def value(self, obs: np.ndarray) -> np.ndarray:
        """State values for a batch of normalised observations."""
        return numpy_forward(self.critic_layers, self._encode(obs))[..., 0]

    def act_value(self, obs: np.ndarray, rng: np.random.Generator
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(action, logp, value) for a batch: :meth:`act` then :meth:`value`."""
        action, logp = self.act(obs, rng)
        return action, logp, self.value(obs)


@dataclass
class TorchPolicy:
    """Frozen copy of an :class:`ActorCritic` with a convolutional or lookup encoder,
    evaluated in torch without gradients; the same interface as :class:`NumpyPolicy`."""

    net: ActorCritic
    log_std: np.ndarray | None
    discrete: bool
    # the policy's and the value's encoders as one convolution (None: a shared encoder,
    # or lookups)
    paired: PairedGridConv | None = None

    def __post_init__(self) -> None:
        # Where the copied nets live (a GPU run's rollouts run them there): found once,
        # not at every env step; refreshing the weights in place never moves them.
        self.device = next(self.net.parameters()).device

    @torch.no_grad()
    def act_value(self, obs: np.ndarray, rng: np.random.Generator
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(action, logp, value) for a batch: what :meth:`act` then :meth:`value` give,
        with both encoders in one pass when they are separate."""
        x = torch.as_tensor(obs, device=self.device)
        nets = self.net.lookup_nets()
        if nets is not None:  # the numbers evaluate() will compute at these weights
            rows = self.net.encode.lookup.rows_of(x)  # type: ignore[union-attr]
            out = lookup_mlp.output(nets[0], rows).numpy()
            action, logp = sample_actions(out, self.log_std, self.discrete, rng, False)
            return action, logp, lookup_mlp.output(nets[1], rows)[:, 0].numpy()
        if self.net.encoder == "ego-mlp":
            features_pi, features_v = self.net.ego_features(x)
        elif self.paired is None:
            features_pi = features_v = self.net.encode(x)
        else:
            features_pi, features_v = self.paired(x)
        out = self.net.actor(features_pi).cpu().numpy()
        action, logp = sample_actions(out, self.log_std, self.discrete, rng, False)
        return action, logp, self.net.critic(features_v).squeeze(-1).cpu().numpy()

    @torch.no_grad()
    def act(self, obs: np.ndarray, rng: np.random.Generator, deterministic: bool = False
            ) -> tuple[np.ndarray, np.ndarray]:
        """Sample actions for a batch of normalised observations; return (action, logp)."""
        x = torch.as_tensor(obs, device=self.device)
        nets = self.net.lookup_nets()
        if nets is not None:
            out = lookup_mlp.output(nets[0], self.net.encode.lookup.rows_of(x)).numpy()  # type: ignore[union-attr]
        else:
            out = self.net.actor(self.net.encode(x)).cpu().numpy()
        return sample_actions(out, self.log_std, self.discrete, rng, deterministic)

    @torch.no_grad()
    def value(self, obs: np.ndarray) -> np.ndarray:
        """State values for a batch of normalised observations."""
        return self.net.value(torch.as_tensor(obs, device=self.device)).cpu().numpy()
