"""config_path: the one rule by which all three packages find their YAML data."""

import pytest

from quad_gait.config import config_path


def _source_tree(root, package, files):
    # A checkout: <root>/<package>/<package>/__init__.py and <root>/<package>/config/.
    (root / package / package).mkdir(parents=True)
    (root / package / package / '__init__.py').write_text('')
    (root / package / 'config').mkdir()
    for name in files:
        (root / package / 'config' / name).write_text('source: 1\n')
    return root / package


def _installed(prefix, package, files):
    # colcon's layout: <prefix>/lib/python3.X/site-packages/<package>, <prefix>/share/<package>.
    site = prefix / 'lib' / 'python3.11' / 'site-packages'
    (site / package).mkdir(parents=True)
    (site / package / '__init__.py').write_text('')
    share = prefix / 'share' / package / 'config'
    share.mkdir(parents=True)
    for name in files:
        (share / name).write_text('installed: 1\n')
    return site, share


def _ament_prefix(prefix, package, files):
    # An ament prefix that holds the package's share (what setup.bash puts on the path).
    index = prefix / 'share' / 'ament_index' / 'resource_index' / 'packages'
    index.mkdir(parents=True)
    (index / package).write_text('')
    share = prefix / 'share' / package / 'config'
    share.mkdir(parents=True)
    for name in files:
        (share / name).write_text('ament: 1\n')
    return share


@pytest.mark.parametrize('name, package', [('gaits.yaml', 'quad_gait'),
                                           ('sim.yaml', 'quad_bg_sim'),
                                           ('bag_tools.yaml', 'quad_msgs_tools')])
def test_the_packages_find_their_data(name, package):
    path = config_path(name, package)
    assert path.is_file() and path.parent.name == 'config', path
    assert package in path.parts


def test_a_checkout_uses_its_config_directory(tmp_path, monkeypatch):
    root = _source_tree(tmp_path, 'h1_checkout_pkg', ['a.yaml'])
    monkeypatch.syspath_prepend(str(root))
    monkeypatch.delenv('AMENT_PREFIX_PATH', raising=False)
    assert config_path('a.yaml', 'h1_checkout_pkg') == root / 'config' / 'a.yaml'
    # Missing everywhere: the checkout's path, for the reader's one-line error.
    assert config_path('b.yaml', 'h1_checkout_pkg') == root / 'config' / 'b.yaml'


def test_installed_but_not_sourced_uses_its_own_prefix(tmp_path, monkeypatch):
    # setup.bash not sourced: no AMENT_PREFIX_PATH, the package is found by PYTHONPATH only.
    site, share = _installed(tmp_path, 'h1_installed_pkg', ['a.yaml'])
    monkeypatch.syspath_prepend(str(site))
    monkeypatch.delenv('AMENT_PREFIX_PATH', raising=False)
    assert config_path('a.yaml', 'h1_installed_pkg') == share / 'a.yaml'


def test_the_ament_index_wins_when_it_holds_the_file(tmp_path, monkeypatch):
    root = _source_tree(tmp_path / 'src', 'h1_indexed_pkg', ['a.yaml', 'only_source.yaml'])
    share = _ament_prefix(tmp_path / 'install', 'h1_indexed_pkg', ['a.yaml'])
    monkeypatch.syspath_prepend(str(root))
    monkeypatch.setenv('AMENT_PREFIX_PATH', str(tmp_path / 'install'))
    assert config_path('a.yaml', 'h1_indexed_pkg') == share / 'a.yaml'
    assert config_path('only_source.yaml', 'h1_indexed_pkg') == (
        root / 'config' / 'only_source.yaml')


def test_the_packages_find_their_data_without_the_ament_index(tmp_path):
    # As after a build without `source install/setup.bash`: the packages are importable (by
    # PYTHONPATH), AMENT_PREFIX_PATH is unset; each package's data still resolves.
    import os
    import pathlib
    import subprocess
    import sys

    import quad_bg_sim
    import quad_gait
    import quad_msgs_tools
    roots = [str(pathlib.Path(p.__file__).resolve().parents[1])
             for p in (quad_gait, quad_bg_sim, quad_msgs_tools)]
    env = {k: v for k, v in os.environ.items() if k not in ('AMENT_PREFIX_PATH',
                                                            'COLCON_PREFIX_PATH')}
    env['PYTHONPATH'] = os.pathsep.join(roots + [env.get('PYTHONPATH', '')])
    # Through each package's own reader of its data (old and new code alike).
    code = ('from quad_gait.gaits import load_gaits\n'
            'from quad_bg_sim.runner import step_limits\n'
            'from quad_msgs_tools.config import load_config\n'
            "print(len(load_gaits()), step_limits('quad').model, load_config()[1].rate)\n")
    out = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                         env=env, cwd=tmp_path, check=True).stdout
    assert out.split() == ['6', 'quad', '1.0'], out
