"""
``--backend ray``: a sweep's chunks as Ray core tasks, on a running cluster or a local Ray.

The same interface as :class:`quad_bg_sim.sweep.backends.LocalBackend`: ``imap_unordered(fn,
chunks)`` yields ``fn(chunk)`` for every chunk as the tasks finish, and ``close()`` (or leaving
the ``with`` block) disconnects. Each task runs a whole chunk (many runs), and at most
``2 x CPUs`` tasks are in flight (``ray.wait``): the driver never floods the scheduler, and a
resumed or interrupted sweep never has more than that in the air.

Where Ray runs:

* ``address`` (``--address``), else ``RAY_ADDRESS``: a running cluster (``ray start --head``
  on one machine, ``ray start --address=HEAD:PORT`` on the others). The address is probed
  with a plain TCP connection first (``connect_timeout``), so an unreachable one is one line
  before any run, not Ray's minute of retries and its log lines.
* ``start_local=True``: a private Ray on this machine only, started and stopped by the
  backend: its node address is 127.0.0.1 (the driver, raylet and GCS talk over loopback), no
  dashboard, usage statistics off, a small object store (``object_store_mb``), ``num_cpus`` =
  ``workers`` or the machine's cores, Ray's logging at ERROR. It fits a 2-core machine and CI.
  Ray 2.61's gRPC servers (GCS, raylet, workers) nevertheless listen on every interface (``ss
  -ltn`` shows ``*:PORT``; Ray has no option to bind them to loopback): on a machine reachable
  from others, firewall its ports; Ray 2.61 keeps an authentication token in
  ``~/.ray/auth_token``, generated on its first start.

The compiled kernel is shared through the code cache (quad_bg_sim.bondgraph.cache), never sent
with the tasks: every worker process loads the kernel its node's cache holds. Each task sets
``QUAD_BG_SIM_CACHE`` (and ``QUAD_BG_SIM_NATIVE``) to the driver's values before it runs, when
the driver has them set; on a multi-node cluster leave them unset (each node then builds the
kernel once, into its own ``~/.cache/quad_bg_sim``) or point them at a path every node has.
The workers import quad_bg_sim from the environment ``ray start`` was run in: source
``ros_ws/install/setup.bash`` before ``ray start`` on every node.
"""

import contextlib
import io
import logging
import os
import socket
import sys
from typing import Any, Callable, Iterable, Iterator
import warnings

# The environment passed on to the tasks when the driver has it set.
FORWARDED_ENV = ('QUAD_BG_SIM_CACHE', 'QUAD_BG_SIM_NATIVE')
OBJECT_STORE_MB = 150
CONNECT_TIMEOUT_S = 5.0
# Tasks in flight per CPU of the cluster.
IN_FLIGHT_PER_CPU = 2
LOCALHOST = ('127.0.0.1', 'localhost', '::1')


def _quiet_environment() -> None:
    """Usage statistics off and Ray's own chatter down, before ray is imported."""
    os.environ['RAY_USAGE_STATS_ENABLED'] = '0'
    os.environ.setdefault('RAY_DISABLE_IMPORT_WARNING', '1')
    os.environ.setdefault('RAY_DEDUP_LOGS', '0')
    # Ray's "accelerator env var override" FutureWarning on every init.
    os.environ.setdefault('RAY_ACCEL_ENV_VAR_OVERRIDE_ON_ZERO', '0')


def _import_ray():
    _quiet_environment()
    try:
        import ray
    except ImportError:
        raise ValueError('--backend ray: ray is not installed (pip install ray==2.61.0)') \
            from None
    return ray


def split_address(address: str) -> tuple[str, int]:
    """``'HOST:PORT'`` -> ``(HOST, PORT)``; a bad address is one line (ValueError)."""
    host, sep, port = address.strip().rpartition(':')
    host = host.strip('[]')
    if not sep or not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise ValueError(f"--address '{address}': expected HOST:PORT (the head node's GCS "
                         'port, ray start --head --port=PORT)')
    return host, int(port)


def probe(address: str, timeout: float = CONNECT_TIMEOUT_S) -> None:
    """
    Check that something listens at a Ray GCS address ``HOST:PORT``.

    :raises ValueError: one line naming the address and why it cannot be reached.
    """
    host, port = split_address(address)
    try:
        with socket.create_connection((host, port), timeout=timeout):
            pass
    except socket.timeout:
        raise ValueError(f'cannot reach the Ray cluster at {address}: no answer within '
                         f'{timeout:g} s') from None
    except OSError as exc:
        raise ValueError(f'cannot reach the Ray cluster at {address}: '
                         f'{exc.strerror or exc}') from None


@contextlib.contextmanager
def _silenced():
    """Send stdout and stderr, Python's and the file descriptors' (Ray's C++ logs), to null."""
    sys.stdout.flush()
    sys.stderr.flush()
    saved = [os.dup(1), os.dup(2)]
    null = os.open(os.devnull, os.O_WRONLY)
    sink = io.StringIO()
    try:
        os.dup2(null, 1)
        os.dup2(null, 2)
        with warnings.catch_warnings(), contextlib.redirect_stderr(sink), \
                contextlib.redirect_stdout(sink):
            warnings.simplefilter('ignore')
            yield
    finally:
        os.dup2(saved[0], 1)
        os.dup2(saved[1], 2)
        for fd in saved + [null]:
            os.close(fd)


