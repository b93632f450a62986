"""The ``info`` block of same-step auto-reset: the last observation of each episode that
ended in a step, which the rollout needs to bootstrap the value at a time limit.

gymnasium's layout: ``info["final_obs"]`` an object array with the last observation at
each ended env (None elsewhere) and ``info["_final_obs"]`` the boolean mask of those envs.
"""

from __future__ import annotations

from typing import Any

import numpy as np


def final_obs_info(last: dict[int, np.ndarray], num_envs: int) -> dict[str, Any]:
    """The info block for the episodes ``last`` maps to their last observation
    (``{env index: observation}``); an empty dict when none ended."""
    if not last:
        return {}
    final = np.empty(num_envs, dtype=object)
    mask = np.zeros(num_envs, dtype=bool)
    for i, obs in last.items():
        final[i], mask[i] = obs, True
    return {"final_obs": final, "_final_obs": mask}


def ended_obs(info: dict[str, Any]) -> dict[int, np.ndarray]:
    """The inverse of :func:`final_obs_info`: ``{env index: last observation}`` of the
    episodes that ended in this step (empty when none did)."""
    if "_final_obs" not in info:
        return {}
    return {int(i): info["final_obs"][i] for i in np.flatnonzero(info["_final_obs"])}
