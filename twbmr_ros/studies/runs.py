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

"""What the command-line tools share: outputs written whole or not at all, and their stop."""

import contextlib
import os
import signal
import threading
from typing import Callable, Mapping


def write_all(folder: str, files: Mapping[str, Callable[[str], None]]) -> None:
    """
    Write every ``name: writer(path)`` into ``folder``, each whole or not at all.

    Every writer writes a hidden partial file first (``.partial.NAME``, the same extension);
    only once all of them are written are they renamed into place.  An error or an interrupt
    while they are written leaves no partial file behind, and the earlier files as they were.
    """
    os.makedirs(folder, exist_ok=True)
    written = []
    try:
        for name, writer in files.items():
            partial = os.path.join(folder, f'.partial.{name}')
            written.append((partial, os.path.join(folder, name)))
            writer(partial)
        for partial, path in written:
            os.replace(partial, path)
    finally:
        for partial, _ in written:
            if os.path.exists(partial):
                os.remove(partial)


def interrupt_once(signum, frame):
    """
    Signal handler: raise KeyboardInterrupt, and ignore SIGINT and SIGTERM from now on.

    The stop under way (partial outputs removed, processes ended, a summary) then runs to
    its end: a second Ctrl-C cannot cut it short.
    """
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    raise KeyboardInterrupt


@contextlib.contextmanager
def stop_on_signals():
    """
    Within the block, the first SIGINT or SIGTERM raises KeyboardInterrupt (`interrupt_once`).

    Only on the main thread (elsewhere the block runs as it is); the handlers from before are
    restored after it.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = {number: signal.signal(number, interrupt_once)
                for number in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield
    finally:
        for number, handler in previous.items():
            signal.signal(number, handler)
