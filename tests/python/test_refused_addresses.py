"""Rater requests from an address over its budget of unknown tokens are refused before the app
(refused_addresses.py), each test on SQLite and on PostgreSQL: with the database's own reply and no statement,
only until the address's bucket holds a token again, while another server over the same database still asks
the database; and an unknown token under the budget is counted in the one writing transaction that found
no rater."""

import secrets
import time
from contextlib import contextmanager

from fastapi.testclient import TestClient
from sqlalchemy import event, insert

from exprgen_server.models import RateBucket

from study_client import app_client, join, make_settings, new_study

FLOOD = ("203.0.113.9", 40000)


def guess(client, path="/api/tasks/next", **kwargs):
    """A rater request with a token nobody has."""
    return client.post(path, headers={"X-Rater-Token": secrets.token_urlsafe(32)} | kwargs.pop("headers", {}),
                       **kwargs)


@contextmanager
def statements_of(app):
    """The SQL statements `app` sends to its database meanwhile."""
    sent = []

    def record(_connection, _cursor, statement, *_args):
        sent.append(statement)

    event.listen(app.state.engine, "before_cursor_execute", record)
    try:
        yield sent
    finally:
        event.remove(app.state.engine, "before_cursor_execute", record)


def without_retry_after(reply) -> tuple:
    return reply.status_code, reply.content, {k: v for k, v in reply.headers.items() if k != "retry-after"}


def test_an_address_over_budget_gets_the_databases_refusal_before_the_app_and_another_server_asks_again(
        database_url, tmp_path):
    settings = make_settings(database_url, tmp_path, unknown_tokens_per_ip_per_minute=2)
    with app_client(settings) as one, app_client(settings) as two:  # two servers over one database
        flood_one, flood_two = (TestClient(app, client=FLOOD) for app in (one.app, two.app))
        study_id = new_study(one, n_humans=1)
        rater = join(one, study_id)
        assert [guess(flood_one).status_code for _ in range(2)] == [401, 401]  # the second takes the last token
        # The other server has not seen the address over budget: it asks the database, which refuses.
        with statements_of(two.app) as sent:
            from_database = guess(flood_two)
        assert sent
        assert from_database.status_code == 429 and "unknown rater tokens" in from_database.json()["detail"]

        # The server that took the last token refuses from memory at once, before the app.
        with statements_of(one.app) as sent:
            from_memory = guess(flood_one)
            # Never parsed: the app would answer a body that is not JSON with its 422 before any dependency ran.
            not_json = guess(flood_one, "/api/answers", content=b"{not json",
                             headers={"Content-Type": "application/json"})
            image = flood_one.get("/api/tasks/1/images/character", headers={"X-Rater-Token": "x" * 43})
        assert sent == []
        assert without_retry_after(from_memory) == without_retry_after(from_database)
        assert without_retry_after(not_json) == without_retry_after(image) == without_retry_after(from_database)
        assert 1 <= int(from_memory.headers["retry-after"]) <= int(from_database.headers["retry-after"]) <= 30
        assert from_memory.headers["cache-control"] == "no-store"  # the API's headers, as every reply under /api/

        # What is not a rater request with a token is the app's to answer, as before.
        assert flood_one.post("/api/tasks/next").status_code == 401  # no token
        assert flood_one.get(f"/api/studies/{study_id}/public",
                             headers={"X-Rater-Token": "x" * 43}).status_code == 200
        assert flood_one.get("/api/answers", headers={"X-Rater-Token": "x" * 43}).status_code == 405
        oversize = guess(flood_one, "/api/answers", content=b"0" * (settings.json_max_bytes + 1))
        assert oversize.status_code == 413

        # The other server, once the database refused it, refuses from memory too (a real rater's token from that
        # address included).
        assert flood_two.post("/api/tasks/next", headers=rater.headers).status_code == 429
        with statements_of(two.app) as sent:
            assert without_retry_after(guess(flood_two)) == without_retry_after(from_database)
        assert sent == []
        assert one.post("/api/tasks/next", headers=rater.headers).status_code == 200  # another address


def test_the_refusal_from_memory_ends_when_the_bucket_holds_a_token_again(database_url, tmp_path):
    # A token every 3 s and none left: the refusals below have 3 s to come before the refill, even on a busy
    # machine (with half a second, one came late on a loaded CI-like run and got the refilled token's 401).
    settings = make_settings(database_url, tmp_path, unknown_tokens_per_ip_per_minute=20)
    with app_client(settings) as client:
        flood = TestClient(client.app, client=FLOOD)
        counted_at = time.time()
        with client.app.state.session_factory() as session:
            session.execute(insert(RateBucket).values(key=f"unknown-token:{FLOOD[0]}", tokens=0.0,
                                                      counted_at=counted_at))
            session.commit()
        assert guess(flood).status_code == 429
        refilled_at = counted_at + 3
        limits = client.app.state.rate_limits
        with statements_of(client.app) as sent:
            assert guess(flood).status_code == 429
        assert sent == [] and 1 <= limits.refused(limits.unknown_tokens, FLOOD[0]) <= 3  # Retry-After's seconds
        time.sleep(max(0.0, refilled_at - time.time()) + 0.05)
        assert limits.refused(limits.unknown_tokens, FLOOD[0]) is None
        with statements_of(client.app) as sent:
            assert guess(flood).status_code == 401  # the database's answer: the token it refilled
        assert sent
        assert guess(flood).status_code == 429


def test_an_unknown_token_is_counted_in_the_writing_transaction_that_found_no_rater(database_url, tmp_path):
    settings = make_settings(database_url, tmp_path, unknown_tokens_per_ip_per_minute=5)
    with app_client(settings) as client:
        flood = TestClient(client.app, client=FLOOD)
        begun = []

        def record(connection):
            begun.append(connection)

        event.listen(client.app.state.engine, "begin", record)
        try:
            assert guess(flood).status_code == 401
        finally:
            event.remove(client.app.state.engine, "begin", record)
        assert len(begun) == 1  # one transaction: the rater's lock query, then the address's take, one commit
        with client.app.state.session_factory() as session:
            assert session.get(RateBucket, f"unknown-token:{FLOOD[0]}").tokens == 4
