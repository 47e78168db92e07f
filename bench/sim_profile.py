"""
Where the simulator node's tick goes: py-spy attached to ``sim`` during a real-time run.

``python -m bench.sim_profile --py-spy /tmp/pyspy-venv/bin/py-spy`` runs one item-4
configuration (500 Hz, recorder on, 25 s) and samples the simulator with py-spy (native frames,
200 Hz, 12 s), then writes bench/results/sim_profile.json: the share of the physics thread's
tick samples under each frame. py-spy is not a project dependency: install it into a throwaway
venv (``python3 -m venv /tmp/pyspy-venv && /tmp/pyspy-venv/bin/pip install py-spy``); the report
shows the last profile taken, with this command.
"""

import argparse
from collections import Counter
import json
from pathlib import Path
import subprocess
import sys
import tempfile
import threading
import time

from bench.common import load_results, log, save_results

# Frames whose inclusive share of the tick is reported, by a substring of py-spy's frame text.
FRAMES = {
    'publish (SimNode._publish)': 'SimNode._publish ',
    'Publisher.publish (rclpy)': 'Publisher.publish ',
    'Fast DDS write (DataWriterImpl::write_w_timestamp)': 'DataWriterImpl::write_w_timestamp',
    'shared-memory push (SharedMemTransport::send)': 'SharedMemTransport::send',
    'semaphore post (waking subscribers)': 'sem_post',
    'message conversion (convert_from_py)': 'convert_from_py',
    'physics (Plant.step)': 'Plant.step ',
    'integrator step': 'FixedStepSolver.step ',
    'the C step (BoundKernel.rosenbrock)': 'BoundKernel.rosenbrock ',
    'energy bookkeeping (Derived.powers)': 'Derived.powers ',
    'energy bookkeeping, C (BoundKernel.group_powers)': 'BoundKernel.group_powers ',
    'observation (observation.StateSampler)': 'StateSampler.',
}


def summarise(raw: str) -> dict:
    """Shares of the physics thread's tick samples under each of :data:`FRAMES`."""
    counts: Counter = Counter()
    threads: Counter = Counter()
    total = 0
    for line in raw.splitlines():
        stack, _, n = line.rstrip().rpartition(' ')
        if not n.isdigit():
            continue
        frames = stack.split(';')
        threads[frames[0].split(': ')[-1]] += int(n)
        if not any('_tick_once' in f for f in frames):
            continue
        total += int(n)
        for label, needle in FRAMES.items():
            if any(needle in f for f in frames):
                counts[label] += int(n)
    return {'tick_samples': total, 'thread_samples': dict(threads),
            'tick_shares': {k: counts[k] / total if total else None for k in FRAMES}}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog='python -m bench.sim_profile')
    p.add_argument('--py-spy', required=True, help='path of a py-spy executable')
    p.add_argument('--domain', type=int, default=88)
    args = p.parse_args(argv)
    if not Path(args.py_spy).is_file():
        p.error(f'--py-spy {args.py_spy}: no such file')
    from bench import realtime
    result: dict = {}
    run = threading.Thread(target=lambda: result.update(
        realtime.measure(500.0, True, False, 25.0, args.domain)))
    run.start()
    pid = None
    pattern = f'quad_bg_sim/sim --ros-args -p model:={realtime.MODEL}'
    for _ in range(600):
        found = subprocess.run(['pgrep', '-f', pattern], capture_output=True,
                               text=True).stdout.split()
        if found:
            pid = found[0]
            break
        time.sleep(0.1)
    if pid is None:
        run.join()
        raise SystemExit('sim_profile: error: the simulator did not start')
    time.sleep(8.0)
    with tempfile.NamedTemporaryFile(suffix='.txt') as tmp:
        cmd = [args.py_spy, 'record', '-p', pid, '-d', '12', '-r', '200', '-f', 'raw', '-o',
               tmp.name, '--threads', '-n']
        log('sim_profile: ' + ' '.join(cmd))
        subprocess.run(cmd, capture_output=True)
        raw = Path(tmp.name).read_text()
    run.join()
    shown = cmd[:4] + ['<sim pid>'] + cmd[5:9] + ['<file>'] + cmd[11:]
    data = {'py_spy_command': ' '.join(shown), **summarise(raw),
            'run': {k: result.get(k) for k in ('rate_hz', 'recorder', 'achieved_rtf',
                                               'tick_ms', 'cpu_percent', 'overruns')}}
    command = f'python -m bench.sim_profile --py-spy {args.py_spy}'
    save_results('sim_profile', data, command, quick=False)
    print(json.dumps(load_results('sim_profile')['tick_shares'], indent=1))
    return 0


if __name__ == '__main__':
    sys.exit(main())
