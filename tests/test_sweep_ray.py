"""
The Ray backend on a real cluster: a head and a worker node started as separate processes.

One cluster for the module (``ray start --head`` and ``ray start --address`` on 127.0.0.1, one
CPU each, no dashboard, a 100 MB object store, a private ``--temp-dir``), stopped by the test:
each ``ray start --block`` runs in its own process session, and teardown signals those sessions
and then any process left that names the private temp dir, by pid. (``ray stop --force`` would
stop every Ray on the machine, another user's or another test's included.)

The same small study runs through ``sweep --backend local`` and ``sweep --backend ray
--address``: the tables agree in every input and metric column. ``optimise`` with the same seed
and batch asks and scores the same trials on both backends. An unreachable address is one line
and exit 2, quickly, before any run.
"""

import contextlib
import math
import os
from pathlib import Path
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import textwrap
import time

import pytest

pytest.importorskip('ray', reason='ray is not installed (requirements.txt pins it)')

sys.path.insert(0, str(Path(__file__).resolve().parent))
from nodes_support import executable, ros_env  # noqa: E402,I100

from quad_bg_sim.sweep.results import read_results  # noqa: E402,I100

pytestmark = pytest.mark.slow
RAY = shutil.which('ray') or str(Path(sys.executable).with_name('ray'))
# Columns that depend on the machine's speed, not on the run.
WALL_COLUMNS = {'wall_s', 'rtf'}

STUDY = """\
name: ray_small
model: quad
gait: trot
duration: 0.4
parameters:
  mu_f: [0.4, 0.6, 0.8]
  servo.natural_frequency: [110.0, 150.0]
design: grid
metrics: [distance_x_m, slip_mean_mps, energy_J.positive, distance_per_joule_m_per_J,
          stance_fraction]
objective: {maximise: distance_x_m}
"""

OPTIMISE_STUDY = """\
name: ray_optimise
model: quad
gait: trot
duration: 0.4
parameters:
  gait.step_period: {from: 0.8, to: 1.2, steps: 3}
  servo.natural_frequency: [110.0, 130.0, 150.0]
design: grid
metrics: [distance_x_m, energy_J.positive]
objective: {maximise: distance_x_m}
"""


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(('127.0.0.1', 0))
        return s.getsockname()[1]


def _listening(port: int) -> bool:
    with contextlib.suppress(OSError), socket.create_connection(('127.0.0.1', port), 0.5):
        return True
    return False


def _env() -> dict:
    env = ros_env(int(os.environ.get('ROS_DOMAIN_ID', '42')))
    env['RAY_USAGE_STATS_ENABLED'] = '0'
    env.pop('RAY_ADDRESS', None)
    return env


def _sessions_and_strays(sessions: set[int], marker: str) -> list[int]:
    """Pids in one of ``sessions`` or whose command line names ``marker`` (our temp dir)."""
    pids = []
    for entry in Path('/proc').iterdir():
        if not entry.name.isdigit() or int(entry.name) == os.getpid():
            continue
        try:
            stat = (entry / 'stat').read_text()
            sid = int(stat.rsplit(')', 1)[1].split()[4])
            cmdline = (entry / 'cmdline').read_bytes().decode(errors='replace')
        except (OSError, IndexError, ValueError):
            continue
        if sid in sessions or marker in cmdline:
            pids.append(int(entry.name))
    return pids


def _stop(processes: list[subprocess.Popen], marker: str) -> None:
    sessions = {p.pid for p in processes}
    for sig, wait in ((signal.SIGTERM, 10.0), (signal.SIGKILL, 5.0)):
        pids = _sessions_and_strays(sessions, marker)
        for pid in pids:
            with contextlib.suppress(ProcessLookupError, PermissionError):
                os.kill(pid, sig)
        end = time.monotonic() + wait
        while time.monotonic() < end and _sessions_and_strays(sessions, marker):
            for p in processes:
                p.poll()
            time.sleep(0.2)
    for p in processes:
        with contextlib.suppress(subprocess.TimeoutExpired):
            p.wait(timeout=5)


@pytest.fixture(scope='module')
def cluster():
    """Start a two-node Ray cluster on 127.0.0.1 (one CPU per node); yield ``HOST:PORT``."""
    # Short: Ray's sockets live under it, and a Unix socket path has at most 107 bytes.
    temp = tempfile.mkdtemp(prefix='qbr', dir='/tmp')
    port = _free_port()
    env = _env()
    common = ['--node-ip-address=127.0.0.1', '--num-cpus=1',
              f'--object-store-memory={100 * 2 ** 20}', '--disable-usage-stats', '--block']
    processes = []
    log = open(Path(temp) / 'ray_start.log', 'w')
    try:
        processes.append(subprocess.Popen(
            [RAY, 'start', '--head', f'--port={port}', '--include-dashboard=false',
             f'--temp-dir={temp}'] + common,
            env=env, stdout=log, stderr=subprocess.STDOUT, start_new_session=True))
        end = time.monotonic() + 90
        while not _listening(port):
            assert processes[0].poll() is None, (Path(temp) / 'ray_start.log').read_text()
            assert time.monotonic() < end, 'the Ray head did not start in 90 s'
            time.sleep(0.3)
        address = f'127.0.0.1:{port}'
        processes.append(subprocess.Popen(
            [RAY, 'start', f'--address={address}', f'--temp-dir={temp}'] + common,
            env=env, stdout=log, stderr=subprocess.STDOUT, start_new_session=True))
        # Wait for both nodes' CPUs (the worker node registers a few seconds after the head).
        probe = ('import ray, sys; ray.init(address=sys.argv[1], logging_level=40, '
                 'log_to_driver=False, _node_ip_address="127.0.0.1"); '
                 'print(int(ray.cluster_resources().get("CPU", 0)))')
        end = time.monotonic() + 90
        while True:
            r = subprocess.run([sys.executable, '-c', probe, address], env=env,
                               capture_output=True, text=True, timeout=120)
            if r.returncode == 0 and r.stdout.strip().splitlines()[-1:] == ['2']:
                break
            assert time.monotonic() < end, f'2 CPUs never joined: {r.stdout} {r.stderr[-500:]}'
            time.sleep(1.0)
        yield address
    finally:
        _stop(processes, temp)
        log.close()
        shutil.rmtree(temp, ignore_errors=True)


