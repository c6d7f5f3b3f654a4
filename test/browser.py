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
A headless Chromium for the tests of the ``view`` page (selenium with Debian's chromium).

Without a browser the tests skip with the reason, except under ``CI=true``, where a missing
browser fails them: CI must not turn into a silent skip (``.ci/run`` installs it).
"""

import io
import json
import os
import shutil
import time
from urllib.parse import urlparse

import numpy as np
import pytest

LOCAL = {'127.0.0.1', 'localhost', '[::1]', '::1'}


def need_browser():
    """Return (chromium, chromedriver) paths; skip (fail under CI=true) where missing."""
    from twbmr_ros.view.browser import find_browser
    chromium, driver = find_browser()
    missing = [name for name, path in (('chromium', chromium), ('chromedriver', driver),
                                       ) if path is None]
    try:
        import selenium  # noqa: F401
    except ImportError:
        missing.append('selenium (pip)')
    try:
        import viser  # noqa: F401
    except ImportError:
        missing.append('viser (pip install twbmr_ros[view])')
    if missing:
        why = (f'the view tests need {", ".join(missing)}: apt-get install chromium '
               'chromium-driver (as .ci/run does)')
        if os.environ.get('CI') == 'true':
            pytest.fail(why + ' -- under CI=true a missing browser fails')
        pytest.skip(why)
    return chromium, driver


class Browser:
    """One headless Chromium page, with its network log."""

    def __init__(self):
        from twbmr_ros.view.browser import headless_chromium
        need_browser()
        self.driver, self.profile = headless_chromium(network_log=True)
        self.hosts = set()

    def load(self, url):
        self.driver.get(url)

    def requested_hosts(self) -> set:
        """Return every host the page sent a request to so far (http, ws)."""
        for entry in self.driver.get_log('performance'):
            message = json.loads(entry['message'])['message']
            if message['method'] in ('Network.requestWillBeSent',
                                     'Network.webSocketCreated'):
                url = (message['params'].get('request') or message['params'])['url']
                if urlparse(url).scheme in ('http', 'https', 'ws', 'wss'):
                    self.hosts.add(urlparse(url).hostname)
        return set(self.hosts)

    def text(self) -> str:
        return self.driver.execute_script('return document.body.innerText')

    def wait_text(self, predicate, timeout=120.0):
        """Return the page's text once ``predicate(text)``; fail after ``timeout`` s."""
        end = time.monotonic() + timeout
        text = ''
        while time.monotonic() < end:
            text = self.text()
            if predicate(text):
                return text
            time.sleep(0.2)
        raise AssertionError(f'the page never showed what was waited for; it shows:\n{text}')

    def button(self, label, folder=None):
        """Return the (first) button ``label`` of the page, or of its panel folder ``folder``."""
        from selenium.webdriver.common.by import By
        within = self.driver if folder is None else self.folder(folder)
        buttons = [b for b in within.find_elements(By.TAG_NAME, 'button')
                   if b.text.strip() == label]
        assert buttons, f'no button {label!r} on the page' + (
            f' in {folder!r}' if folder else '')
        return buttons[0]

    def folder(self, title):
        """Return the panel's folder ``title`` (viser's: a bordered paper, its title first)."""
        from selenium.webdriver.common.by import By
        found = self.driver.find_elements(
            By.XPATH, f"//div[@data-with-border='true'][./div[normalize-space(text())="
            f"'{title}']]")
        assert len(found) == 1, f'{len(found)} folders {title!r} on the page'
        return found[0]

    def screenshot(self) -> np.ndarray:
        """Return the page as RGB pixels, shape (H, W, 3)."""
        import matplotlib.image
        png = self.driver.get_screenshot_as_png()
        return (matplotlib.image.imread(io.BytesIO(png), format='png')[:, :, :3] * 255
                ).round().astype(np.uint8)

    def close(self):
        self.driver.quit()
        shutil.rmtree(self.profile, ignore_errors=True)


def colour_mask(pixels, rgb, tolerance=40) -> np.ndarray:
    """Return where the pixels are within ``tolerance`` of a colour (per channel)."""
    return np.all(np.abs(pixels.astype(int) - np.array(rgb)) <= tolerance, axis=-1)
