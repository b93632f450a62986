"""Environment construction (importing this registers the Key-Door grid world ids and
CarRacingFast-v0)."""

from bcgail.envs.carracing.registry import register as _register_carracing
from bcgail.envs.factory import check_env_id, make_env, make_vec_env
from bcgail.envs.keydoor.env import register as _register_keydoor

_register_keydoor()
_register_carracing()

__all__ = ["check_env_id", "make_env", "make_vec_env"]
