"""The Jazzy ament_flake8 checks (configuration in .flake8) over every Python file we own."""

from pathlib import Path
import subprocess
import sys

ROOT = Path(__file__).resolve().parents[1]


def test_flake8_is_clean():
    targets = [str(ROOT / p) for p in ('ros_ws/src', 'tests', 'bench') if (ROOT / p).exists()]
    result = subprocess.run([sys.executable, '-m', 'flake8', '--config', str(ROOT / '.flake8'),
                             *targets], capture_output=True, text=True, cwd=ROOT)
    assert result.returncode == 0, result.stdout[-6000:] + result.stderr[-2000:]


def test_package_xml_parses_with_catkin_pkg():
    # A package.xml that catkin_pkg rejects builds silently as plain Python, without the
    # ament index hook: check every one.
    from catkin_pkg.package import parse_package
    for xml in sorted((ROOT / 'ros_ws/src').glob('*/package.xml')):
        package = parse_package(str(xml))
        assert package.get_build_type() == 'ament_python', xml
