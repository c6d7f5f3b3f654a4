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

"""The Gymnasium environments (twbmr_ros.gym): checker, seeding, vector API, the LQR law."""

import importlib
import math
import os
import runpy
import subprocess
import sys
import warnings

from helpers import BROKEN_LAWS, write_module
import numpy as np
import pytest

from twbmr_ros.core.config_files import node_configs
from twbmr_ros.core.controller.law_protocol import LawError, lqr, vectorised
from twbmr_ros.core.physics.model import State
from twbmr_ros.core.simulator.closed_loop import _run_nodes
from twbmr_ros.core.simulator.scenario import _run_manoeuvre, Manoeuvre

gymnasium = pytest.importorskip('gymnasium')
check_env = pytest.importorskip('gymnasium.utils.env_checker').check_env
AutoresetMode = pytest.importorskip('gymnasium.vector').AutoresetMode
tg = pytest.importorskip('twbmr_ros.gym')

LOCKSTEP = {'lockstep': True}


def make(**kwargs):
    return gymnasium.make(tg.ENV_ID, **kwargs).unwrapped


def make_vec(num, **kwargs):
    return gymnasium.make_vec(tg.ENV_ID, num_envs=num,
                              vectorization_mode='vector_entry_point', **kwargs)


def rollout(env, actions, seed):
    """Return the observations, rewards and flags of a run (reset again after an end)."""
    rows = []
    observation, _ = env.reset(seed=seed)
    rows.append((observation, 0.0, False, False))
    for action in actions:
        observation, value, terminated, truncated, _ = env.step(action)
        rows.append((observation, value, terminated, truncated))
        if terminated or truncated:
            observation, _ = env.reset()
            rows.append((observation, 0.0, False, False))
    return rows


def test_the_checker_passes_on_the_single_environment():
    env = make()
    with warnings.catch_warnings():
        warnings.simplefilter('ignore')    # the advice on unbounded and unnormalised boxes
        check_env(env)
    assert env.action_space.high.tolist() == [20.0, 20.0]    # max_wheel_torque (N m)
    assert env.observation_space.shape == (6,)


def test_realistic_sensors_reset_with_a_seed_repeat_bit_for_bit_noise_included():
    env = make(params_files=['realistic.yaml'], v_command_range=(0.0, 0.0),
               w_command_range=(0.0, 0.0))
    actions = np.random.default_rng(1).uniform(-2.0, 2.0, size=(40, 2))
    first = rollout(env, actions, seed=5)
    again = rollout(env, actions, seed=5)
    other = rollout(env, actions, seed=6)
    assert all(np.array_equal(a[0], b[0]) and a[1:] == b[1:] for a, b in zip(first, again))
    # The noise is on: the robot that starts at the same pitch reads differently.
    exact = rollout(make(v_command_range=(0.0, 0.0), w_command_range=(0.0, 0.0)),
                    actions, seed=5)
    assert exact[0][0][0] != first[0][0][0] or exact[3][0][2] != first[3][0][2]
    assert not np.array_equal(first[3][0], other[3][0])


def test_domain_randomisation_draws_the_robot_from_the_seed():
    env = make(randomise={'body_mass': (30.0, 50.0)})
    masses = []
    for seed in (1, 1, 2):
        env.reset(seed=seed)
        masses.append(env._engine.configs[0].robot.body_mass)
    assert masses[0] == masses[1] != masses[2] and all(30.0 <= m <= 50.0 for m in masses)
    with pytest.raises(ValueError, match='wheel_massx'):
        make(randomise={'wheel_massx': (1.0, 2.0)})


def test_domain_randomisation_draws_the_slope_and_refuses_one_out_of_range():
    env = make(randomise={'terrain.slope': (0.0, 0.15), 'body_mass': (30.0, 50.0)})
    slopes = []
    for seed in (1, 1, 2):
        env.reset(seed=seed)
        slopes.append(env._engine.configs[0].terrain.slope)
    assert slopes[0] == slopes[1] != slopes[2] and all(0.0 <= a <= 0.15 for a in slopes)
    for bad in ((-0.1, 0.1), (0.1, 2.0)):
        with pytest.raises(ValueError, match='terrain.slope'):
            make(randomise={'terrain.slope': bad})


def test_domain_randomisation_draws_the_friction_and_the_info_flags_slip():
    env = make(randomise={'terrain.friction': (0.03, 0.06)})
    frictions = []
    for seed in (1, 1, 2):
        env.reset(seed=seed)
        frictions.append(env._engine.configs[0].terrain.friction)
    assert frictions[0] == frictions[1] != frictions[2]
    assert all(0.03 <= mu <= 0.06 for mu in frictions)
    for bad in ((0.0, 0.1), (-0.2, 0.1)):
        with pytest.raises(ValueError, match='terrain.friction'):
            make(randomise={'terrain.friction': bad})
    # 15 N m on each wheel of a robot at rest needs far more grip than mu 0.06 gives
    # (the tractions near 2 T / r = 150 N against mu (m_B + 2 m_W) g = 26 N): they spin.
    flags = []
    for env_ in (env, make()):
        _, info = env_.reset(seed=3)
        assert info['slipping'] is False and info['slip_steps'] == 0
        seen = []
        for _ in range(10):
            _, _, terminated, _, info = env_.step(np.array([15.0, 15.0]))
            seen.append(info['slipping'])
            assert info['slip_steps'] == sum(seen)
            if terminated:
                break
        flags.append(seen)
    assert all(flags[0]) and not any(flags[1])     # on ice every step slips; on the paper's
    _, info = env.reset(seed=3)                    # ground none; a new episode counts anew
    assert info['slip_steps'] == 0


