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

"""Control laws as objects (core/controller/law_protocol.py) in the controller core, in-process."""

import math
import os
import subprocess
import sys

from helpers import failing_law, STATE_FEEDBACK_LAW, write_module
import numpy as np
import pytest

from twbmr_ros.core.config_files import node_configs
from twbmr_ros.core.controller import supervisor as node
from twbmr_ros.core.controller.law_protocol import LawError, load_law, LqrLaw, vectorised
from twbmr_ros.core.controller.supervisor import build_controller, ControllerNodeConfig
from twbmr_ros.core.settings import build, ParameterError
from twbmr_ros.core.simulator.closed_loop import received
from twbmr_ros.core.simulator.scenario import _run_manoeuvre, spin_impulse

STAMPED = {'cmd_vel_stamped': True}


def manoeuvre_torques(law, duration=2.0):
    """Return the torques and the largest |pitch| of a spin with an impulse, in lockstep."""
    engine, configs = node_configs((), controller=dict(STAMPED, law=law))
    answers, pitch = [], []
    _run_manoeuvre(engine, configs, spin_impulse(impulse_time=1.0).replace(duration=duration),
                   observe=lambda s: (answers.append(s.answers[0]),
                                      pitch.append(s.engine.robots[0].sim.state.pitch)))
    return answers, max(abs(p) for p in pitch)


def test_the_lqr_law_object_answers_as_the_built_in_law_bit_for_bit():
    built_in, worst = manoeuvre_torques('')
    protocol, _ = manoeuvre_torques('twbmr_ros.core.controller.law_protocol:lqr')
    assert protocol == built_in and len(built_in) == 400
    assert 0.001 < worst < 0.3          # the impulse tipped it, the law caught it


def test_a_law_from_a_file_outside_the_package_balances(tmp_path, monkeypatch):
    monkeypatch.syspath_prepend(write_module(tmp_path, 'outside_law_a', STATE_FEEDBACK_LAW))
    answers, worst = manoeuvre_torques('outside_law_a:law')
    assert worst < 0.3 and any(abs(a[0][1][0]) > 1.0 for a in answers)
    # A class is a factory: called with the configuration, which is no gains.
    with pytest.raises(ParameterError, match="law 'outside_law_a:StateFeedback': the factory"):
        manoeuvre_torques('outside_law_a:StateFeedback')


def test_a_failing_law_gives_zero_torque_an_error_naming_it_and_recovers(tmp_path,
                                                                         monkeypatch):
    monkeypatch.syspath_prepend(write_module(tmp_path, 'outside_law_b', failing_law(40)))
    engine, configs = node_configs((), simulator={'lockstep': True,
                                                  'initial_state.pitch': 0.05},
                                   controller={'law': 'outside_law_b:failing'})
    config = configs[0]
    law = config.custom_law
    state, controller = engine.start(), node.initial_controller(config)
    answers, logs = [], []
    for _ in range(150):
        state, sample = engine.sample(state)
        odometry, wheels, imu = received(engine, sample, 0)
        controller, out = node.receive_odometry(config, controller, odometry)
        controller, more = node.receive_imu(config, controller, imu)
        for stamp_ns, torques in out.answers + more.answers:
            state = engine.take_torques(state, 0, torques, stamp_ns, state.step + 1)
            answers.append(torques)
        logs += [line for line in out.logs + more.logs if line[1].startswith('law')]
        state = engine.integrate(state, engine.steps_per_imu)
    assert len(answers) == 150
    assert all(t != (0.0, 0.0) for t in answers[:39])
    assert all(t == (0.0, 0.0) for t in answers[39:69])
    assert all(t != (0.0, 0.0) for t in answers[69:])     # balancing again
    errors = [text for level, key, text in logs if level == 'error']
    assert len(errors) == 30 and 'law outside_law_b:failing' in errors[0]
    assert 'broken on purpose' in errors[0] and 't = 0.195 s' in errors[0]
    assert 'not finite' in errors[10] and 'shape (3,)' in errors[20]
    assert [key for level, key, _ in logs if level == 'info'] == ['law_back']
    assert law.resets == 1 + 30         # at start, then before each call after an error
    assert abs(state.robots[0].sim.state.pitch) < 0.1


