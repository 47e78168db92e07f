"""
The bag tools' exceptions: each carries a one-line message that names the offending input.

The command-line tools print ``str(exc)`` and exit with status 2, so every message must make
sense on its own, without a traceback.
"""


class BagError(Exception):
    """A bag (directory or .mcap file) cannot be read, written or repaired as asked."""


class NotAnMcapError(BagError):
    """The file is empty, truncated before its header ends, or not MCAP at all."""


class TruncatedHeaderError(NotAnMcapError):
    """The file is empty or ends inside the MCAP magic or header record."""


class ProfileError(BagError):
    """The MCAP file is valid but not a ROS 2 (``ros2`` profile) recording."""


class MissingMetadataError(BagError):
    """A bag directory has no ``metadata.yaml`` (typically: its recorder was killed)."""


class MetadataError(BagError):
    """``metadata.yaml`` (or the ``rosbag2`` metadata record) is not valid rosbag2 metadata."""


class IncompleteBagError(BagError):
    """An MCAP file ends without summary and footer: it needs ``repair``."""


class UnknownMessageTypeError(BagError):
    """A message type has no definition installed, or its name is not ``pkg/msg/Type``."""


class BagExistsError(BagError):
    """The output directory of a recording or repair already exists."""


class BagWriteError(BagError):
    """Writing failed (disk full, permissions, I/O error); data already on disk stays readable."""
