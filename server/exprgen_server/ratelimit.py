"""Rate limits kept in the database, so that every server process and machine over it counts the same
requests. Each is a token bucket: N a minute is a burst of N, refilled at N a minute.

- A rater's own bucket is two columns of their row (models.Rater.rate_tokens, rate_counted_at), taken in the
  transaction that locks the row for each request of theirs anyway (ratings.begin_rater_request): no
  statement of its own.
- The buckets per client address (unknown tokens, new sessions) are rows of `rate_buckets`, keyed
  `<budget>:<address>`, taken by one upsert whose condition only one transaction at a time can pass for the
  last token (the row's lock on PostgreSQL, the write lock on SQLite). A bucket left alone for a minute is
  full again, the same as no row, so every take first deletes those: the table holds an address for about a
  minute after its last counted request, and nothing exports it.
- Only failures count against an address (tokens that match no rater), but once its bucket is empty every
  rater request from it is refused: a known token learns it in the query that locks the rater's row, at no
  cost of its own (`ADDRESS_LEFT`), and a process that found the bucket empty, or emptied it, refuses the
  address's requests before asking the database anything (`RateLimits.refused`; for rater requests before the
  app sees them, refused_addresses.py).

A bucket's tokens are computed in SQL (`available`) from the row the transaction sees, so one expression
decides in the rater's lock query and in the upsert. Times are seconds since the epoch by each server's clock:
machines over one database need their clocks in step (NTP keeps them within milliseconds, and a bucket
refills over seconds).
"""

import ipaddress
import math
import threading
import time
from dataclasses import dataclass

from sqlalchemy import ColumnElement, Double, bindparam, case, delete, select
from sqlalchemy.dialects import postgresql, sqlite
from sqlalchemy.orm import Session

from exprgen_server.config import Settings
from exprgen_server.db import begin_write
from exprgen_server.models import RateBucket

REFILL_S = 60.0  # N a minute: an empty bucket is full again after a minute, whatever N
BUCKETS = RateBucket.__table__
NOW = bindparam("now", type_=Double)


def available(tokens: ColumnElement, counted_at: ColumnElement, prefix: str = "") -> ColumnElement[float]:
    """SQL: a bucket's tokens at `now`: what it held when last counted plus the refill since, at most full; a
    bucket never counted (NULL) is full. Its budget is bound as `<prefix>capacity` and `<prefix>per_second`
    (`Budget.params`), so that one query can read buckets of two budgets."""
    capacity, per_second = (bindparam(prefix + name, type_=Double) for name in ("capacity", "per_second"))
    refilled = tokens + (NOW - counted_at) * per_second
    return case((tokens.is_(None) | (refilled > capacity), capacity), else_=refilled)


@dataclass(frozen=True)
class Budget:
    """`per_minute` requests a minute, counted in buckets named `name` (per address: `name:<address>`)."""

    name: str
    per_minute: int

    def params(self, now: float, prefix: str = "") -> dict[str, float]:
        """The bound parameters of `available(..., prefix)` at `now`."""
        return {"now": now, prefix + "capacity": float(self.per_minute),
                prefix + "per_second": self.per_minute / REFILL_S}

    def wait_s(self, tokens: float) -> int:
        """Whole seconds until a bucket holding `tokens` (< 1) holds one: a Retry-After."""
        return max(1, math.ceil((1.0 - tokens) * REFILL_S / self.per_minute))


def _take(insert):
    """Take one token from the bucket `key`, a full one if there is no row: the tokens left if taken, no row
    if the bucket holds less than one (then nothing changes)."""
    left = available(BUCKETS.c.tokens, BUCKETS.c.counted_at)
    return (insert(BUCKETS).values(key=bindparam("key"), tokens=bindparam("capacity", type_=Double) - 1,
                                   counted_at=NOW)
            .on_conflict_do_update(index_elements=[BUCKETS.c.key], set_={"tokens": left - 1, "counted_at": NOW},
                                   where=left >= 1)
            .returning(BUCKETS.c.tokens))


TAKE = {"sqlite": _take(sqlite.insert), "postgresql": _take(postgresql.insert)}
# What an address's bucket of unknown tokens holds, for the queries of a rater's request (NULL: no row, full).
ADDRESS_LEFT = select(available(BUCKETS.c.tokens, BUCKETS.c.counted_at, "address_")).where(
    BUCKETS.c.key == bindparam("address_key")).scalar_subquery()
TOKENS_LEFT = select(available(BUCKETS.c.tokens, BUCKETS.c.counted_at)).where(BUCKETS.c.key == bindparam("key"))
# Rows another transaction holds are left to it (SKIP LOCKED): taking never waits on a prune, so two takes
# pruning at once cannot deadlock. SQLite has no row locks (its write lock orders everything) and no clause.
PRUNE = delete(BUCKETS).where(BUCKETS.c.key.in_(
    select(BUCKETS.c.key).where(BUCKETS.c.counted_at < bindparam("cutoff")).with_for_update(skip_locked=True)))