def pitch_from_vertical(state, slope, direction):
    """Return the pitch from the vertical (rad) on a plane: the IMU's, the controller's."""
    return state[3] - np.arctan2(np.sin(slope) * np.cos(state[4] - direction), np.cos(slope))


def test_on_a_slope_both_environments_observe_the_pitch_from_the_vertical():
    # The controller node reads the pitch of the IMU's orientation in odom; the plane's
    # normal leans back by atan(tan(a) cos(psi - beta)) facing psi (test_closed_loop.py).
    kwargs = {'randomise': {'terrain.slope': (0.05, 0.3),
                            'terrain.slope_direction': (-3.0, 3.0)}, 'initial_pitch': 0.1}
    actions = np.random.default_rng(2).uniform(-5.0, 5.0, size=(20, 3, 2))
    actions[:, :, 1] *= -1.0                                    # turning on the plane
    env, envs = make(**kwargs), make_vec(3, **kwargs)
    observation, _ = env.reset(seed=3)
    observations, _ = envs.reset(seed=3)
    for action in actions:
        terrain = env._engine.configs[0].terrain
        assert terrain.slope > 0.0
        assert observation[0] == pytest.approx(pitch_from_vertical(
            env._state.robots[0].sim.state, terrain.slope, terrain.slope_direction), abs=1e-12)
        ground, state = envs.unwrapped._ground, envs.unwrapped._state.robots[0].sim.state
        np.testing.assert_allclose(observations[:, 0], pitch_from_vertical(
            state, np.arctan2(ground.sin_slope, ground.cos_slope),
            np.arctan2(ground.sin_direction, ground.cos_direction)), rtol=0, atol=1e-12)
        observation, *_ = env.step(action[0])
        observations, *_ = envs.step(action)


def test_bad_actions_and_arguments_raise_naming_them_and_change_nothing():
    with pytest.raises(ValueError, match='unknown argument.*max_steps'):
        make(max_steps=10)
    env, fresh = make(), make()
    env.reset(seed=2)
    fresh.reset(seed=2)
    for bad, text in (((math.nan, 0.0), 'non-finite'), ((1.0, 2.0, 3.0), 'shape'),
                      (np.zeros((2, 2)), 'shape'), ('ab', 'numbers'), ([{}, 1.0], 'numbers')):
        with pytest.raises(ValueError, match=text):
            env.step(bad)
    assert np.array_equal(env.step((1.0, -1.0))[0], fresh.step((1.0, -1.0))[0])
    vec = make_vec(2)
    vec.reset(seed=0)
    with pytest.raises(ValueError, match='non-finite'):
        vec.step(np.array([[0.0, 0.0], [math.nan, 0.0]]))
    with pytest.raises(ValueError, match=r'shape \(2, 2\)'):
        vec.step(np.zeros(2))


def test_out_of_range_actions_are_clipped_as_the_simulator_clips():
    env, other = make(), make()
    env.reset(seed=4)
    other.reset(seed=4)
    big = env.step((100.0, -100.0))
    limit = other.step((20.0, -20.0))
    assert np.array_equal(big[0], limit[0]) and big[1] == limit[1]


def test_the_vector_environment_keeps_the_gymnasium_vector_api():
    envs = make_vec(3, episode_steps=4)
    assert isinstance(envs, gymnasium.vector.VectorEnv)
    assert envs.metadata['autoreset_mode'] == AutoresetMode.NEXT_STEP
    assert envs.single_observation_space == make().observation_space
    assert envs.observation_space.shape == (3, 6) and envs.action_space.shape == (3, 2)
    observations, info = envs.reset(seed=[10, 11, 12])
    assert observations.dtype == np.float64 and observations.shape == (3, 6)
    assert observations in envs.observation_space and info['time'].shape == (3,)
    for k in range(4):
        observations, rewards, terminated, truncated, info = envs.step(np.zeros((3, 2)))
        assert rewards.shape == terminated.shape == truncated.shape == (3,)
        assert terminated.dtype == truncated.dtype == np.bool_
    assert truncated.all() and not terminated.any()
    # Next step: every robot starts again; its action is ignored, reward 0, not done.
    ignored, rewards, terminated, truncated, info = envs.step(np.full((3, 2), 5.0))
    assert not terminated.any() and not truncated.any() and rewards.tolist() == [0.0] * 3
    second = []
    for s in (10, 11, 12):      # each robot's next episode, from the same generator
        env = make()
        first = env.reset(seed=s)[0]
        second.append(env.reset()[0])
        assert not np.array_equal(first, second[-1])
    assert np.allclose(ignored, second, rtol=1e-12, atol=1e-12)
    assert info['time'].tolist() == [0.0] * 3


