"""Atomic output: a folder's files appear all together or not at all, a file whole or not at all.

Folders
    The new folder is written completely under a hidden temporary sibling ``.NAME.XXXXXXXX``
    and then put in place by one rename.  An existing folder is swapped with the new one by
    ``renameat2(RENAME_EXCHANGE)`` (Linux): at every instant ``NAME`` is either the complete
    old folder or the complete new one; the old one is then removed from the temporary name.
    Where that call is missing the old folder is renamed aside (``.NAME.old.XXXXXXXX``), the
    new one renamed in, the old one removed: a crash between the two renames leaves no
    ``NAME`` but both complete folders under their hidden names.  Files of an earlier run
    never stay beside new ones.  Two runs into one folder end with one complete folder (the
    last to commit): no step tests ``exists()`` before renaming, each rename's own error says
    whether the target is there.

    To keep ``--out ~`` from replacing a home folder, an existing folder is replaced only if
    it holds nothing but regular files with names usmc writes (``gains.json``, ``report.pdf``,
    ``dynamics.json``, ``update.*``, ``controller*`` and the names being written).

Files
    Written to a hidden temporary sibling and put in place by ``os.replace``.  A symlink at
    the path is replaced by the file (its target is left alone); a device or a pipe at the
    path (``/dev/full``) is refused, since the rename would replace it.

Appends
    :func:`append_file` adds whole lines to a log that grows as work finishes (a sweep's
    ``runs.csv``): one ``write`` under ``O_APPEND``, synced, with a signal held until it is
    done; a last line torn by a crash (no final newline) is cut off first, so the file always
    ends with a whole line and a resumed run reads only whole rows.

Every ``OSError`` (read-only file system, disk full, a folder where a file should go) becomes
an :class:`~usmc.errors.InputError` of one line naming the path, and nothing is left behind.
A SIGINT/SIGTERM received before the commit aborts it (:mod:`usmc.interrupt`); one arriving
during the commit is held until the rename is done.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import errno
import os
import shutil
import stat
import tempfile
from pathlib import Path
from typing import Callable, Iterable, Mapping

from usmc import interrupt
from usmc.errors import InputError

__all__ = ["append_file", "check_file", "check_folder", "replace_file", "write_file", "write_files", "write_folder"]

_KNOWN = ("gains.json", "report.pdf", "dynamics.json", "update.c", "update.h", "update.py")
_AT_FDCWD = -100
_RENAME_EXCHANGE = 2


def _where(path: Path, label: str | None) -> str:
    return f"{label} {path}" if label else str(path)


def _oserror(path: Path, label: str | None, err: OSError, doing: str) -> InputError:
    reason = err.strerror or type(err).__name__
    return InputError(f"{_where(path, label)}: cannot {doing} ({reason})")


def _check_name(path: Path, label: str | None) -> None:
    if path.name in ("", ".", ".."):
        raise InputError(f"{_where(path, label)}: not a file or folder name (expected a path such as build/out)")


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def _renameat2() -> Callable[[str, str], None] | None:
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or None, use_errno=True)
        fn = libc.renameat2
    except (OSError, AttributeError):
        return None

    def exchange(a: str, b: str) -> None:
        if fn(_AT_FDCWD, os.fsencode(a), _AT_FDCWD, os.fsencode(b), _RENAME_EXCHANGE) != 0:
            code = ctypes.get_errno()
            raise OSError(code, os.strerror(code), b)

    return exchange


_EXCHANGE = _renameat2()


def _replaceable(folder: Path, names: Iterable[str], label: str | None) -> None:
    """Raise unless ``folder`` holds only regular files with names usmc writes."""
    allowed = set(names) | set(_KNOWN)
    try:
        entries = list(os.scandir(folder))
    except FileNotFoundError:
        raise  # moved away by a racing run: the caller retries
    except OSError as err:
        raise _oserror(folder, label, err, "read the existing folder") from None
    for e in entries:
        ok = e.is_file(follow_symlinks=False) and (e.name in allowed or e.name.startswith("controller"))
        if not ok:
            kind = "folder" if e.is_dir(follow_symlinks=False) else "file"
            raise InputError(
                f"{_where(folder, label)}: exists and holds the {kind} {e.name!r}, which usmc did not write "
                "(expected a folder of an earlier run, an empty folder, or a new path)"
            )


def _commit_folder(tmp: Path, folder: Path, names: Iterable[str], label: str | None) -> None:
    """Put ``tmp`` at ``folder`` (see the module docstring); retried if another run races."""
    for _ in range(20):
        try:
            os.rename(tmp, folder)  # fails when folder exists and is not empty
            return
        except OSError as err:
            if err.errno not in (errno.EEXIST, errno.ENOTEMPTY, errno.ENOTDIR, errno.EISDIR):
                raise
        try:
            st = os.lstat(folder)
        except FileNotFoundError:
            continue  # removed meanwhile by a racing run: try the plain rename again
        if not stat.S_ISDIR(st.st_mode):
            raise InputError(f"{_where(folder, label)}: exists and is not a folder")
        try:
            _replaceable(folder, names, label)
        except FileNotFoundError:
            continue
        if _EXCHANGE is not None:
            try:
                _EXCHANGE(str(tmp), str(folder))
            except FileNotFoundError:
                continue
            except OSError as err:
                if err.errno not in (errno.EINVAL, errno.ENOSYS):
                    raise
            else:
                shutil.rmtree(tmp, ignore_errors=True)  # tmp now holds the old folder
                return
        aside = Path(tempfile.mkdtemp(prefix=f".{folder.name}.old.", dir=folder.parent))
        try:
            os.rename(folder, aside / "old")
        except FileNotFoundError:
            aside.rmdir()
            continue
        try:
            os.rename(tmp, folder)
        except OSError as err:
            if err.errno not in (errno.EEXIST, errno.ENOTEMPTY):
                raise
            shutil.rmtree(aside, ignore_errors=True)
            continue  # another run committed between our two renames: replace it in turn
        shutil.rmtree(aside, ignore_errors=True)
        return
    raise InputError(f"{_where(folder, label)}: other processes keep replacing it; try again")


def check_folder(folder, names: Iterable[str] = (), label: str | None = None) -> Path:
    """Refuse, before any work, what :func:`write_folder` would refuse at the end.

    ``folder`` must be a usable name; if it exists it must be a folder that :func:`write_folder`
    may replace (only regular files named ``names`` or as the module docstring lists); otherwise
    its nearest existing ancestor must be a writable folder.

    Raises
    ------
    InputError
        Naming the path and what is wrong (one line).
    """
    folder = Path(folder)
    _check_name(folder, label)
    try:
        st = os.lstat(folder)
    except (FileNotFoundError, NotADirectoryError):
        st = None  # an ancestor is missing or is a file: said below
    except OSError as err:
        raise _oserror(folder, label, err, "inspect the folder") from None
    if st is not None:
        if not stat.S_ISDIR(st.st_mode):
            raise InputError(f"{_where(folder, label)}: exists and is not a folder")
        _replaceable(folder, names, label)
        _writable(folder.parent if str(folder.parent) else Path("."), folder, label)
        return folder
    ancestor = folder.parent
    while not ancestor.exists() and ancestor != ancestor.parent:
        ancestor = ancestor.parent
    if not ancestor.is_dir():
        raise InputError(f"{_where(folder, label)}: {ancestor} is not a folder")
    _writable(ancestor, folder, label)
    return folder


def check_file(path, label: str | None = None) -> Path:
    """Refuse, before any work, what :func:`write_file` would refuse at the end (a folder, a
    missing parent folder, a device or pipe, a read-only folder).

    Raises
    ------
    InputError
        Naming the path and what is wrong (one line).
    """
    path = Path(path)
    _check_name(path, label)
    parent = path.parent
    if not parent.is_dir():
        raise InputError(f"{_where(path, label)}: the folder {parent} does not exist")
    if path.is_dir():
        raise InputError(f"{_where(path, label)}: is a folder (expected a file name)")
    try:
        st = os.lstat(path)
    except FileNotFoundError:
        st = None
    except OSError as err:
        raise _oserror(path, label, err, "write the file") from None
    if st is not None and not (stat.S_ISREG(st.st_mode) or stat.S_ISLNK(st.st_mode)):
        raise InputError(f"{_where(path, label)}: exists and is not a regular file (expected a file name)")
    _writable(parent, path, label)
    return path


def _writable(folder: Path, path: Path, label: str | None) -> None:
    if not os.access(folder, os.W_OK | os.X_OK):
        raise InputError(f"{_where(path, label)}: cannot write in the folder {folder} (permission denied)")


def write_folder(folder, files: Mapping[str, str | bytes], label: str | None = None) -> Path:
    """Write ``files`` (name -> content) as the folder ``folder``, atomically (module docstring).

    Parameters
    ----------
    folder : str or Path
    files : mapping of file name to text or bytes
    label : str, optional
        Prefix of error messages (the command line passes its option, e.g. ``--out``).

    Raises
    ------
    InputError
        On any ``OSError``, when ``folder`` is not a folder name, is a file, or is a folder
        with files usmc did not write.  Nothing is left behind.
    Interrupted
        When SIGINT/SIGTERM arrived before the commit (nothing is written).
    """
    folder = Path(folder)
    _check_name(folder, label)
    parent = folder.parent
    try:
        parent.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise _oserror(parent, label, err, "create the folder") from None
    try:
        tmp = Path(tempfile.mkdtemp(prefix=f".{folder.name}.", dir=parent))
    except OSError as err:
        raise _oserror(folder, label, err, "write in its folder") from None
    try:
        os.chmod(tmp, 0o777 & ~_umask())  # mkdtemp makes it private; the result is an ordinary folder
        for name, content in files.items():
            if not name or os.sep in name or name in (".", ".."):
                raise InputError(f"{_where(folder, label)}: {name!r} is not a file name")
            binary = isinstance(content, bytes)
            with open(tmp / name, "wb" if binary else "w", encoding=None if binary else "utf-8") as fh:
                fh.write(content)
                fh.flush()
                os.fsync(fh.fileno())
        interrupt.check()
        with interrupt.deferred():
            _commit_folder(tmp, folder, files, label)
    except OSError as err:
        shutil.rmtree(tmp, ignore_errors=True)
        raise _oserror(folder, label, err, "write the folder") from None
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return folder


def replace_file(path: Path, content: str | bytes, durable: bool = False) -> None:
    """The one primitive of every file usmc writes, output or cache entry: ``content`` into a
    temporary sibling of ``path`` (mode 0666 less the umask, as ``open`` would give), flushed
    (and synced when ``durable``), then renamed over ``path``.  A SIGINT/SIGTERM before the
    rename aborts it; the temporary file never stays behind.

    Raises
    ------
    OSError
        As raised by the file system (the callers say what it means for them).
    """
    fd, tmp_name = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    tmp = Path(tmp_name)
    try:
        os.fchmod(fd, 0o666 & ~_umask())  # mkstemp makes it private; the result is an ordinary file
        binary = isinstance(content, bytes)
        with os.fdopen(fd, "wb" if binary else "w", encoding=None if binary else "utf-8") as fh:
            fh.write(content)
            fh.flush()
            if durable:
                os.fsync(fh.fileno())
        interrupt.check()
        with interrupt.deferred():
            os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def write_files(files: Mapping[Path, str | bytes], label: str | None = None) -> list[Path]:
    """Write several files with :func:`write_file`, each checked before any is written (a
    missing folder or a folder in a file's place is reported before the first file changes)."""
    paths = [Path(p) for p in files]
    for path in paths:
        check_file(path, label)
    return [write_file(path, files[path], label) for path in paths]


def write_file(path, content: str | bytes, label: str | None = None) -> Path:
    """Write one file through a temporary sibling and ``os.replace`` (all or nothing).

    Parameters
    ----------
    path : str or Path
    content : text or bytes
    label : str, optional
        Prefix of error messages (the command line passes its option, e.g. ``--csv``).

    Raises
    ------
    InputError
        On any ``OSError``, when ``path`` is a folder or its folder does not exist.
    Interrupted
        When SIGINT/SIGTERM arrived before the commit (nothing is written).
    """
    path = check_file(path, label)  # a device or a pipe (/dev/full, /dev/stdout): a rename would replace it
    try:
        replace_file(path, content, durable=True)
    except OSError as err:
        raise _oserror(path, label, err, "write the file") from None
    return path


#: Bytes read at a time when looking back for the end of the last whole line.
_TAIL_BLOCK = 65536


def _cut_torn_line(fd: int) -> None:
    """Truncate the file after its last newline (to 0 when it has none)."""
    end = size = os.fstat(fd).st_size
    if size == 0 or os.pread(fd, 1, size - 1) == b"\n":
        return
    while end > 0:
        start = max(0, end - _TAIL_BLOCK)
        cut = os.pread(fd, end - start, start).rfind(b"\n")
        if cut >= 0:
            os.ftruncate(fd, start + cut + 1)
            return
        end = start
    os.ftruncate(fd, 0)


def append_file(path, text: str, label: str | None = None) -> Path:
    """Append whole lines ``text`` to a file, created with mode 0666 less the umask when missing.

    A torn last line (a crash during an earlier append) is cut off first; ``text`` then goes in
    one synced write that a SIGINT/SIGTERM does not interrupt.  ``append_file(path, "")`` only
    cuts a torn line (before the file is read to resume).

    Raises
    ------
    InputError
        On any ``OSError``, when ``path`` is a folder or its folder does not exist.
    """
    path = check_file(path, label)
    data = memoryview(text.encode("utf-8"))
    try:
        fd = os.open(path, os.O_RDWR | os.O_CREAT | os.O_APPEND, 0o666)  # open applies the umask
        try:
            with interrupt.deferred():
                _cut_torn_line(fd)
                while data:
                    data = data[os.write(fd, data) :]
                os.fsync(fd)
        finally:
            os.close(fd)
    except OSError as err:
        raise _oserror(path, label, err, "append to the file") from None
    return path
