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
``view [--host 127.0.0.1] [--port 8080] [--bag DIR]``: the run, or a bag, in the browser.

Live: a plain rclpy node (`twbmr_ros.view.live.ViewNode`) that finds every robot of the
running simulation by its namespace and serves a page (viser) with the 3D scene, the plots
of the last 10 s and the controls.  ``--bag DIR`` plays a recorded bag on the same page
(`twbmr_ros.view.replay`, on the node `twbmr_ros.view.replay_node.ReplayNode`);
``--ros-args --params-file FILE`` gives the URDF of robots whose robot_description the bag
lacks.  The page is served on ``--host`` only (default
127.0.0.1: nothing is exposed to the network unless asked).  An optional extra: without
viser it exits 2 with the line that installs it; a port in use, or a bag that cannot be
played, exits 2 with one line.
"""

import argparse
import errno
import socket
import sys

import rclpy

from . import OneLineParser
from ..ros.node_main import BAD_START, run_node

INSTALL = 'pip install "twbmr_ros[view]" (viser and yourdfpy, pinned in requirements-ros.txt)'


def port_number(text: str) -> int:
    """Return a TCP port given on the command line (1 to 65535); argparse says what is wrong."""
    try:
        port = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f'{text!r} is not a port number (1 to 65535)') from None
    if not 1 <= port <= 65535:
        raise argparse.ArgumentTypeError(f'{port} is not a port number (1 to 65535)')
    return port


def port_free(host: str, port: int) -> str:
    """Return '' if the page can be served on (host, port), else why not."""
    with socket.socket(socket.AF_INET6 if ':' in host else socket.AF_INET) as probe:
        probe.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            probe.bind((host, port))
        except OSError as err:
            if err.errno == errno.EADDRINUSE:
                return (f'port {port} on {host} is in use (another view?): give another '
                        'with --port')
            return f'cannot serve on {host}:{port}: {err.strerror}: give another --host'
    return ''


def replay(options, ros_args) -> int:
    """Play a bag on the page until SIGINT/SIGTERM; exit 0 (2: a bag that cannot be played)."""
    from ..core.config_files import ConfigFileError, ros_arguments
    from ..core.physics.description import DescriptionError
    from ..core.settings import ParameterError
    from ..view.replay import BagError, params_descriptions, read_recording
    try:
        recording = read_recording(options.bag)
        files = [path for flag, path in ros_arguments(ros_args) if flag == '--params-file']
        missing = [robot for robot in recording.robots if robot not in recording.descriptions]
        # read even when the bag has every URDF: a typo in them is said all the same
        descriptions = params_descriptions(files, missing) if missing or files else {}
    except (BagError, ConfigFileError, ParameterError, DescriptionError) as err:
        print(f'view: {err}', file=sys.stderr)
        return BAD_START
    from ..view.replay_node import ReplayNode

    def create():
        node = ReplayNode(options.host, options.port, recording, descriptions)
        print(f'view: http://{options.host}:{node.page.port} (bag {options.bag}, '
              f'{recording.duration:.1f} s, robots: '
              f'{", ".join(r or "robot" for r in recording.robots)})', flush=True)
        return node

    return run_node(create, 'twbmr_view', ros_args)


def main(args=None):
    """Serve the page of the live run (or of ``--bag``); exit 0 at SIGINT/SIGTERM."""
    argv = sys.argv if args is None else args
    parser = OneLineParser(prog='view', description=__doc__.strip().splitlines()[0])
    parser.add_argument('--host', default='127.0.0.1',
                        help='address to serve the page on (default 127.0.0.1)')
    parser.add_argument('--port', type=port_number, default=8080, help='port (default 8080)')
    parser.add_argument('--bag', metavar='DIR', help='play this bag instead of the live run')
    options = parser.parse_args(rclpy.utilities.remove_ros_args(argv)[1:])
    try:
        import viser  # noqa: F401 - the optional extra
        import yourdfpy  # noqa: F401
    except ImportError as err:
        print(f'view: needs the view extra ({err.name} is missing): {INSTALL}',
              file=sys.stderr)
        return BAD_START
    why = port_free(options.host, options.port)
    if why:
        print(f'view: {why}', file=sys.stderr)
        return BAD_START
    if options.bag is not None:
        return replay(options, argv)
    from ..view.live import ViewNode

    def create():
        node = ViewNode(options.host, options.port)
        print(f'view: http://{options.host}:{node.page.port}', flush=True)
        return node

    return run_node(create, 'twbmr_view', argv)


if __name__ == '__main__':
    sys.exit(main())