def test_the_vector_environment_says_why_realistic_sensors_run_robot_by_robot():
    envs = make_vec(2, params_files=['realistic.yaml']).unwrapped
    assert envs.sensor_models == ('sensor models (noise, bias, quantisation, latency)',
                                  'a motor model', 'the estimator (estimator: filter)')
    assert make_vec(2).unwrapped.sensor_models == ()
    with pytest.raises(ValueError, match='reset'):
        envs.step(np.zeros((2, 2)))


@pytest.mark.parametrize('randomise, files', [
    (None, ()), ({'body_mass': (20.0, 60.0)}, ()), (None, ('realistic.yaml',)),
    ({'body_mass': (20.0, 60.0)}, ('realistic.yaml',)), ({'terrain.slope': (0.0, 0.2)}, ())])
def test_each_robot_of_the_vector_environment_runs_the_single_environment(randomise, files):
    n, seed, steps = 3, 7, 200
    kwargs = {'episode_steps': 80, 'initial_pitch': 0.5, 'randomise': randomise,
              'params_files': files}
    actions = np.random.default_rng(0).uniform(-15.0, 15.0, size=(steps, n, 2))
    actions[:, 1] = 0.0         # robot 1 falls, robots 0 and 2 are truncated
    envs = make_vec(n, **kwargs)
    observations, _ = envs.reset(seed=seed)
    rows = [[(observations[i], 0.0, False, False)] for i in range(n)]
    for action in actions:
        observations, rewards, terminated, truncated, _ = envs.step(action)
        for i in range(n):
            rows[i].append((observations[i], rewards[i], terminated[i], truncated[i]))
    for i in range(n):
        env = make(**kwargs)
        expected = [(env.reset(seed=seed + i)[0], 0.0, False, False)]
        ended = False
        for action in actions[:, i]:
            if ended:       # the vector environment's autoreset step
                expected.append((env.reset()[0], 0.0, False, False))
                ended = False
                continue
            observation, value, terminated, truncated, _ = env.step(action)
            expected.append((observation, value, terminated, truncated))
            ended = terminated or truncated
        got = rows[i]
        assert [r[2:] for r in got] == [r[2:] for r in expected], i
        assert np.allclose([r[0] for r in got], [r[0] for r in expected], rtol=1e-12,
                           atol=1e-12)
        assert np.allclose([r[1] for r in got], [r[1] for r in expected], rtol=1e-12,
                           atol=1e-12)
    assert any(r[2] for r in rows[1]) and any(r[3] for r in rows[0])


def test_on_ice_each_robot_of_the_vector_environment_slips_as_the_single_one():
    # config/ice.yaml (mu 0.15), each robot on its own slope, and random torques: the wheels
    # slip and grip again; each robot of the vector environment runs the single
    # environment's episodes (the slipping equations), and its info flags each step its
    # wheels slipped in, and counts them over the episode (back to 0 at the autoreset).
    n, seed, steps = 2, 5, 50
    kwargs = {'episode_steps': 20, 'initial_pitch': 0.2,
              'randomise': {'terrain.slope': (0.0, 0.1)}, 'params_files': ['ice.yaml']}
    actions = np.random.default_rng(1).uniform(-8.0, 8.0, size=(steps, n, 2))
    envs = make_vec(n, **kwargs)
    observations, info = envs.reset(seed=seed)
    assert not info['slipping'].any() and not info['slip_steps'].any()
    rows = [[] for _ in range(n)]
    for action in actions:
        observations, rewards, terminated, truncated, info = envs.step(action)
        for i in range(n):
            rows[i].append((observations[i], terminated[i] or truncated[i],
                            bool(info['slipping'][i]), int(info['slip_steps'][i])))
    assert any(r[2] for row in rows for r in row) and not all(r[2] for row in rows for r in row)
    for i in range(n):
        env = make(**kwargs)
        env.reset(seed=seed + i)
        ended, count = False, 0
        for k, action in enumerate(actions[:, i]):
            observation, done, slipping, slip_steps = rows[i][k]
            if ended:                   # the autoreset step
                assert np.allclose(observation, env.reset()[0], rtol=0.0, atol=1e-12)
                assert (slipping, slip_steps) == (False, 0)
                ended, count = False, 0
                continue
            before = env._state.robots[0].slip[0]
            expected, _, terminated, truncated, _ = env.step(action)
            now = bool(tg.balance.slipped(before, env._state.robots[0]))
            count += now
            assert np.allclose(observation, expected, rtol=0.0, atol=1e-12), (i, k)
            assert (done, slipping, slip_steps) == (terminated or truncated, now, count), (i, k)
            ended = terminated or truncated


