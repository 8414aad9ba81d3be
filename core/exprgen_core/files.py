"""Writing a file so that readers never see half of it: the one atomic writer of the project."""

import os
from pathlib import Path


def write_atomically(path: Path, data: bytes) -> None:
    """Write `data` to a temporary file beside `path`, then rename it: readers (the server, a concurrent
    build) see the old file or the new one, never half of one, and a kill mid-write keeps the old one. The
    temporary name carries the process id, so two processes writing the same file at once (a training run and
    the test suite filling one cache) both succeed and the later rename wins. Creates the folder; OSError if
    it cannot be written."""
    temporary = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        temporary.write_bytes(data)
        os.replace(temporary, path)
    except BaseException:
        temporary.unlink(missing_ok=True)
        raise
