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
The ``view`` page (an optional extra: ``viser``): the live run or a bag in the browser.

`feed` turns serialized messages into `twbmr_ros.core.view_state` (the same for the live
node and a bag), `page` draws that state with viser (the only module that imports it),
`live` is the rclpy node of a running simulation, `replay` plays a bag (on the node
`replay_node`);
`browser` is the headless Chromium of the docs' screenshot.  The nodes never
import this package.
"""

__all__ = ['browser', 'feed', 'live', 'page', 'replay', 'replay_node']