def test_the_lqr_law_gives_the_controller_nodes_torques_in_lockstep():
    v, w, seed, steps = 0.3, 0.2, 3, 300
    kwargs = {'v_command_range': (v, v), 'w_command_range': (w, w), 'initial_pitch': 0.1}
    env = make(**kwargs)
    engine, configs = node_configs((), simulator=LOCKSTEP)
    law = lqr(configs[0])
    law.reset()
    observation, _ = env.reset(seed=seed)
    torques = []
    for _ in range(steps):
        action = law(observation)
        torques.append(action)
        observation, _, terminated, _, _ = env.step(action)
        assert not terminated
    # The two nodes, with stamped commands ahead (none goes stale) from the same start.
    episode = tg.balance.Episode(env.task, gymnasium.utils.seeding.np_random(seed)[0])
    engine, configs = node_configs((), simulator=dict(LOCKSTEP, **{
        'initial_state.pitch': episode.pitch}))
    commands = [(k * 100_000_000, v, w) for k in range(0, 25)]
    answers = []
    _run_nodes(engine, configs, steps * engine.steps_per_imu, commands,
               observe=lambda s: answers.append(s.answers[0][-1][1]))
    assert np.array_equal(np.array(torques), np.array(answers))
    assert np.abs(np.array(answers)).max() > 1.0       # the robot was driven, and turned
    assert abs(observation[1] - v) < 0.05 and abs(observation[3] - w) < 0.05
    # The same law vectorised on the vector environment: robot for robot the same torques.
    envs = make_vec(2, **kwargs)
    policy = vectorised(law, 2)
    observations, _ = envs.reset(seed=[seed, seed])
    batch = []
    for _ in range(steps):
        action = policy(observations)
        batch.append(action)
        observations, *_ = envs.step(action)
    batch = np.array(batch)
    assert np.allclose(batch[:, 0], np.array(torques), rtol=1e-12, atol=1e-12)
    assert np.array_equal(batch[:, 0], batch[:, 1])


def test_evaluate_runs_a_law_on_the_vector_environment():
    envs = make_vec(4, episode_steps=150, v_command_range=(0.0, 0.0),
                    w_command_range=(0.0, 0.0), initial_pitch=0.3)
    law = lqr(node_configs(())[1][0])
    balanced = tg.evaluate(envs, law, 160, seed=0)
    assert balanced['falls'] == 0 and balanced['torques'].shape == (160, 4, 2)

    class Weak:
        period = 0.005

        def reset(self):
            pass

        def __call__(self, observation):
            return (0.0, 0.0)

    fallen = tg.evaluate(envs, Weak(), 160, seed=0)
    assert fallen['falls'] > 0 and fallen['return'] < balanced['return']


def readme_example(name):
    """Return the code block of doc/learning.md marked ``<!-- example:NAME -->``."""
    with open(os.path.abspath(os.path.join(os.path.dirname(__file__), '..', '..',
                                           'doc', 'learning.md'))) as handle:
        text = handle.read()
    after = text.split(f'<!-- example:{name} -->\n```python\n', 1)[1]
    return after.split('\n```\n', 1)[0] + '\n'


def test_the_readme_example_tunes_a_law_that_the_controller_runs(tmp_path, monkeypatch,
                                                                 capsys):
    for name in ('my_law.py', 'train.py'):
        (tmp_path / name).write_text(readme_example(name))
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.chdir(tmp_path)
    runpy.run_path(str(tmp_path / 'train.py'), run_name='__main__')
    lines = capsys.readouterr().out.splitlines()
    start, best = (float(line.rsplit(' ', 1)[1]) for line in lines[-2:])
    assert lines[-2].startswith('start:') and best > start
    gains = np.loadtxt(tmp_path / 'gains.txt')
    assert gains.shape == (4,)
    # The tuned law in the controller core, against the simulator's engine, in lockstep.
    sys.modules.pop('my_law', None)
    engine, configs = node_configs((), controller={'law': 'my_law:law',
                                                   'cmd_vel_stamped': True})
    assert np.array_equal(configs[0].custom_law.gains, gains)
    states = []
    _run_manoeuvre(engine, configs, Manoeuvre(duration=6.0, commands=((0.0, 0.3, 0.0),),
                                              initial_state=State(pitch=0.1)),
                   observe=lambda s: states.append(s.engine.robots[0].sim.state))
    pitch = [abs(state.pitch) for state in states]
    # Caught from 0.1 rad, it drives at the commanded speed, the oscillation dying out.
    assert pitch[0] == 0.1 and max(pitch) < 0.3 and max(pitch[-200:]) < 0.3 * max(pitch)
    assert abs(states[-1].velocity - 0.3) < 0.1


