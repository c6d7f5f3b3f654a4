# Copyright 2026 The twbmr_ros Authors
#
# Licensed under the Apache License, Version 2.0 (the "License");
# you may not use this file except in compliance with the License.
# You may obtain a copy of the License at
#
#     http://www.apache.org/licenses/LICENSE-2.0
#
# Unless required by applicable law or agreed to in writing, software
# distributed under the License is distributed on an "AS IS" BASIS,
# WITHOUT WARRANTIES OR CONDITIONS OF ANY KIND, either express or implied.
# See the License for the specific language governing permissions and
# limitations under the License.

"""
Gymnasium environments on the simulator's engine (an optional extra: ``gymnasium``).

Importing this registers ``twbmr_ros/Balance-v0``: ``gymnasium.make('twbmr_ros/Balance-v0')``
is one robot (`BalanceEnv`), ``gymnasium.make_vec('twbmr_ros/Balance-v0', num_envs=N,
vectorization_mode='vector_entry_point')`` N robots on the batch engine (`BalanceVectorEnv`).
`evaluate` runs a control law (`twbmr_ros.core.control.laws.Law`) on a vector environment.
The nodes never import this package.
"""

import gymnasium
import numpy as np

from .balance import BalanceEnv, BalanceTask, BalanceVectorEnv, RANDOMISABLE, reward
from ..core.control.laws import vectorised

ENV_ID = 'twbmr_ros/Balance-v0'

if ENV_ID not in gymnasium.registry:
    gymnasium.register(id=ENV_ID, entry_point='twbmr_ros.gym.balance:BalanceEnv',
                       vector_entry_point='twbmr_ros.gym.balance:BalanceVectorEnv')


def evaluate(envs, law, steps: int, seed=None):
    """
    Run ``law`` on every robot of a vector environment for ``steps`` steps.

    The law's memory of a robot is reset where its episode starts again (autoreset).

    Parameters
    ----------
    envs : BalanceVectorEnv
        From ``gymnasium.make_vec`` (any Gymnasium vector environment of this task).
    law : Law
        `twbmr_ros.core.control.laws.Law` (made a policy by `vectorised`).
    steps : int
        Steps of every robot.
    seed : int, optional
        Given to ``envs.reset``.

    Returns
    -------
    dict
        ``'return'``: mean reward per step over all robots and steps; ``'falls'``: episodes
        terminated by a fall; ``'torques'``: the actions, shape (steps, N, 2).

    """
    policy = vectorised(law, envs.num_envs)
    observations, _ = envs.reset(seed=seed)
    started = np.zeros(envs.num_envs, dtype=bool)
    total, falls, actions = 0.0, 0, []
    for _ in range(steps):
        policy.reset(started)
        torques = policy(observations)
        actions.append(torques)
        observations, rewards, terminated, truncated, _ = envs.step(torques)
        total += float(np.sum(rewards))
        falls += int(np.sum(terminated))
        started = terminated | truncated
    return {'return': total / (steps * envs.num_envs), 'falls': falls,
            'torques': np.array(actions)}


__all__ = ['BalanceEnv', 'BalanceTask', 'BalanceVectorEnv', 'ENV_ID', 'evaluate',
           'RANDOMISABLE', 'reward']
