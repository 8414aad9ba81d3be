"""How fast a real `exprgen serve` refuses request bodies over their cap, and what a healthy request waits
meanwhile (issue 30's finding: 10 MB of JSON posted to a session start took 9.5 s to refuse, and
/api/health waited as long).

A temporary SQLite database and a server on 127.0.0.1. For each kind of oversize body, ROUNDS requests, one
at a time: the time from sending the request line to the whole reply, its status, and how many bytes the
reply had. Then the same bodies posted by FLOOD clients at once while one client times /api/health.

    .venv/bin/python benchmarks/oversize_bodies.py [--megabytes 10] [--rounds 5] [--flood 8]
"""

import argparse
import http.client
import os
import socket
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
EXPRGEN = ROOT / ".venv" / "bin" / "exprgen"


def free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


def request(port: int, method: str, path: str, body=None, headers=None) -> tuple[int, int, float]:
    """(status, reply bytes, seconds) of one request; `body` may be an iterable of chunks (sent chunked)."""
    connection = http.client.HTTPConnection("127.0.0.1", port, timeout=120)
    started = time.perf_counter()
    try:
        chunked = body is not None and not isinstance(body, bytes)
        connection.request(method, path, body=body, headers=headers or {}, encode_chunked=chunked)
        response = connection.getresponse()
        data = response.read()
        return response.status, len(data), time.perf_counter() - started
    except (ConnectionResetError, BrokenPipeError):
        # The server answered and closed while the body was still being sent: refused without reading it.
        return 0, 0, time.perf_counter() - started
    finally:
        connection.close()


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--megabytes", type=float, default=10.0, help="size of each oversize body (default 10)")
    parser.add_argument("--rounds", type=int, default=5, help="requests of each kind, one at a time (default 5)")
    parser.add_argument("--flood", type=int, default=8, help="clients posting oversize bodies at once (default 8)")
    args = parser.parse_args()
    size = int(args.megabytes * 1024 * 1024)
    json_body = b"[" + b"0," * (size // 2 - 1) + b"0]"
    json_headers = {"Content-Type": "application/json"}

    def chunks():
        step = 1 << 16
        for start in range(0, len(json_body), step):
            yield json_body[start:start + step]

    kinds = {
        "session start, Content-Length": ("/api/studies/1/sessions", lambda: json_body, json_headers),
        "session start, chunked": ("/api/studies/1/sessions", chunks, json_headers),
        "answer, unknown token": ("/api/answers", lambda: json_body, json_headers | {"X-Rater-Token": "nobody"}),
    }
    port = free_port()
    with tempfile.TemporaryDirectory() as folder:
        env = {**os.environ, "DATABASE_URL": f"sqlite:///{folder}/db.sqlite3"}
        server = subprocess.Popen([str(EXPRGEN), "serve", "--port", str(port)], env=env,
                                  stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        try:
            deadline = time.monotonic() + 60
            while True:
                try:
                    if request(port, "GET", "/api/health")[0] == 200:
                        break
                except OSError:
                    pass
                if time.monotonic() > deadline or server.poll() is not None:
                    print("exprgen serve did not start", file=sys.stderr)
                    return 1
                time.sleep(0.2)
            print(f"bodies of {size / 1e6:.1f} MB; the JSON cap is the server's (EXPRGEN_JSON_MAX_BYTES)")
            for name, (path, body, headers) in kinds.items():
                results = [request(port, "POST", path, body(), headers) for _ in range(args.rounds)]
                seconds = sorted(result[2] for result in results)
                statuses = sorted({result[0] for result in results})
                print(f"{name:32s} status {statuses} reply {max(r[1] for r in results)} B  "
                      f"median {1000 * statistics.median(seconds):.1f} ms, max {1000 * seconds[-1]:.1f} ms")
            health: list[float] = []
            stop = threading.Event()

            def flood(path, body, headers):
                while not stop.is_set():
                    request(port, "POST", path, body(), headers)

            path, body, headers = kinds["session start, Content-Length"]
            threads = [threading.Thread(target=flood, args=(path, body, headers)) for _ in range(args.flood)]
            for thread in threads:
                thread.start()
            ends = time.monotonic() + 5
            while time.monotonic() < ends:
                health.append(request(port, "GET", "/api/health")[2])
            stop.set()
            for thread in threads:
                thread.join()
            health.sort()
            p99 = health[int(0.99 * (len(health) - 1))]
            print(f"/api/health during a flood of {args.flood} clients: {len(health)} requests, median "
                  f"{1000 * statistics.median(health):.1f} ms, p99 {1000 * p99:.1f} ms")
        finally:
            server.terminate()
            server.wait(timeout=30)
    return 0


if __name__ == "__main__":
    sys.exit(main())
