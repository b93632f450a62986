"""Convolutional encoders for pixel observations (CarRacingFast-v0's 4 stacked grey frames).

Two sizes, chosen by ``TrainConfig.cnn``:

- ``"authors"``: the authors' nets. Policy and value share the Nature-style CNN of
  pytorch-a2c-ppo-acktr (conv 32 8x8/4, 64 4x4/2, 32 3x3/1, then fc 512, ReLU), with a
  linear head each; the discriminator has 4 convolutions of 32, 64, 128 and 256 channels
  (kernel 4, stride 2, ReLU), the action concatenated after them, then 100-100 tanh.
- ``"small"`` (the default): the same layout at a fraction of the cost
  (``benchmarks/carracing_train.py`` measures both). The policy's first convolution has
  a 4x4 kernel at stride 4 (a learned 4x downsampling to 24x24), then two narrow 3x3
  convolutions at stride 2 (8, 16 and 32 channels in all) and fc 256: about 0.75 M
  multiply-adds per frame, against 9.8 M for the authors'. The discriminator trains 5
  epochs per iteration with a gradient penalty (a double backward), so it reads the
  frames averaged 4x4 to 24x24 once per iteration (:class:`ImagePairRows`), and its
  penalty is taken on those; two convolutions (8 channels 2x2/2, 16 3x3/2), then the
  action and 100-100 tanh: about 0.1 M multiply-adds per pair, against 42 M for the
  authors'. A first layer whose stride equals its kernel is a :class:`PatchConv`.

Observations arrive as uint8 (never through the running mean / std filter, which would
blur what a pixel means across frames and cost a float copy of every frame); the nets
cast them and scale them to [0, 1] per minibatch.
"""

from __future__ import annotations

import torch
from torch import nn

from bcgail.nets.mlp import mlp

CNN_SIZES = ("small", "authors")

# (out channels, kernel, stride) of each convolution, for the policy / value encoder and
# for the discriminator; ``pool``: the average-pooling factor applied to the frames first;
# ``features``: the encoder's fully connected layer (None: the flat conv output is used).
SPECS: dict[str, dict[str, dict]] = {
    "authors": {
        "policy": {"pool": 1, "convs": [(32, 8, 4), (64, 4, 2), (32, 3, 1)], "features": 512},
        "disc": {"pool": 1, "convs": [(32, 4, 2), (64, 4, 2), (128, 4, 2), (256, 4, 2)],
                 "features": None},
    },
    "small": {
        "policy": {"pool": 1, "convs": [(8, 4, 4), (16, 3, 2), (32, 3, 2)], "features": 256,
                   "patch": True},
        "disc": {"pool": 4, "convs": [(8, 2, 2), (16, 3, 2)], "features": None,
                 "patch": True},
    },
}

PIXEL_SCALE = 1.0 / 255.0


class PatchConv(nn.Module):
    """A convolution whose stride equals its kernel (non-overlapping patches), as one
    matrix product over the patches: the same function as ``nn.Conv2d(c_in, out, k, k)``
    with the same weight layout, but torch's CPU convolution backward at 4 input channels
    and stride 4 took over half of a small-CNN minibatch, and the product takes a fraction.
    Input ``(B, C, H, W)`` uint8 or float; ``scale`` multiplies the inputs (folded into the
    product, so the full-size frames are never multiplied).
    """

    def __init__(self, c_in: int, out: int, kernel: int, scale: float = 1.0) -> None:
        super().__init__()
        self.kernel, self.scale = kernel, scale
        self.weight = nn.Parameter(torch.empty(out, c_in, kernel, kernel))
        self.bias = nn.Parameter(torch.zeros(out))
        nn.init.orthogonal_(self.weight, gain=2 ** 0.5)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        b, c, h, w = x.shape
        k = self.kernel
        hk, wk = h // k, w // k
        # (B, C, H, W) -> rows of patches (B * H/k * W/k, C * k * k), in the weight's
        # (c, i, j) order; the copy is made on the uint8 frames, then cast.
        patches = (x[:, :, :hk * k, :wk * k].reshape(b, c, hk, k, wk, k)
                   .permute(0, 2, 4, 1, 3, 5).reshape(b * hk * wk, c * k * k).float())
        out = patches @ self.weight.reshape(len(self.bias), -1).t()
        out = out * self.scale + self.bias
        return out.reshape(b, hk, wk, -1).permute(0, 3, 1, 2)