def test_the_vector_environment_gives_the_same_robots_in_one_thread_or_several():
    # On numpy in one thread or two, and on the default backend (the compiled kernel where
    # numba is installed, on its own threads): the same robots.
    n, steps = 1024, 30
    kwargs = {'episode_steps': 20, 'initial_pitch': 1.2, 'randomise': {'body_mass': (30., 50.)}}
    actions = np.random.default_rng(2).uniform(-20.0, 20.0, size=(steps, n, 2))
    runs = []
    for options in ({'backend': 'numpy', 'workers': 1}, {'backend': 'numpy', 'workers': 2},
                    {}):
        envs = make_vec(n, **options, **kwargs)
        rows = [envs.reset(seed=3)[0]]
        for action in actions:
            observations, rewards, terminated, truncated, _ = envs.step(action)
            rows.append((observations, rewards, terminated, truncated))
        envs.close()
        runs.append(rows)
    one = runs[0]
    for two in runs[1:]:
        assert np.allclose(one[0], two[0], rtol=1e-12, atol=1e-12)
        for a, b in zip(one[1:], two[1:]):
            assert np.allclose(a[0], b[0], rtol=1e-12, atol=1e-12)
            assert np.allclose(a[1], b[1], rtol=1e-12, atol=1e-12)
            assert np.array_equal(a[2], b[2]) and np.array_equal(a[3], b[3])
    with pytest.raises(ValueError, match='backend must be one of'):
        make_vec(2, backend='cuda')
    assert np.any(one[1][2]) and np.any(one[20][3])        # falls, time limits: restarts


# ---- a stranger's call patterns (issue 28) ------------------------------------------------
def sb3_make_vec_env(env_id, n_envs, seed):
    """
    Stable-Baselines3 2.x's ``make_vec_env`` with its ``DummyVecEnv``, as it calls Gymnasium.

    Its ``make_env`` asks for ``render_mode='rgb_array'`` and retries without it on a
    TypeError only; it seeds each action space with ``seed + rank`` and wraps each in its
    Monitor (here Gymnasium's RecordEpisodeStatistics); ``DummyVecEnv`` reads each
    ``render_mode``, resets each with ``seed + rank`` and resets one when it is done.
    """
    envs = []
    for rank in range(n_envs):
        kwargs = {'render_mode': 'rgb_array'}
        try:
            env = gymnasium.make(env_id, **kwargs)
        except TypeError:
            env = gymnasium.make(env_id)
        env.action_space.seed(seed + rank)
        envs.append(gymnasium.wrappers.RecordEpisodeStatistics(env))
    render_modes = [env.render_mode for env in envs]
    observations = [env.reset(seed=seed + rank)[0] for rank, env in enumerate(envs)]
    return envs, render_modes, np.array(observations)


def test_stable_baselines3s_make_vec_env_builds_rendering_environments():
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter('default')
        envs, render_modes, observations = sb3_make_vec_env(tg.ENV_ID, 8, seed=3)
    assert not [w for w in caught if 'render' in str(w.message)]
    assert render_modes == ['rgb_array'] * 8
    assert observations.shape == (8, 6)
    for env in envs:
        for _ in range(3):
            _, _, terminated, truncated, _ = env.step(env.action_space.sample())
            if terminated or truncated:
                env.reset()
    frame = envs[0].render()
    assert frame.shape == (480, 640, 3) and frame.dtype == np.uint8
    # The same robots as without the render_mode (nothing else changed).
    assert np.array_equal(observations[0], make().reset(seed=3)[0])


# ---- rendering (issue 31) ------------------------------------------------------------------
def blue(frame):
    """Return the (column, row) of the pixels of the body's colour (as test_render.py)."""
    rgb = frame.astype(int)
    rows, columns = np.nonzero((rgb[..., 2] - rgb[..., 0] > 40) & (rgb[..., 2] > 80))
    return np.stack((columns, rows), axis=1).astype(float)


def test_the_checker_passes_with_rgb_array_frames_at_the_step_rate(tmp_path):
    env = make(render_mode='rgb_array', width=160, height=120)
    with warnings.catch_warnings():
        warnings.simplefilter('ignore')    # the advice on unbounded and unnormalised boxes
        check_env(env)
    assert env.metadata['render_modes'] == ['rgb_array']
    # One frame a step: a step is one controller sample, 5 ms by default, 20 ms here.
    assert env.metadata['render_fps'] == 200 == round(1.0 / env.sample_period)
    slow = tmp_path / 'slow.yaml'
    slow.write_text('/**:\n  ros__parameters:\n    publish_rate: 50.0\n'
                    '    sample_period: 0.02\n')
    assert make(params_files=[str(slow)]).metadata['render_fps'] == 50
    assert make_vec(2, params_files=[str(slow)]).metadata['render_fps'] == 50
    env.reset(seed=0)
    frame = env.render()
    assert frame.shape == (120, 160, 3) and frame.dtype == np.uint8


