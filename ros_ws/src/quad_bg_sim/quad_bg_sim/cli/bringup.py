"""
``bringup``: one run of the node graph: simulator, gait node and (optionally) the recorder.

Each is a separate process on one DDS domain (default: the project domain 42 with
localhost-only discovery; ``ROS_DOMAIN_ID`` and ``ROS_AUTOMATIC_DISCOVERY_RANGE`` in the
environment, or ``--domain``, override it). The executables are found next to this one in the
colcon install tree (``install/<pkg>/lib/<pkg>/<exe>``), or on ``AMENT_PREFIX_PATH``. The
simulator runs ``--duration`` seconds of simulation time and exits by itself, writing the run
metrics and record once its readers have acknowledged its last states; bring-up then stops
the others (SIGINT, then SIGTERM and SIGKILL after a timeout), the recorder last (it takes
what DDS still holds for it before closing the bag), prints the metrics JSON (the fields of
``simulate --json``, plus ``sim_node`` timing figures and the files written) and writes the
plots into ``--out``. Ctrl-C stops the run early the same way (simulator first, so that it
writes what it has). This process never imports rclpy. The children's logs go to stderr;
stdout carries only the JSON.

With ``--record``, the states the simulator published (``sim_node.published``) are compared
per topic with the recorder's report (``record --report``, ``recorder_report.json`` in
``--out``): any state missing from the bag is printed, per topic with its stamp ranges
(``bag_loss`` in the JSON), and the exit code is 1. A child that dies (a signal) or exits
before the run ends is named in one line (exit 2); a dead recorder's bag is left for
``repair``.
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
from typing import Any, Sequence

from quad_gait.gaits import mirror_name, resolve_gait

from ..cli.common import add_steering_arguments, guarded, parse_assignments
from ..models import build_model, MODELS

# The project's DDS domain (the Makefile's too), used when the environment sets none.
PROJECT_DOMAIN = '42'
# Gaits with an executable of their own; any other gait runs in `gait` with the parameter.
GAIT_EXECUTABLES = ('trot', 'pace', 'bound', 'amble', 'walk')
# Wall seconds a child gets to exit after SIGINT, then after SIGTERM.
STOP_TIMEOUTS = (5.0, 3.0)
# The recorder's: it takes what DDS still holds for it before it closes the bag.
RECORDER_STOP_TIMEOUTS = (60.0, 5.0)
# The recorder's own report (quad_msgs_tools' record --report), in the output directory.
RECORDER_REPORT = 'recorder_report.json'
# Exit code of a run whose bag lacks states the simulator published.
EXIT_LOSS = 1
# The recorder closes (and fsyncs) a chunk at least this often: a killed recorder loses this
# much of what it had received, plus what it had not received yet (its lag).
RECORD_CHUNK_INTERVAL = 0.25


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
    add_steering_arguments(p, 'the gait node')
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
    :param label: what it is, for messages (``the gait node (quad_gait trot)``).
    :param timeouts: wall seconds it gets to exit after SIGINT, then after SIGTERM.
    """

    def __init__(self, name: str, argv: Sequence[str], env: dict[str, str],
                 label: str | None = None,
                 timeouts: tuple[float, float] = STOP_TIMEOUTS) -> None:
        self.name = name
        self.label = label or name
        self.timeouts = timeouts
        self.argv = list(argv)
        self.process = subprocess.Popen(
            self.argv, env=env, stdin=subprocess.DEVNULL, stdout=sys.stderr.fileno(),
            stderr=sys.stderr.fileno(), start_new_session=True, preexec_fn=_die_with_parent)

    def poll(self) -> int | None:
        """Return the exit code, or None while it runs."""
        return self.process.poll()

    def stop(self) -> int:
        """Stop it (SIGINT, then SIGTERM, then SIGKILL) and return its exit code."""
        for sig, timeout in zip((signal.SIGINT, signal.SIGTERM), self.timeouts):
            if self.process.poll() is not None:
                break
            self.process.send_signal(sig)
            try:
                self.process.wait(timeout)
            except subprocess.TimeoutExpired:
                continue
        if self.process.poll() is None:
            print(f'bringup: {self.label} did not stop: killed', file=sys.stderr)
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
    gait, _ = resolve_gait(args.gait or None, model.name, model.legs, mirrored=args.mirrored)
    gait_name = mirror_name(gait.name) if args.mirrored else gait.name
    out = Path(args.out or f'out/bringup_{model.name}_{gait_name}')
    _check_writable(out, '--out')
    if args.record is not None and not args.record.strip():
        raise ValueError("--record '': give a bag directory")
    if args.record and Path(args.record).exists():
        raise ValueError(f'--record {args.record}: already exists (the recorder writes a new '
                         'bag directory)')
    if args.record:
        _check_writable(Path(args.record), '--record')
    out.mkdir(parents=True, exist_ok=True)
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
    report_file = out / RECORDER_REPORT
    for stale in (metrics_file, record_file, report_file):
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
    if args.cmd_vel:
        from quad_gait.velocity_profile import load_profile
        load_profile(args.cmd_vel)                     # a bad profile: one line, before starting
        gait_argv += _param('cmd_vel_profile', str(Path(args.cmd_vel).resolve()))
    if args.heading_hold != 'auto':
        gait_argv += _param('heading_hold', args.heading_hold)

    timeout = args.timeout or (120.0 + args.duration * (5.0 if args.rtf == 0 else
                                                        2.0 / args.rtf))
    pace = 'lockstep' if args.rtf == 0 else f'real-time factor {args.rtf:g}'
    print(f'bringup: {model.name} {gait_name}, {args.duration:g} s at {pace}, domain '
          f'{env["ROS_DOMAIN_ID"]}; output in {out}', file=sys.stderr)
    children: list[Child] = []
    start = time.monotonic()
    try:
        if recorder is not None:
            record_argv = [str(recorder), '-o', args.record, '--report', str(report_file),
                           '--chunk-interval', repr(RECORD_CHUNK_INTERVAL)]
            children.append(Child('record', record_argv, env,
                                  'the recorder (quad_msgs_tools record)',
                                  RECORDER_STOP_TIMEOUTS))
        children.append(Child('gait', gait_argv, env,
                              f'the gait node (quad_gait {gait_exe_name})'))
        sim_child = Child('sim', sim_argv, env, 'the simulator (quad_bg_sim sim)')
        children.append(sim_child)
        failure = _wait(sim_child, children, timeout, start)
        if failure and recorder is not None and children[0].poll() is not None \
                and children[0].poll() < 0:
            failure += f'; the bag is left as it was: run: repair {args.record}'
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
    lossy = False
    if recorder is not None:
        metrics['files']['bag'] = args.record
        published = metrics.get('sim_node', {}).get('published', {})
        loss = bag_loss(published, report_file, 1.0 / args.rate)
        metrics['files']['recorder_report'] = str(report_file)
        metrics['bag_loss'] = loss
        for line in loss_lines(loss, args.record):
            print(f'bringup: {line}', file=sys.stderr)
        if codes.get('record'):
            print(f'bringup: the recorder exited with code {codes["record"]}', file=sys.stderr)
        lossy = bool(loss) or bool(codes.get('record'))
    print(json.dumps(metrics))
    if failure == 'interrupted':
        return 130
    return EXIT_LOSS if lossy else 0


