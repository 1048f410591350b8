"""File helpers: atomic writes, so an interrupted run never leaves a half-written file, and the
check each command makes of its output paths before it starts any work."""

from __future__ import annotations

import contextlib
import os
import secrets
import stat
import time
from collections.abc import Iterable
from pathlib import Path

from .errors import OutputError

#: Temporary files are named ``.<name>.dcplan-tmp-<random>`` beside their target.
TMP_MARK = ".dcplan-tmp-"
#: Seconds after which a temporary is taken for one a killed write left behind: the next write
#: to the same target removes it (no write of one file takes this long).
STALE_SECONDS = 3600.0
#: Characters of the target's name kept in a temporary's name (NAME_MAX is 255 bytes, UTF-8 up
#: to 4 bytes a character).
_NAME_KEEP = 48


def _tmp_prefix(target: Path) -> str:
    return f".{target.name[:_NAME_KEEP]}{TMP_MARK}"


def _remove_stale(target: Path) -> None:
    """Remove the temporaries of ``target`` older than :data:`STALE_SECONDS` (a killed write's)."""
    prefix, cutoff = _tmp_prefix(target), time.time() - STALE_SECONDS
    with os.scandir(target.parent) as entries:
        for e in entries:
            if e.name.startswith(prefix):
                with contextlib.suppress(OSError):
                    if e.is_file(follow_symlinks=False) and e.stat(follow_symlinks=False).st_mtime < cutoff:
                        os.unlink(e.path)


def _open_tmp(folder: Path, prefix: str) -> tuple[int, Path]:
    """A new empty file ``folder/prefix<random>``, mode 0666 less the umask (as ``open`` makes)."""
    flags = os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_CLOEXEC", 0)
    while True:
        tmp = folder / f"{prefix}{secrets.token_hex(4)}"
        try:
            return os.open(tmp, flags, 0o666), tmp
        except FileExistsError:
            continue


def _fsync_dir(folder: Path) -> None:
    """Flush ``folder``'s entries (a rename into it); best effort: some file systems refuse."""
    with contextlib.suppress(OSError):
        fd = os.open(folder, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)


def _printable(path: str | Path) -> str:
    """``path`` for a one-line message: quoted with escapes when it holds a newline or the like."""
    text = str(path)
    return text if text.isprintable() else repr(text)


def _reason(exc: BaseException) -> str:
    return exc.strerror if isinstance(exc, OSError) and exc.strerror else str(exc)


def atomic_write_bytes(path: str | Path, data: bytes) -> None:
    """Write ``data`` to ``path`` so that a reader sees the old file or the new one, never a part.

    The bytes go to a temporary ``.<name>.dcplan-tmp-<random>`` in the target's folder (created
    if missing), are fsynced, and the temporary is renamed over the target; the folder is then
    fsynced (best effort). A symlink at ``path`` is resolved first: its *target* is replaced and
    the link stays. An existing file keeps its permission bits; a new file gets the umask's (0644
    typically). Temporaries of the same target older than :data:`STALE_SECONDS` (left by a
    killed write) are removed.

    Raises:
        OutputError: the folder cannot be created, or the file system refuses the write.
    """
    try:
        target = Path(path).resolve()
        target.parent.mkdir(parents=True, exist_ok=True)
        _remove_stale(target)
        mode = stat.S_IMODE(target.stat().st_mode) if target.is_file() else None
        fd, tmp = _open_tmp(target.parent, _tmp_prefix(target))
    except (OSError, RuntimeError) as exc:  # RuntimeError: a symlink loop
        raise OutputError(f"{_printable(path)}: cannot write ({_reason(exc)})") from None
    try:
        with os.fdopen(fd, "wb") as fh:
            if mode is not None:
                os.fchmod(fh.fileno(), mode)
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, target)
    except BaseException as exc:
        tmp.unlink(missing_ok=True)
        if isinstance(exc, OSError):
            raise OutputError(f"{_printable(path)}: cannot write ({_reason(exc)})") from None
        raise
    _fsync_dir(target.parent)


def atomic_write_text(path: str | Path, text: str) -> None:
    """Text version of :func:`atomic_write_bytes` (UTF-8)."""
    atomic_write_bytes(path, text.encode("utf-8"))


def check_output(path: str | Path, what: str, *, folder: bool = False, inside: Iterable[str] = ()) -> Path:
    """Refuse, before any work starts, an output path that the write at the end could not use.

    ``what`` names the argument in the message (``-o``, ``--html``). A file output must not be a
    folder, a device or a pipe; a folder output (``folder=True``) must not be a file, and the
    files it will hold (``inside``, names relative to it) are checked as file outputs. Missing
    folders are fine when they can be made: the nearest existing ancestor must be a folder in
    which a file can be created, which is probed by creating and removing an empty temporary
    (the one check that holds for every user, root included, and every file system). Nothing is
    left behind. Returns the path resolved (symlinks followed, as :func:`atomic_write_bytes` does).

    Raises:
        OutputError: naming ``what`` and the path, and what was expected.
    """
    shown = f"{what} {_printable(path)}"
    try:
        target = Path(path).resolve()
        if folder and target.exists() and not target.is_dir():
            raise OutputError(f"{shown}: is a file; expected a folder to write into")
        if not folder and target.is_dir():
            raise OutputError(f"{shown}: is a folder; expected the path of a file to write")
        if not folder and target.exists() and not target.is_file():
            raise OutputError(f"{shown}: is not a regular file (a device or a pipe); expected the path of a file")
        base = target if folder else target.parent
        while not base.exists():
            base = base.parent
        if not base.is_dir():
            raise OutputError(f"{shown}: {_printable(base)} is a file, not a folder")
        fd, tmp = _open_tmp(base, f".probe{TMP_MARK}")
        os.close(fd)
        tmp.unlink()
    except (OSError, RuntimeError) as exc:
        raise OutputError(f"{shown}: cannot write there ({_reason(exc)})") from None
    for name in inside:
        check_output(Path(path) / name, what)
    return target


def check_outputs(outputs: Iterable[tuple[str, str | Path | None]]) -> None:
    """:func:`check_output` for each file output ``(what, path)`` given (None is skipped); two
    arguments that name one file are refused too (the second write would replace the first)."""
    seen: dict[Path, str] = {}
    for what, path in outputs:
        if path is None:
            continue
        target = check_output(path, what)
        if target in seen:
            raise OutputError(f"{what} {_printable(path)}: the same file as {seen[target]}; give each output its own file")
        seen[target] = f"{what} {_printable(path)}"
