"""Simulated raters against a real `exprgen serve` on 127.0.0.1: latency, throughput, and crash safety.

For SQLite (a temporary file) and PostgreSQL (a temporary cluster, tests/python/postgres_cluster.py):
1. Load: RATERS raters at once (arriving over the first RAMP seconds), each starting a Prolific session and
   answering every question until the completion code: loading each assignment's two images once, as the
   rater page does, then pausing THINK seconds (uniform 0.5x-1.5x) before each answer as a person would.
   THINK is 4 s by default: looking at a face or a character and picking one of seven expressions, or a
   closeness from 1 to 5; `--think 2` is the stress case of raters clicking through twice as fast.
   Prints p50/p99 latency of the requests, requests per second, errors (any reply but 200/201), and the CPU a
   request costs in the servers, in PostgreSQL and in the raters' client (class CpuUse).
   `--flood-bad-tokens N`: meanwhile N clients, each from an address of its own (X-Forwarded-For, which the
   server believes from 127.0.0.1 here), send rater requests with random tokens, FLOOD_RATE a second in all
   (or as fast as they are answered, if slower); the latency printed is still the real raters' alone. The
   rate is fixed so that the clients' own CPU, which this machine's server shares, is the same whatever the
   server answers. `--flood-oversize N`: meanwhile N more clients, an address each too, post bodies over the
   JSON cap (a declared 10 MB, of which they send the first 64 KiB, or chunked until refused), in turn a
   session start and an answer with a random token, OVERSIZE_RATE a second in all. The attack's clients run in
   a process of their own (class Attack), as an attacker's would.
2. Crash: the same load; after KILL_AFTER seconds a process of the first server gets SIGKILL (--kill: its main
   process, then started again on the same port and database at once; one of its --workers, which uvicorn's
   supervisor replaces; or all of them, then started again). Raters retry requests that got no reply, with
   the same idempotency key. Then every answer that got a success reply must be stored exactly once.
Bounded: at most --raters raters (default 500) and --time-limit seconds per run (default 300).

    .venv/bin/python benchmarks/ratings_load.py [--raters 500] [--think 4] [--backends sqlite,postgresql]
        [--servers 2]  (server processes over one database, requests spread over them in turn)
        [--workers 2]  (each server is `exprgen serve --workers 2`)  [--kill main|worker|all]
        [--phases load,crash]  [--flood-bad-tokens 32 [--flood-rate 300]]  [--flood-oversize 8 [--oversize-rate 50]]
"""

import argparse
import asyncio
import io
import itertools
import json
import multiprocessing
import os
import random
import resource
import secrets
import signal
import socket
import statistics
import subprocess
import sys
import tempfile
import time
import uuid
from dataclasses import dataclass
from pathlib import Path

import aiohttp
import httpx
import uvloop
from PIL import Image
from sqlalchemy import create_engine, text

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "tests" / "python"))
from postgres_cluster import TemporaryPostgres  # noqa: E402

ADMIN_TOKEN = "load-test-admin-token-0123456789"
ADMIN = {"Authorization": f"Bearer {ADMIN_TOKEN}"}
# No reply, or one cut off (the server was killed while sending it): the request is sent again.
FORK = multiprocessing.get_context("fork")  # the attack's process: a copy of this one, servers' bases and all
CONNECTION_ERRORS = (aiohttp.ClientConnectionError, aiohttp.ClientPayloadError, asyncio.TimeoutError)


def png(color: tuple[int, int, int]) -> bytes:
    buffer = io.BytesIO()
    Image.new("RGB", (16, 16), color).save(buffer, "PNG")
    return buffer.getvalue()


def free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


