"""Caches of decoded data and measured features under var/: written so a reader never sees half a file.

    key = f"v1 {file_digest(tarball)}"        # a key that follows the tarball's content, not its date
    save_npz(cache, key=key, images=images)   # numpy's .npz, replaced atomically

Each writer stages its file under a name of its own (its process id) before the rename
(exprgen_core.files.write_atomically), so two commands that fill the same cache at once (a training run and
the test suite, say) both succeed; the later rename wins, and both wrote the same content. Checkpoints are
written the same way (`write_torch_atomically`).
"""

import hashlib
import io
from pathlib import Path

import numpy as np

from exprgen_core.files import write_atomically


def save_npz(path: Path, **arrays: np.ndarray | str) -> None:
    """Write `arrays` to `path` (.npz) atomically (exprgen_core.files), creating its folder."""
    buffer = io.BytesIO()
    np.savez(buffer, **arrays)
    write_atomically(path, buffer.getvalue())


def write_torch_atomically(path: Path, contents: dict) -> None:
    """torch.save `contents` to `path` atomically (exprgen_core.files): a checkpoint, whole or not at all."""
    import torch

    buffer = io.BytesIO()
    torch.save(contents, buffer)
    write_atomically(path, buffer.getvalue())


def file_digest(path: Path) -> str:
    """SHA-256 of a file's bytes, hex: a cache keyed by content survives a copy of ../shared (a fresh copy has
    new modification times, and re-measuring FER2013's face mesh takes 6 to 12 minutes)."""
    with path.open("rb") as file:
        return hashlib.file_digest(file, "sha256").hexdigest()