def _check_writable(path: Path, what: str) -> None:
    # The nearest existing ancestor must be a writable directory (path itself need not exist).
    target = path.absolute()
    parent = target
    while not parent.exists() and parent.parent != parent:
        parent = parent.parent
    if target.exists() and not target.is_dir():
        raise ValueError(f'{what} {path}: not a directory')
    if not parent.is_dir():
        raise ValueError(f'{what} {path}: {parent} is not a directory')
    if not os.access(parent, os.W_OK | os.X_OK):
        raise ValueError(f'{what} {path}: {parent} is not writable')


def _recorded(report: Path) -> dict[str, dict] | None:
    """Per topic what the recorder had (its report), None without one."""
    try:
        topics = json.loads(report.read_text())['topics']
    except (OSError, ValueError, KeyError, TypeError):
        return None
    return topics if isinstance(topics, dict) else None


def bag_loss(published: dict[str, dict], report: Path, period: float) -> dict[str, Any]:
    """
    Compare what the simulator published with what the bag holds, per topic.

    A stamped topic (the state topics) must hold every state, from the first stamp to the
    last; a topic the recorder found no stamps in (the robot markers, paced by wall time from
    before the recorder joined) is not compared. The recorder's report gives its states,
    first and last stamps and the gaps between.

    :param published: the simulator's ``sim_node.published``.
    :param report: the recorder's report (``record --report``).
    :param period: the publish period, s (for ranges the recorder did not measure).
    :return: per topic with a loss: ``published``, ``recorded``, ``missing`` and ``ranges``
        (``[from_s, to_s, states]``, inclusive); ``{'bag': message}`` without a report.
    """
    recorded = _recorded(report)
    if recorded is None:
        return {'bag': f'the recorder report {report} is missing or unreadable'}
    out: dict[str, Any] = {}
    for topic, pub in sorted(published.items()):
        rec = recorded.get(topic) or {}
        if rec.get('messages') and 'states' not in rec:
            continue    # no stamps in its messages: nothing to compare state by state
        states = pub.get('states', 0)
        if not rec.get('states'):
            first, last = pub.get('first_stamp_ns', 0), pub.get('last_stamp_ns', 0)
            out[topic] = {'published': states, 'recorded': 0, 'missing': states,
                          'ranges': [[first / 1e9, last / 1e9, states]]}
            continue
        step = rec.get('period_ns') or round(period * 1e9)
        ranges = []
        if rec['first_stamp_ns'] > pub['first_stamp_ns']:
            ranges.append([pub['first_stamp_ns'] / 1e9, (rec['first_stamp_ns'] - step) / 1e9,
                           round((rec['first_stamp_ns'] - pub['first_stamp_ns']) / step)])
        for gap in rec.get('gaps', []):
            ranges.append([(gap['after_ns'] + step) / 1e9, (gap['before_ns'] - step) / 1e9,
                           gap['missing']])
        if rec['last_stamp_ns'] < pub['last_stamp_ns']:
            ranges.append([(rec['last_stamp_ns'] + step) / 1e9, pub['last_stamp_ns'] / 1e9,
                           round((pub['last_stamp_ns'] - rec['last_stamp_ns']) / step)])
        missing = states - rec['states']
        extra = {k: rec[k] for k in ('not_written', 'lost_in_transport') if rec.get(k)}
        if missing or ranges or extra:
            out[topic] = {'published': states, 'recorded': rec['states'], 'missing': missing,
                          'ranges': ranges, **extra}
    return out