class Server:
    """`exprgen serve` on 127.0.0.1:port over database_url; can be killed and started again."""

    def __init__(self, database_url: str, port: int, log: Path, workers: int = 1) -> None:
        self.port = port
        self.log = log
        self.workers = workers
        self.env = {**os.environ, "DATABASE_URL": database_url, "EXPRGEN_ADMIN_TOKEN": ADMIN_TOKEN,
                    "EXPRGEN_RATER_REQUESTS_PER_MINUTE": "600",
                    "EXPRGEN_SESSION_STARTS_PER_IP_PER_MINUTE": "100000",  # every rater comes from 127.0.0.1
                    "EXPRGEN_TRUSTED_PROXIES": "127.0.0.1"}  # the flood's X-Forwarded-For
        self.process = None

    def start(self) -> None:
        exprgen = Path(sys.executable).parent / "exprgen"
        self.process = subprocess.Popen(
            [str(exprgen), "serve", "--host", "127.0.0.1", "--port", str(self.port), "--workers", str(self.workers)],
            env=self.env,
            stdout=subprocess.DEVNULL, stderr=self.log.open("ab"))
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:
            if self.process.poll() is not None:
                sys.exit(f"ratings_load.py: exprgen serve exited with {self.process.returncode}")
            try:
                if httpx.get(f"http://127.0.0.1:{self.port}/api/health", timeout=2).status_code == 200:
                    return
            except httpx.TransportError:
                time.sleep(0.1)
        sys.exit("ratings_load.py: exprgen serve did not answer within 60 s")

    def worker_pids(self) -> list[int]:
        """The worker processes of `--workers N` (uvicorn's, multiprocessing children of the main process)."""
        return [pid for pid, line in children_of(self.process.pid)
                if "multiprocessing.spawn" in line and "resource_tracker" not in line]

    def kill(self, what: str = "main") -> None:
        """SIGKILL of the main process, of one worker, or of all; waits until the killed processes are gone."""
        if what == "worker":
            os.kill(self.worker_pids()[0], signal.SIGKILL)
            return
        workers = self.worker_pids()
        for pid in workers if what == "all" else []:
            os.kill(pid, signal.SIGKILL)
        self.process.send_signal(signal.SIGKILL)
        self.process.wait()
        deadline = time.monotonic() + 15  # a main process's workers end with it (exprgen_server.supervision)
        while any(Path(f"/proc/{pid}").exists() and "Z" not in Path(f"/proc/{pid}/stat").read_text().split()[2]
                  for pid in workers):
            if time.monotonic() > deadline:
                sys.exit(f"ratings_load.py: workers {workers} outlived their killed main process by 15 s")
            time.sleep(0.05)

    def stop(self) -> None:
        if self.process and self.process.poll() is None:
            self.process.terminate()
            try:
                self.process.wait(timeout=20)
            except subprocess.TimeoutExpired:
                self.kill()


def children_of(pid: int) -> list[tuple[int, str]]:
    """(pid, command line) of the running processes whose parent is `pid`."""
    children = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            parent = int(stat.read_text().rpartition(")")[2].split()[1])
            line = (stat.parent / "cmdline").read_bytes().decode(errors="replace")
        except OSError:
            continue
        if parent == pid:
            children.append((int(stat.parent.name), line))
    return children


