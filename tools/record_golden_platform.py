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
Record the golden digests of this platform from the code before the redesign.

The goldens are the results of commit `GOLDEN_COMMIT`; on a platform whose floating-point
kernels differ (test/test_golden.py says which those are) they differ in the last bit.  This
checks that commit out in a temporary worktree, runs its own golden test in recording mode
(with the same venv and ROS set-up), and adds its digests to test/golden/golden.json under
this platform's fingerprint, so that test/test_golden.py compares bit for bit here from now
on.  Run it as ``tools/with_ros.sh python3 tools/record_golden_platform.py``.
"""

import json
import os
import subprocess
import sys
import tempfile

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
GOLDEN_COMMIT = '82264a8'
"""The commit whose results the goldens are (the code before the redesign)."""


def record_in_worktree(worktree):
    """Run the golden test of `GOLDEN_COMMIT` in recording mode; return its golden data."""
    subprocess.run(['git', '-C', ROOT, 'worktree', 'add', '--detach', worktree, GOLDEN_COMMIT],
                   check=True, stdout=subprocess.DEVNULL)
    env = dict(os.environ, TWBMR_RECORD_GOLDEN='1',
               TWBMR_VENV=os.environ.get('VIRTUAL_ENV', os.path.join(ROOT, '.venv')))
    subprocess.run([os.path.join(worktree, 'tools', 'with_ros.sh'), 'python3', '-m', 'pytest',
                    '-p', 'no:cacheprovider', '-q', 'test/test_golden.py'],
                   cwd=worktree, env=env, check=True)
    with open(os.path.join(worktree, 'test', 'golden', 'golden.json')) as handle:
        return json.load(handle)


def main():
    sys.path.insert(0, os.path.join(ROOT, 'test'))
    from test_golden import fingerprint, GOLDEN, split
    here = fingerprint()
    with tempfile.TemporaryDirectory(prefix='twbmr-golden-') as folder:
        worktree = os.path.join(folder, 'before')
        try:
            recorded = record_in_worktree(worktree)
        finally:
            subprocess.run(['git', '-C', ROOT, 'worktree', 'remove', '--force', worktree],
                           stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    with open(GOLDEN) as handle:
        golden = json.load(handle)
    digests = {section: split(values)[0] for section, values in recorded.items()
               if section in golden and section != 'platforms'}
    platforms = [p for p in golden['platforms'] if p['fingerprint'] != here]
    golden['platforms'] = platforms + [{'fingerprint': here, 'sha256': digests,
                                        'recorded_from': GOLDEN_COMMIT}]
    with open(GOLDEN, 'w') as handle:
        json.dump(golden, handle, indent=1, sort_keys=True)
        handle.write('\n')
    print(f'recorded the digests of {GOLDEN_COMMIT} for {here}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