@pytest.mark.parametrize('spec, text', [
    ('no_such_module_xyz:law', "law 'no_such_module_xyz:law': cannot import"),
    ('math', 'law must be package.module:attribute'),
    ('math:no_such', 'math has no attribute no_such'),
    ('math:pi', 'neither a control law nor a factory'),
    ('outside_law_c:Slow', 'sample period of 0.01 s.*every 0.005 s'),
])
def test_a_law_that_cannot_be_loaded_is_refused_naming_the_parameter(spec, text, tmp_path,
                                                                     monkeypatch):
    source = 'class Slow:\n    period = 0.01\n    def __init__(self, config):\n        pass\n' \
             '    def reset(self):\n        pass\n    def __call__(self, observation):\n' \
             '        return (0.0, 0.0)\n'
    monkeypatch.syspath_prepend(write_module(tmp_path, 'outside_law_c', source))
    with pytest.raises(ParameterError, match=text):
        build_controller(build(ControllerNodeConfig, {'law': spec}))
    with pytest.raises(LawError, match=text.replace('law ', '--law ', 1)
                       if text.startswith('law ') else text):
        load_law(spec, build(ControllerNodeConfig, {}), parameter='--law')


COUNTING_FACTORY = STATE_FEEDBACK_LAW + """

made = []


def make(config):
    made.append(config)
    return StateFeedback()
"""


def test_a_configuration_is_plain_data_and_build_controller_designs_and_loads_once(
        tmp_path, monkeypatch):
    monkeypatch.syspath_prepend(write_module(tmp_path, 'counting_law', COUNTING_FACTORY))
    # Naming a law, even one that is not there, only validates: nothing is imported.
    assert build(ControllerNodeConfig, {'law': 'no_such_module_here:law'}).law \
        == 'no_such_module_here:law'
    assert 'counting_law' not in sys.modules
    config = build(ControllerNodeConfig, {'law': 'counting_law:make', 'max_speed': 1.0})
    assert 'counting_law' not in sys.modules
    controller = build_controller(config)
    made = sys.modules['counting_law'].made
    assert made == [config]             # the factory is given the plain configuration
    assert controller.custom_law is not None and controller.control == config.control
    # A run-time change (max_speed may change, the design may not) keeps the design and the
    # law object: nothing is designed or imported again.
    changed = build(ControllerNodeConfig, {'law': 'counting_law:make', 'max_speed': 2.0})
    retuned = node.with_settings(controller, changed)
    assert retuned.control.max_speed == 2.0 and retuned.custom_law is controller.custom_law
    assert retuned.gains is controller.gains and len(made) == 1


def test_a_law_is_vectorised_as_arrays_or_as_copies(tmp_path, monkeypatch):
    monkeypatch.syspath_prepend(write_module(tmp_path, 'outside_law_d', STATE_FEEDBACK_LAW))
    config = build(ControllerNodeConfig, {})
    rng = np.random.default_rng(0)
    observations = rng.normal(0.0, 0.1, size=(5, 6))
    one = load_law('outside_law_d:law', config)
    copies = vectorised(one, 5)
    assert len(copies.laws) == 5 and copies.laws[0] is not one
    assert np.array_equal(copies(observations), np.array([one(o) for o in observations]))
    lqr = LqrLaw(build_controller(config).gains, config.control)
    batch = vectorised(lqr, 5)
    expected = []
    for row in observations:
        lqr.reset()
        expected.append(lqr(row))
    assert np.allclose(batch(observations), expected, rtol=1e-12, atol=1e-12)
    assert math.isclose(batch.period, 0.005)


def test_loading_a_law_imports_no_gymnasium():
    code = ('import sys\n'
            'from twbmr_ros.apps import sweep\n'
            'from twbmr_ros.core.config_files import node_configs\n'
            "node_configs((), controller={'law': 'twbmr_ros.core.controller.law_protocol:lqr'})\n"
            "assert 'gymnasium' not in sys.modules, 'gymnasium was imported'\n"
            "print('ok')\n")
    root = os.path.abspath(os.path.join(os.path.dirname(__file__), '..', '..', '..'))
    run = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                         timeout=60, env=dict(os.environ, PYTHONPATH=os.pathsep.join(
                             [root] + [p for p in os.environ.get('PYTHONPATH', '').split(
                                 os.pathsep) if p])))
    assert run.returncode == 0 and run.stdout.strip() == 'ok', run.stderr