def top_edge_slope(pixels):
    """Return the slope (rows down per column right) of the top edge of a blob of pixels."""
    columns = np.unique(pixels[:, 0])
    tops = np.array([pixels[pixels[:, 0] == c, 1].min() for c in columns])
    inner = slice(len(columns) // 5, len(columns) - len(columns) // 5)     # not the corners
    return np.polyfit(columns[inner], tops[inner], 1)[0]


def test_a_frame_shows_the_robot_where_the_state_is_and_leaning_as_it_pitches():
    still = {'initial_pitch': 0.0, 'v_command_range': (0.0, 0.0),
             'w_command_range': (0.0, 0.0)}
    env = make(render_mode='rgb_array', camera='side', width=320, height=240, **still)
    env.reset(seed=1)
    pitches = []
    for _ in range(120):            # the wheels driven forward tip the body back
        env.step([4.0, 4.0])
        pitch = env._state.robots[0].sim.state.pitch
        if len(pitches) < 4 and abs(pitch) > 0.08 * (len(pitches) + 1):
            pitches.append(pitch)
            # The body's top edge, at right angles to its axis, slopes by the pitch.
            slope = top_edge_slope(blue(env.render()))
            assert math.atan(slope) == pytest.approx(pitch, abs=0.03)
    assert len(pitches) == 4 and pitches[-1] < -0.3
    # From the follow camera the robot stays in the middle while the ground moves under it.
    follow = make(render_mode='rgb_array', width=320, height=240, **still)
    follow.reset(seed=1)
    first = follow.render()
    for _ in range(60):
        follow.step([3.0, 3.0])
    assert follow._state.robots[0].sim.state.x_c > 0.02
    moved = follow.render()
    assert np.mean(np.any(first != moved, axis=2)) > 0.01
    assert np.linalg.norm(blue(moved).mean(axis=0) - blue(first).mean(axis=0)) < 30.0


def test_rendering_costs_nothing_unless_a_frame_is_asked_for():
    code = ('import sys, gymnasium, twbmr_ros.gym\n'
            'for mode in (None, "rgb_array"):\n'
            '    env = gymnasium.make("twbmr_ros/Balance-v0", render_mode=mode)\n'
            '    env.reset(seed=0)\n'
            '    for _ in range(20):\n'
            '        env.step([0.0, 0.0])\n'
            '    assert env.unwrapped._frames._renderer is None\n'
            'print(sorted(m for m in sys.modules if m.split(".")[0] == "matplotlib"))\n'
            'print(env.render().shape)\n'
            'print("matplotlib" in sys.modules)\n')
    out = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                         check=True).stdout.splitlines()
    assert out == ['[]', '(480, 640, 3)', 'True']


def test_the_vector_environment_renders_robot_0_or_a_grid_of_the_first_k():
    kwargs = {'initial_pitch': 0.3, 'episode_steps': 50}
    envs = make_vec(4, render_mode='rgb_array', width=160, height=120, **kwargs)
    grid = make_vec(4, render_mode='rgb_array', width=160, height=120, render_robots=3,
                    **kwargs)
    assert envs.render_mode == 'rgb_array' and envs.metadata['render_modes'] == ['rgb_array']
    envs.reset(seed=5)
    grid.reset(seed=5)
    actions = np.random.default_rng(1).uniform(-5.0, 5.0, size=(10, 4, 2))
    for action in actions:
        envs.step(action)
        grid.step(action)
    frame, tiles = envs.render(), grid.render()
    assert frame.shape == tiles.shape == (120, 160, 3)
    # Robot i of the vector is the single environment seeded with 5 + i: the same frames.
    for i, size in ((0, (160, 120)), (0, (80, 60)), (1, (80, 60)), (2, (80, 60))):
        env = make(render_mode='rgb_array', width=size[0], height=size[1], **kwargs)
        env.reset(seed=5 + i)
        for action in actions[:, i]:
            env.step(action)
        if size == (160, 120):
            assert np.array_equal(frame, env.render())
            continue
        row, column = divmod(i, 2)      # 3 robots: 2 columns, 2 rows of 80 x 60
        tile = tiles[60 * row:60 * row + 60, 80 * column:80 * column + 80]
        assert np.array_equal(tile, env.render())
    assert (tiles[60:, 80:] == tiles[0, 0]).all()       # no fourth robot: the sky's colour
    assert make_vec(2).render() is None
    with pytest.raises(ValueError, match='render_robots must be an integer from 1 to num_envs'):
        make_vec(2, render_mode='rgb_array', render_robots=3)
    realistic = make_vec(2, render_mode='rgb_array', width=64, height=48,
                         params_files=['realistic.yaml'])
    with pytest.raises(ValueError, match='call reset'):
        realistic.render()
    realistic.reset(seed=0)
    assert realistic.render().shape == (48, 64, 3)


def test_record_video_writes_a_video_of_an_episode(tmp_path):
    pytest.importorskip('moviepy')
    env = gymnasium.make(tg.ENV_ID, render_mode='rgb_array', width=160, height=120,
                         episode_steps=30)
    env = gymnasium.wrappers.RecordVideo(env, str(tmp_path / 'videos'),
                                         episode_trigger=lambda k: True,
                                         name_prefix='balance')
    env.reset(seed=0)
    done = False
    while not done:
        _, _, terminated, truncated, _ = env.step([0.0, 0.0])
        done = terminated or truncated
    env.close()
    videos = list((tmp_path / 'videos').glob('balance-episode-0.mp4'))
    assert videos and videos[0].stat().st_size > 1000
    imageio = pytest.importorskip('imageio.v3')
    frames = imageio.imread(videos[0])
    assert frames.shape[1:] == (120, 160, 3) and len(frames) >= 30


