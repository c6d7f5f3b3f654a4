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
Write the README's screenshot of the view page: ``view --bag`` of a bag, in headless Chromium.

``python3 tools/view_screenshot.py --bag demo_output/demo_bag --output doc/figures/view.png``
(run inside tools/with_ros.sh; `make docs-figures` runs it on the demo's bag): it starts
``view --bag`` on a free port, opens the page, scrubs to ``--time`` and saves the page as
the browser drew it.
"""

import argparse
import re
import shutil
import socket
import subprocess
import sys
import time

from selenium.webdriver.common.by import By
from selenium.webdriver.common.keys import Keys

from twbmr_ros.view.browser import headless_chromium


def free_port() -> int:
    """Return a port that is free on 127.0.0.1 now."""
    with socket.socket() as probe:
        probe.bind(('127.0.0.1', 0))
        return probe.getsockname()[1]


def wait_for(predicate, timeout, what):
    """Poll ``predicate`` until true; raise after ``timeout`` s of wall time."""
    end = time.monotonic() + timeout
    while not predicate():
        if time.monotonic() > end:
            raise SystemExit(f'view_screenshot: {what} did not happen in {timeout:g} s')
        time.sleep(0.2)


def main():
    """Serve the bag, scrub, save the screenshot; exit 0."""
    parser = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    parser.add_argument('--bag', required=True)
    parser.add_argument('--output', required=True)
    parser.add_argument('--time', type=float, default=1.9,
                        help="bag time shown (s; default: in the demo's first step forward)")
    options = parser.parse_args()
    port = free_port()
    view = subprocess.Popen([sys.executable, '-m', 'twbmr_ros.apps.view', '--port', str(port),
                             '--bag', options.bag], stdout=subprocess.PIPE, text=True)
    browser, profile = None, None
    try:
        line = view.stdout.readline()
        while line and not line.startswith('view: http://'):
            line = view.stdout.readline()           # viser's own banner
        if not line:
            raise SystemExit('view_screenshot: view did not start')
        browser, profile = headless_chromium(size=(1280, 800))
        browser.get(f'http://127.0.0.1:{port}')
        text = browser.find_element(By.TAG_NAME, 'body')
        wait_for(lambda: 'upright' in text.text or 'FALLEN' in text.text, 120, 'the robot')
        fields = browser.find_elements(By.CSS_SELECTOR, 'input:not([type="checkbox"])')
        scrub = [field for field in fields if field.is_displayed() and field.is_enabled()][0]
        scrub.send_keys(Keys.CONTROL, 'a')
        scrub.send_keys(f'{options.time:.2f}', Keys.ENTER)
        wait_for(lambda: any(abs(float(t) - options.time) < 0.05
                             for t in re.findall(r't = ([-\d.]+) s', text.text)), 60, 'the scrub')
        # the browser's own note on software WebGL is not part of the page: close it
        browser.execute_script("document.querySelectorAll('.mantine-Notification-root button')"
                               '.forEach(button => button.click())')
        time.sleep(2.0)             # the plots and the scene of that time drawn
        browser.save_screenshot(options.output)
        print(f'view_screenshot: wrote {options.output} ({options.bag} at {options.time} s)')
    finally:
        if browser is not None:
            browser.quit()
            shutil.rmtree(profile, ignore_errors=True)
        view.terminate()
        view.wait(30)


if __name__ == '__main__':
    main()
