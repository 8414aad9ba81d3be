"""Worker processes that end with their supervisor.

`exprgen serve --workers N` runs uvicorn's supervisor and N worker processes sharing one listening socket. A
supervisor killed with SIGKILL (the OOM killer, `kill -9`, a container's hard stop) cannot stop its workers:
they would go on holding the port, so the restart that follows fails with "address already in use" and two
generations of the server answer at once. Each worker therefore asks the kernel for SIGTERM when its parent
dies (Linux's PR_SET_PDEATHSIG; elsewhere a thread watches the parent), and SIGTERM is uvicorn's graceful
shutdown: requests in flight finish, each answer they acknowledge is committed.
"""

import ctypes
import ctypes.util
import multiprocessing
import os
import signal
import sys
import threading
import time

PR_SET_PDEATHSIG = 1  # <linux/prctl.h>
WATCH_INTERVAL_S = 0.5


def die_with_parent() -> None:
    """In a worker process (a multiprocessing child, as uvicorn's are): end with SIGTERM when the parent
    ends. Does nothing in a process nobody supervises, which a shell or a process manager started."""
    supervisor = multiprocessing.parent_process()
    if supervisor is None:
        return
    # The supervisor's pid as it started this process, not os.getppid() now: a supervisor that died while this
    # worker was still importing the app has already been replaced by the reaper, which getppid() would name.
    parent = supervisor.pid
    if sys.platform.startswith("linux"):
        libc = ctypes.CDLL(ctypes.util.find_library("c"), use_errno=True)
        if libc.prctl(PR_SET_PDEATHSIG, signal.SIGTERM, 0, 0, 0) != 0:
            raise OSError(ctypes.get_errno(), "die_with_parent: prctl(PR_SET_PDEATHSIG) failed")
        if os.getppid() != parent:  # it died before the request took effect
            os.kill(os.getpid(), signal.SIGTERM)
        return
    threading.Thread(target=_watch, args=(parent,), name="exprgen-parent-watch", daemon=True).start()


def _watch(parent: int) -> None:
    while os.getppid() == parent:
        time.sleep(WATCH_INTERVAL_S)
    os.kill(os.getpid(), signal.SIGTERM)