def _run_task(fn: Callable[[Any], Any], chunk: Any, env: dict[str, str]) -> Any:
    """Run one Ray task: the driver's cache settings, then ``fn(chunk)``."""
    os.environ.update(env)
    return fn(chunk)


class RayBackend:
    """
    Run a sweep's chunks as Ray tasks; the interface of ``LocalBackend``.

    :param address: ``HOST:PORT`` of a running cluster's head (None: ``RAY_ADDRESS``).
    :param start_local: with no address, start a private local Ray (else an error).
    :param workers: the CPUs to use: ``num_cpus`` of a local Ray, and the CPUs the
        backpressure counts on a cluster (default: the cluster's CPUs).
    :param object_store_mb: the local Ray's object store (the chunks and rows are small).
    :param connect_timeout: seconds to wait for the address to answer.
    :param temp_dir: the local Ray's session folder (default: Ray's /tmp/ray).
    :raises ValueError: one line: no address and no ``start_local``, an unreachable or
        malformed address, ray not installed, Ray refusing to start.
    """

    name = 'ray'

    def __init__(self, address: str | None = None, start_local: bool = False,
                 workers: int | None = None, object_store_mb: int = OBJECT_STORE_MB,
                 connect_timeout: float = CONNECT_TIMEOUT_S,
                 temp_dir: str | None = None) -> None:
        if workers is not None and workers < 1:
            raise ValueError(f'--workers must be at least 1, got {workers}')
        address = address or os.environ.get('RAY_ADDRESS') or None
        if address is None and not start_local:
            raise ValueError('--backend ray needs a cluster: --address HOST:PORT or '
                             'RAY_ADDRESS (or --ray-local: a private Ray on this machine)')
        if address is not None and address != 'auto' and '://' not in address:
            probe(address, connect_timeout)
        ray = _import_ray()
        self._ray = ray
        self.address = address
        self.started = address is None
        kwargs: dict[str, Any] = {'logging_level': logging.ERROR, 'log_to_driver': False,
                                  'configure_logging': True}
        if self.started:
            kwargs.update(address='local', num_cpus=workers or os.cpu_count() or 1,
                          object_store_memory=object_store_mb * 2 ** 20,
                          include_dashboard=False, dashboard_host='127.0.0.1',
                          _node_ip_address='127.0.0.1')
            if temp_dir:
                kwargs['_temp_dir'] = str(temp_dir)
        else:
            kwargs['address'] = address
            if address != 'auto' and '://' not in address \
                    and split_address(address)[0] in LOCALHOST:
                kwargs['_node_ip_address'] = '127.0.0.1'
        # Ray's start-up prints (and warns) on stdout and stderr: keep it out of the sweep's.
        try:
            with _silenced():
                ray.init(**kwargs)
        except (ConnectionError, TimeoutError, RuntimeError, ValueError, OSError) as exc:
            where = f'the Ray cluster at {address}' if address else 'a local Ray'
            reason = str(exc).strip().splitlines()
            raise ValueError(f'cannot connect to {where}: '
                             f'{reason[0] if reason else type(exc).__name__}') from None
        cpus = int(ray.cluster_resources().get('CPU', 1))
        self.cpus = workers or max(1, cpus)
        self.in_flight = IN_FLIGHT_PER_CPU * self.cpus
        self._env = {k: os.environ[k] for k in FORWARDED_ENV if os.environ.get(k)}
        self._task = ray.remote(num_cpus=1, max_retries=2)(_run_task)
        self._closed = False

    @property
    def workers(self) -> int:
        """The CPUs the backend counts on (the local Ray's or the cluster's)."""
        return self.cpus

    def imap_unordered(self, fn: Callable[[Any], Any], chunks: Iterable[Any]) -> Iterator[Any]:
        """
        Yield ``fn(chunk)`` for every chunk, in the order the tasks finish.

        ``fn`` must be picklable (a top-level function or a ``functools.partial`` of one); it
        is put into the object store once, not sent with every task. An exception raised by a
        task (not a failed point, which ``run_chunk`` records in its row) is raised here.
        """
        ray = self._ray
        fn_ref = ray.put(fn)
        pending: list = []
        it = iter(chunks)
        exhausted = False
        try:
            while True:
                while not exhausted and len(pending) < self.in_flight:
                    try:
                        chunk = next(it)
                    except StopIteration:
                        exhausted = True
                        break
                    pending.append(self._task.remote(fn_ref, chunk, self._env))
                if not pending:
                    return
                done, pending = ray.wait(pending, num_returns=1)
                for ref in done:
                    yield _unwrap(ray, ref)
        finally:
            for ref in pending:
                with contextlib.suppress(Exception):
                    ray.cancel(ref, force=True)

    def close(self) -> None:
        """Disconnect from the cluster (and stop the local Ray this backend started)."""
        if not self._closed:
            self._closed = True
            with contextlib.redirect_stderr(io.StringIO()), contextlib.suppress(Exception):
                self._ray.shutdown()

    def __enter__(self) -> 'RayBackend':
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _unwrap(ray, ref) -> Any:
    """``ray.get(ref)``; a task's own exception comes back as itself, not as RayTaskError."""
    try:
        return ray.get(ref)
    except ray.exceptions.RayTaskError as exc:
        cause = exc.as_instanceof_cause()
        raise (exc.cause if isinstance(getattr(exc, 'cause', None), BaseException)
               else cause) from None


__all__ = ['probe', 'RayBackend', 'split_address']