def cpu_seconds(pid: int, ended_children: bool = False) -> float:
    """The user plus system CPU time of a process (with `ended_children`, plus that of its children that have
    ended), in seconds; 0 for a process that is gone."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rpartition(")")[2].split()
    except OSError:
        return 0.0
    ticks = sum(int(field) for field in fields[11:15 if ended_children else 13])  # utime stime (cutime cstime)
    return ticks / os.sysconf("SC_CLK_TCK")


class CpuUse:
    """CPU seconds used so far by the servers (each main process, its workers and those that ended), by
    PostgreSQL (its postmaster, its backends and those that ended) and by this process, the raters' client:
    where the CPU of a request goes."""

    def __init__(self, servers: list[Server], postgres: TemporaryPostgres | None) -> None:
        self.servers, self.postgres = servers, postgres

    @staticmethod
    def tree(pid: int) -> float:
        return cpu_seconds(pid, ended_children=True) + sum(cpu_seconds(child) for child, _ in children_of(pid))

    def now(self) -> dict[str, float]:
        use = {"servers": sum(self.tree(server.process.pid) for server in self.servers)}
        if self.postgres is not None:
            use["PostgreSQL"] = self.tree(int((self.postgres.data / "postmaster.pid").read_text().split()[0]))
        client = resource.getrusage(resource.RUSAGE_SELF)
        use["the raters' client"] = client.ru_utime + client.ru_stime
        return use


def make_study(base: str, stimuli: int) -> int:
    study = httpx.post(f"{base}/api/studies", headers=ADMIN, json={
        "title": "Load", "instructions": "Rate.", "consent_text": "I agree.", "ratings_per_stimulus": 1000,
        "stimuli_per_rater": 2, "attention_check_every": 2,
        "attention_checks": [{"prompt": "Select joy.", "answer": "joy"}], "completion_code": "LOAD1234",
    }).json()
    consent = {"subject": "p", "given_at": "2026-12-01T00:00:00Z", "scope": "load test", "document": "v1"}
    for index in range(stimuli):
        files = [("human_image", ("h.png", png((index, 0, 0)), "image/png")),
                 ("renders", ("r.png", png((0, index, 0)), "image/png"))]
        data = {"consent": json.dumps(consent), "source": "load", "known_label": "joy",
                "render_info": json.dumps([{"character": "mira", "method": "exprgen", "rig": {}}])}
        reply = httpx.post(f"{base}/api/studies/{study['id']}/stimuli", headers=ADMIN, files=files, data=data)
        assert reply.status_code == 201, reply.text
    return study["id"]


@dataclass
class Reply:
    status_code: int
    body: bytes

    @property
    def text(self) -> str:
        return self.body.decode(errors="replace")

    def json(self):
        return json.loads(self.body)


class Load:
    def __init__(self, bases: list[str], study_id: int, think: float, ramp: float, deadline: float) -> None:
        self.bases, self.study_id, self.think, self.ramp, self.deadline = bases, study_id, think, ramp, deadline
        self.latencies: list[tuple[float, float]] = []  # (when it was sent, in seconds from the start; latency)
        self.started = time.perf_counter()
        self.errors: list[str] = []
        self.acknowledged: list[str] = []  # idempotency keys of answers that got a success reply
        self.finished = 0
        self.lost_starts = 0
        self.record_latency = True
        self._turn = itertools.count()

    async def call(self, client: aiohttp.ClientSession, method: str, path: str, **kwargs) -> Reply | None:
        """The reply; a request that got none is sent again (same body, so the same key) until the deadline.
        Each try goes to the next server in turn, as a load balancer would spread them."""
        while time.monotonic() < self.deadline:
            base = self.bases[next(self._turn) % len(self.bases)]
            started = time.perf_counter()
            try:
                async with client.request(method, f"{base}{path}", **kwargs) as reply:
                    response = Reply(reply.status, await reply.read())
            except CONNECTION_ERRORS:
                await asyncio.sleep(0.2)
                continue
            if self.record_latency:
                self.latencies.append((started - self.started, time.perf_counter() - started))
            if response.status_code >= 500:
                self.errors.append(f"{method} {path}: {response.status_code}")
                await asyncio.sleep(0.2)
                continue
            return response
        self.errors.append(f"{method} {path}: no reply before the time limit")
        return None

    async def rater(self, client: aiohttp.ClientSession, index: int, delay: float) -> None:
        await asyncio.sleep(delay)
        pid = f"load{index}x{uuid.uuid4().hex[:8]}"
        # As the rater page does: a session key of its own, so a start whose reply was lost resumes when sent
        # again.
        start = await self.call(client, "POST", f"/api/studies/{self.study_id}/sessions", json={
            "consent": True, "PROLIFIC_PID": pid, "STUDY_ID": "load", "SESSION_ID": pid,
            "session_key": secrets.token_urlsafe(32)})
        if start is None:
            return
        if start.status_code == 409:  # started before a crash and cannot be resumed: must not happen
            self.lost_starts += 1
            return
        if start.status_code not in (200, 201):
            self.errors.append(f"start: {start.status_code} {start.text}")
            return
        headers = {"X-Rater-Token": start.json()["token"]}
        step = await self.call(client, "POST", "/api/tasks/next", headers=headers)
        step = step.json() if step is not None else None
        loaded = set()
        while step is not None and step["task"] is not None:
            task = step["task"]
            # As the rater page does: each image of an assignment loaded once, by the first question showing it.
            for url in set(task["images"].values()) - loaded:
                loaded.add(url)
                image = await self.call(client, "GET", url, headers=headers)
                if image is None or image.status_code != 200:
                    self.errors.append(f"image: {image.status_code if image else 'no reply'}")
                    return
            await asyncio.sleep(self.think * random.uniform(0.5, 1.5))
            body = {"idempotency_key": uuid.uuid4().hex, "kind": task["kind"]}
            if task["kind"] == "attention":
                body |= {"check_index": task["check_index"], "label": "joy"}
            elif task["kind"] == "closeness":
                body |= {"assignment_id": task["assignment_id"], "closeness": random.randint(1, 5)}
            else:
                body |= {"assignment_id": task["assignment_id"], "label": random.choice(["joy", "anger"])}
            reply = await self.call(client, "POST", "/api/answers", headers=headers, json=body)
            if reply is None:
                return
            if reply.status_code != 200:
                self.errors.append(f"answer: {reply.status_code} {reply.text[:200]}")
                return
            self.acknowledged.append(body["idempotency_key"])
            step = reply.json()["next"]
        if step is not None and step["finish"] is not None:
            self.finished += 1

    async def run(self, raters: int) -> None:
        self.started = time.perf_counter()
        # aiohttp: httpx's pool costs the client so much CPU per request at 500 connections that the client,
        # not the server, set the latency measured.
        connector = aiohttp.TCPConnector(limit=raters)
        async with aiohttp.ClientSession(connector=connector, timeout=aiohttp.ClientTimeout(total=30)) as client:
            await asyncio.gather(*(self.rater(client, index, self.ramp * index / raters) for index in range(raters)))


class Attack:
    """`--flood-bad-tokens` and `--flood-oversize`: their clients in a process of their own, as an attacker's
    are, so that the raters' latency is the server's and not also the time the raters' own event loop spends
    sending the attack (on this machine they still share its cores with the servers)."""

    def __init__(self, bases: list[str], study_id: int, deadline: float, flood: int, flood_rate: float,
                 oversize: int, oversize_rate: float) -> None:
        self.bases, self.study_id, self.deadline = bases, study_id, deadline
        self.clients, self.flood_rate = flood, flood_rate
        self.oversize_clients, self.oversize_rate = oversize, oversize_rate
        self._turn = itertools.count()
        self.flood_replies: dict[int, int] = {}  # status -> how many, of the bad tokens' requests
        self.oversize_replies: dict[int | str, int] = {}  # status (or "closed": cut off unanswered) -> how many
        self.flooding = True
        self._stop = FORK.Event()
        self._replies_from, self._replies_to = FORK.Pipe(duplex=False)
        self._process = None

    def start(self) -> None:
        if self.clients or self.oversize_clients:
            self._process = FORK.Process(target=self._main, daemon=True)
            self._process.start()

    def stop(self) -> None:
        """End the attack; its replies' counts are in `flood_replies` and `oversize_replies` then."""
        if self._process is None:
            return
        self._stop.set()
        self.flood_replies, self.oversize_replies = self._replies_from.recv()
        self._process.join()

    def _main(self) -> None:
        uvloop.run(self._attack())
        self._replies_to.send((self.flood_replies, self.oversize_replies))

    async def _attack(self) -> None:
        timeout = aiohttp.ClientTimeout(total=30)
        async with aiohttp.ClientSession(connector=aiohttp.TCPConnector(limit=max(self.clients, 1)),
                                         timeout=timeout) as bad:
            floods = [asyncio.ensure_future(self.flood(bad, index, self.clients)) for index in range(self.clients)]
            floods += [asyncio.ensure_future(self.oversize(index, self.oversize_clients))
                       for index in range(self.oversize_clients)]
            await asyncio.to_thread(self._stop.wait, max(0.0, self.deadline - time.monotonic()))
            self.flooding = False
            await asyncio.gather(*floods)

    async def flood(self, client: aiohttp.ClientSession, index: int, clients: int) -> None:
        """Rater requests with random tokens from one address, its share of the flood rate, until the raters are
        done."""
        headers = {"X-Forwarded-For": f"203.0.{index // 250}.{index % 250 + 1}"}
        interval, due = clients / self.flood_rate, time.monotonic() + random.uniform(0, clients / self.flood_rate)
        while self.flooding and time.monotonic() < self.deadline:
            await asyncio.sleep(max(0.0, due - time.monotonic()))
            due = max(due, time.monotonic()) + interval  # a slow reply delays the next, no burst to catch up
            base = self.bases[next(self._turn) % len(self.bases)]
            try:
                async with client.post(f"{base}/api/tasks/next",
                                       headers=headers | {"X-Rater-Token": secrets.token_urlsafe(32)}) as reply:
                    await reply.read()
                    self.flood_replies[reply.status] = self.flood_replies.get(reply.status, 0) + 1
            except CONNECTION_ERRORS:
                await asyncio.sleep(0.2)

    async def oversize(self, index: int, clients: int) -> None:
        """Bodies over the JSON cap from one address, its share of the oversize rate, until the raters are done:
        raw HTTP/1.1, a connection each (the server closes one whose body it did not read)."""
        interval = clients / self.oversize_rate
        due = time.monotonic() + random.uniform(0, interval)
        for turn in itertools.count():
            if not self.flooding or time.monotonic() >= self.deadline:
                return
            await asyncio.sleep(max(0.0, due - time.monotonic()))
            due = max(due, time.monotonic()) + interval
            host, port = self.bases[next(self._turn) % len(self.bases)].removeprefix("http://").split(":")
            path = f"/api/studies/{self.study_id}/sessions" if turn % 2 else "/api/answers"
            chunked = turn % 4 >= 2
            head = (f"POST {path} HTTP/1.1\r\nHost: {host}\r\nContent-Type: application/json\r\n"
                    f"X-Forwarded-For: 198.18.{index // 250}.{index % 250 + 1}\r\n"
                    f"X-Rater-Token: {secrets.token_urlsafe(32)}\r\n"
                    + ("Transfer-Encoding: chunked\r\n" if chunked else f"Content-Length: {10 << 20}\r\n") + "\r\n")
            piece = b"[" + b"0," * (1 << 15)
            body = b"".join(b"%x\r\n%s\r\n" % (len(piece), piece) for _ in range(2)) if chunked else piece
            try:
                reader, writer = await asyncio.open_connection(host, int(port))
                try:
                    writer.write(head.encode() + body)
                    status_line = await asyncio.wait_for(reader.readline(), 30)
                finally:
                    writer.close()
                status = int(status_line.split()[1]) if status_line else "closed"
            except (OSError, asyncio.TimeoutError, IndexError, ValueError):
                status = "closed"
            self.oversize_replies[status] = self.oversize_replies.get(status, 0) + 1