def scope_address(scope) -> str:
    """The address an ASGI request counts against: its connection's, which `exprgen serve` takes from
    X-Forwarded-For only when a proxy that EXPRGEN_TRUSTED_PROXIES names sent it (cli.py)."""
    client = scope.get("client")
    return address_of(client[0] if client else "unknown")


def address_of(host: str) -> str:
    """The address a client's requests count against: an IPv6 client's /64 network (what one subscriber is
    given, so one host cannot pick a new address per request), else the address as given."""
    try:
        address = ipaddress.ip_address(host)
    except ValueError:
        return host[:100]  # not an address (a test client's name, say): as it is, within the key's column
    if address.version == 6:
        if address.ipv4_mapped is not None:  # an IPv4 client of a dual-stack socket
            return str(address.ipv4_mapped)
        return str(ipaddress.ip_network(f"{address}/64", strict=False))
    return str(address)


class OverLimit(Exception):
    """A bucket of `budget` is empty: `wait_s` seconds until it holds a request again."""

    def __init__(self, budget: Budget, wait_s: int) -> None:
        super().__init__(budget.name, wait_s)
        self.budget, self.wait_s = budget, wait_s


class RateLimits:
    """The server's budgets, and this process's memory of the address buckets it found or left empty.

    The memory lets a process refuse an address whose bucket it saw empty, until that bucket has refilled one
    token, with no database statement at all: a flood of bad tokens then costs the database one take per
    process per refill, not one per request. It only caches what the table said (other processes' takes can
    only empty a bucket further), so the count stays the table's; or what this process's own take of the last
    token left, which a rollback of its request undoes, and then one refill's worth of requests is refused that
    the table would let through.
    """

    def __init__(self, settings: Settings) -> None:
        self.rater = Budget("rater", settings.rater_requests_per_minute)
        self.unknown_tokens = Budget("unknown-token", settings.unknown_tokens_per_ip_per_minute)
        self.session_starts = Budget("session-start", settings.session_starts_per_ip_per_minute)
        self._empty_until: dict[str, float] = {}  # bucket key -> when it holds a token again
        self._lock = threading.Lock()

    def request_params(self, now: float, address: str) -> dict:
        """The bound parameters of a rater request's query: the rater's bucket (`available(..., "rater_")`)
        and the address's (`ADDRESS_LEFT`)."""
        return {**self.rater.params(now, "rater_"), **self.unknown_tokens.params(now, "address_"),
                "address_key": f"{self.unknown_tokens.name}:{address}"}

    def check(self, rater_left: float, address_left: float | None) -> None:
        """Raise OverLimit if a rater request's buckets, as its query read them, hold less than a request."""
        for budget, left in ((self.unknown_tokens, address_left), (self.rater, rater_left)):
            if left is not None and left < 1:
                raise OverLimit(budget, budget.wait_s(left))

    def refused(self, budget: Budget, address: str) -> int | None:
        """Seconds to wait if this process found `address`'s bucket empty and it has not refilled since."""
        key, now = f"{budget.name}:{address}", time.time()
        with self._lock:
            until = self._empty_until.get(key)
            if until is None:
                return None
            if until <= now:
                del self._empty_until[key]
                return None
        return max(1, math.ceil(until - now))

    def take(self, session: Session, budget: Budget, address: str, begun: bool = False) -> int | None:
        """Take one request from `address`'s bucket, in a writing transaction begun here, or (`begun`) in the one
        the caller began and has written nothing in. None: taken (the caller commits it, with what else it
        writes). Else the seconds to wait, and the transaction ended."""
        if (wait := self.refused(budget, address)) is not None:
            session.rollback()
            return wait
        key, now = f"{budget.name}:{address}", time.time()
        if not begun:
            begin_write(session)
        session.execute(PRUNE, {"cutoff": now - REFILL_S})
        params = {"key": key, **budget.params(now)}
        left = session.execute(TAKE[session.get_bind().dialect.name], params).scalar()
        if left is not None:
            if left < 1:  # this took the last token: the next request need not ask the database to learn that
                self._remember_empty(key, budget, left, now)
            return None
        tokens = session.execute(TOKENS_LEFT, params).scalar_one()
        session.rollback()
        self._remember_empty(key, budget, tokens, now)
        return budget.wait_s(tokens)

    def _remember_empty(self, key: str, budget: Budget, tokens: float, now: float) -> None:
        """Note that bucket `key` held `tokens` (< 1) at `now`, until it refills to one."""
        with self._lock:
            if len(self._empty_until) > 10_000:  # forget refilled buckets rather than grow without bound
                self._empty_until = {k: until for k, until in self._empty_until.items() if until > now}
            self._empty_until[key] = now + (1.0 - tokens) * REFILL_S / budget.per_minute
