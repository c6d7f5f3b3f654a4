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
The simulator: its configuration and physics step, the engine, the node's run loop.

The in-process closed loop of one robot (`closed_loop`, `scenario`) and of many at once
(`batch`, the compiled `kernel`) run it with the controller core.
"""

__all__ = ['batch', 'closed_loop', 'engine', 'kernel', 'run_loop', 'scenario', 'simulation']
