"""Policy architectures: wider MLPs with ReLU as settings, and a network of your own
(any ``nn.Module`` from a factory ``net(in_dim, out_dim)``) for the policy and value."""

from torch import nn

import bcgail


def layer_norm_net(in_dim: int, out_dim: int) -> nn.Module:
    """Two 128-unit layers with LayerNorm and SiLU."""
    return nn.Sequential(nn.Linear(in_dim, 128), nn.LayerNorm(128), nn.SiLU(),
                         nn.Linear(128, 128), nn.LayerNorm(128), nn.SiLU(),
                         nn.Linear(128, out_dim))


wide = bcgail.train(env="Hopper-v5", algo="bc-gail", steps=16_384, eval_episodes=3,
                    policy_hidden=(256, 256), policy_activation="relu", out="runs/wide")
print(f"256-256 relu: return {wide.final['return_mean']:.1f}")

own = bcgail.train(env="Hopper-v5", algo="bc-gail", steps=16_384, eval_episodes=3,
                   net=layer_norm_net, out="runs/layer-norm")
policy = bcgail.load_policy(own.directory, net=layer_norm_net)
print(f"LayerNorm net: return {own.final['return_mean']:.1f}; actor "
      f"{type(policy.module.actor).__name__} of {len(policy.module.actor)} modules")
