"""
``bringup``: one run of the node graph: simulator, gait node and (optionally) the recorder.

Each is a separate process on one DDS domain (default: the project domain 42 with
localhost-only discovery; ``ROS_DOMAIN_ID`` and ``ROS_AUTOMATIC_DISCOVERY_RANGE`` in the
environment, or ``--domain``, override it). The executables are found next to this one in the
colcon install tree (``install/<pkg>/lib/<pkg>/<exe>``), or on ``AMENT_PREFIX_PATH``. The
simulator runs ``--duration`` seconds of simulation time and exits by itself, writing the run
metrics and record; bring-up then stops the others (SIGINT, then SIGTERM and SIGKILL after a
timeout), prints the metrics JSON (the fields of ``simulate --json``, plus ``sim_node`` timing
figures and the files written) and writes the plots into ``--out``. Ctrl-C stops the run early
the same way (simulator first, so that it writes what it has). This process never imports
rclpy. The children's logs go to stderr; stdout carries only the JSON.
"""

import argparse
import ctypes
import json
import os
from pathlib import Path
import signal
import subprocess
import sys
import time
from typing import Sequence

from ..cli.common import guarded, parse_assignments
from ..models import build_model, MODELS
from ..runner import resolve_gait

# The project's DDS domain (the Makefile's too), used when the environment sets none.
PROJECT_DOMAIN = '42'
# Gaits with an executable of their own; any other gait runs in `gait` with the parameter.
GAIT_EXECUTABLES = ('trot', 'pace', 'bound', 'amble', 'walk')
# Wall seconds a child gets to exit after SIGINT, then after SIGTERM.
STOP_TIMEOUTS = (5.0, 3.0)


def find_executable(package: str, name: str, here: str | None = None) -> Path | None:
    """
    Find an installed executable of a colcon workspace.

    Looks next to this program first (isolated layout ``install/<pkg>/lib/<pkg>``, merged
    layout ``install/lib/<pkg>``), then in every prefix of ``AMENT_PREFIX_PATH``.

    :param package: the package, e.g. ``quad_gait``.
    :param name: the executable, e.g. ``trot``.
    :param here: path of the running program (default: ``sys.argv[0]``).
    :return: the path, or None.
    """
    candidates = []
    me = Path(here or sys.argv[0]).resolve()
    if me.parent.parent.name == 'lib':
        prefix = me.parent.parent.parent
        candidates += [prefix.parent / package / 'lib' / package / name,
                       prefix / 'lib' / package / name]
    for prefix in filter(None, os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep)):
        candidates.append(Path(prefix) / 'lib' / package / name)
    for path in candidates:
        if path.is_file() and os.access(path, os.X_OK):
            return path
    return None


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog='bringup',
        description='Run the simulator node, a gait node and optionally the bag recorder as '
                    'separate processes for --duration simulated seconds; print the run '
                    'metrics as JSON and write the plots.')
    p.add_argument('--model', default='quad', choices=sorted(MODELS))
    p.add_argument('--gait', default=None,
                   help="gait from quad_gait config/gaits.yaml (default: the model's own)")
    p.add_argument('--duration', type=float, default=10.0, help='simulated seconds (10)')
    p.add_argument('--rtf', type=float, default=1.0,
                   help='real-time factor: 1 = wall clock, 0 = lockstep, as fast as the '
                        'graph answers (1)')
    p.add_argument('--rate', type=float, default=500.0,
                   help='state publish rate, Hz: the control rate (500)')
    p.add_argument('--record', metavar='DIR', help='record a bag into DIR (must not exist)')
    p.add_argument('--out', metavar='DIR', help='directory for metrics, record and plots '
                   '(default: out/bringup_<model>_<gait>)')
    p.add_argument('--set', nargs='+', default=[], metavar='NAME=VALUE',
                   help='override plant parameters')
    p.add_argument('--mirrored', action='store_true', help='exchange left and right legs')
    p.add_argument('--domain', type=int, help='ROS_DOMAIN_ID (default: the environment variable, '
                   f'else {PROJECT_DOMAIN})')
    p.add_argument('--timeout', type=float, default=None,
                   help='wall seconds before giving up (default: from duration and rtf)')
    return p


