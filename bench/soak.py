"""
Soak: simulator, gait node and recorder at 500 Hz real time for ``--minutes`` (30 by default).

``python -m bench soak [--minutes M]`` (or ``python -m bench.soak --minutes M``). The installed
``sim``, ``trot`` and ``record`` run on a private DDS domain (localhost discovery) with the run
record capped (the simulator's ``record_duration``, 60 s), so that nothing grows by design.
Every ``SAMPLE_S`` seconds of wall time each process's resident set (``VmRSS``) is sampled.
Figures, per process: RSS at the end of the warm-up (the first ``WARMUP_FRACTION`` of the run,
at most ``WARMUP_S``, at least until the run record is full: imports, code caches, DDS
history, the record and the bounded windows filling),
RSS at the end, the growth between (medians of a few samples at each end) and the slope of a
line fitted after the warm-up (MB per minute); and the states lost: what the simulator reports
published against what the recorder's report says the bag holds (quad_bg_sim.cli.bringup's
comparison, per state topic, with the gaps). Targets: growth < 5 MB per process, no state
lost. The bag is deleted afterwards (about 4 GB per 30 min); its report is kept in the results.
"""

import argparse
import json
import os
from pathlib import Path
import shutil
import subprocess
import sys
import tempfile
import time

import numpy as np

from bench.common import executable, load_average, log, save_results, stop_process

RATE_HZ = 500.0
MODEL, GAIT = 'quad', 'trot'
DOMAIN = 90
SAMPLE_S = 5.0
WARMUP_FRACTION = 0.2
WARMUP_S = 120.0
# Samples whose median stands for the RSS at either end of the measured window.
END_SAMPLES = 5
RECORD_DURATION_S = 60.0
TARGETS = {'rss_growth_mb': 5.0, 'lost_states': 0}
PROCESSES = (('sim', ('quad_bg_sim', 'sim')), ('gait', ('quad_gait', GAIT)),
             ('record', ('quad_msgs_tools', 'record')))


def _rss_mb(pid: int) -> float | None:
    try:
        for line in Path(f'/proc/{pid}/status').read_text().splitlines():
            if line.startswith('VmRSS:'):
                return int(line.split()[1]) / 1024.0
    except (OSError, ValueError):
        return None
    return None