def test_other_render_modes_are_refused_naming_the_one_there_is():
    with pytest.raises(ValueError, match=r"render_mode='ansi' is not a render mode of "
                                         r'twbmr_ros/Balance-v0: its render_modes are '
                                         r"\['rgb_array'\]"):
        tg.BalanceEnv(render_mode='ansi')
    with pytest.raises(ValueError, match='render_mode'):
        tg.BalanceVectorEnv(2, render_mode='human')
    with pytest.raises(ValueError, match="camera must be one of follow, side, got 'top'"):
        make(render_mode='rgb_array', camera='top')
    with pytest.raises(ValueError, match=r'unknown argument\(s\) widht .*camera.*width'):
        make(render_mode='rgb_array', widht=100)
    # gymnasium.make's own: rgb_array_list collects the frames (RenderCollection).
    env = gymnasium.make(tg.ENV_ID, render_mode='rgb_array_list', width=32, height=24)
    env.reset(seed=0)
    env.step([0.0, 0.0])
    assert [f.shape for f in env.render()] == [(24, 32, 3)] * 2


@pytest.mark.parametrize('files', [(), ('realistic.yaml',)])
def test_an_unseeded_reset_of_the_vector_environment_goes_on_with_the_seeded_stream(files):
    runs = []
    for _ in range(2):
        envs = make_vec(2, params_files=files)
        envs.reset(seed=10)
        runs.append(envs.reset()[0])
    assert np.array_equal(runs[0], runs[1])
    for i in range(2):      # each robot as the single environment: reset(seed=10 + i); reset()
        env = make(params_files=files)
        first = env.reset(seed=10 + i)[0]
        second = env.reset()[0]
        assert not np.array_equal(first, second)
        assert np.allclose(runs[0][i], second, rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize('files', [(), ('realistic.yaml',)])
def test_reset_mask_starts_only_the_robots_it_names(files):
    # Gymnasium 1.x partial reset: robot 1 starts again (its generator going on, or from a
    # new seed), robots 0 and 2 go on as if nothing happened.
    n, actions = 3, np.random.default_rng(4).uniform(-3.0, 3.0, size=(6, 3, 2))
    plain, masked = make_vec(n, params_files=files), make_vec(n, params_files=files)
    for envs in (plain, masked):
        envs.reset(seed=20)
        for action in actions[:3]:
            before = envs.step(action)[0]
    mask = np.array([False, True, False])
    observations, info = masked.reset(options={'reset_mask': mask})
    assert np.array_equal(observations[[0, 2]], before[[0, 2]])
    assert info['time'][1] == 0.0 and info['time'][0] > 0.0
    single = make(params_files=files)
    single.reset(seed=21)
    assert np.allclose(observations[1], single.reset()[0], rtol=1e-12, atol=1e-12)
    for action in actions[3:]:
        a, b = plain.step(action), masked.step(action)
        assert np.array_equal(a[0][[0, 2]], b[0][[0, 2]])
        assert np.array_equal(a[1][[0, 2]], b[1][[0, 2]])
        expected = single.step(action[1])
        assert np.allclose(b[0][1], expected[0], rtol=1e-12, atol=1e-12)
    seeded = masked.reset(seed=[0, 7, 0], options={'reset_mask': mask})[0]
    assert np.allclose(seeded[1], make(params_files=files).reset(seed=7)[0], rtol=1e-12,
                       atol=1e-12)
    for bad, text in ((np.array([0, 1, 0]), 'bool array of shape'),
                      (np.array([True, False]), r'shape \(3,\)'),
                      (np.zeros(3, dtype=bool), 'all false')):
        with pytest.raises(ValueError, match=text):
            masked.reset(options={'reset_mask': bad})
    with pytest.raises(ValueError, match='without it first'):
        make_vec(n, params_files=files).reset(options={'reset_mask': mask})
    with pytest.raises(ValueError, match='unknown reset option.*reset_mask'):
        masked.reset(options={'mask': mask})


def test_complex_bool_and_none_actions_are_refused_for_what_they_are():
    env = make()
    env.reset(seed=1)
    for bad, text in (((1.0 + 2.0j, 0.0), 'complex'), ((True, False), 'booleans'),
                      (None, 'not numbers'), ((None, None), 'not numbers'),
                      ((None, 1.0), 'not numbers')):
        with warnings.catch_warnings():
            warnings.simplefilter('error')          # no numpy ComplexWarning either
            with pytest.raises(ValueError, match=text) as raised:
                env.step(bad)
        assert 'non-finite' not in str(raised.value)
    assert env.step(np.array([1, -1], dtype=np.int32))[0].shape == (6,)
    vec = make_vec(2)
    vec.reset(seed=0)
    with pytest.raises(ValueError, match='complex'):
        vec.step(np.zeros((2, 2), dtype=complex))


def test_the_episode_length_is_episode_steps_not_a_spec_time_limit():
    # Both environments truncate themselves (the vector one has no TimeLimit wrapper), so the
    # spec has no max_episode_steps that could cut a longer episode_steps short.
    assert gymnasium.spec(tg.ENV_ID).max_episode_steps is None
    env = gymnasium.make(tg.ENV_ID, episode_steps=3)
    env.reset(seed=0)
    assert [env.step((0.0, 0.0))[3] for _ in range(3)] == [False, False, True]
    with pytest.raises(ValueError, match='max_episode_steps.*episode length is episode_steps'):
        make_vec(2, max_episode_steps=100)


class Recording:
    """A batched law that records its calls and resets (the observation it was given)."""

    period = 0.005
    batched = True

    def __init__(self):
        self.calls = []

    def reset(self, mask=None):
        self.calls.append(('reset', None if mask is None else np.array(mask)))

    def __call__(self, observations):
        self.calls.append(('call', np.array(observations)))
        return np.zeros((len(observations), 2))


def test_evaluate_starts_the_law_afresh_on_each_episodes_first_observation():
    envs = make_vec(1, episode_steps=3)
    law = Recording()
    result = tg.evaluate(envs, law, 8, seed=5)
    # The single robot's episodes: three steps each, then the autoreset step.
    env = make(episode_steps=3)
    firsts, rewards = [env.reset(seed=5)[0]], []
    for _ in range(2):
        rewards += [env.step((0.0, 0.0))[1] for _ in range(3)]
        firsts.append(env.reset()[0])
    calls = law.calls[1:]                   # after the reset of vectorised
    assert law.calls[0] == ('reset', None)
    resets = [k for k, call in enumerate(calls) if call[0] == 'reset']
    assert len(resets) == 2
    assert [calls[k][1].tolist() for k in resets] == [[True], [True]]
    # Each reset comes after the autoreset step (4th and 8th calls), before the next call.
    assert resets == [4, 9]
    assert np.array_equal(calls[0][1][0], firsts[0])
    assert np.allclose(calls[resets[0] + 1][1][0], firsts[1], rtol=1e-12, atol=1e-12)
    # The mean reward of the six steps of the two episodes, not of 8 steps with two zeros.
    assert result['return'] == pytest.approx(np.mean(rewards), rel=1e-12)
    assert result['falls'] == 0 and result['torques'].shape == (8, 1, 2)


def test_evaluate_names_the_law_that_fails(tmp_path, monkeypatch):
    envs = make_vec(2, episode_steps=5)
    monkeypatch.syspath_prepend(write_module(tmp_path, 'gym_broken_laws', BROKEN_LAWS))
    Broken = importlib.import_module('gym_broken_laws').Answer     # a module it writes

    for answer, text in ((None, 'RuntimeError: broken on purpose'),
                         ((math.nan, 0.0), r'non-finite torques \[nan, 0.0\] at step 0'),
                         ((1.0, 2.0, 3.0), r'returned shape \(3,\), not \(2,\)')):
        with pytest.raises(LawError, match=rf'the law \S*Answer .*{text}'):
            tg.evaluate(envs, Broken(answer), 3, seed=0)


@pytest.mark.parametrize('mode', ['NEXT_STEP', 'SAME_STEP', 'DISABLED'])
def test_evaluate_keeps_each_autoreset_mode_of_gymnasiums_own_vector_environment(mode):
    # Gymnasium's SyncVectorEnv of single environments, in each autoreset mode (disabled:
    # evaluate resets the ended robots with reset_mask): every episode's first observation
    # reaches a freshly reset law, and the return is the mean reward of the episodes' steps.
    envs = gymnasium.make_vec(tg.ENV_ID, num_envs=1, vectorization_mode='sync',
                              vector_kwargs={'autoreset_mode': AutoresetMode[mode]},
                              episode_steps=3)
    law = Recording()
    result = tg.evaluate(envs, law, 9, seed=5)
    env = make(episode_steps=3)
    firsts, rewards = [env.reset(seed=5)[0]], []
    while len(rewards) < (7 if mode == 'NEXT_STEP' else 9):     # next step: 2 autoresets
        rewards.append(env.step((0.0, 0.0))[1])
        if len(rewards) % 3 == 0:
            firsts.append(env.reset()[0])
    calls = law.calls[1:]
    after_resets = [calls[k + 1][1][0] for k, call in enumerate(calls[:-1])
                    if call[0] == 'reset']
    assert len(after_resets) == 2
    assert np.allclose(after_resets, firsts[1:3], rtol=1e-12, atol=1e-12)
    assert result['return'] == pytest.approx(np.mean(rewards), rel=1e-12)


def test_evaluate_refuses_a_law_of_another_sample_period_and_no_steps():
    # Run at the environments' 5 ms, a law written for 10 ms would be silently wrong.
    class Slow(Recording):
        period = 0.01

    for envs in (make_vec(2), gymnasium.make_vec(tg.ENV_ID, num_envs=2,
                                                 vectorization_mode='sync')):
        with pytest.raises(LawError, match=r'Slow is written for a sample period of 0.01 s, '
                           r'the controller samples every 0.005 s'):
            tg.evaluate(envs, Slow(), 3, seed=0)
    assert make_vec(1).unwrapped.sample_period == make().sample_period == 0.005
    with pytest.raises(ValueError, match='steps must be an integer >= 1, got 0'):
        tg.evaluate(make_vec(1), Recording(), 0)
    with pytest.raises(LawError, match=r'the law \S*Recording is not a control law'):
        tg.evaluate(make_vec(1), Recording, 3)          # the class, not a law
