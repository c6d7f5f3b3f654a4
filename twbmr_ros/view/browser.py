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
A headless Chromium driven by selenium: the docs' screenshot of the page, and its tests.

Debian's ``chromium`` and ``chromium-driver`` (apt); it renders WebGL in software
(SwiftShader), with a fresh profile and no background network traffic of its own.
"""

import importlib.util
import shutil
import tempfile

__all__ = ['count_frames', 'FLAGS', 'find_browser', 'frames_received', 'headless_chromium',
           'missing']

FLAGS = ('--headless=new', '--no-sandbox', '--use-angle=swiftshader',
         '--enable-unsafe-swiftshader', '--disable-background-networking',
         '--disable-component-update', '--disable-sync', '--no-first-run')
"""The flags that make a headless Chromium draw WebGL here and ask nothing of the network."""


def find_browser():
    """Return the paths of chromium and chromedriver (None where missing)."""
    return (shutil.which('chromium') or shutil.which('chromium-browser'),
            shutil.which('chromedriver'))


def missing() -> list:
    """Return what a headless page of ``view`` needs and is not installed here (names)."""
    chromium, driver = find_browser()
    absent = [name for name, path in (('chromium', chromium), ('chromedriver', driver))
              if path is None]
    return absent + [module for module in ('selenium', 'viser', 'yourdfpy')
                     if importlib.util.find_spec(module) is None]


def headless_chromium(size=(960, 640), network_log=False):
    """
    Start a headless Chromium; return ``(driver, profile directory)`` (remove it after).

    Parameters
    ----------
    size : tuple of int
        Window width and height (pixels).
    network_log : bool
        Keep the performance log (every request the page sends).

    """
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service
    chromium, driver = find_browser()
    profile = tempfile.mkdtemp(prefix='twbmr-chromium-')
    options = webdriver.ChromeOptions()
    for flag in FLAGS + (f'--window-size={size[0]},{size[1]}', f'--user-data-dir={profile}'):
        options.add_argument(flag)
    options.binary_location = chromium
    if network_log:
        options.set_capability('goog:loggingPrefs', {'performance': 'ALL'})
    browser = webdriver.Chrome(options=options, service=Service(driver))
    browser.set_page_load_timeout(120)
    browser.set_script_timeout(120)
    return browser, profile


COUNT_FRAMES = """(() => {
  const frames = window.__twbmrFrames = [];
  const draws = window.__twbmrDraws = [];
  const shown = window.__twbmrShown = [];
  let received = 0, drawnUpTo = 0;
  const drawn = () => {
    const now = Date.now();
    draws.push(now);
    if (received > drawnUpTo) { shown.push(now); drawnUpTo = received; }
    requestAnimationFrame(drawn);
  };
  requestAnimationFrame(drawn);
  const Native = window.Worker;
  window.Worker = class extends Native {
    constructor(...args) {
      super(...args);
      this.addEventListener('message', (event) => {
        if (event.data && event.data.type === 'message_batch') {
          frames.push(Date.now());
          received += 1;
        }
      });
    }
  };
})();"""
"""Run in each page before its own scripts: viser's client takes the websocket in a worker,
which hands each frame it received to the page as one ``message_batch`` message; this
notes when each came, when the browser gave the page an animation frame (the rate it can
draw at), and which of those frames came after an update not drawn yet (the frames that
drew an update: the rate the user sees the page move at), in ms since the epoch."""


def count_frames(browser) -> None:
    """Make the pages the browser opens from now on note each frame they receive."""
    browser.execute_cdp_cmd('Page.addScriptToEvaluateOnNewDocument', {'source': COUNT_FRAMES})


def frames_received(browser) -> tuple:
    """
    Return when the page received each frame, and drew, since the last call.

    ``(received, drawn, shown)``: lists of times (s since the epoch) of the frames of
    messages the page received (the view sends one per frame it draws), of its animation
    frames, and of those animation frames that drew an update received since the one
    before.  The page must have been opened after `count_frames`.
    """
    lists = browser.execute_script(
        'return [window.__twbmrFrames || [], window.__twbmrDraws || [], '
        'window.__twbmrShown || []].map((l) => l.splice(0, l.length));')
    return tuple([t * 1e-3 for t in times] for times in lists)
