"""ens3's simulated Khepera as Gymnasium environments (``pip install 'ens3[gym]'``).

Importing this module registers ``ens3/Khepera-v0`` (obstacle avoidance, eq. 2, world
``challenging``) and ``ens3/KheperaPhototaxis-v0`` (phototaxis, eq. 3, world ``light_open``);
both take ``world=``, ``steps=``, ``task=``, ``robot=``, ``render_mode=`` ("rgb_array",
"human") and ``dtype=`` (np.float32 for float32 spaces), and make vector envs with
``gymnasium.make_vec(id, num_envs=K)`` (one lockstep batch; ``autoreset_mode=`` next-step or
same-step). ``ens3.gym.sb3.KheperaVecEnv`` is the vector env for Stable-Baselines3
(``pip install 'ens3[sb3]'``). docs/python.md shows them at work.
"""

from __future__ import annotations

from gymnasium.envs.registration import register, registry

from ens3.gym.env import KheperaEnv, KheperaVectorEnv
from ens3.gym.policy import NetworkPolicy

__all__ = ["IDS", "KheperaEnv", "KheperaVectorEnv", "NetworkPolicy"]

IDS = {
    "ens3/Khepera-v0": {"task": "obstacle", "world": "challenging"},
    "ens3/KheperaPhototaxis-v0": {"task": "phototaxis", "world": "light_open"},
}

for _id, _kwargs in IDS.items():
    if _id not in registry:  # registering twice would warn
        register(id=_id, entry_point="ens3.gym.env:KheperaEnv",
                 vector_entry_point="ens3.gym.env:KheperaVectorEnv", kwargs=_kwargs)
