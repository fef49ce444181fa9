"""Atomic `.npz` writing and checked `.npz` reading, numpy only.

Checkpoints, replay buffers and saved policies all go through here, so a crash
mid-write never leaves a half-written file under the final name, and a missing
or corrupt file surfaces as one `SkillswitchError` line.
"""

from __future__ import annotations

import os
import tempfile
import zipfile
from collections.abc import Mapping

import numpy as np

from skillswitch.errors import SkillswitchError


def _write_atomic(path: str | os.PathLike, write, suffix: str) -> None:
    """Call `write(file)` on a temporary file beside `path`, fsync, rename over `path`.

    The temporary file lives in the same directory, so the final `os.replace`
    is a rename within one filesystem: readers see the old file or the new
    one, never half of one.
    """
    path = os.fspath(path)
    directory = os.path.dirname(os.path.abspath(path))
    os.makedirs(directory, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=directory, prefix=".", suffix=suffix)
    try:
        with os.fdopen(fd, "wb") as f:
            write(f)
            f.flush()
            os.fsync(f.fileno())
        os.chmod(tmp, 0o644)  # mkstemp makes files private; these are ordinary outputs
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    # Persist the rename itself; not every platform lets a directory be opened.
    try:
        dir_fd = os.open(directory, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(dir_fd)
    finally:
        os.close(dir_fd)


def save_npz_atomic(path: str | os.PathLike, arrays: Mapping[str, np.ndarray]) -> None:
    """Write `arrays` to `path` as an uncompressed `.npz`, atomically."""
    _write_atomic(path, lambda f: np.savez(f, **arrays), ".npz.tmp")


def write_text_atomic(path: str | os.PathLike, text: str) -> None:
    """Write `text` (UTF-8) to `path`, atomically."""
    _write_atomic(path, lambda f: f.write(text.encode()), ".tmp")


def write_bytes_atomic(path: str | os.PathLike, data: bytes) -> None:
    """Write `data` to `path`, atomically."""
    _write_atomic(path, lambda f: f.write(data), ".tmp")


def load_npz(path: str | os.PathLike) -> dict[str, np.ndarray]:
    """Read every array of the `.npz` at `path` into memory.

    Raises `SkillswitchError` if the file is missing or not a readable `.npz`.
    """
    path = os.fspath(path)
    if not os.path.isfile(path):
        raise SkillswitchError(f"file not found: {path}")
    if not zipfile.is_zipfile(path):
        raise SkillswitchError(f"corrupt or unreadable .npz file {path}: not a zip archive")
    try:
        with np.load(path, allow_pickle=False) as data:
            return {name: data[name] for name in data.files}
    except (OSError, ValueError, EOFError, zipfile.BadZipFile) as exc:
        raise SkillswitchError(f"corrupt or unreadable .npz file {path}: {exc}") from exc