class Child:
    """
    One child process of the run.

    :param name: for messages.
    :param argv: the command.
    :param env: its environment.
    """

    def __init__(self, name: str, argv: Sequence[str], env: dict[str, str]) -> None:
        self.name = name
        self.argv = list(argv)
        self.process = subprocess.Popen(
            self.argv, env=env, stdin=subprocess.DEVNULL, stdout=sys.stderr.fileno(),
            stderr=sys.stderr.fileno(), start_new_session=True, preexec_fn=_die_with_parent)

    def poll(self) -> int | None:
        """Return the exit code, or None while it runs."""
        return self.process.poll()

    def stop(self) -> int:
        """Stop it (SIGINT, then SIGTERM, then SIGKILL) and return its exit code."""
        for sig, timeout in zip((signal.SIGINT, signal.SIGTERM), STOP_TIMEOUTS):
            if self.process.poll() is not None:
                break
            self.process.send_signal(sig)
            try:
                self.process.wait(timeout)
            except subprocess.TimeoutExpired:
                continue
        if self.process.poll() is None:
            print(f'bringup: {self.name} did not stop: killed', file=sys.stderr)
            self.process.kill()
        return self.process.wait()


def _die_with_parent() -> None:
    # If bring-up itself is killed, the kernel sends SIGTERM to the children (Linux).
    try:
        ctypes.CDLL('libc.so.6', use_errno=True).prctl(1, signal.SIGTERM)
    except OSError:
        pass


def _param(name: str, value) -> list[str]:
    if isinstance(value, bool):
        value = 'true' if value else 'false'
    elif isinstance(value, (list, tuple)):
        value = '[' + ', '.join(repr(float(v)) if not isinstance(v, str) else repr(v)
                                for v in value) + ']'
    elif isinstance(value, float):
        value = repr(value)
    return ['-p', f'{name}:={value}']


def main(argv: list[str] | None = None) -> int:
    """Run the node graph once."""
    args = _parser().parse_args(argv)

    def body() -> int:
        return _bringup(args)

    return guarded('bringup', body)


