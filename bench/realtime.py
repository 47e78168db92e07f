"""
Item 4, real-time quality of the node graph: simulator, gait node, optionally the recorder.

Each configuration runs the installed ``sim`` and ``gait`` executables (and ``record``) on a
private DDS domain (80-89, localhost discovery) for a 60 s window of wall time (10 s with
``--quick``), with a probe node subscribed to ``joint_states``: bench/node_rates.py's probe and
process helpers, with the recorder and the CPU hog added here. Figures:

* achieved real-time factor: the simulator's own ``sim_node.achieved_rtf`` (simulated s over
  wall s of its run), and its deviation from 1;
* publish-period error at the probe: |arrival interval - nominal period|, p50, p99, max;
* command-to-state latency (command received -> first state published that applied it) and
  the state-to-command round trip, p50, p99, max, from the simulator's report;
* CPU per node (% of one core, /proc/<pid>/stat over the window);
* recorder drops: what the recorder reports lost (not written, lost in transport) and the
  joint_states it holds against the states the simulator published.

Configurations: 250, 500 and 1000 Hz without and with the recorder, and each rate with the
recorder and a CPU hog (a busy loop pinned to core 1, killed after the run); and 500 Hz with the
recorder and ``RMW_FASTRTPS_PUBLICATION_MODE=ASYNCHRONOUS`` (Fast DDS sends from its own
thread instead of the publishing one), the measured form of a proposal.
"""

import os
from pathlib import Path
import re
import shutil
import subprocess
import sys
import tempfile
import threading
import time

import numpy as np

from bench.common import executable, HOG_CORE, load_average, log, pinned, stop_process

RATES = (250.0, 500.0, 1000.0)
DOMAINS = range(80, 90)
MODEL, GAIT = 'quad', 'trot'
TARGETS = {'rtf_deviation': 0.005, 'period_p99_ms': 1.0, 'command_to_state_p99_ms': 3.0,
           'recorder_drops': 0}
STATE_TOPICS = ('/clock', '/joint_states', '/odom', '/foot_contacts', '/motor_power',
                '/energy')
REQUIRED = (('quad_bg_sim', 'sim'), ('quad_gait', 'gait'))
OPTIONAL = (('quad_msgs_tools', 'record'),)


def missing_executables() -> list[str]:
    """Return the executables item 4 needs that are not installed."""
    return [f'{pkg}/{name}' for pkg, name in REQUIRED + OPTIONAL
            if not executable(pkg, name).is_file()]


def _percentiles(values: np.ndarray) -> dict:
    if values.size == 0:
        return {'n': 0, 'p50': None, 'p99': None, 'max': None}
    return {'n': int(values.size), 'p50': float(np.percentile(values, 50)),
            'p99': float(np.percentile(values, 99)), 'max': float(values.max())}


_TOPIC_LINE = re.compile(r'^\s+(\S+) \[[^\]]+\]: (\d+) messages(?: \(lost: (.*)\))?$')


def parse_recorder_report(text: str) -> dict:
    """Per-topic message counts and losses from the recorder's closing report."""
    topics = {}
    for line in text.splitlines():
        m = _TOPIC_LINE.match(line)
        if not m:
            continue
        lost = {'not_written': 0, 'transport': 0}
        for part in (m.group(3) or '').split(','):
            part = part.strip()
            if part.endswith('not written'):
                lost['not_written'] = int(part.split()[0])
            elif part.endswith('lost in transport'):
                lost['transport'] = int(part.split()[0])
        topics[m.group(1)] = {'messages': int(m.group(2)), **lost}
    return topics


