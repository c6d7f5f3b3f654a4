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
The studies' library: what ``sweep`` and ``reproduce_paper`` run beneath their command line.

`cluster` runs a sweep's chunks in-process or on Dask, `montecarlo` draws the ``--vary``
samples and reports the Monte Carlo statistics, `runs` writes a study's outputs whole or not
at all and stops it on SIGINT/SIGTERM.
"""

__all__ = ['cluster', 'montecarlo', 'runs', 'simulated_bag', 'traction']