def _bringup(args: argparse.Namespace) -> int:
    for name in ('duration', 'rate'):
        value = getattr(args, name)
        if not (value > 0 and value < float('inf')):
            raise ValueError(f'--{name} must be a positive number, got {value!r}')
    if not args.rtf >= 0:
        raise ValueError(f'--rtf must be 0 (lockstep) or positive, got {args.rtf!r}')
    overrides = parse_assignments(args.set)
    model = build_model(args.model, overrides=overrides)
    gait = resolve_gait(model, args.gait, mirrored=args.mirrored)
    gait_name = gait.name[:-len('_mirrored')] if args.mirrored else gait.name
    out = Path(args.out or f'out/bringup_{model.name}_{gait_name}')
    out.mkdir(parents=True, exist_ok=True)
    if args.record and Path(args.record).exists():
        raise ValueError(f'--record {args.record}: already exists (the recorder writes a new '
                         'bag directory)')
    sim = find_executable('quad_bg_sim', 'sim')
    gait_exe_name = gait_name if gait_name in GAIT_EXECUTABLES else 'gait'
    gait_exe = find_executable('quad_gait', gait_exe_name)
    for exe, pkg, name in ((sim, 'quad_bg_sim', 'sim'), (gait_exe, 'quad_gait', gait_exe_name)):
        if exe is None:
            raise ValueError(f"cannot find the executable '{name}' of {pkg} (next to "
                             f'{sys.argv[0]} or on AMENT_PREFIX_PATH): build the workspace '
                             '(make build) and source ros_ws/install/setup.bash')
    recorder = None
    if args.record:
        recorder = find_executable('quad_msgs_tools', 'record')
        if recorder is None:
            print('bringup: not recording: the record executable of quad_msgs_tools is not '
                  'installed', file=sys.stderr)

    env = dict(os.environ)
    if args.domain is not None:
        env['ROS_DOMAIN_ID'] = str(args.domain)
    env.setdefault('ROS_DOMAIN_ID', PROJECT_DOMAIN)
    env.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    env['PYTHONUNBUFFERED'] = '1'
    metrics_file, record_file = out / 'metrics.json', out / 'record.npz'
    for stale in (metrics_file, record_file):
        stale.unlink(missing_ok=True)

    sim_argv = [str(sim), '--ros-args']
    for name, value in (('model', model.name), ('duration', float(args.duration)),
                        ('real_time_factor', float(args.rtf)),
                        ('publish_rate', float(args.rate)), ('initial_gait', gait_name),
                        ('metrics_file', str(metrics_file)), ('record_file', str(record_file)),
                        ('wait_for_commands', True),
                        ('wait_for_subscribers', 2 if recorder else 0),
                        ('wait_for_all_topics', recorder is not None)):
        sim_argv += _param(name, value)
    if overrides:
        sim_argv += ['-p', 'parameter_overrides:=[' + ', '.join(
            f"'{k}={v!r}'" for k, v in overrides.items()) + ']']
    if args.mirrored:
        sim_argv += _param('initial_angles', list(gait.reference(0.0, model.joints)[0]))
    gait_argv = [str(gait_exe), '--ros-args'] + _param('model', model.name)
    if gait_exe_name == 'gait':
        gait_argv += _param('gait', gait_name)
    if args.mirrored:
        gait_argv += _param('mirrored', True)

    timeout = args.timeout or (120.0 + args.duration * (5.0 if args.rtf == 0 else
                                                        2.0 / args.rtf))
    pace = 'lockstep' if args.rtf == 0 else f'real-time factor {args.rtf:g}'
    print(f'bringup: {model.name} {gait_name}, {args.duration:g} s at {pace}, domain '
          f'{env["ROS_DOMAIN_ID"]}; output in {out}', file=sys.stderr)
    children: list[Child] = []
    try:
        if recorder is not None:
            children.append(Child('record', [str(recorder), '-o', args.record], env))
        children.append(Child('gait', gait_argv, env))
        sim_child = Child('sim', sim_argv, env)
        children.append(sim_child)
        failure = _wait(sim_child, children, timeout)
    except KeyboardInterrupt:
        print('bringup: interrupted: stopping', file=sys.stderr)
        failure = 'interrupted'
    finally:
        codes = _stop_all(children)
    if failure == 'interrupted' and not metrics_file.exists():
        return 130
    if failure and failure != 'interrupted':
        raise ValueError(failure)
    if codes.get('sim'):
        raise ValueError(f'the simulator exited with code {codes["sim"]}')
    if not metrics_file.exists():
        raise ValueError(f'the simulator wrote no metrics ({metrics_file})')
    metrics = json.loads(metrics_file.read_text())
    metrics['files'] = _plots(record_file, out)
    metrics['files'].update({'metrics': str(metrics_file), 'record': str(record_file)})
    if recorder is not None:
        metrics['files']['bag'] = args.record
    print(json.dumps(metrics))
    return 130 if failure == 'interrupted' else 0


def _wait(sim: Child, children: list[Child], timeout: float) -> str | None:
    end = time.monotonic() + timeout
    while True:
        if sim.poll() is not None:
            return None
        for child in children:
            code = child.poll()
            if child is not sim and code is not None:
                return f'{child.name} exited with code {code} before the run ended'
        if time.monotonic() > end:
            return f'the run did not end within {timeout:g} s of wall time (--timeout)'
        time.sleep(0.1)


def _stop_all(children: list[Child]) -> dict[str, int]:
    # The simulator first: it writes the metrics of what ran; then the gait node and recorder.
    order = sorted(children, key=lambda c: c.name != 'sim')
    return {child.name: child.stop() for child in order}


def _plots(record_file: Path, out: Path) -> dict[str, str]:
    from ..conversions import load_record
    from ..plots import plot_body_x, plot_joint_angles, plot_paths
    if not record_file.exists():
        return {}
    record = load_record(record_file)
    if len(record.t) < 2:
        return {}
    files = {'joint_angles': str(plot_joint_angles(record, out / 'joint_angles.png',
                                                   f'{record.model} {record.gait or ""}: link '
                                                   'angles (node graph)'))}
    if record.walking:
        label = f'{record.model} {record.gait}'
        files['body_x'] = str(plot_body_x({label: record}, out / 'body_x.png'))
        files['path'] = str(plot_paths({label: record}, out / 'path.png'))
    return files


if __name__ == '__main__':
    sys.exit(main())
