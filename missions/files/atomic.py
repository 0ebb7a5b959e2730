"""Atomic output: a failed run leaves nothing half-written and its output directory as it was."""

from __future__ import annotations

import os
import shutil
import tempfile
from contextlib import suppress
from pathlib import Path
from types import TracebackType


def _read_umask() -> int:
    # os.umask can only be read by setting it; done once at import, before any threads write.
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


# mkstemp creates files 0600; our outputs are ordinary files, so give them the usual mode.
_UMASK = _read_umask()
_FILE_MODE = 0o666 & ~_UMASK
_DIR_MODE = 0o777 & ~_UMASK


def _fsync_dir(path: Path) -> None:
    # Makes the rename itself durable; not every platform lets a directory be opened.
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def write_bytes_atomic(path: str | os.PathLike[str], data: bytes) -> None:
    """Write `data` to `path` via a temp file in the same directory, fsync, os.replace."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.chmod(tmp, _FILE_MODE)
        os.replace(tmp, path)
    except BaseException:
        with suppress(FileNotFoundError):
            os.unlink(tmp)
        raise
    _fsync_dir(path.parent)


def write_text_atomic(path: str | os.PathLike[str], text: str) -> None:
    """Write `text` as UTF-8, byte for byte (no newline translation), atomically."""
    write_bytes_atomic(path, text.encode("utf-8"))


class OutputDir:
    """Stage a run's files next to DIR; move them into DIR only if the `with` body succeeds.

    ``with OutputDir(out) as stage:`` yields the staging directory (a Path): write every file
    of the run under it. On success the staged files replace their namesakes in DIR (created
    if missing); files of DIR that the run did not write are left alone. On an exception
    nothing in DIR changes and the staging directory is removed.
    """

    def __init__(self, path: str | os.PathLike[str]) -> None:
        self.path = Path(path)
        self.staging: Path | None = None

    def __enter__(self) -> Path:
        # The staging directory sits next to DIR so that every move is a same-filesystem rename.
        parent = self.path.absolute().parent
        parent.mkdir(parents=True, exist_ok=True)
        self.staging = Path(tempfile.mkdtemp(dir=parent, prefix=f".{self.path.name}.staging-"))
        return self.staging

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        staging = self.staging
        assert staging is not None, "OutputDir used without entering it"
        try:
            if exc_type is None:
                self._commit(staging)
        finally:
            shutil.rmtree(staging, ignore_errors=True)
            self.staging = None

    def _commit(self, staging: Path) -> None:
        files = sorted(p for p in staging.rglob("*") if p.is_file() or p.is_symlink())
        if not self.path.exists():
            # Nothing to merge with: one rename publishes the whole run at once.
            os.chmod(staging, _DIR_MODE)
            staging.rename(self.path)
            _fsync_dir(self.path.absolute().parent)
            return
        if not self.path.is_dir():
            raise NotADirectoryError(f"{self.path}: output path exists and is not a directory")
        # Files DIR already has are first moved aside, so that a failure halfway through the
        # moves can put DIR back exactly as it was.
        backup = staging.parent / f"{staging.name}.backup"
        backup.mkdir()
        moved: list[tuple[Path, Path, Path | None]] = []  # (staged, target, backed-up old file)
        created_dirs: list[Path] = []
        try:
            for src in files:
                rel = src.relative_to(staging)
                target = self.path / rel
                for d in reversed(target.parents):
                    if d == self.path or self.path not in d.parents:
                        continue
                    if not d.exists():
                        d.mkdir()
                        created_dirs.append(d)
                old: Path | None = None
                if target.exists() or target.is_symlink():
                    if target.is_dir():
                        raise IsADirectoryError(f"{target}: a directory is in the way of a file")
                    old = backup / str(len(moved))
                    os.replace(target, old)
                moved.append((src, target, old))
                os.replace(src, target)
        except BaseException:
            for src, target, old in reversed(moved):
                with suppress(OSError):
                    if target.exists() or target.is_symlink():
                        os.replace(target, src)
                    if old is not None:
                        os.replace(old, target)
            for d in reversed(created_dirs):
                with suppress(OSError):
                    d.rmdir()
            raise
        finally:
            shutil.rmtree(backup, ignore_errors=True)
        for d in {t.parent for _, t, _ in moved}:
            _fsync_dir(d)
