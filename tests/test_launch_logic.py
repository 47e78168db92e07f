"""
The simulator's exit ends the graph: in walk.launch.py, and through the executables.

``launch`` is not on PyPI, so the launch file is checked as text (its AST: the arguments it
declares and the OnProcessExit(sim) -> EmitEvent(Shutdown) wiring), and built only where
launch is installed. The same rule is tested through ``bringup``, which starts the graph as
processes: a simulator that exits with an error after the start (a wrapper runs the real
simulator for a few seconds, stops it and exits 3) ends the gait node and the recorder,
bringup exits 2 with one line, and the bag is closed and readable.
"""

import ast
import json
import os
import pathlib
import subprocess
import sys
import textwrap
import threading
import time

import pytest

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))
import nodes_support as ns  # noqa: E402,I100

LAUNCH_FILE = ns.SRC / 'quad_bg_sim' / 'launch' / 'walk.launch.py'
SIM_DIES_DOMAIN = 94


def _calls(tree: ast.AST, name: str) -> list[ast.Call]:
    return [n for n in ast.walk(tree) if isinstance(n, ast.Call)
            and getattr(n.func, 'id', getattr(n.func, 'attr', None)) == name]


def _keyword(call: ast.Call, name: str) -> ast.AST | None:
    return next((k.value for k in call.keywords if k.arg == name), None)


def test_the_launch_file_declares_the_arguments_and_shuts_down_when_the_sim_exits():
    tree = ast.parse(LAUNCH_FILE.read_text())
    arguments = next(n for n in ast.walk(tree) if isinstance(n, ast.Assign)
                     and getattr(n.targets[0], 'id', '') == 'ARGUMENTS')
    names = {t.elts[0].value for t in arguments.value.elts}
    assert {'model', 'gait', 'real_time_factor', 'publish_rate', 'namespace',
            'record'} <= names
    [handler] = _calls(tree, 'OnProcessExit')
    assert getattr(_keyword(handler, 'target_action'), 'id', None) == 'sim'
    # ``sim`` is the simulator's Node action.
    [sim] = [n.value for n in ast.walk(tree) if isinstance(n, ast.Assign)
             and getattr(n.targets[0], 'id', '') == 'sim']
    assert _keyword(sim, 'executable').value == 'sim'
    emits = [c for c in _calls(handler, 'EmitEvent')
             if _calls(_keyword(c, 'event'), 'Shutdown')]
    assert emits, 'on_exit has no EmitEvent(event=Shutdown(...))'
    assert _calls(tree, 'RegisterEventHandler') and _calls(tree, 'PushRosNamespace')
    [recorder] = [c for c in _calls(tree, 'Node') if _keyword(c, 'executable').value == 'record']
    assert _keyword(recorder, 'condition') is not None


def test_the_launch_file_builds_where_launch_is_installed():
    pytest.importorskip('launch')
    pytest.importorskip('launch_ros')
    import importlib.util
    spec = importlib.util.spec_from_file_location('walk_launch', LAUNCH_FILE)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    description = module.generate_launch_description()
    names = {a.name for a in description.get_launch_arguments()}
    assert names >= {'model', 'namespace', 'record'}


FAKE_SIM = """\
#!{python}
# The real simulator for a few seconds of wall time, then stopped, then an error exit.
import json, os, signal, subprocess, sys, time
real = subprocess.Popen(json.loads(os.environ['REAL_SIM']) + sys.argv[1:])
end = time.monotonic() + float(os.environ['FAKE_SIM_SECONDS'])
while time.monotonic() < end and real.poll() is None:
    time.sleep(0.05)
if real.poll() is None:
    real.send_signal(signal.SIGINT)
    real.wait(60)
sys.exit(3)
"""


def _alive(pid: int) -> bool:
    try:
        state = pathlib.Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()[0]
    except OSError:
        return False
    return state != 'Z'


@pytest.mark.dds
@pytest.mark.slow
def test_a_simulator_that_exits_with_an_error_ends_the_graph(tmp_path):
    from quad_msgs_tools.reader import BagReader
    prefix = tmp_path / 'fake_prefix'
    fake = prefix / 'lib' / 'quad_bg_sim' / 'sim'
    fake.parent.mkdir(parents=True)
    fake.write_text(textwrap.dedent(FAKE_SIM.format(python=sys.executable)))
    fake.chmod(0o755)
    env = ns.ros_env(SIM_DIES_DOMAIN)
    # bringup run as a module finds its executables on AMENT_PREFIX_PATH: the fake sim first.
    env['AMENT_PREFIX_PATH'] = os.pathsep.join([str(prefix), env['AMENT_PREFIX_PATH']])
    env['REAL_SIM'] = json.dumps(ns.executable('quad_bg_sim', 'sim'))
    env['FAKE_SIM_SECONDS'] = '12'
    bag = tmp_path / 'bag'
    proc = subprocess.Popen(
        [sys.executable, '-m', 'quad_bg_sim.cli.bringup', '--model', 'quad', '--gait', 'trot',
         '--duration', '600', '--rtf', '1', '--record', str(bag), '--out', str(tmp_path / 'out')],
        env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=tmp_path)
    lines: list[str] = []
    reader = threading.Thread(target=lambda: lines.extend(proc.stderr), daemon=True)
    reader.start()
    try:
        end = time.monotonic() + 60
        children: dict[str, int] = {}
        while not {'sim', 'trot', 'record'} <= set(children):
            assert time.monotonic() < end and proc.poll() is None, ''.join(lines)
            children = ns.child_pids(proc.pid)
            time.sleep(0.1)
        grandchildren = ns.child_pids(children['sim'])
        proc.stdout.read()
        proc.wait(120)
    finally:
        if proc.poll() is None:
            proc.kill()
    reader.join(5)
    text = ''.join(lines)
    assert proc.returncode == 2, text[-3000:]
    errors = [line for line in text.splitlines() if line.startswith('bringup: error: ')]
    assert errors == ['bringup: error: the simulator exited with code 3'], text[-3000:]
    assert 'Traceback' not in text
    # Every process of the graph is gone: gait node, recorder and the real simulator.
    for name, pid in {**children, **grandchildren}.items():
        assert not _alive(pid), f'{name} (pid {pid}) still runs'
    # The recorder closed its bag: metadata written, indexed, the states in it.
    assert (bag / 'metadata.yaml').is_file()
    counts = ns.mcap_message_counts(bag)
    assert counts.get('/joint_states', 0) > 0 and BagReader(bag).topics, counts
