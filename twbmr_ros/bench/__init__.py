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
The benchmark's machinery, out of the runtime path: only ``benchmark`` imports it.

`in_process` measures the in-process figures (the core, the batch, the sweep, the Gymnasium
environments), `processes` the groups of node processes and the ping-pong over DDS, `report`
writes the table and the JSON and compares two runs; `harness` starts the installed
executables as ``ros2 run`` does and stops them by process id (the benchmark's and the
tests').
"""

__all__ = ['harness', 'identify', 'in_process', 'processes', 'report']