def _conv_stack(channels: int, size: tuple[int, int], pool: int,
                convs: list[tuple[int, int, int]], patch_first: bool = False,
                scale: float = 1.0) -> tuple[nn.Sequential, int]:
    """The pooling and ReLU convolutions of a spec, and their flat output size.

    ``patch_first``: the first convolution (stride equal to kernel) is a
    :class:`PatchConv` that also applies ``scale`` to its inputs.
    """
    layers: list[nn.Module] = [nn.AvgPool2d(pool)] if pool > 1 else []
    if size[0] % pool or size[1] % pool:
        raise ValueError(f"frames of {size} do not split into {pool}x{pool} blocks")
    c, h, w = channels, size[0] // pool, size[1] // pool
    for i, (out, kernel, stride) in enumerate(convs):
        conv: nn.Module
        if i == 0 and patch_first:
            if stride != kernel:
                raise ValueError("a patch convolution needs its stride equal to its kernel")
            conv = PatchConv(c, out, kernel, scale)
        else:
            conv = nn.Conv2d(c, out, kernel, stride)
            nn.init.orthogonal_(conv.weight, gain=2 ** 0.5)  # ReLU gain, as for the MLPs
            nn.init.zeros_(conv.bias)
        layers += [conv, nn.ReLU()]
        c, h, w = out, (h - kernel) // stride + 1, (w - kernel) // stride + 1
        if h < 1 or w < 1:
            raise ValueError(f"frames of {size} are too small for the convolutions {convs}")
    return nn.Sequential(*layers), c * h * w


class ImageEncoder(nn.Module):
    """Flat pixels ``(batch, C * H * W)`` (uint8 or float in [0, 255]) -> features.

    Args:
        shape: one observation's ``(C, H, W)``.
        size: ``"small"`` or ``"authors"`` (:data:`SPECS`).
    """

    def __init__(self, shape: tuple[int, int, int], size: str) -> None:
        super().__init__()
        if size not in SPECS:
            raise ValueError(f"unknown cnn {size!r}; choose one of {CNN_SIZES}")
        spec = SPECS[size]["policy"]
        self.shape = (int(shape[0]), int(shape[1]), int(shape[2]))
        # A patch first layer takes the uint8 frames and scales them itself.
        self.patch = bool(spec.get("patch", False))
        self.convs, flat = _conv_stack(self.shape[0], self.shape[1:], spec["pool"],
                                       spec["convs"], self.patch, PIXEL_SCALE)
        fc = nn.Linear(flat, spec["features"])
        nn.init.orthogonal_(fc.weight, gain=2 ** 0.5)
        nn.init.zeros_(fc.bias)
        self.fc = nn.Sequential(fc, nn.ReLU())
        self.out_dim = int(spec["features"])

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        frames = x.reshape(-1, *self.shape)
        if not self.patch:
            frames = frames.float() * PIXEL_SCALE
        return self.fc(self.convs(frames).flatten(1))


