"""
The package boundaries of docs/architecture.md, checked on the sources.

Dependencies run one way, quad_gait <- quad_bg_sim <- quad_msgs_tools; the core never imports
rclpy; one module per package builds ROS messages; the bag tools load nothing of the engine;
every package.xml declares exactly what its modules import.
"""

import ast
from pathlib import Path
import subprocess
import sys
import xml.etree.ElementTree as ET

import pytest

ROOT = Path(__file__).resolve().parents[1]
SRC = ROOT / 'ros_ws' / 'src'
PACKAGES = ('quad_gait', 'quad_bg_sim', 'quad_msgs_tools')
# Which package may import which (the dependency direction).
ALLOWED = {
    'quad_gait': {'quad_gait'},
    'quad_bg_sim': {'quad_gait', 'quad_bg_sim'},
    'quad_msgs_tools': {'quad_gait', 'quad_bg_sim', 'quad_msgs_tools'},
}
# The ROS adapters: the only modules that may import rclpy (path inside the package).
ROS_ADAPTERS = {
    'quad_gait': {'node_support.py', 'nodes/gait_node.py'},
    'quad_bg_sim': {'nodes/sim_node.py'},
    'quad_msgs_tools': {'ros_adapters.py', 'cli/record.py', 'cli/play.py', 'cli/live.py'},
}
# The one module of each package that builds ROS messages (besides the ROS adapters).
MESSAGE_BUILDERS = {
    'quad_gait': {'protocol.py'},
    'quad_bg_sim': {'messages.py'},
    'quad_msgs_tools': set(),
}
# Import name -> the package.xml key that provides it (other than ROS packages of that name).
PYTHON_KEYS = {
    'numpy': 'python3-numpy', 'scipy': 'python3-scipy', 'sympy': 'python3-sympy',
    'yaml': 'python3-yaml', 'matplotlib': 'python3-matplotlib',
    'zstandard': 'python3-zstandard', 'lz4': 'python3-lz4',
    'tqdm': 'python3-tqdm',
}
# The engine's modules (sympy, scipy, the compiled kernels).
ENGINE = ('quad_bg_sim.bondgraph', 'quad_bg_sim.models', 'quad_bg_sim.plant',
          'quad_bg_sim.runner')
# From requirements.txt only (no rosdep key): named in a package.xml comment (imageio_ffmpeg
# and foxglove are optional: animate's .mp4 without a system ffmpeg, live's server; ray and
# optuna: sweep's and optimise's Ray backend and optimise's search, no rosdep keys).
PIP_ONLY = {'mcap', 'mcap_ros2', 'imageio_ffmpeg', 'foxglove', 'ray', 'optuna'}
# The sweep's Parquet writer (PyPI only, like the above).
PIP_ONLY |= {'pyarrow'}


def modules(package: str) -> list[Path]:
    return sorted((SRC / package / package).rglob('*.py'))


def imported_names(path: Path) -> set[str]:
    """Top-level names of the modules a file imports, at module level or inside functions."""
    names = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            names.update(alias.name.split('.')[0] for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            names.add(node.module.split('.')[0])
    return names


def is_message_package(name: str) -> bool:
    return name in {'builtin_interfaces', 'rcl_interfaces', 'std_srvs'} or \
        (name.endswith('_msgs') and name != 'quad_msgs_tools')


def relative(package: str, path: Path) -> str:
    return path.relative_to(SRC / package / package).as_posix()


@pytest.mark.parametrize('package', PACKAGES)
def test_dependencies_run_one_way(package):
    wrong = {relative(package, p): sorted((imported_names(p) & set(PACKAGES)) - ALLOWED[package])
             for p in modules(package)}
    assert not {k: v for k, v in wrong.items() if v}


@pytest.mark.parametrize('package', PACKAGES)
def test_only_the_ros_adapters_import_rclpy(package):
    users = {relative(package, p) for p in modules(package) if 'rclpy' in imported_names(p)}
    assert users <= ROS_ADAPTERS[package]


@pytest.mark.parametrize('package', PACKAGES)
def test_one_module_builds_messages(package):
    users = {relative(package, p) for p in modules(package)
             if any(is_message_package(n) for n in imported_names(p))}
    assert users - ROS_ADAPTERS[package] <= MESSAGE_BUILDERS[package]


@pytest.mark.parametrize('package', PACKAGES)
def test_package_xml_declares_what_the_modules_import(package):
    tree = ET.parse(SRC / package / 'package.xml')
    declared = {e.text.strip() for e in tree.getroot() if e.tag in ('exec_depend', 'depend')}
    used = set()
    for path in modules(package):
        for name in imported_names(path) - set(sys.stdlib_module_names) - {package} - PIP_ONLY:
            used.add(PYTHON_KEYS.get(name, name))
    assert declared == used, f'declared only: {sorted(declared - used)}, ' \
                             f'imported only: {sorted(used - declared)}'


def _loaded_by(statement: str) -> set[str]:
    code = f'import sys; {statement}; print(" ".join(sorted(sys.modules)))'
    result = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                            timeout=120)
    assert result.returncode == 0, result.stderr[-2000:]
    return set(result.stdout.split())


def test_bag_tools_load_nothing_of_the_simulator():
    loaded = _loaded_by('import quad_msgs_tools.cli.record, quad_msgs_tools.cli.repair, '
                        'quad_msgs_tools.cli.play, quad_msgs_tools.cli.info')
    assert not {m for m in loaded if m.split('.')[0] in ('quad_bg_sim', 'sympy', 'scipy')}


def test_compare_loads_the_engine_only_for_offline_runs():
    loaded = _loaded_by('import quad_msgs_tools.cli.compare')
    assert not {m for m in loaded if m.split('.')[0] in ('sympy', 'scipy')
                or m.startswith(ENGINE)}
    assert 'quad_bg_sim.analysis.metrics' in loaded


def test_run_analysis_loads_no_engine():
    loaded = _loaded_by('import quad_bg_sim.analysis.run_record, quad_bg_sim.analysis.metrics, '
                        'quad_bg_sim.analysis.plots')
    assert not {m for m in loaded if m.split('.')[0] in ('sympy', 'scipy', 'rclpy')
                or m.startswith(ENGINE)}


def test_the_gait_core_loads_no_ros():
    loaded = _loaded_by('import quad_gait.gaits, quad_gait.schedule, quad_gait.servo, '
                        'quad_gait.controller')
    assert 'rclpy' not in loaded


def test_animate_loads_no_ros_and_no_engine():
    # A bag is drawn from its markers, a record through quad_bg_sim.geometry: neither needs
    # rclpy, and only a record without link lengths builds the model (the engine).
    loaded = _loaded_by('import quad_msgs_tools.cli.animate, quad_msgs_tools.animate, '
                        'quad_bg_sim.geometry, quad_bg_sim.analysis.run_record')
    assert not {m for m in loaded if m.split('.')[0] in ('sympy', 'scipy', 'rclpy')
                or m.startswith(ENGINE)}


def test_the_sweep_core_loads_no_ros():
    # Studies, designs, the worker, the local backend and the results run in plain processes
    # (and Ray workers): none of them may need rclpy.
    loaded = _loaded_by('import quad_bg_sim.sweep.study, quad_bg_sim.sweep.worker, '
                        'quad_bg_sim.sweep.backends, quad_bg_sim.sweep.results, '
                        'quad_bg_sim.sweep.plots, quad_bg_sim.cli.sweep')
    assert 'rclpy' not in loaded
