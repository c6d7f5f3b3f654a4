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
The ROS 2 simulation standard (simulation_interfaces) served by the simulator, over real DDS.

First the types: every type the simulator uses must have the type hash of real ROS 2 Jazzy's
simulation_interfaces 1.5.1 (a client built against the apt package talks to the simulator
only then), and the standard's constants and defaults.  On the PyPI path the types are built
by tools/build_interfaces.sh; on a ROS 2 machine they are the apt package's.
"""

import json
import os

import pytest

HASHES = {
    'msg/Bounds':
        'RIHS01_e8624fe51f0f5548197542697d924c5699ac7198f1e4c68e50c3ca2af73f5b3f',
    'msg/EntityCategory':
        'RIHS01_43bdf7933fddf75f6970f7a8fe7078524355d821d390b3954bb46ac36c03dfe1',
    'msg/EntityFilters':
        'RIHS01_8e7b12e8ea062f14c55de4877221fe1b7cd9749665a7ad8a4ab855fc4b148303',
    'msg/EntityState':
        'RIHS01_2e0464a85eb80a939025075d6c20761eca6a4cb9d6baf2c0ba373467c8b598d0',
    'msg/Result':
        'RIHS01_cf43a306adff3337a0a47143d8f5689933bc70a30478f13b077dc1fe3bc5ad17',
    'msg/SimulationState':
        'RIHS01_bb9f87ccdd98fba113052a512d9801e84ce732d0a2b3c2b0cb281828de36e415',
    'msg/SimulatorFeatures':
        'RIHS01_8b101c8529bc0ea3dcf056078254768f39832b9ef0adaf93bd5cea96c0de3305',
    'msg/TagsFilter':
        'RIHS01_5c3efc51e8ed04c266c09cb4691ec95b964cd410558e01d8c83646b038826b45',
    'srv/GetEntities':
        'RIHS01_cb90004c48cd50f37732fb008e22c34c261dd680a723bf0f85d8437ea4498bf7',
    'srv/GetEntitiesStates':
        'RIHS01_0a76170d0c1c90e1eaf805cfab78ea801d1f82df309a28c1f0fae4b570f19754',
    'srv/GetEntityState':
        'RIHS01_749c91f2a2353d98367b64f2995a0f5842ce92a08ec1ffb3e185540a91557fb5',
    'srv/GetSimulationState':
        'RIHS01_3362dcebee4b1afebbf9c4beee5c79c1455385aded62092a892d61fde8644f30',
    'srv/GetSimulatorFeatures':
        'RIHS01_abb9439c8cf196722a469fb6c68b44b484f198c2a1356ac38849a29c2a20a794',
    'srv/ResetSimulation':
        'RIHS01_4ce285d7ff9b8ac70dcc95161f32bf54c05a6f4b13427990e41ab40c36c39646',
    'srv/SetEntityState':
        'RIHS01_ca210e7d2b66629ae133c8e1edf5246e618106d75c78ed0556c0e7a33c59ee5e',
    'srv/SetSimulationState':
        'RIHS01_a868b916dce49974f637ba252141258c4b07b0c06858b88af560e3eb6bfbcb30',
    'srv/StepSimulation':
        'RIHS01_913fe0653690ce6bf8f09f316e6a626747012e9fca31e26719910d417aa8565c',
    'action/SimulateSteps':
        'RIHS01_f0837c898e1219cd73bf4c041feab41e8c533e8e1057e982744dba7b093467eb',
}
"""The RIHS01 hashes of real Jazzy's simulation_interfaces 1.5.1, of every type the simulator
uses (its services and action, and the types nested in them)."""


def _share():
    from ament_index_python.packages import get_package_share_directory, PackageNotFoundError
    try:
        return get_package_share_directory('simulation_interfaces')
    except PackageNotFoundError:
        pytest.skip('simulation_interfaces is not installed (apt: ros-jazzy-simulation-'
                    'interfaces; tools/with_ros.sh builds it on the PyPI path)')


@pytest.mark.parametrize('name', sorted(HASHES))
def test_every_type_used_has_the_type_hash_of_jazzy(name):
    path = os.path.join(_share(), f'{name}.json')
    assert os.path.exists(path), f'{name} is not in simulation_interfaces'
    with open(path) as handle:
        hashes = {entry['type_name']: entry['hash_string']
                  for entry in json.load(handle)['type_hashes']}
    assert hashes[f'simulation_interfaces/{name}'] == HASHES[name]


def test_the_constants_and_defaults_are_the_standards():
    _share()
    from simulation_interfaces.action import SimulateSteps
    from simulation_interfaces.msg import (Bounds, EntityCategory, Result, SimulationState,
                                           SimulatorFeatures, TagsFilter)
    from simulation_interfaces.srv import (ResetSimulation, SetEntityState, SetSimulationState,
                                           StepSimulation)
    assert (Result.RESULT_FEATURE_UNSUPPORTED, Result.RESULT_OK, Result.RESULT_NOT_FOUND,
            Result.RESULT_INCORRECT_STATE, Result.RESULT_OPERATION_FAILED) == (0, 1, 2, 3, 4)
    assert (SimulationState.STATE_STOPPED, SimulationState.STATE_PLAYING,
            SimulationState.STATE_PAUSED, SimulationState.STATE_QUITTING,
            SimulationState.STATE_NO_WORLD, SimulationState.STATE_LOADING_WORLD) == tuple(
                range(6))
    features = {name: getattr(SimulatorFeatures, name) for name in dir(SimulatorFeatures)
                if name.isupper() and not name.startswith('_') and name != 'SLOT_TYPES'}
    assert features == {
        'SPAWNING': 0, 'DELETING': 1, 'NAMED_POSES': 2, 'POSE_BOUNDS': 3, 'ENTITY_TAGS': 4,
        'ENTITY_BOUNDS': 5, 'ENTITY_BOUNDS_BOX': 6, 'ENTITY_BOUNDS_CONVEX': 7,
        'ENTITY_CATEGORIES': 8, 'SPAWNING_RESOURCE_STRING': 9, 'ENTITY_STATE_GETTING': 10,
        'ENTITY_STATE_SETTING': 11, 'ENTITY_INFO_GETTING': 12, 'ENTITY_INFO_SETTING': 13,
        'SPAWNABLES': 14, 'SIMULATION_RESET': 20, 'SIMULATION_RESET_TIME': 21,
        'SIMULATION_RESET_STATE': 22, 'SIMULATION_RESET_SPAWNED': 23,
        'SIMULATION_STATE_GETTING': 24, 'SIMULATION_STATE_SETTING': 25,
        'SIMULATION_STATE_PAUSE': 26, 'STEP_SIMULATION_SINGLE': 31,
        'STEP_SIMULATION_MULTIPLE': 32, 'STEP_SIMULATION_ACTION': 33, 'WORLD_LOADING': 40,
        'WORLD_RESOURCE_STRING': 41, 'WORLD_TAGS': 42, 'WORLD_UNLOADING': 43,
        'WORLD_INFO_GETTING': 44, 'AVAILABLE_WORLDS': 45}
    response = SetSimulationState.Response
    assert (response.ALREADY_IN_TARGET_STATE, response.STATE_TRANSITION_ERROR,
            response.INCORRECT_TRANSITION) == (101, 102, 103)
    request = ResetSimulation.Request
    assert (request.SCOPE_DEFAULT, request.SCOPE_TIME, request.SCOPE_STATE,
            request.SCOPE_SPAWNED, request.SCOPE_ALL) == (0, 1, 2, 4, 255)
    assert SetEntityState.Response.INVALID_POSE == 101
    assert StepSimulation.Request().steps == 1
    assert SimulateSteps.Goal().steps == 0
    assert (Bounds.TYPE_EMPTY, Bounds.TYPE_BOX, Bounds.TYPE_CONVEX_HULL,
            Bounds.TYPE_SPHERE) == (0, 1, 2, 3)
    assert (EntityCategory.CATEGORY_OBJECT, EntityCategory.CATEGORY_ROBOT,
            EntityCategory.CATEGORY_HUMAN, EntityCategory.CATEGORY_DYNAMIC_OBJECT,
            EntityCategory.CATEGORY_STATIC_OBJECT) == (0, 1, 2, 4, 5)
    assert (TagsFilter.FILTER_MODE_ANY, TagsFilter.FILTER_MODE_ALL) == (0, 1)
