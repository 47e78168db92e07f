"""
``python -m bench.node_rates``: timing of the real-time node graph (simulator + gait node).

For each publish rate (250, 500, 1000 Hz by default) it starts the installed ``sim`` and gait
executables on a private DDS domain, lets them run, and measures with a probe node (subscribed
to ``joint_states`` only) and the simulator's own ``sim_node`` report:

- achieved real-time factor (simulated s per wall s of the run),
- publish period error, p50 and p99 of |arrival interval - nominal period| at the probe,
- state-to-command round trip (state published -> its motor_currents received) and
  command-to-state latency (command received -> first state published that applied it),
  p50 and p99 from the simulator,
- CPU per process (% of one core, from /proc/<pid>/stat over the measuring window).

Not a test: figures depend on the machine and its load. Results go to stdout as JSON and to
bench/results/node_rates.json.
"""

import argparse
import json
import os
from pathlib import Path
import signal
import subprocess
import sys
import tempfile
import threading
import time

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
INSTALL = ROOT / 'ros_ws' / 'install'
RESULTS = ROOT / 'bench' / 'results' / 'node_rates.json'
TICK = os.sysconf('SC_CLK_TCK')


def _exe(package: str, name: str) -> str:
    path = INSTALL / package / 'lib' / package / name
    if not path.is_file():
        raise SystemExit(f'node_rates: error: {path} is not installed (make build)')
    return str(path)


def _env(domain: int) -> dict:
    env = dict(os.environ)
    env.update(ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST',
               PYTHONUNBUFFERED='1')
    prefixes = [str(INSTALL / p) for p in ('quad_bg_sim', 'quad_gait')]
    env['AMENT_PREFIX_PATH'] = os.pathsep.join(prefixes + [env.get('AMENT_PREFIX_PATH', '')])
    paths = [str(p) for p in INSTALL.glob('*/lib/python3*/site-packages')]
    env['PYTHONPATH'] = os.pathsep.join(paths + [env.get('PYTHONPATH', '')])
    return env


def _cpu_seconds(pid: int) -> float:
    fields = Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / TICK


def _probe(domain: int, window: float, settle: float, ready: threading.Event,
           out: dict) -> None:
    sys.path[:0] = [str(p) for p in INSTALL.glob('*/lib/python3*/site-packages')]
    import rclpy
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import JointState

    from quad_gait.node_support import PumpedCallbackGroup, TopicPump
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=domain)
    node = rclpy.create_node('bench_probe', context=context, start_parameter_services=False)
    arrivals: list[tuple[float, int]] = []
    sub = node.create_subscription(
        JointState, 'joint_states',
        lambda m: arrivals.append((time.monotonic(), m.header.stamp.sec * 10**9
                                   + m.header.stamp.nanosec)),
        QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE),
        callback_group=PumpedCallbackGroup())
    pump = TopicPump(node, [sub], period=0.02)
    thread = threading.Thread(target=pump.run, daemon=True)
    thread.start()
    ready.wait()
    time.sleep(settle)
    arrivals.clear()
    time.sleep(window)
    out['arrivals'] = list(arrivals)
    pump.stop()
    thread.join(2.0)
    node.destroy_node()
    rclpy.try_shutdown(context=context)


def measure(model: str, gait: str, rate: float, window: float, domain: int) -> dict:
    """Run the graph at ``rate`` and return the figures."""
    work = Path(tempfile.mkdtemp(prefix='node_rates_'))
    metrics = work / 'metrics.json'
    duration = window + 4.0
    env = _env(domain)
    sim_cmd = [_exe('quad_bg_sim', 'sim'), '--ros-args', '-p', f'model:={model}',
               '-p', f'publish_rate:={float(rate)!r}', '-p', f'duration:={duration!r}',
               '-p', f'metrics_file:={metrics}']
    gait_cmd = [_exe('quad_gait', 'gait'), '--ros-args', '-p', f'gait:={gait}',
                '-p', f'model:={model}']
    logs = [open(work / 'sim.log', 'w'), open(work / 'gait.log', 'w')]
    sim = subprocess.Popen(sim_cmd, env=env, stdout=logs[0], stderr=subprocess.STDOUT)
    gait_p = subprocess.Popen(gait_cmd, env=env, stdout=logs[1], stderr=subprocess.STDOUT)
    ready, out = threading.Event(), {}
    probe = threading.Thread(target=_probe, args=(domain, window, 1.0, ready, out))
    probe.start()
    try:
        end = time.monotonic() + 120
        while 'clock running' not in (work / 'sim.log').read_text():
            if sim.poll() is not None or time.monotonic() > end:
                raise SystemExit('node_rates: error: the simulator did not start:\n'
                                 + (work / 'sim.log').read_text()[-2000:])
            time.sleep(0.05)
        ready.set()
        time.sleep(1.0)
        cpu0 = {p.pid: _cpu_seconds(p.pid) for p in (sim, gait_p)}
        wall0 = time.monotonic()
        probe.join()
        wall = time.monotonic() - wall0
        cpu = {name: (_cpu_seconds(p.pid) - cpu0[p.pid]) / wall
               for name, p in (('sim', sim), ('gait', gait_p))}
        sim.wait(duration + 60)
    finally:
        for p in (sim, gait_p):
            if p.poll() is None:
                p.send_signal(signal.SIGINT)
                try:
                    p.wait(10)
                except subprocess.TimeoutExpired:
                    p.kill()
        for f in logs:
            f.close()
    report = json.loads(metrics.read_text())['sim_node']
    times = np.array([a[0] for a in out['arrivals']])
    stamps = np.array([a[1] for a in out['arrivals']])
    period = 1.0 / rate
    error = np.abs(np.diff(times) - period) * 1e3
    return {
        'model': model, 'gait': gait, 'rate_hz': rate, 'window_s': window,
        'received_hz': (len(times) - 1) / (times[-1] - times[0]),
        'lost_states': int(np.sum(np.diff(stamps) // round(period * 1e9) - 1)),
        'achieved_rtf': report['achieved_rtf'],
        'period_error_ms': {'p50': float(np.percentile(error, 50)),
                            'p99': float(np.percentile(error, 99))},
        'round_trip_ms': report['round_trip_ms'],
        'command_to_state_ms': report['command_to_state_ms'],
        'tick_ms': report['tick_ms'], 'late_commands': report['late_commands'],
        'overruns': report['overruns'],
        'cpu_percent': {k: round(100 * v, 1) for k, v in cpu.items()},
    }


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog='python -m bench.node_rates', description=__doc__.split(
        '\n')[1])
    p.add_argument('--rates', type=float, nargs='+', default=[250.0, 500.0, 1000.0])
    p.add_argument('--model', default='quad')
    p.add_argument('--gait', default='trot')
    p.add_argument('--window', type=float, default=5.0, help='measuring window, s (5)')
    p.add_argument('--domain', type=int, default=79)
    args = p.parse_args(argv)
    results = [measure(args.model, args.gait, r, args.window, args.domain) for r in args.rates]
    text = json.dumps({'uname': os.uname().release, 'cpus': os.cpu_count(),
                       'load_average': os.getloadavg(), 'runs': results}, indent=1)
    RESULTS.parent.mkdir(parents=True, exist_ok=True)
    RESULTS.write_text(text + '\n')
    print(text)
    return 0


if __name__ == '__main__':
    sys.exit(main())
