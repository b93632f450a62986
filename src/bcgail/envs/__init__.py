"""Environment construction."""

from bcgail.envs.factory import check_env_id, make_env, make_vec_env

__all__ = ["check_env_id", "make_env", "make_vec_env"]
