"""GAIL's discriminator: BCE on logits with a gradient penalty, reward ``softplus(d)``."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
import torch.nn.functional as F

from bcgail.minibatches import minibatch_indices
from bcgail.nets import lookup_critic
from bcgail.nets.cnn import ImagePairNet, ImagePairRows
from bcgail.nets.grid import ActionHead, GridPairNet, StateOnly, egocentric_shape, recentre
from bcgail.nets.lookup import EgoLookupPairNet, IndexedGrids
from bcgail.nets.mlp import mlp, one_hot_float
from bcgail.rewards.base import Pairs


@dataclass
class DiscriminatorConfig:
    """Discriminator settings (method.md section 2)."""

    hidden: int = 100
    lr: float = 1e-3
    batch_size: int = 128
    grad_penalty: float = 10.0
    warmup_iterations: int = 10
    warmup_epochs: int = 100
    epochs: int = 5
    # the policy side of each update is drawn from this many latest rollouts (1: only the
    # current one, as in the authors' code); not kept in checkpoints (a resumed run
    # refills it)
    replay: int = 1


def gradient_penalty(net: torch.nn.Module, expert: torch.Tensor, policy: torch.Tensor,
                     generator: torch.Generator | None = None) -> torch.Tensor:
    """``mean((||grad_x d(x_mix)|| - 1)^2)`` at random mixes of expert and policy inputs."""
    # Drawn on the CPU (the run's generator), then moved: the same draws on any device.
    u = torch.rand(expert.shape[0], 1, generator=generator).to(expert.device)
    if isinstance(net, EgoLookupPairNet):  # rows of ids: the net mixes after its lookup
        return net.gradient_penalty(expert, policy, u)
    mix = (u * expert + (1 - u) * policy).requires_grad_(True)
    out = net(mix)
    (grad,) = torch.autograd.grad(out.sum(), mix, create_graph=True)
    return ((grad.norm(dim=1) - 1) ** 2).mean()


def add_spectral_norm(net: torch.nn.Module) -> None:
    """Spectral normalisation (one power iteration per forward, torch's parametrisation) of
    the weight of every linear and convolutional layer in ``net``, in place."""
    from torch.nn.utils.parametrizations import spectral_norm

    for module in list(net.modules()):
        weight = getattr(module, "weight", None)
        if isinstance(weight, torch.nn.Parameter) and weight.dim() >= 2:
            spectral_norm(module)


def discriminator_loss(logits_expert: torch.Tensor, logits_policy: torch.Tensor
                       ) -> torch.Tensor:
    """Binary cross-entropy on logits: expert label 1, policy label 0.

    Written with softplus, ``-log D = softplus(-d)`` and ``-log(1 - D) = softplus(d)``,
    which stays finite for any logit.
    """
    return F.softplus(-logits_expert).mean() + F.softplus(logits_policy).mean()


def action_tensor(pairs: Pairs, n_actions: int | None) -> torch.Tensor:
    """The pairs' actions as float rows (one-hot when ``n_actions`` is given)."""
    if n_actions is not None:
        return one_hot_float(torch.as_tensor(pairs.actions).reshape(-1), n_actions)
    return torch.as_tensor(pairs.actions, dtype=torch.float32).reshape(len(pairs), -1)


def pairs_tensor(pairs: Pairs, n_actions: int | None, obs_categories: int | None = None,
                 egocentric: tuple[int, int] | None = None) -> torch.Tensor:
    """Concatenate flat states with actions (one-hot when ``n_actions`` is given; states
    one-hot too when they are grids of ``obs_categories`` object ids). ``egocentric``: the
    grids' ``(H, W)``, to one-hot their egocentric views instead (:func:`recentre`, one
    more id for "outside")."""
    if obs_categories is not None:  # the ids as they are: no float copy before the lookup
        ids = torch.as_tensor(pairs.obs).reshape(len(pairs), -1)
        if egocentric is not None:
            ids = recentre(ids, egocentric, obs_categories)
            obs_categories += 1
        obs = one_hot_float(ids, obs_categories).flatten(1)
    else:
        obs = torch.as_tensor(pairs.obs, dtype=torch.float32).reshape(len(pairs), -1)
    return torch.cat([obs, action_tensor(pairs, n_actions)], dim=1)


# Rows per forward pass when a discriminator scores all of a rollout's (or the expert's)
# image pairs: bounds the float copy and the activations, not the result.
IMAGE_CHUNK = 512


class GAILDiscriminator:
    """The adversarial reward model of GAIL.

    Args:
        obs_dim: flat state size.
        act_dim: action size, or the number of actions when ``discrete``.
        discrete: one-hot the actions.
        config: network and schedule settings.
        generator: torch RNG for minibatches and penalty mixes.
        trainable: False freezes the random initial network (the frozen-discriminator
            ablation).
        obs_categories: states are grids of this many object ids, one-hot encoded.
        grid: the grid's ``(H, W)`` to read the one-hot state with a convolution
            (:class:`GridPairNet`) instead of an MLP; needs ``obs_categories``.
        egocentric: read each grid state as its egocentric view (the grid re-centred on
            the agent, :func:`recentre`) with the convolution of ``grid``'s view shape;
            needs ``grid``.
        image: uint8 image states of this ``(C, H, W)``: read by an :class:`ImagePairNet`
            of size ``cnn`` ("small" or "authors"); the pairs then carry uint8 pixels and
            each minibatch is scaled to [0, 1] when it is drawn (:class:`ImagePairRows`).
        action_head: one output per discrete action, ``d(s, a) = net(s)[a]``
            (:class:`ActionHead`), instead of the action joining the net's input; needs
            ``discrete`` and a non-image state.
        state_only: the net reads the state alone, ``d(s, a) = net(s)``
            (:class:`StateOnly`); needs a non-image state.
        lookup: an MLP over the egocentric view whose first layer is a lookup
            (:class:`EgoLookupPairNet`, ``disc_encoder="ego-mlp"``); its rows carry the
            grid's ids, not their one-hot; needs ``grid``, ``obs_categories`` and
            ``action_head``.
        device: where the net and its input rows live ("cpu", "cuda", ...); the lookup
            critic is CPU-only.
        hide_rows: image states only: frame rows from this index on read black (a
            dashboard that gives the expert away).
        shift_pad: image states only: each training minibatch's frames (expert and
            policy) are translated at random by up to this many pixels of the full frame
            (replicate padding, then a crop back to size; 0: no augmentation).
        spectral_norm: spectral normalisation of every weight of the net.
    """

    def __init__(self, obs_dim: int, act_dim: int, discrete: bool, config: DiscriminatorConfig,
                 generator: torch.Generator, trainable: bool = True,
                 obs_categories: int | None = None, grid: tuple[int, int] | None = None,
                 image: tuple[int, int, int] | None = None, cnn: str = "small",
                 action_head: bool = False, state_only: bool = False,
                 egocentric: bool = False, lookup: bool = False,
                 device: str | torch.device = "cpu", hide_rows: int | None = None,
                 shift_pad: int = 0, spectral_norm: bool = False) -> None:
        self.device = torch.device(device)
        if (hide_rows is not None or shift_pad) and image is None:
            raise ValueError("hide_rows and shift_pad apply to image states only")
        self.hide_rows, self.shift_pad = hide_rows, shift_pad
        if lookup and self.device.type != "cpu":
            raise ValueError("the lookup critic (disc_encoder ego-mlp) runs on the CPU only")
        if lookup and (grid is None or obs_categories is None or not action_head
                       or egocentric):
            raise ValueError("a lookup critic needs a grid of object ids and action_head")
        if egocentric and (grid is None or obs_categories is None):
            raise ValueError("an egocentric critic needs a grid of object ids")
        if action_head and (not discrete or image is not None):
            raise ValueError("action_head needs discrete actions and non-image states")
        if state_only and (image is not None or action_head):
            raise ValueError("state_only needs non-image states and no action_head")
        self.config, self.generator, self.trainable = config, generator, trainable
        self.n_actions = act_dim if discrete else None
        self.obs_categories = obs_categories
        self.image = image
        self.egocentric = grid if egocentric else None
        self.lookup = lookup
        if egocentric:
            assert grid is not None and obs_categories is not None
            # The net reads the view: its shape and one more id ("outside").
            grid, obs_categories = egocentric_shape(grid), obs_categories + 1
            obs_dim = grid[0] * grid[1]
        h = config.hidden
        state_dim = obs_dim * (obs_categories or 1)  # the flat (one-hot) state's width
        self.net: torch.nn.Module
        if lookup:
            assert grid is not None and obs_categories is not None
            self.net = EgoLookupPairNet(grid, obs_categories, act_dim, h)
        elif image is not None:
            self.net = ImagePairNet(image, act_dim, h, cnn)
        elif grid is not None:
            assert obs_categories is not None, "a grid critic needs categorical states"
            self.net = GridPairNet(grid, obs_categories, act_dim, h, action_head, state_only)
        elif state_only:
            self.net = StateOnly(mlp([state_dim, h, h, 1]), state_dim)
        elif action_head:
            self.net = ActionHead(mlp([state_dim, h, h, act_dim]), state_dim)
        else:
            self.net = mlp([state_dim + act_dim, h, h, 1])
        if spectral_norm:
            add_spectral_norm(self.net)
        self.net.to(self.device)
        self.optimizer = torch.optim.Adam(self.net.parameters(), lr=config.lr, fused=True)
        self._expert_cache: tuple[Pairs, torch.Tensor] | None = None
        self._replay: list[torch.Tensor] = []

    def epochs_at(self, iteration: int) -> int:
        """Discriminator epochs after rollout ``iteration`` (more during the warm-up)."""
        cfg = self.config
        return cfg.warmup_epochs if iteration < cfg.warmup_iterations else cfg.epochs

    def update(self, policy: Pairs, expert: Pairs | None, iteration: int) -> dict[str, float]:
        """Train for this iteration's epochs; one epoch pairs expert and policy minibatches."""
        assert expert is not None, "GAIL needs expert pairs"
        x_now, x_e = self._inputs(policy), self._expert_inputs(expert)
        # Metrics (and the Wasserstein centre) on at most as many expert rows as policy
        # rows, evenly spaced: the grid world's 11k one-hot expert pairs through the
        # critic each iteration cost more than its training steps did.
        stride = max(1, len(x_e) // len(x_now))
        if not self.trainable:
            return self.summary(x_e[::stride], x_now)
        x_p = x_now
        if self.config.replay > 1:
            if isinstance(x_now, ImagePairRows):
                raise ValueError("a replay of rollouts needs flat (non-image) pairs")
            self._replay = [*self._replay, x_now][-self.config.replay:]
            if isinstance(x_now, IndexedGrids):
                x_p = IndexedGrids.of(torch.cat([x.ids for x in self._replay]),
                                      self.net.lookup)  # type: ignore[arg-type]
            else:
                x_p = torch.cat(self._replay)  # type: ignore[arg-type]
        # Equal-sized expert and policy minibatches (the penalty mixes them row by row).
        bs = min(self.config.batch_size, len(x_p), len(x_e))
        written_out = self._written_out()
        total = torch.zeros((), device=self.device)
        steps = 0
        for _ in range(self.epochs_at(iteration)):
            # One pass over the smaller side: zip stops at its last full minibatch.
            batches_p = minibatch_indices(len(x_p), bs, self.generator)
            batches_e = minibatch_indices(len(x_e), bs, self.generator)
            for idx_p, idx_e in zip(batches_p, batches_e):
                e, p = x_e[idx_e], x_p[idx_p]
                if self.shift_pad:
                    e, p = self._shift(e), self._shift(p)  # type: ignore[arg-type]
                if written_out:
                    # The same loss and gradient as below, to float32 rounding, without
                    # autograd's double backward (bcgail.nets.lookup_critic).
                    u = torch.rand(e.shape[0], 1, generator=self.generator)
                    self.optimizer.zero_grad(set_to_none=True)
                    loss = lookup_critic.bce_penalty_backward(
                        self.net, e, p, u, self.config.grad_penalty)  # type: ignore[arg-type]
                    self.optimizer.step()
                    total += loss
                    steps += 1
                    continue
                if isinstance(self.net, EgoLookupPairNet):
                    # The same values as below (the mixes' draw comes first here, and
                    # nothing else draws in between), each side's lookup done once.
                    u = torch.rand(e.shape[0], 1, generator=self.generator)
                    d_e, d_p, penalty = self.net.logits_and_penalty(e, p, u)
                else:
                    d_e, d_p, penalty = self.net(e), self.net(p), None
                loss = self.loss(d_e, d_p)
                extra = self.expert_extra_loss(e)
                if extra is not None:
                    loss = loss + extra
                if penalty is None:
                    penalty = gradient_penalty(self.net, e, p, self.generator)
                loss = loss + self.config.grad_penalty * penalty
                self.optimizer.zero_grad(set_to_none=True)
                loss.backward()
                self.optimizer.step()
                total += loss.detach()
                steps += 1
        return {"disc_loss": float(total) / max(steps, 1),
                **self.summary(x_e[::stride], x_now)}

    def _shift(self, rows: torch.Tensor) -> torch.Tensor:
        """Float image rows ``[frames, action]`` with each row's frames translated by a
        random offset of up to ``shift_pad`` full-frame pixels (in the net's pooled frames,
        ``ceil(shift_pad / pool)``), edges replicated; the actions are kept."""
        net: ImagePairNet = self.net  # type: ignore[assignment]
        c, h, w = net.shape
        pad = -(-self.shift_pad // net.pool)
        frames = rows[:, :net.state_dim].reshape(-1, c, h, w)
        padded = F.pad(frames, (pad, pad, pad, pad), mode="replicate")
        # One offset per row, from the run's generator: reproducible.
        dy, dx = torch.randint(0, 2 * pad + 1, (2, len(rows)), generator=self.generator)
        ys = (dy[:, None] + torch.arange(h)).to(rows.device)  # (B, h) source rows
        xs = (dx[:, None] + torch.arange(w)).to(rows.device)
        batch = torch.arange(len(rows), device=rows.device)[:, None, None]
        shifted = padded.permute(0, 2, 3, 1)[batch, ys[:, :, None], xs[:, None, :]]
        return torch.cat([shifted.permute(0, 3, 1, 2).reshape(len(rows), -1),
                          rows[:, net.state_dim:]], dim=1)

    def _written_out(self) -> bool:
        # A lookup critic under GAIL's own loss (not a subclass's) has its gradient
        # written out; any other net or loss goes through autograd.
        cls = type(self)
        return (isinstance(self.net, EgoLookupPairNet) and len(self.net.rest) == 3
                and cls.loss is GAILDiscriminator.loss
                and cls.expert_extra_loss is GAILDiscriminator.expert_extra_loss)

    def loss(self, logits_expert: torch.Tensor, logits_policy: torch.Tensor) -> torch.Tensor:
        """The loss of one minibatch pair, before the gradient penalty (BCE here)."""
        return discriminator_loss(logits_expert, logits_policy)

    def expert_extra_loss(self, expert_rows: torch.Tensor) -> torch.Tensor | None:
        """A further loss term on the expert minibatch's rows; None (GAIL's: none)."""
        return None

    def _inputs(self, pairs: Pairs) -> torch.Tensor | ImagePairRows | IndexedGrids:
        if self.image is not None:
            if pairs.obs.dtype != np.uint8:
                raise ValueError("an image discriminator needs the uint8 pixels, unfiltered")
            frames = np.ascontiguousarray(pairs.obs)
            if self.hide_rows is not None:
                frames = frames.reshape(len(pairs), *self.image).copy()
                frames[:, :, self.hide_rows:, :] = 0
            pixels = torch.from_numpy(frames).reshape(len(pairs), -1)
            net: ImagePairNet = self.net  # type: ignore[assignment]
            return ImagePairRows.from_pixels(
                pixels.to(self.device), action_tensor(pairs, self.n_actions).to(self.device),
                self.image, net.pool)
        if self.lookup:
            ids = torch.as_tensor(pairs.obs, dtype=torch.float32).reshape(len(pairs), -1)
            # Their table rows found once for the iteration's minibatches and summary.
            return IndexedGrids.of(torch.cat([ids, action_tensor(pairs, self.n_actions)], dim=1),
                                   self.net.lookup)  # type: ignore[arg-type]
        return pairs_tensor(pairs, self.n_actions, self.obs_categories,
                            self.egocentric).to(self.device)

    def _net_all(self, x: torch.Tensor | ImagePairRows | IndexedGrids) -> torch.Tensor:
        """The net on every row of ``x``; image rows in chunks of :data:`IMAGE_CHUNK`."""
        if isinstance(x, ImagePairRows):
            return torch.cat([self.net(x.floats(slice(i, i + IMAGE_CHUNK)))
                              for i in range(0, len(x), IMAGE_CHUNK)])
        return self.net(x)

    def _expert_inputs(self, expert: Pairs) -> torch.Tensor | ImagePairRows | IndexedGrids:
        # The loop hands over the same Pairs object while its filter is static: encode
        # those pairs once instead of every iteration.
        if self._expert_cache is None or self._expert_cache[0] is not expert:
            self._expert_cache = (expert, self._inputs(expert))
        return self._expert_cache[1]

    @torch.no_grad()
    def summary(self, x_e: torch.Tensor, x_p: torch.Tensor) -> dict[str, float]:
        """Metrics after this iteration's training, on all expert and policy inputs: the
        share of each side classified right, and the gap between their mean logits (how
        far apart the discriminator holds them; it says more than the accuracies once
        both are near 1)."""
        d_e, d_p = self._net_all(x_e), self._net_all(x_p)
        return {"disc_acc_expert": float((d_e > 0).float().mean()),
                "disc_acc_policy": float((d_p < 0).float().mean()),
                "critic_gap": float(d_e.mean() - d_p.mean())}

    @torch.no_grad()
    def logits(self, pairs: Pairs) -> torch.Tensor:
        """Discriminator logits ``d(s, a)``."""
        return self._net_all(self._inputs(pairs)).squeeze(-1)

    def reward(self, policy: Pairs, env_rewards: np.ndarray) -> np.ndarray:
        """``-log(1 - D(s, a)) = softplus(d(s, a))``."""
        return F.softplus(self.logits(policy)).cpu().numpy().astype(np.float32)

    def state_dict(self) -> dict:
        """Network and optimiser state."""
        return {"net": self.net.state_dict(), "optimizer": self.optimizer.state_dict()}

    def load_state_dict(self, state: dict) -> None:
        """Restore what :meth:`state_dict` returned."""
        self.net.load_state_dict(state["net"])
        self.optimizer.load_state_dict(state["optimizer"])