class ImagePairNet(nn.Module):
    """A discriminator ``d(s, a)`` over flat rows ``[pixels scaled to [0, 1], action]``.

    One flat input, like the MLP discriminator's, so that the gradient penalty's mixes of
    expert and policy rows (and its gradient, taken on the scaled pixels) work unchanged:
    the pixel part goes through the convolutions, the action joins after them. The pixels
    are the frames averaged over ``pool`` x ``pool`` blocks (:attr:`pool`, done by
    :class:`ImagePairRows`, once per set of pairs rather than once per epoch).
    """

    def __init__(self, shape: tuple[int, int, int], act_dim: int, hidden: int,
                 size: str) -> None:
        super().__init__()
        if size not in SPECS:
            raise ValueError(f"unknown cnn {size!r}; choose one of {CNN_SIZES}")
        spec = SPECS[size]["disc"]
        self.pool = int(spec["pool"])
        if shape[1] % self.pool or shape[2] % self.pool:
            raise ValueError(f"frames of {shape[1:]} do not split into {self.pool}x"
                             f"{self.pool} blocks")
        self.shape = (int(shape[0]), int(shape[1]) // self.pool, int(shape[2]) // self.pool)
        self.state_dim = self.shape[0] * self.shape[1] * self.shape[2]
        self.convs, flat = _conv_stack(self.shape[0], self.shape[1:], 1, spec["convs"],
                                       bool(spec.get("patch", False)))
        self.head = mlp([flat + act_dim, hidden, hidden, 1])

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        features = self.convs(x[:, :self.state_dim].reshape(-1, *self.shape)).flatten(1)
        return self.head(torch.cat([features, x[:, self.state_dim:]], dim=1))


class ImagePairRows:
    """(pixels, action) pairs kept as uint8 pixels, turned into :class:`ImagePairNet`
    rows only for the rows asked for: the 20 expert episodes are 650 MB as uint8 stacks
    and would be 2.6 GB as floats. With a pooling factor (:meth:`from_pixels`) the
    states are the block means, scaled, as float32 (1/16 of the pixels at 4x4: 163 MB for
    those episodes), computed once.

    ``rows[idx]`` with an index tensor gives the float rows ``[pixels / 255, action]`` of
    those pairs (a minibatch); with a slice, another :class:`ImagePairRows` over the same
    memory (the discriminator's evenly spaced metric rows), and :meth:`floats` the float
    rows of a slice.
    """

    def __init__(self, states: torch.Tensor, actions: torch.Tensor) -> None:
        if states.dtype not in (torch.uint8, torch.float32) or len(states) != len(actions):
            raise ValueError("ImagePairRows needs uint8 pixels (or float32 scaled block "
                             "means) and one action row per pair")
        self.states, self.actions = states.reshape(len(states), -1), actions

    @classmethod
    def from_pixels(cls, pixels: torch.Tensor, actions: torch.Tensor,
                    shape: tuple[int, int, int], pool: int, chunk: int = 512
                    ) -> ImagePairRows:
        """Pairs of uint8 ``pixels`` (one flat row of ``shape`` each): kept as they are
        for ``pool == 1``, else averaged over ``pool`` x ``pool`` blocks ``chunk`` rows
        at a time (so the float copy stays small)."""
        if pixels.dtype != torch.uint8:
            raise ValueError("ImagePairRows.from_pixels needs uint8 pixels")
        if pool == 1:
            return cls(pixels, actions)
        frames = pixels.reshape(len(pixels), *shape)
        means = torch.cat([nn.functional.avg_pool2d(frames[i:i + chunk].float(), pool)
                           for i in range(0, len(frames), chunk)]) if len(frames) else \
            torch.zeros(0, shape[0], shape[1] // pool, shape[2] // pool)
        return cls((means * PIXEL_SCALE).reshape(len(pixels), -1), actions)

    def __len__(self) -> int:
        return int(self.states.shape[0])

    def __getitem__(self, idx: torch.Tensor | slice) -> torch.Tensor | ImagePairRows:
        if isinstance(idx, slice):
            return ImagePairRows(self.states[idx], self.actions[idx])
        return self.floats(idx)

    def floats(self, idx: torch.Tensor | slice) -> torch.Tensor:
        """The float rows ``[pixels / 255, action]`` of the pairs ``idx``."""
        states = self.states[idx]
        if states.dtype == torch.uint8:
            states = states.float() * PIXEL_SCALE
        return torch.cat([states, self.actions[idx]], dim=1)
