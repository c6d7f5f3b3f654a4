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
Benchmark of the installed simulator's pacing against the wall clock, over real DDS.

Run from the package root after ``colcon build`` and ``source install/setup.bash``::

    python3 benchmarks/bench_realtime.py [--duration 60] [--rtf 1.0] [--free-duration 10]

It starts the installed ``simulator`` in a fresh ROS domain (localhost discovery), listens
to ``/clock`` (best effort, depth 1: always the newest time) and prints

* paced run (``real_time_factor`` = --rtf, default 1.0) over --duration s of wall time,
  measured from the first /clock message received: the drift
  ``|(sim - sim0) - rtf (wall - wall0)|`` (wall = reception time, so the probe's own
  latency counts), largest, 99th percentile and final, in ms, and the achieved
  factor (simulated s per wall s) with its relative error from --rtf;
* free running (``real_time_factor`` = 0.0) over --free-duration s (default 10): the
  simulated seconds per wall second;
* the simulator's own /diagnostics counters (overruns, resyncs) at the end of each run.

The parameters are given in a parameter file read after config/simulator.yaml: a
``-p name:=value`` would be overridden by that file's node-specific entry.
"""

import argparse
import os
import sys
import tempfile
import time

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(os.path.dirname(HERE), 'test'))

from diagnostic_msgs.msg import DiagnosticArray  # noqa: E402
from rclpy.qos import QoSProfile, ReliabilityPolicy  # noqa: E402
from ros_harness import next_domain_id, Probe, RosProcess  # noqa: E402
from rosgraph_msgs.msg import Clock  # noqa: E402

LATEST = QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT)


def run(rtf: float, duration: float, tmpdir: str) -> dict:
    """Run the simulator at ``rtf`` for ``duration`` s of wall time; return the figures."""
    path = os.path.join(tmpdir, f'rtf_{rtf:g}.yaml')
    with open(path, 'w') as out:
        out.write(f'/**/*:\n  ros__parameters:\n    real_time_factor: {float(rtf)!r}\n')
    domain = next_domain_id()
    probe = Probe(domain, 'bench_realtime')
    samples = []
    diagnostics = {}
    probe.node.create_subscription(
        Clock, '/clock',
        lambda m: samples.append((time.monotonic(), m.clock.sec + m.clock.nanosec * 1e-9)),
        LATEST)

    def on_diagnostics(msg):
        for status in msg.status:
            diagnostics.update({kv.key: kv.value for kv in status.values})

    probe.node.create_subscription(DiagnosticArray, '/diagnostics', on_diagnostics, 10)
    sim = RosProcess('simulator', domain,
                     param_files=['robot.yaml', 'simulator.yaml', path])
    try:
        if not probe.spin_until(lambda: samples, 30.0):
            raise RuntimeError(f'no /clock from the simulator:\n{sim.output()}')
        wall0, sim0 = samples[0]
        drifts = []
        seen = 0
        end = wall0 + duration
        while time.monotonic() < end:
            probe.executor.spin_once(timeout_sec=0.05)
            for wall, stamp in samples[seen:]:
                drifts.append(abs((stamp - sim0) - rtf * (wall - wall0)))
            seen = len(samples)
        wall1, sim1 = samples[-1]
        status = sim.stop()
    finally:
        sim.kill()
        probe.close()
    return {'factor': (sim1 - sim0) / (wall1 - wall0), 'wall': wall1 - wall0,
            'sim': sim1 - sim0, 'max_drift': max(drifts) if drifts else float('nan'),
            'p99_drift': sorted(drifts)[int(0.99 * (len(drifts) - 1))] if drifts else float('nan'),
            'final_drift': drifts[-1] if drifts else float('nan'), 'messages': len(samples),
            'exit': status, 'diagnostics': diagnostics}


def main():
    """Parse the options, run both measurements and print labelled figures."""
    parser = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    parser.add_argument('--duration', type=float, default=60.0,
                        help='wall time of the paced run (s), default 60')
    parser.add_argument('--rtf', type=float, default=1.0,
                        help='real_time_factor of the paced run, default 1.0')
    parser.add_argument('--free-duration', type=float, default=10.0,
                        help='wall time of the free-running run (s), default 10')
    args = parser.parse_args()
    if args.rtf <= 0.0:
        parser.error('--rtf must be > 0 (the free-running speed is measured anyway)')
    with tempfile.TemporaryDirectory(prefix='bench-realtime-') as tmpdir:
        paced = run(args.rtf, args.duration, tmpdir)
        free = run(0.0, args.free_duration, tmpdir)
    diag = paced['diagnostics']
    print(f'paced run, real_time_factor {args.rtf:g}, {paced["wall"]:.1f} s wall, '
          f'{paced["messages"]} /clock messages')
    print(f'  drift |sim - rtf * wall|, max    : {paced["max_drift"] * 1e3:8.2f} ms')
    print(f'  drift |sim - rtf * wall|, 99 %   : {paced["p99_drift"] * 1e3:8.2f} ms')
    print(f'  drift |sim - rtf * wall|, final  : {paced["final_drift"] * 1e3:8.2f} ms')
    print(f'  achieved factor (sim s / wall s) : {paced["factor"]:10.4f} '
          f'({(paced["factor"] / args.rtf - 1.0) * 100:+.3f} % from {args.rtf:g})')
    print(f'  simulator overruns / resyncs     : {diag.get("overruns", "?")} / '
          f'{diag.get("resyncs", "?")}')
    print(f'  exit status after SIGINT         : {paced["exit"]}')
    print(f'free running, real_time_factor 0, {free["wall"]:.1f} s wall')
    print(f'  speed (simulated s per wall s)   : {free["factor"]:10.2f}')
    print(f'  simulator measured factor        : '
          f'{free["diagnostics"].get("real_time_factor_measured", "?")}')
    print(f'  exit status after SIGINT         : {free["exit"]}')
    return 0 if paced['exit'] == 0 and free['exit'] == 0 else 1


if __name__ == '__main__':
    sys.exit(main())
