"""Let the unit tests import the package from a plain checkout (installed copy preferred)."""

import pathlib
import sys

try:
    import quad_msgs_tools  # noqa: F401
except ImportError:
    sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent.parent))