def stored_keys(database_url: str) -> dict[str, int]:
    engine = create_engine(database_url)
    with engine.connect() as connection:
        rows = connection.execute(text(
            "SELECT idempotency_key, count(*) FROM responses GROUP BY idempotency_key UNION ALL "
            "SELECT idempotency_key, count(*) FROM attention_check_outcomes GROUP BY idempotency_key")).all()
    engine.dispose()
    counts: dict[str, int] = {}
    for key, n in rows:
        counts[key] = counts.get(key, 0) + n
    return counts


def percentile(values: list[float], q: float) -> float:
    return statistics.quantiles(values, n=100, method="inclusive")[q - 1] if len(values) > 1 else values[0]


def run_backend(name: str, database_url: str, args) -> None:
    for phase in args.phases.split(","):
        servers = [Server(database_url, free_port(), args.log, args.workers) for _ in range(args.servers)]
        try:
            for server in servers:
                server.start()
            bases = [f"http://127.0.0.1:{server.port}" for server in servers]
            study_id = make_study(bases[0], args.stimuli)
            deadline = time.monotonic() + args.time_limit
            load = Load(bases, study_id, args.think, args.ramp, deadline)
            attack = Attack(bases, study_id, deadline, args.flood_bad_tokens, args.flood_rate, args.flood_oversize,
                            args.oversize_rate)
            if phase == "crash":
                load.record_latency = False

                back_after = []

                async def crash_midway():
                    await asyncio.sleep(args.kill_after)
                    killed = time.perf_counter()
                    await asyncio.to_thread(servers[0].kill, args.kill)
                    if args.kill != "worker":  # uvicorn's supervisor replaces a worker itself
                        await asyncio.to_thread(servers[0].start)
                        back_after.append(time.perf_counter() - killed)

                async def both():
                    await asyncio.gather(load.run(args.raters), crash_midway())

                started = time.perf_counter()
                uvloop.run(both())
            else:
                cpu = CpuUse(servers, args.postgres if name == "postgresql" else None)
                attack.start()
                cpu_before, started = cpu.now(), time.perf_counter()
                try:
                    uvloop.run(load.run(args.raters))
                finally:
                    attack.stop()
                cpu_used = {part: seconds - cpu_before[part] for part, seconds in cpu.now().items()}
            wall = time.perf_counter() - started
        finally:
            for server in servers:
                server.stop()
        name_servers = (f"{name}x{args.servers}" if args.servers > 1 else name) + (
            f"/w{args.workers}" if args.workers > 1 else "")
        if phase == "load":
            lat = sorted(latency for _, latency in load.latencies)
            arriving = [latency for sent, latency in load.latencies if sent < args.ramp]
            after = [latency for sent, latency in load.latencies if sent >= args.ramp]
            print(f"{name_servers:12s} load : {args.raters} raters, {len(lat)} requests in {wall:.1f} s = "
                  f"{len(lat) / wall:.0f} requests/s; latency p50 {percentile(lat, 50) * 1000:.1f} ms, "
                  f"p99 {percentile(lat, 99) * 1000:.1f} ms, max {lat[-1] * 1000:.1f} ms; "
                  f"{load.finished} finished; errors {len(load.errors)}")
            per_request = ", ".join(f"{part} {seconds * 1000 / len(lat):.2f} ms" for part, seconds in cpu_used.items())
            busy = sum(cpu_used.values()) / (wall * os.cpu_count())
            print(f"{'':12s}        CPU a request: {per_request} (the {os.cpu_count()} cores {busy:.0%} busy in all"
                  f"{', the attack besides' if args.flood_bad_tokens or args.flood_oversize else ''})")
            if args.flood_bad_tokens:
                replies = ", ".join(f"{n} {status}" for status, n in sorted(attack.flood_replies.items()))
                print(f"{'':12s}        meanwhile {args.flood_bad_tokens} clients sent "
                      f"{sum(attack.flood_replies.values()) / wall:.0f} requests/s with bad tokens: {replies}")
            if args.flood_oversize:
                replies = ", ".join(f"{n} {status}" for status, n in sorted(attack.oversize_replies.items(), key=str))
                print(f"{'':12s}        meanwhile {args.flood_oversize} clients sent "
                      f"{sum(attack.oversize_replies.values()) / wall:.0f} oversize bodies/s: {replies}")
            # Most of the load's peak is its first RAMP seconds: every rater starts, asks for a question and loads
            # its images then, and none of them is thinking yet.
            print(f"{'':12s}        p99 while the raters arrive (first {args.ramp:.0f} s, {len(arriving)} requests) "
                  f"{percentile(sorted(arriving), 99) * 1000:.1f} ms, after that "
                  f"{percentile(sorted(after), 99) * 1000:.1f} ms")
        else:
            counts = stored_keys(database_url)
            missing = [key for key in load.acknowledged if counts.get(key, 0) == 0]
            twice = [key for key, n in counts.items() if n > 1]
            restarted = ("its supervisor replaced it" if args.kill == "worker" else
                         f"restarted, answering again {back_after[0]:.1f} s after the kill")
            print(f"{name_servers:12s} crash: SIGKILL of {args.kill} after {args.kill_after:.0f} s, {restarted}; "
                  f"{len(load.acknowledged)} acknowledged answers: {len(missing)} missing, {len(twice)} stored twice; "
                  f"{load.finished} raters finished, {load.lost_starts} lost their session start in the crash; "
                  f"errors {len(load.errors)} {load.errors[:3]}")
        for error in load.errors[:3]:
            print(f"           e.g. {error}")
        if load.errors:
            errors = [line for line in args.log.read_text(errors="replace").splitlines() if "Error" in line]
            print("           server log:", *errors[-3:], sep="\n             ")
        if phase == "crash":
            break
        if name == "sqlite":
            Path(database_url.removeprefix("sqlite:///")).unlink()
            for suffix in ("-wal", "-shm"):
                Path(database_url.removeprefix("sqlite:///") + suffix).unlink(missing_ok=True)
        else:
            database_url = args.postgres.new_database()