def growth(times: list[float], rss: list[float], warmup: float) -> dict:
    """
    Summarize one process's RSS samples after the warm-up.

    :param times: wall seconds since the clock started.
    :param rss: MB at those times.
    :param warmup: seconds of warm-up to leave out.
    :return: ``start_mb``, ``end_mb``, ``growth_mb`` (medians of END_SAMPLES samples at each
        end), ``slope_mb_per_min`` (least squares), ``peak_mb``, ``samples``.
    """
    t = np.array([a for a, v in zip(times, rss) if a >= warmup and v is not None])
    v = np.array([v for a, v in zip(times, rss) if a >= warmup and v is not None])
    if v.size < 2:
        return {'samples': int(v.size)}
    k = min(END_SAMPLES, max(1, v.size // 4))
    start, end = float(np.median(v[:k])), float(np.median(v[-k:]))
    slope = float(np.polyfit(t / 60.0, v, 1)[0])
    return {'start_mb': start, 'end_mb': end, 'growth_mb': end - start,
            'slope_mb_per_min': slope, 'peak_mb': float(v.max()), 'samples': int(v.size)}


def _bringup_comparison():
    try:
        from quad_bg_sim.nodes import bringup
    except ImportError:     # the workspace is not sourced: its install tree is next to us
        from bench.common import INSTALL
        sys.path[:0] = [str(p) for p in INSTALL.glob('*/lib/python3*/site-packages')]
        from quad_bg_sim.nodes import bringup
    return bringup.bag_loss, bringup.loss_lines


def soak(minutes: float, domain: int = DOMAIN) -> dict:
    """Run the graph for ``minutes`` of simulated (= wall) time; return the figures."""
    from bench import node_rates
    bag_loss, loss_lines = _bringup_comparison()
    duration = 60.0 * minutes
    work = Path(tempfile.mkdtemp(prefix='bench-soak-'))
    metrics, report = work / 'metrics.json', work / 'recorder_report.json'
    env = node_rates._env(domain)
    commands = {
        'record': [str(executable('quad_msgs_tools', 'record')), '-o', str(work / 'bag'),
                   '--report', str(report)],
        'gait': [str(executable('quad_gait', GAIT)), '--ros-args', '-p', f'model:={MODEL}'],
        'sim': [str(executable('quad_bg_sim', 'sim')), '--ros-args',
                '-p', f'model:={MODEL}', '-p', f'initial_gait:={GAIT}',
                '-p', f'publish_rate:={RATE_HZ!r}', '-p', 'real_time_factor:=1.0',
                '-p', f'duration:={duration!r}', '-p', f'metrics_file:={metrics}',
                '-p', f'record_duration:={RECORD_DURATION_S!r}',
                '-p', 'wait_for_commands:=true', '-p', 'wait_for_subscribers:=2',
                '-p', 'wait_for_all_topics:=true'],
    }
    # The run record's arrays are touched as they fill: its RSS grows by design until it is
    # full, so the warm-up lasts at least that long.
    warmup = max(min(WARMUP_S, WARMUP_FRACTION * duration), RECORD_DURATION_S + 2 * SAMPLE_S)
    out: dict = {'minutes': minutes, 'rate_hz': RATE_HZ, 'model': MODEL, 'gait': GAIT,
                 'record_duration_s': RECORD_DURATION_S, 'warmup_s': warmup,
                 'sample_s': SAMPLE_S, 'domain': domain, 'targets': TARGETS,
                 'load_average_start': load_average(),
                 'commands': {n: ' '.join(c) for n, c in commands.items()}}
    procs: dict[str, subprocess.Popen] = {}
    logs = {}
    samples: dict[str, list] = {n: [] for n in commands}
    times: list[float] = []
    try:
        for name in ('record', 'gait', 'sim'):
            logs[name] = open(work / f'{name}.log', 'w')
            procs[name] = subprocess.Popen(commands[name], env=env, stdout=logs[name],
                                           stderr=subprocess.STDOUT)
        sim_log = work / 'sim.log'
        end = time.monotonic() + 180
        while 'clock running' not in sim_log.read_text():
            if procs['sim'].poll() is not None or time.monotonic() > end:
                out['error'] = 'the simulator did not start: ' + sim_log.read_text()[-500:]
                return out
            time.sleep(0.1)
        start = time.monotonic()
        log(f'soak: clock running; {minutes:g} min, RSS every {SAMPLE_S:g} s')
        next_log = start + 60
        while procs['sim'].poll() is None:
            for name, proc in procs.items():
                samples[name].append(_rss_mb(proc.pid))
            times.append(time.monotonic() - start)
            dead = [n for n, p in procs.items() if n != 'sim' and p.poll() is not None]
            if dead:
                out['error'] = f'{dead[0]} exited with code {procs[dead[0]].returncode}'
                break
            if time.monotonic() >= next_log:
                next_log += 60
                log('soak: ' + ', '.join(f'{n} {samples[n][-1]:.1f} MB' for n in procs
                                         if samples[n][-1] is not None))
            if time.monotonic() > start + 2 * duration + 120:
                out['error'] = 'the simulator did not end in twice its duration'
                break
            time.sleep(SAMPLE_S)
    finally:
        codes = {}
        # As bringup: the simulator first (it waits for its readers' acknowledgements), the
        # recorder last (it drains what DDS holds for it).
        for name, timeout in (('sim', 30.0), ('gait', 10.0), ('record', 60.0)):
            if name in procs:
                codes[name] = stop_process(procs[name], timeout)
        for f in logs.values():
            f.close()
    out['exit_codes'] = codes
    out['rss_mb'] = {n: growth(times, samples[n], warmup) for n in samples}
    out['rss_samples'] = {'t_s': times, **samples}
    if not metrics.exists():
        out.setdefault('error', 'no metrics from the simulator: '
                       + (work / 'sim.log').read_text()[-500:])
        return out
    node = json.loads(metrics.read_text())['sim_node']
    out['sim_node'] = {k: node.get(k) for k in (
        'simulated_s', 'run_wall_s', 'achieved_rtf', 'ticks', 'overruns', 'late_commands',
        'watchdog_trips', 'record_truncated', 'acked', 'published')}
    loss = bag_loss(node.get('published', {}), report, 1.0 / RATE_HZ)
    out['loss'] = loss
    out['loss_lines'] = loss_lines(loss, str(work / 'bag'))
    out['lost_states'] = (None if 'bag' in loss
                          else sum(max(0, e['missing']) for e in loss.values()))
    try:
        out['recorder_report'] = json.loads(report.read_text())
    except (OSError, ValueError):
        pass
    out['bag_bytes'] = sum(p.stat().st_size for p in (work / 'bag').glob('*'))
    out['load_average_end'] = load_average()
    shutil.rmtree(work, ignore_errors=True)
    return out


def missing_executables() -> list[str]:
    """Return the executables the soak needs that are not installed."""
    return [f'{pkg}/{name}' for _, (pkg, name) in PROCESSES
            if not executable(pkg, name).is_file()]


def run(quick: bool = False, repeats: int | None = None, minutes: float | None = None) -> dict:
    """Run the soak once (``--quick``: 2 minutes)."""
    missing = missing_executables()
    if missing:
        return {'error': f'not installed: {", ".join(missing)}', 'missing': missing}
    minutes = minutes if minutes is not None else (2.0 if quick else 30.0)
    result = soak(minutes)
    verdict = {name: (r.get('growth_mb') is not None
                      and r['growth_mb'] < TARGETS['rss_growth_mb'])
               for name, r in result.get('rss_mb', {}).items()}
    result['meets'] = {'rss_growth': verdict, 'lost_states': result.get('lost_states') == 0}
    return result


def main(argv: list[str] | None = None) -> int:
    """``python -m bench.soak``: run it, save bench/results/soak.json, print the figures."""
    p = argparse.ArgumentParser(prog='python -m bench.soak', description=__doc__.split('\n')[1])
    p.add_argument('--minutes', type=float, default=30.0, help='length of the run (30)')
    p.add_argument('--quick', action='store_true', help='a smoke run: results/quick/')
    args = p.parse_args(argv)
    if not args.minutes > 0:
        print(f'python -m bench.soak: error: --minutes must be positive, got {args.minutes}',
              file=sys.stderr)
        return 2
    started = time.perf_counter()
    data = run(quick=args.quick, minutes=args.minutes)
    data['elapsed_s'] = time.perf_counter() - started
    command = f'python -m bench.soak --minutes {args.minutes:g}' + \
        (' --quick' if args.quick else '')
    path = save_results('soak', data, command, args.quick)
    log(f'soak: results in {path}')
    print(json.dumps({k: data.get(k) for k in ('error', 'rss_mb', 'lost_states', 'meets')},
                     indent=1))
    return 1 if data.get('error') else 0


if __name__ == '__main__':
    os.environ.setdefault('PYTHONUNBUFFERED', '1')
    sys.exit(main())
