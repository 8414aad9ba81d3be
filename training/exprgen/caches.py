"""Caches of decoded data and measured features under var/: written so a reader never sees half a file.

    key = f"v1 {file_digest(tarball)}"        # a key that follows the tarball's content, not its date
    save_npz(cache, key=key, images=images)   # numpy's .npz, replaced atomically

Each writer stages its file under a name of its own (its process id) before the rename, so two commands
that fill the same cache at once (a training run and the test suite, say) both succeed; the later rename
wins, and both wrote the same content.
"""

import hashlib
import os
from pathlib import Path

import numpy as np


def save_npz(path: Path, **arrays: np.ndarray | str) -> None:
    """Write `arrays` to `path` (.npz) atomically, creating its folder."""
    path.parent.mkdir(parents=True, exist_ok=True)
    partial = path.with_name(f"{path.stem}.{os.getpid()}.partial.npz")
    try:
        np.savez(partial, **arrays)
        partial.replace(path)
    finally:
        partial.unlink(missing_ok=True)


def file_digest(path: Path) -> str:
    """SHA-256 of a file's bytes, hex: a cache keyed by content survives a copy of ../shared (a fresh copy has
    new modification times, and re-measuring FER2013's face mesh takes 6 to 12 minutes)."""
    with path.open("rb") as file:
        return hashlib.file_digest(file, "sha256").hexdigest()