def main() -> None:
    # A SIGTERM (from `timeout`, say) unwinds like Ctrl-C, so the servers and clusters started here stop too.
    signal.signal(signal.SIGTERM, lambda *_: sys.exit("ratings_load.py: terminated"))
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--raters", type=int, default=500, help="simulated raters at once (at most 500)")
    parser.add_argument("--think", type=float, default=4.0, help="mean seconds a rater takes per answer")
    parser.add_argument("--ramp", type=float, default=5.0, help="seconds over which the raters arrive")
    parser.add_argument("--stimuli", type=int, default=20)
    parser.add_argument("--kill-after", type=float, default=8.0, help="seconds into the crash run to SIGKILL")
    parser.add_argument("--time-limit", type=float, default=300.0, help="seconds per run at most")
    parser.add_argument("--backends", default="sqlite,postgresql")
    parser.add_argument("--servers", type=int, default=1,
                        help="server processes over the one database, requests spread over them in turn")
    parser.add_argument("--workers", type=int, default=1, help="each server's `exprgen serve --workers`")
    parser.add_argument("--kill", choices=("main", "worker", "all"), default="main",
                        help="what the crash run kills of the first server (worker needs --workers 2 or more)")
    parser.add_argument("--phases", default="load,crash", help="load, crash or both (default: %(default)s)")
    parser.add_argument("--flood-bad-tokens", type=int, default=0, metavar="N",
                        help="N clients, an address each, sending random rater tokens during the load phase")
    parser.add_argument("--flood-rate", type=float, default=300.0,
                        help="the flood's requests a second, all its clients together (default: %(default)s)")
    parser.add_argument("--flood-oversize", type=int, default=0, metavar="N",
                        help="N more clients, an address each, posting bodies over the JSON cap during the load phase")
    parser.add_argument("--oversize-rate", type=float, default=50.0,
                        help="the oversize bodies a second, all their clients together (default: %(default)s)")
    args = parser.parse_args()
    if not 1 <= args.raters <= 500:
        sys.exit("ratings_load.py: --raters must be 1 to 500")
    if args.kill == "worker" and args.workers < 2:
        sys.exit("ratings_load.py: --kill worker needs --workers 2 or more")
    if not set(args.phases.split(",")) <= {"load", "crash"}:
        sys.exit(f"ratings_load.py: --phases is load, crash or load,crash, not {args.phases!r}")
    backends = args.backends.split(",")
    with tempfile.TemporaryDirectory(prefix="exprgen-load-") as folder:
        args.log = Path(folder) / "server.log"
        if "sqlite" in backends:
            run_backend("sqlite", f"sqlite:///{folder}/load.sqlite3", args)
        if "postgresql" in backends:
            args.postgres = TemporaryPostgres().start()
            try:
                run_backend("postgresql", args.postgres.new_database(), args)
            finally:
                args.postgres.stop()


if __name__ == "__main__":
    main()