def _write(path: Path, text: str) -> Path:
    path.write_text(textwrap.dedent(text))
    return path


def _sweep(*args, timeout=300):
    return subprocess.run(executable('quad_bg_sim', 'sweep') + [str(a) for a in args],
                          capture_output=True, text=True, timeout=timeout, env=_env())


def _optimise(*args, timeout=300):
    return subprocess.run(executable('quad_bg_sim', 'optimise') + [str(a) for a in args],
                          capture_output=True, text=True, timeout=timeout, env=_env())


def _same(a, b) -> bool:
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
        return True
    return a == b


def test_local_and_ray_give_identical_tables(cluster, tmp_path):
    study = _write(tmp_path / 'small.yaml', STUDY)
    local = _sweep(study, '--out', tmp_path / 'local', '--backend', 'local', '--workers', '2',
                   '--chunk-size', '1', '--quiet')
    assert local.returncode == 0, local.stderr
    ray = _sweep(study, '--out', tmp_path / 'ray', '--backend', 'ray', '--address', cluster,
                 '--chunk-size', '1', '--quiet')
    assert ray.returncode == 0, ray.stderr
    a, b = read_results(tmp_path / 'local'), read_results(tmp_path / 'ray')
    assert len(a) == len(b) == 6
    assert [r['index'] for r in a] == [r['index'] for r in b] == list(range(6))
    columns = set(a[0]) | set(b[0])
    assert {'mu_f', 'servo.natural_frequency', 'distance_x_m', 'energy_J.positive',
            'stance_fraction.front_left', 'error'} <= columns
    for ra, rb in zip(a, b):
        assert not ra['error'] and not rb['error']
        differ = [c for c in sorted(columns - WALL_COLUMNS) if not _same(ra.get(c), rb.get(c))]
        assert not differ, (ra['index'], {c: (ra.get(c), rb.get(c)) for c in differ})
        assert isinstance(ra['distance_x_m'], float)


def test_the_backend_spreads_chunks_with_backpressure(cluster):
    from quad_bg_sim.sweep.ray_backend import RayBackend
    with RayBackend(address=cluster) as backend:
        assert backend.cpus == 2 and backend.in_flight == 4
        # abs is a builtin: it pickles by reference, every worker has it.
        got = list(backend.imap_unordered(abs, range(-40, 0)))
    assert sorted(got) == list(range(1, 41))


def test_optimise_asks_the_same_trials_on_ray_as_locally(cluster, tmp_path):
    study = _write(tmp_path / 'opt.yaml', OPTIMISE_STUDY)
    reports = []
    for name, backend in (('local', ['--backend', 'local', '--workers', '2']),
                          ('ray', ['--backend', 'ray', '--address', cluster])):
        r = _optimise(study, '--trials', '4', '--batch', '2', '--seed', '3', '--out',
                      tmp_path / name, '--json', '--quiet', '--no-confirm', *backend)
        assert r.returncode == 0, r.stderr
        import json
        reports.append(json.loads(r.stdout.strip().splitlines()[-1]))
    a, b = reports
    assert a['best'] == b['best']
    assert a['trials_in_study'] == b['trials_in_study'] == 4
    assert (tmp_path / 'local' / 'trials.csv').read_text() == \
        (tmp_path / 'ray' / 'trials.csv').read_text()


def test_an_unreachable_address_is_one_line_before_any_run(tmp_path):
    study = _write(tmp_path / 'small.yaml', STUDY)
    port = _free_port()
    start = time.monotonic()
    r = _sweep(study, '--out', tmp_path / 'out', '--backend', 'ray', '--address',
               f'127.0.0.1:{port}', '--quiet', timeout=60)
    took = time.monotonic() - start
    assert r.returncode == 2, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith('sweep: error:'), r.stderr
    assert f'127.0.0.1:{port}' in lines[0] and 'cannot reach' in lines[0]
    assert 'Traceback' not in r.stderr and took < 30
    assert not read_results(tmp_path / 'out')
    r = _optimise(study, '--out', tmp_path / 'opt', '--backend', 'ray', '--address',
                  f'127.0.0.1:{port}', '--quiet', timeout=60)
    lines = r.stderr.strip().splitlines()
    assert r.returncode == 2 and len(lines) == 1, r.stderr
    assert lines[0].startswith('optimise: error:') and 'cannot reach' in lines[0]


@pytest.mark.parametrize('address, words', [
    ('nonsense', 'expected HOST:PORT'),
    ('127.0.0.1:99999', 'expected HOST:PORT'),
])
def test_a_malformed_address_is_one_line(address, words):
    from quad_bg_sim.sweep.ray_backend import RayBackend
    with pytest.raises(ValueError, match=words):
        RayBackend(address=address)


def test_no_address_and_no_local_ray_is_one_line(monkeypatch):
    from quad_bg_sim.sweep.ray_backend import RayBackend
    monkeypatch.delenv('RAY_ADDRESS', raising=False)
    with pytest.raises(ValueError, match='needs a cluster'):
        RayBackend()
