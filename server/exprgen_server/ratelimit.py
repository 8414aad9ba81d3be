"""A per-key rate limit: a token bucket per key, in this process's memory.

Each server worker keeps its own buckets, so with N workers a key may reach N times the limit at most; the
limit is there to stop a runaway client, not to meter exactly. Keeping them in memory stores nothing about
raters (their addresses included) in the database.
"""

import math
import threading
import time


class RateLimiter:
    def __init__(self, requests_per_minute: int, *, clock=time.monotonic) -> None:
        self.capacity = float(requests_per_minute)
        self.refill_per_second = requests_per_minute / 60.0
        self.clock = clock
        self._buckets: dict[object, tuple[float, float]] = {}  # key -> (tokens, when)
        self._lock = threading.Lock()

    def retry_after(self, key: object) -> int | None:
        """Take one request from `key`'s bucket: None if allowed, else the whole seconds to wait."""
        now = self.clock()
        with self._lock:
            tokens, when = self._buckets.get(key, (self.capacity, now))
            tokens = min(self.capacity, tokens + (now - when) * self.refill_per_second)
            if tokens < 1.0:
                self._buckets[key] = (tokens, now)
                return max(1, math.ceil((1.0 - tokens) / self.refill_per_second))
            self._buckets[key] = (tokens - 1.0, now)
            if len(self._buckets) > 100_000:  # forget idle raters rather than grow without bound
                self._buckets = {k: v for k, v in self._buckets.items() if now - v[1] < 60.0}
            return None
