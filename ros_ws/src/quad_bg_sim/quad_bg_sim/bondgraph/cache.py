"""
The code cache's directory and files, trusted only when they are the user's own.

Generated Python is executed and built C libraries are loaded from the cache, so whoever can
write there can run code in the process. The directory is created private (mode 0700); an
existing one that another user owns or others may write to is not used (the process takes a
private temporary directory instead, with one line on stderr saying why). Every file is checked
the same way before it is read (a regular file, the user's, writable by no one else), and its
content against the sha256 stored with it (:mod:`.codegen`, :mod:`.native`).
"""

import atexit
import hashlib
import os
from pathlib import Path
import shutil
import stat
import sys
import tempfile

_temporary: dict[str, Path] = {}
_warned: set[str] = set()


def warn(message: str) -> None:
    """Print ``quad_bg_sim: message`` on stderr, once per process and message."""
    if message not in _warned:
        _warned.add(message)
        print(f'quad_bg_sim: {message}', file=sys.stderr)


def configured_dir() -> Path | None:
    """``$QUAD_BG_SIM_CACHE``, else ``~/.cache/quad_bg_sim``; None when it is set empty."""
    value = os.environ.get('QUAD_BG_SIM_CACHE')
    if value == '':
        return None
    return Path(value) if value else Path.home() / '.cache' / 'quad_bg_sim'


def _owner_problem(st: os.stat_result) -> str | None:
    euid = os.geteuid() if hasattr(os, 'geteuid') else None
    if euid is not None and st.st_uid != euid:
        return f'owned by uid {st.st_uid}, not {euid}'
    if st.st_mode & 0o022:
        return f'writable by group or others (mode {stat.S_IMODE(st.st_mode):04o})'
    return None


def directory_problem(folder: Path) -> str | None:
    """Why ``folder`` cannot be trusted as a cache, or None when it can."""
    try:
        st = os.lstat(folder)
        if stat.S_ISLNK(st.st_mode):
            # A link's own mode is always 0777; only its owner (the user or root) matters.
            euid = os.geteuid() if hasattr(os, 'geteuid') else None
            if euid is not None and st.st_uid not in (euid, 0):
                return f'a symbolic link owned by uid {st.st_uid}'
            st = os.stat(folder)
    except OSError as exc:
        return f'cannot be read ({exc.strerror})'
    if not stat.S_ISDIR(st.st_mode):
        return 'not a directory'
    return _owner_problem(st)


def file_problem(path: Path) -> str | None:
    """Why the cache file ``path`` cannot be trusted, or None when it can."""
    try:
        st = os.lstat(path)
    except OSError as exc:
        return f'cannot be read ({exc.strerror})'
    if stat.S_ISLNK(st.st_mode):
        return 'a symbolic link'
    if not stat.S_ISREG(st.st_mode):
        return 'not a regular file'
    return _owner_problem(st)


def cache_dir() -> Path | None:
    """
    Return the directory to cache generated code in, created private if it does not exist.

    :return: :func:`configured_dir` when it is trusted; a private temporary directory (removed
        at exit) when it exists but is not; None when the cache is disabled or the directory
        cannot be created (the code is then not cached).
    """
    folder = configured_dir()
    if folder is None:
        return None
    key = str(folder)
    if key in _temporary:
        return _temporary[key]
    try:
        folder.mkdir(mode=0o700, parents=True, exist_ok=True)
    except OSError:
        return None     # e.g. its parent is a file: no cache, as before
    problem = directory_problem(folder)
    if problem is None:
        return folder
    temporary = Path(tempfile.mkdtemp(prefix='quad_bg_sim-cache-'))
    atexit.register(shutil.rmtree, temporary, ignore_errors=True)
    _temporary[key] = temporary
    warn(f'code cache {folder} is not used ({problem}); using a private temporary cache')
    return temporary


def sha256(data: bytes) -> str:
    """Hex sha256 of ``data``."""
    return hashlib.sha256(data).hexdigest()


def write_private(path: Path, data: bytes) -> None:
    """Write ``path`` atomically, readable and writable by the user only."""
    descriptor, tmp = tempfile.mkstemp(dir=path.parent, prefix=f'.{path.name}.', suffix='.tmp')
    try:
        with os.fdopen(descriptor, 'wb') as out:
            out.write(data)
        os.replace(tmp, path)   # atomic: concurrent processes never read half a file
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
