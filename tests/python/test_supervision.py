"""Workers that end with their supervisor (exprgen_server.supervision), even one that died before they asked."""

import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

# A supervisor that starts one worker (multiprocessing, spawned, as uvicorn's are), prints its pid and waits;
# the worker calls die_with_parent only once the file `go` exists, then lives on unless it is ended.
SUPERVISOR = textwrap.dedent("""
    import multiprocessing, sys, time
    from pathlib import Path

    def worker(go):
        while not Path(go).exists():
            time.sleep(0.05)
        from exprgen_server.supervision import die_with_parent
        die_with_parent()
        time.sleep(60)

    if __name__ == "__main__":
        process = multiprocessing.get_context("spawn").Process(target=worker, args=(sys.argv[1],))
        process.start()
        print(process.pid, flush=True)
        time.sleep(60)
""")


def running(pid: int) -> bool:
    try:
        return Path(f"/proc/{pid}/stat").read_text().rpartition(")")[2].split()[0] != "Z"
    except OSError:
        return False


def test_a_worker_whose_supervisor_died_before_it_asked_still_ends(tmp_path):
    script = tmp_path / "supervisor.py"
    script.write_text(SUPERVISOR)
    go = tmp_path / "go"
    supervisor = subprocess.Popen([sys.executable, str(script), str(go)], stdout=subprocess.PIPE, text=True)
    worker = int(supervisor.stdout.readline())
    try:
        supervisor.kill()  # before the worker asks to end with it: the reaper is its parent by then
        supervisor.wait()
        go.touch()
        deadline = time.monotonic() + 10
        while running(worker):
            assert time.monotonic() < deadline, "the worker outlived its supervisor by 10 s"
            time.sleep(0.05)
    finally:
        if running(worker):
            os.kill(worker, signal.SIGKILL)
