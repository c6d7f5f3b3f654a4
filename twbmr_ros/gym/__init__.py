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
`evaluate` runs a control law (`twbmr_ros.core.controller.law_protocol.Law`) on a vector
environment. The nodes never import this package.
"""

import math
from typing import Optional

import gymnasium
from gymnasium.vector import AutoresetMode
import numpy as np

from .balance import BalanceEnv, BalanceTask, BalanceVectorEnv, RANDOMISABLE, reward
from ..core.controller.law_protocol import check_law, LawError, vectorised

ENV_ID = 'twbmr_ros/Balance-v0'

if ENV_ID not in gymnasium.registry:
    gymnasium.register(id=ENV_ID, entry_point='twbmr_ros.gym.balance:BalanceEnv',
                       vector_entry_point='twbmr_ros.gym.balance:BalanceVectorEnv')


def evaluate(envs, law, steps: int, seed=None):
    """
    Run ``law`` on every robot of a vector environment for ``steps`` steps.

    The law's memory of a robot is reset where its episode starts again, before it sees
    that episode's first observation: with ``NEXT_STEP`` autoreset (this task's) after the
    step that starts it (whose action the environment ignores), with ``SAME_STEP`` after
    the step that ended the episode, and with ``DISABLED`` after the ``reset_mask`` reset
    that `evaluate` then makes.

    Parameters
    ----------
    envs : BalanceVectorEnv
        From ``gymnasium.make_vec`` (any Gymnasium vector environment of this task).
    law : Law
        `twbmr_ros.core.controller.law_protocol.Law` (made a policy by `vectorised`).
    steps : int
        Steps of every robot.
    seed : int, optional
        Given to ``envs.reset``.

    Returns
    -------
    dict
        ``'return'``: mean reward per step over the steps of the robots' episodes (the
        autoreset steps, which start an episode, ignore the action and give reward 0, are
        not counted); ``'falls'``: episodes terminated by a fall; ``'torques'``: the
        actions, shape (steps, N, 2).

    Raises
    ------
    LawError
        Naming the law: one written for another sample period than the environments'
        (``sample_period``), or, naming the step and what it did, one that raises or does
        not answer finite torques (T_L, T_R) for every robot.

    """
    if not (isinstance(steps, (int, np.integer)) and steps >= 1):
        raise ValueError(f'steps must be an integer >= 1, got {steps!r}')
    name = _name(law)
    check_law(law, f'the law {name}', _sample_period(envs))
    policy = vectorised(law, envs.num_envs)
    mode = envs.metadata.get('autoreset_mode', AutoresetMode.NEXT_STEP)
    observations, _ = envs.reset(seed=seed)
    starting = np.zeros(envs.num_envs, dtype=bool)     # this step starts their next episode
    total, counted, falls, actions = 0.0, 0, 0, []
    for step in range(steps):
        torques = _answer(policy, observations, name, step, envs.num_envs)
        actions.append(torques)
        observations, rewards, terminated, truncated, _ = envs.step(torques)
        rewards = np.asarray(rewards, dtype=float)
        if mode == AutoresetMode.NEXT_STEP:
            total += float(np.sum(rewards[~starting]))
            counted += int(np.sum(~starting))
            if starting.any():
                policy.reset(starting)
        else:
            total += float(np.sum(rewards))
            counted += envs.num_envs
        falls += int(np.sum(terminated))
        ended = np.asarray(terminated) | np.asarray(truncated)
        if mode == AutoresetMode.NEXT_STEP:
            starting = ended
        elif ended.any():
            if mode == AutoresetMode.DISABLED:
                observations, _ = envs.reset(options={'reset_mask': ended})
            policy.reset(ended)
    return {'return': total / counted if counted else math.nan, 'falls': falls,
            'torques': np.array(actions)}


def _sample_period(envs) -> Optional[float]:
    """Return the controller sample period of a vector environment of this task, or None."""
    own = getattr(envs.unwrapped, 'sample_period', None)
    if own is None and hasattr(envs, 'get_attr'):      # Gymnasium's vector of single ones
        try:
            own = envs.get_attr('sample_period')[0]
        except AttributeError:
            own = None
    return own


def _name(law) -> str:
    """Return how the errors name a law: its class (or the class given instead of one)."""
    kind = law if isinstance(law, type) else type(law)
    return f'{kind.__module__}.{kind.__qualname__}'


def _answer(policy, observations, name: str, step: int, num: int) -> np.ndarray:
    """Return the policy's torques (num, 2), or raise a LawError naming the law and the step."""
    try:
        torques = policy(observations)
    except Exception as err:     # noqa: B902 - any error of a foreign law is named
        raise LawError(f'the law {name} failed at step {step}: {type(err).__name__}: '
                       f'{err}') from err
    bad = np.argwhere(~np.isfinite(torques))
    if bad.size:
        robot = int(bad[0][0])
        raise LawError(f'the law {name} answered non-finite torques {torques[robot].tolist()} '
                       f'at step {step} (robot {robot}); (T_L, T_R) must be finite N m')
    return torques


__all__ = ['BalanceEnv', 'BalanceTask', 'BalanceVectorEnv', 'ENV_ID', 'evaluate',
           'RANDOMISABLE', 'reward']
