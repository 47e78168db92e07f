"""
What every benchmark suite shares: paths, timed child processes, medians and the results files.

Every figure is measured in a child process pinned to one core (``taskset -c 0``) unless a suite
says otherwise, so the parent's own work (and the other core's load) stays out of it. The raw
samples are kept in ``bench/results/<suite>.json``; the report is rebuilt from those files.
"""

from dataclasses import dataclass
import datetime
import json
import os
from pathlib import Path
import platform
import shlex
import shutil
import signal
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from typing import Any, Iterable, Mapping, Sequence

ROOT = Path(__file__).resolve().parents[1]
BENCH = ROOT / 'bench'
RESULTS = BENCH / 'results'
DOC = ROOT / 'docs' / 'benchmarks.md'
INSTALL = ROOT / 'ros_ws' / 'install'
SIMULATE = INSTALL / 'quad_bg_sim' / 'lib' / 'quad_bg_sim' / 'simulate'
# The core the measured process runs on; a CPU hog, where a suite uses one, takes the other.
BENCH_CORE = 0
HOG_CORE = 1


def executable(package: str, name: str) -> Path:
    """Return the path colcon installs ``name`` of ``package`` to (it may not exist)."""
    return INSTALL / package / 'lib' / package / name


def pinned(cmd: Sequence[str], core: int | None = BENCH_CORE) -> list[str]:
    """Prefix ``cmd`` with ``taskset -c core`` (when taskset exists and ``core`` is given)."""
    if core is None or shutil.which('taskset') is None:
        return list(cmd)
    return ['taskset', '-c', str(core), *cmd]


def display(cmd: Sequence[str], env: Mapping[str, str] | None = None) -> str:
    """Return the command as a shell line, paths relative to the repository, env first."""
    root = str(ROOT) + '/'
    words = ['python' if w == sys.executable else w.replace(root, '') for w in cmd]
    prefix = [f'{k}={shlex.quote(v)}' for k, v in (env or {}).items()]
    return ' '.join(prefix + [shlex.quote(w) for w in words])


@dataclass
class ProcessRun:
    """One child process: wall time from start to exit, peak memory, output."""

    wall_s: float
    max_rss_mb: float
    user_s: float
    system_s: float
    returncode: int
    stdout: str
    stderr: str

    def json(self) -> Any:
        """Parse the last non-empty stdout line as JSON."""
        lines = [ln for ln in self.stdout.splitlines() if ln.strip()]
        if not lines:
            raise ValueError(f'no output (exit {self.returncode}): {self.stderr.strip()[-300:]}')
        return json.loads(lines[-1])

    def error_line(self) -> str:
        """Return the last line of stderr (a CLI's one-line error)."""
        lines = [ln for ln in self.stderr.strip().splitlines() if ln.strip()]
        return lines[-1].strip() if lines else f'exit {self.returncode}'


def run_process(cmd: Sequence[str], env: Mapping[str, str] | None = None,
                timeout: float = 900.0, cwd: Path = ROOT) -> ProcessRun:
    """
    Run ``cmd`` to completion and measure it with ``wait4``: that child's own resource usage.

    :param env: variables added to (or, with an empty value, set in) the current environment.
    :param timeout: wall seconds after which the child is killed (its run is then a failure).
    :return: the measured run; a non-zero exit is returned, not raised.
    """
    full_env = dict(os.environ)
    full_env.update(env or {})
    # Output goes to files, not pipes, so nothing has to read while the parent blocks in wait4.
    with tempfile.TemporaryFile('w+') as out, tempfile.TemporaryFile('w+') as err:
        start = time.perf_counter()
        proc = subprocess.Popen(list(cmd), stdout=out, stderr=err, env=full_env, cwd=cwd)
        killer = threading.Timer(timeout, proc.kill)
        killer.start()
        try:
            _, status, usage = os.wait4(proc.pid, 0)
        finally:
            killer.cancel()
        wall = time.perf_counter() - start
        proc.returncode = os.waitstatus_to_exitcode(status)
        out.seek(0)
        err.seek(0)
        stdout, stderr = out.read(), err.read()
    if proc.returncode < 0:
        stderr += f'\nbench: killed by signal {-proc.returncode} (timeout {timeout:.0f} s?)'
    return ProcessRun(wall, usage.ru_maxrss / 1024.0, usage.ru_utime, usage.ru_stime,
                      proc.returncode, stdout, stderr)


