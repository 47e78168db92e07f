"""Where the package's YAML data lives: config/ of the source tree, else the installed share/."""

from pathlib import Path


def config_path(name: str) -> Path:
    """Path of ``config/<name>`` of quad_bg_sim (source tree first, then the installed share/)."""
    source = Path(__file__).resolve().parents[1] / 'config' / name
    if source.exists():
        return source
    try:
        from ament_index_python.packages import get_package_share_directory
        return Path(get_package_share_directory('quad_bg_sim')) / 'config' / name
    except (ImportError, LookupError, OSError, ValueError):
        return source
