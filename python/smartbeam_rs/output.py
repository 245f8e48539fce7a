"""All-or-nothing output folders.

:func:`atomic_output_dir` hands out a hidden staging folder beside the target;
files are written there and the folder is moved into place only when the block
finishes without error. On an exception (including Ctrl-C, and SIGTERM in the command
line, which raises it) the staging folder is removed, so the target is either untouched
or complete. Folders and files get the permissions of the process's umask, as
``mkdir`` and ``open`` would give them.
"""

from __future__ import annotations

import os
import shutil
import tempfile
from contextlib import contextmanager
from pathlib import Path

from .errors import InputError


def check_output_dir(path: str | Path, force: bool) -> Path:
    """Refuse a file, a non-empty existing folder unless ``force``, and a folder that cannot
    be created or written — found by creating (and removing) a probe folder where the
    staging folder will go, so that the check holds for any user and file system."""
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise InputError(f"--out: {path} exists and is not a folder")
    if path.is_dir() and any(path.iterdir()) and not force:
        raise InputError(f"--out: {path} is not empty; pass --force to replace it")
    parent = path.absolute().parent
    existing = next(folder for folder in (parent, *parent.parents) if folder.exists())
    if not existing.is_dir():
        raise InputError(f"--out: cannot create {path}: {existing} is not a folder")
    try:
        probe = tempfile.mkdtemp(prefix=f".{path.name}.probe-", dir=existing)
        os.rmdir(probe)
    except OSError as exc:
        raise InputError(
            f"--out: cannot create {path}: {existing} is not writable ({exc.strerror})"
        ) from None
    return path


def _umask() -> int:
    """The process's file-creation mask (read by setting it, then restoring it)."""
    mask = os.umask(0o077)
    os.umask(mask)
    return mask


@contextmanager
def atomic_output_dir(path: str | Path, force: bool = False):
    """Yield a staging folder that replaces ``path`` when the block succeeds.

    Raises
    ------
    InputError
        ``path`` is a file, or a non-empty folder and ``force`` is false.
    """
    path = check_output_dir(path, force).resolve()
    path.parent.mkdir(parents=True, exist_ok=True)
    staging = Path(tempfile.mkdtemp(prefix=f".{path.name}.partial-", dir=path.parent))
    try:
        staging.chmod(0o777 & ~_umask())  # mkdtemp's folder is private; the result need not be
        yield staging
    except BaseException:
        shutil.rmtree(staging, ignore_errors=True)
        raise
    old = None
    if path.exists():
        old = path.with_name(f".{path.name}.old-{os.getpid()}")
        path.rename(old)
    staging.rename(path)
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)


def write_text_atomic(path: str | Path, text: str) -> None:
    """Write ``text`` to ``path`` through a temporary file and an atomic rename."""
    path = Path(path)
    handle, temporary = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent)
    try:
        os.chmod(temporary, 0o666 & ~_umask())  # as open() would create it
        with os.fdopen(handle, "w", encoding="utf-8") as stream:
            stream.write(text)
        os.replace(temporary, path)
    except BaseException:
        Path(temporary).unlink(missing_ok=True)
        raise
