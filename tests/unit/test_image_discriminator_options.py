"""The image discriminator's options for CarRacing (issue 34): the dashboard hidden, random
shifts of its frames, spectral normalisation."""

from __future__ import annotations

import numpy as np
import torch

from bcgail.config import TrainConfig
from bcgail.rewards.base import Pairs
from bcgail.rewards.gail import DiscriminatorConfig, GAILDiscriminator

SHAPE = (4, 32, 32)  # pooled 4x4 by the small discriminator: 8x8 frames


def _disc(**kwargs: object) -> GAILDiscriminator:
    torch.manual_seed(0)
    return GAILDiscriminator(int(np.prod(SHAPE)), 3, False,
                             DiscriminatorConfig(batch_size=8, warmup_iterations=0, epochs=1),
                             torch.Generator().manual_seed(0), image=SHAPE, **kwargs)


def _pairs(n: int, seed: int, bar: int | None = None) -> Pairs:
    rng = np.random.default_rng(seed)
    frames = rng.integers(0, 255, (n, *SHAPE), dtype=np.uint8)
    if bar is not None:
        frames[:, :, 12:, :] = bar  # a "dashboard" from row 12 down (the small net reads rows 0-23)
    return Pairs(frames.reshape(n, -1), rng.standard_normal((n, 3)).astype(np.float32))


def test_hidden_rows_make_the_dashboard_invisible() -> None:
    disc = _disc(hide_rows=12)
    a, b = _pairs(6, 1, bar=0), _pairs(6, 1, bar=255)
    assert torch.equal(disc.logits(a), disc.logits(b))
    shown = _disc()
    assert not torch.equal(shown.logits(a), shown.logits(b))


def test_shifted_frames_are_translations_and_the_actions_stay() -> None:
    disc = _disc(shift_pad=4)  # 4 full-frame pixels: 1 pooled pixel
    rows = disc._inputs(_pairs(5, 2))[torch.arange(5)]
    shifted = disc._shift(rows)
    assert shifted.shape == rows.shape
    assert torch.equal(shifted[:, -3:], rows[:, -3:])
    c, h, w = disc.net.shape
    frames = rows[:, :-3].reshape(5, c, h, w)
    padded = torch.nn.functional.pad(frames, (1, 1, 1, 1), mode="replicate")
    out = shifted[:, :-3].reshape(5, c, h, w)
    for i in range(5):  # each row is one of the 9 crops of its padded frames
        crops = [padded[i, :, y:y + h, x:x + w] for y in range(3) for x in range(3)]
        assert any(torch.equal(out[i], crop) for crop in crops)
    metrics = disc.update(_pairs(16, 3), _pairs(16, 4), 0)
    assert np.isfinite(metrics["disc_loss"])


def test_spectral_norm_bounds_each_layer() -> None:
    disc = _disc(spectral_norm=True)
    for _ in range(3):
        disc.update(_pairs(16, 3), _pairs(16, 4), 0)
    linears = [m for m in disc.net.modules() if isinstance(m, torch.nn.Linear)]
    assert linears
    for layer in linears:
        top = torch.linalg.matrix_norm(layer.weight.detach(), ord=2)
        assert top <= 1.05


def test_carracing_hides_its_dashboard_by_default() -> None:
    assert TrainConfig.for_env("CarRacingFast-v0").disc_hide_rows == 84
    assert TrainConfig.for_env("Hopper-v5").disc_hide_rows is None
