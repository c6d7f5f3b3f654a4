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

"""Fixtures for the tests that start real processes: a domain per test, cleanup by pid."""

import gc
import os

import pytest

os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')


@pytest.fixture
def ros():
    """Yield a factory of processes and probes in a fresh domain; kill all of them after."""
    import ros_harness

    class Session:
        def __init__(self):
            self.domain_id = ros_harness.next_domain_id()
            self.processes = []
            self.probes = []

        def start(self, name, **kwargs):
            process = ros_harness.RosProcess(name, self.domain_id, **kwargs)
            self.processes.append(process)
            return process

        def probe(self, name='probe'):
            probe = ros_harness.Probe(self.domain_id, name)
            self.probes.append(probe)
            return probe

    session = Session()
    yield session
    # The probes first, while every process of the test runs, and then the processes, all
    # at once and cleanly (SIGINT, `RosProcess.kill`): no participant of this process is
    # deleted after one of its domain died without a clean exit.
    for probe in session.probes:
        probe.close()
    for process in session.processes:
        process.interrupt()
    for process in session.processes:
        process.kill()
    gc.collect()        # what the test left in reference cycles goes now, not in the next test


ROS_FOLDERS = {'nodes'}
"""Folders of test/ whose every test starts the installed nodes over DDS."""
DDS_MODULES = {'test_benchmark.py', 'test_descriptors.py'}
"""Modules whose tests use DDS without the `ros` fixture (the benchmark, in-process nodes)."""


def uses_dds(item) -> bool:
    """Say whether a test starts a ROS process or uses DDS (its folder, module, fixture, mark)."""
    folder = item.path.parent.relative_to(os.path.dirname(os.path.abspath(__file__))).parts
    return (bool(ROS_FOLDERS.intersection(folder)) or item.path.name in DDS_MODULES
            or 'ros' in getattr(item, 'fixturenames', ()) or item.get_closest_marker('ros'))


def pytest_collection_modifyitems(config, items):
    """
    Mark every test that uses DDS ``ros`` and put all of them in one xdist group.

    The marker is what ``make test-unit`` (``-m "not ros"``) leaves out.  On pytest workers
    the group runs one at a time: ``make test`` on two workers (``--dist loadgroup``,
    tools/run_tests.sh) runs the DDS tests one after the other on one of them, as in one
    process, while the in-process tests (the physics, the goldens, the linters) run beside
    them on the other: a DDS test has at most one busy core beside it, the load the suite is
    checked against.
    """
    for item in items:
        if uses_dds(item):
            item.add_marker(pytest.mark.ros)
            item.add_marker(pytest.mark.xdist_group('dds'))