def loss_lines(loss: dict[str, Any], bag: str) -> list[str]:
    """Describe a :func:`bag_loss` result, one line per topic."""
    if 'bag' in loss:
        return [f'cannot check the bag: {loss["bag"]}']
    lines = []
    for topic, entry in loss.items():
        ranges = ', '.join(f'{a:.3f}-{b:.3f} s ({n})' if n != 1 else f'{a:.3f} s (1)'
                           for a, b, n in entry['ranges'])
        extra = ''.join(f'; {entry[k]} {k.replace("_", " ")}'
                        for k in ('not_written', 'lost_in_transport') if entry.get(k))
        lines.append(f'the bag {bag} lacks {entry["missing"]} of {entry["published"]} states '
                     f'of {topic}' + (f': {ranges}' if ranges else '') + extra)
    return lines


def _wait(sim: Child, children: list[Child], timeout: float, start: float) -> str | None:
    end = time.monotonic() + timeout
    while True:
        for child in [sim] + [c for c in children if c is not sim]:
            code = child.poll()
            if code is None or (child is sim and code >= 0):
                continue
            if code < 0:
                try:
                    how = signal.Signals(-code).name
                except ValueError:
                    how = f'signal {-code}'
                return (f'{child.label} died ({how}) at wall {time.monotonic() - start:.1f} s'
                        ' of the run')
            return f'{child.label} exited with code {code} before the run ended'
        if sim.poll() is not None:
            return None
        if time.monotonic() > end:
            return f'the run did not end within {timeout:g} s of wall time (--timeout)'
        time.sleep(0.05)


def _stop_all(children: list[Child]) -> dict[str, int]:
    # The simulator first: it waits for its readers' acknowledgements and writes the metrics
    # of what ran; then the gait node; the recorder last, once nothing publishes any more: it
    # then takes what DDS still holds for it and closes the bag.
    rank = {'sim': 0, 'gait': 1, 'record': 2}
    order = sorted(children, key=lambda c: rank.get(c.name, 1))
    return {child.name: child.stop() for child in order}


def _plots(record_file: Path, out: Path) -> dict[str, str]:
    from ..analysis.plots import plot_body_x, plot_joint_angles, plot_paths
    from ..analysis.run_record import load_record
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
