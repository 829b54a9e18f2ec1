"""Where and how the package writes files: atomically, under the run's output folder only.

- ``atomic_write`` / ``atomic_writer``: the data go to a temporary file with a unique name in
  the target's own folder (``tempfile.NamedTemporaryFile(dir=..., delete=False)``: created with
  ``O_EXCL``, so a planted file or symlink is never followed and concurrent writers never share
  one), are flushed and fsync'ed, then ``os.replace``d onto the target. A reader sees the old
  file or the new one, never a stub; an interrupted write leaves at most a ``.*.tmp`` file
  beside it. The file gets the usual permissions (0666 less the umask).
- ``plain_name``: a config's ``name`` must be one plain file name (no ``/``, ``..``, drive or
  absolute path), so ``out/<name>`` stays under ``out``.
- ``under``: a relative path from a config (e.g. ``checkpoint_dir``) resolved under the run's
  ``--out`` folder, refused if it is absolute or escapes it (``..``, a symlink out).
- ``writable_dir``: create a folder and prove it writable (a probe file, since ``os.access``
  says yes to root) before any computation starts.
"""

from __future__ import annotations

import contextlib
import os
import re
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import IO

from .errors import UsageError

_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9._+-]{0,127}")


def _umask() -> int:
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


_MODE = 0o666 & ~_umask()


@contextlib.contextmanager
def atomic_writer(path: str | os.PathLike) -> Iterator[IO[bytes]]:
    """A binary file that replaces ``path`` atomically when the block ends without error (on
    an error the temporary file is removed and ``path`` is untouched)."""
    path = Path(path)
    tmp = tempfile.NamedTemporaryFile(
        dir=path.parent, prefix=f".{path.name}.", suffix=".tmp", delete=False
    )
    try:
        with tmp:
            yield tmp
            tmp.flush()
            os.fsync(tmp.fileno())
        os.chmod(tmp.name, _MODE)
        os.replace(tmp.name, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp.name)
        raise


def atomic_write(path: str | os.PathLike, data: bytes | str) -> None:
    """Write ``data`` (str: UTF-8) to ``path`` atomically (module docstring)."""
    with atomic_writer(path) as fh:
        fh.write(data.encode() if isinstance(data, str) else data)


def plain_name(name: str, what: str = "name") -> str:
    """``name`` if it is one plain file name (letters, digits, ``._+-``, not starting with a
    dot, at most 128 characters), else ``UsageError``."""
    if not isinstance(name, str) or not _NAME.fullmatch(name) or ".." in name:
        raise UsageError(
            f"{what} {name!r} must be a plain file name (letters, digits, '._+-', "
            "no '/', '..' or absolute path)"
        )
    return name


def under(root: str | os.PathLike, relative: str, what: str = "path") -> Path:
    """``root / relative``, refused unless ``relative`` is relative and stays inside ``root``
    (after resolving ``..`` and symlinks)."""
    rel = Path(relative)
    if not relative or rel.is_absolute() or rel.drive or ".." in rel.parts:
        raise UsageError(
            f"{what} {relative!r} must be a relative path inside the output "
            f"folder {str(root)!r} (no absolute path, no '..')"
        )
    base = Path(root).resolve()
    target = (base / rel).resolve()
    if not target.is_relative_to(base):
        raise UsageError(
            f"{what} {relative!r} leaves the output folder {str(root)!r} "
            f"(it resolves to {str(target)!r})"
        )
    return Path(root) / rel


def writable_dir(path: str | os.PathLike, what: str = "--out") -> Path:
    """Create ``path`` (and parents) and check a file can be written there; ``UsageError``
    naming ``what`` otherwise."""
    path = Path(path)
    try:
        path.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=path, prefix=".write-probe.", delete=True):
            pass
    except OSError as err:
        raise UsageError(
            f"cannot write to {what} folder {str(path)!r}: {err.strerror or err}"
        ) from None
    return path
