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

"""Command-line applications: drive, record, demo, plot, paper, sweeps, URDF, identify, bench."""

import argparse

__all__ = ['benchmark', 'demo', 'drive', 'identify', 'OneLineParser', 'plot', 'record',
           'reproduce_paper', 'sweep', 'urdf', 'view']


class OneLineParser(argparse.ArgumentParser):
    """argparse's parser whose refusal is one line (exit 2), without the usage."""

    def error(self, message):
        """Exit 2 with ``message`` in one line."""
        self.exit(2, f'{self.prog}: {message} (see {self.prog} --help)\n')