def measure(rate: float, recorder: bool, hog: bool, window: float, domain: int,
            publication_mode: str | None = None) -> dict:
    """
    Run the graph once; return the figures (or ``error``).

    :param publication_mode: ``RMW_FASTRTPS_PUBLICATION_MODE`` for every node (rmw_fastrtps'
        default, synchronous: the publishing thread does the transport send, when None).
    """
    from bench import node_rates
    import json
    work = Path(tempfile.mkdtemp(prefix='bench-realtime-'))
    metrics = work / 'metrics.json'
    settle = 1.0
    env = node_rates._env(domain)
    if publication_mode:
        env['RMW_FASTRTPS_PUBLICATION_MODE'] = publication_mode
    # The clock starts once the gait node has answered and joint_states has its subscribers
    # (gait node, probe, recorder); with the recorder, once every state topic has one too, so
    # the bag holds the run from its first state. The run ends with SIGINT after the window
    # (the simulator writes its metrics on shutdown): a slow run does not lengthen the suite.
    subscribers = 3 if recorder else 2
    sim_cmd = [str(executable('quad_bg_sim', 'sim')), '--ros-args',
               '-p', f'model:={MODEL}', '-p', f'publish_rate:={float(rate)!r}',
               '-p', 'duration:=0.0', '-p', f'metrics_file:={metrics}',
               '-p', f'wait_for_subscribers:={subscribers}',
               '-p', f'wait_for_all_topics:={"true" if recorder else "false"}']
    gait_cmd = [str(executable('quad_gait', 'gait')), '--ros-args', '-p', f'gait:={GAIT}',
                '-p', f'model:={MODEL}']
    rec_cmd = [str(executable('quad_msgs_tools', 'record')), '-o', str(work / 'bag')]
    out = {'rate_hz': rate, 'recorder': recorder, 'hog': hog, 'window_s': window,
           'domain': domain, 'publication_mode': publication_mode,
           'load_average_start': load_average(),
           'commands': {'sim': ' '.join(sim_cmd), 'gait': ' '.join(gait_cmd)}}
    if recorder:
        out['commands']['record'] = ' '.join(rec_cmd)
    procs: dict[str, subprocess.Popen] = {}
    logs = {}
    hog_proc = None
    probe_out: dict = {}
    try:
        if hog:
            hog_cmd = pinned([sys.executable, '-c', 'while True: pass'], core=HOG_CORE)
            out['commands']['hog'] = ' '.join(hog_cmd)
            hog_proc = subprocess.Popen(hog_cmd, stdout=subprocess.DEVNULL,
                                        stderr=subprocess.DEVNULL)
        for name, cmd in (('record', rec_cmd if recorder else None), ('gait', gait_cmd),
                          ('sim', sim_cmd)):
            if cmd is None:
                continue
            logs[name] = open(work / f'{name}.log', 'w')
            procs[name] = subprocess.Popen(cmd, env=env, stdout=logs[name],
                                           stderr=subprocess.STDOUT)
        ready = threading.Event()
        probe = threading.Thread(target=node_rates._probe,
                                 args=(domain, window, settle, ready, probe_out))
        probe.start()
        end = time.monotonic() + 120
        sim_log = work / 'sim.log'
        while 'clock running' not in sim_log.read_text():
            if procs['sim'].poll() is not None or time.monotonic() > end:
                out['error'] = 'the simulator did not start: ' + sim_log.read_text()[-500:]
                ready.set()
                probe.join(window + settle + 10)
                return out
            time.sleep(0.02)
        # The probe's window opens settle seconds after the clock starts, as the CPU window.
        ready.set()
        time.sleep(settle)
        cpu0 = {n: node_rates._cpu_seconds(p.pid) for n, p in procs.items()}
        wall0 = time.monotonic()
        time.sleep(window - 0.5)
        wall = time.monotonic() - wall0
        cpu = {n: (node_rates._cpu_seconds(p.pid) - cpu0[n]) / wall for n, p in procs.items()}
        out['cpu_percent'] = {n: round(100 * v, 1) for n, v in cpu.items()}
        probe.join(window + settle + 10)
    finally:
        codes = {n: stop_process(p) for n, p in reversed(list(procs.items()))}
        if hog_proc is not None:
            hog_proc.kill()   # a busy loop holds no state: no need to ask it
            hog_proc.wait(5)
        for f in logs.values():
            f.close()
    out['exit_codes'] = codes
    if not metrics.exists():
        out.setdefault('error', 'no metrics from the simulator: '
                       + (work / 'sim.log').read_text()[-500:])
        return out
    report = json.loads(metrics.read_text())['sim_node']
    arrivals = probe_out.get('arrivals', [])
    times = np.array([a[0] for a in arrivals])
    stamps = np.array([a[1] for a in arrivals], dtype=np.int64)
    period = 1.0 / rate
    error_ms = np.abs(np.diff(times) - period) * 1e3 if times.size > 1 else np.zeros(0)
    rtf = report.get('achieved_rtf')
    out.update({
        'achieved_rtf': rtf,
        'rtf_deviation': abs(rtf - 1.0) if rtf is not None else None,
        'simulated_s': report.get('simulated_s'),
        'ticks': report.get('ticks'), 'overruns': report.get('overruns'),
        'late_commands': report.get('late_commands'),
        'watchdog_trips': report.get('watchdog_trips'),
        'probe_received_hz': ((times.size - 1) / (times[-1] - times[0])
                              if times.size > 1 else None),
        'probe_lost_states': (int(np.sum(np.diff(stamps) // round(period * 1e9) - 1))
                              if stamps.size > 1 else None),
        'period_error_ms': _percentiles(error_ms),
        'command_to_state_ms': report.get('command_to_state_ms'),
        'round_trip_ms': report.get('round_trip_ms'),
        'tick_ms': report.get('tick_ms'), 'wake_error_ms': report.get('wake_error_ms'),
    })
    if recorder:
        topics = parse_recorder_report((work / 'record.log').read_text())
        joints = topics.get('/joint_states', {})
        out['recorder_topics'] = topics
        out['recorder_lost'] = sum(t['not_written'] + t['transport'] for t in topics.values())
        out['recorder_joint_states'] = joints.get('messages')
        ticks = report.get('ticks')
        out['recorder_missing_joint_states'] = (max(0, ticks - joints['messages'])
                                                if ticks is not None and joints else None)
        # Every state topic is published once per tick: what the bag lacks of any of them.
        out['recorder_missing_by_topic'] = {
            name: max(0, ticks - topics[name]['messages']) for name in STATE_TOPICS
            if name in topics and ticks is not None}
    shutil.rmtree(work, ignore_errors=True)
    return out


def run(quick: bool = False, repeats: int | None = None) -> dict:
    """Run every configuration once (a 60 s window is its own repeat)."""
    missing = missing_executables()
    result = {'model': MODEL, 'gait': GAIT, 'targets': TARGETS, 'missing': missing,
              'runs': [], 'node_rates_reused': (Path(__file__).parent / 'node_rates.py')
              .exists()}
    if any(m in missing for m in ('quad_bg_sim/sim', 'quad_gait/gait')):
        result['error'] = f'not installed: {", ".join(missing)}'
        return result
    has_recorder = 'quad_msgs_tools/record' not in missing
    window = 10.0 if quick else 60.0
    rates = (500.0,) if quick else RATES
    configs = [(r, False, False, None) for r in rates]
    if has_recorder:
        configs += [(r, True, False, None) for r in rates]
        configs += [(r, True, True, None) for r in rates]
    else:
        configs += [(r, False, True, None) for r in rates]
    # The proposal for the tick's cost: Fast DDS sending from its own thread.
    configs.append((500.0, has_recorder, False, 'ASYNCHRONOUS'))
    domains = iter(DOMAINS)
    for rate, rec, hog, mode in configs:
        log(f'realtime: {rate:g} Hz, recorder {"on" if rec else "off"}, '
            f'hog {"on" if hog else "off"}{", " + mode if mode else ""} ({window:g} s)')
        domain = next(domains, 80 + os.getpid() % 10)
        result['runs'].append(measure(rate, rec, hog, window, domain, mode))
    return result