def stop_process(proc: subprocess.Popen, timeout: float = 10.0) -> int | None:
    """Stop a child with SIGINT (SIGKILL after ``timeout`` wall seconds); return its exit code."""
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(timeout)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(5)
    return proc.returncode


def run_json(cmd: Sequence[str], timeout: float = 900.0) -> dict:
    """
    Run a child that prints one JSON object; return it with the command, wall time and memory.

    A failed child gives ``error`` (its last stderr line) instead of its result.
    """
    proc = run_process(cmd, timeout=timeout)
    out = {'command': display(cmd), 'wall_s': proc.wall_s, 'max_rss_mb': proc.max_rss_mb}
    if proc.returncode != 0:
        out['error'] = proc.error_line()
        return out
    out.update(proc.json())
    return out


def median(values: Iterable[float]) -> float:
    """Return the median of the finite values (NaN if there are none)."""
    vals = [float(v) for v in values if v is not None and v == v]
    return statistics.median(vals) if vals else float('nan')


def spread(values: Iterable[float]) -> tuple[float, float]:
    """Return (min, max) of the finite values."""
    vals = [float(v) for v in values if v is not None and v == v]
    return (min(vals), max(vals)) if vals else (float('nan'), float('nan'))


def load_average() -> list[float]:
    """Return the 1, 5 and 15 minute load averages."""
    try:
        return list(os.getloadavg())
    except OSError:
        return []


def machine() -> dict[str, Any]:
    """Describe the machine the figures were taken on."""
    cpu = ''
    try:
        for line in Path('/proc/cpuinfo').read_text().splitlines():
            if line.startswith('model name'):
                cpu = line.split(':', 1)[1].strip()
                break
    except OSError:
        pass
    try:
        rev = subprocess.run(['git', 'rev-parse', '--short', 'HEAD'], cwd=ROOT,
                             capture_output=True, text=True).stdout.strip()
    except OSError:
        rev = ''
    return {'cpu': cpu, 'cores': os.cpu_count(), 'python': platform.python_version(),
            'platform': platform.platform(), 'git': rev}


def results_dir(quick: bool = False) -> Path:
    """Return where results go: bench/results, or bench/results/quick for ``--quick`` runs."""
    return RESULTS / 'quick' if quick else RESULTS


def save_results(suite: str, data: Mapping[str, Any], command: str, quick: bool) -> Path:
    """
    Write ``<results>/<suite>.json`` with the run's context.

    Quick runs go to bench/results/quick, so that a smoke run never replaces the figures of
    docs/benchmarks.md.
    """
    folder = results_dir(quick)
    folder.mkdir(parents=True, exist_ok=True)
    doc = {'suite': suite, 'command': command, 'quick': quick,
           'date': datetime.datetime.now(datetime.timezone.utc).isoformat(timespec='seconds'),
           'machine': machine(), 'load_average_end': load_average(), **data}
    path = folder / f'{suite}.json'
    path.write_text(json.dumps(doc, indent=1, default=_jsonable) + '\n')
    return path


def load_results(suite: str, quick: bool = False) -> dict[str, Any] | None:
    """Read a suite's results, None if it has not run."""
    path = results_dir(quick) / f'{suite}.json'
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        return None


def _jsonable(value: Any) -> Any:
    try:
        import numpy as np
        if isinstance(value, np.generic):
            return value.item()
        if isinstance(value, np.ndarray):
            return value.tolist()
    except ImportError:
        pass
    if isinstance(value, Path):
        return str(value)
    raise TypeError(f'not JSON serialisable: {type(value).__name__}')


def log(message: str) -> None:
    """Progress line on stderr."""
    print(f'bench: {message}', file=sys.stderr, flush=True)


def pin_self(core: int = BENCH_CORE) -> None:
    """Pin the calling process to ``core`` (a worker measuring itself in-process)."""
    try:
        os.sched_setaffinity(0, {core})
    except (AttributeError, OSError):
        pass
