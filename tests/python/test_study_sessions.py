"""Rater sessions over time, each test on SQLite and on PostgreSQL: idle sessions expire and give their open
stimulus back, a start sent twice resumes its session, new sessions are rate-limited per address, stimuli
added late are assigned in each rater's own random order, a study refuses the same picture twice, and
migration 0002 carries a study's raters over from revision 0001."""

import hashlib
import io
import os
import secrets
import time
from datetime import timedelta
from types import SimpleNamespace

import pytest
from PIL import Image as PILImage
from PIL import PngImagePlugin
from fastapi.testclient import TestClient
from sqlalchemy import MetaData, event, func, insert, select, update

from exprgen_server.cli import newest_revision
from exprgen_server.db import begin_write, create_db_engine, migrate, upgrade
from exprgen_server.models import Assignment, HumanImage, Image, RateBucket, Rater, Response, Stimulus, Study, \
    utc_now
from exprgen_server.models import as_utc
from exprgen_server.ratelimit import address_of
from exprgen_server.ratings import ORDER_MODULUS, STIMULI, order_key, order_params
from exprgen_server.uploads import pixel_digest

from study_client import ADMIN, CONSENT, answer_for, app_client, count, join, make_settings, new_study, \
    start_session, study_body, upload


def next_step(client, rater) -> dict:
    reply = client.post("/api/tasks/next", headers=rater.headers)
    assert reply.status_code == 200, reply.text
    return reply.json()


def answer(client, rater, task: dict) -> dict:
    """Answer `task`; the next step."""
    reply = client.post("/api/answers", json=answer_for(task), headers=rater.headers)
    assert reply.status_code == 200, reply.text
    return reply.json()["next"]


def answer_questions(client, rater, n: int) -> dict:
    """Ask for the current question and answer `n` questions from there; the next step."""
    step = next_step(client, rater)
    for _ in range(n):
        step = answer(client, rater, step["task"])
    return step


def rater_row(client, rater) -> Rater:
    with client.app.state.session_factory() as session:
        return session.scalars(select(Rater).where(Rater.platform_rater_id == rater.pid)).one()


def idle_for(client, rater, minutes: float) -> None:
    """Make the rater's latest request `minutes` ago."""
    with client.app.state.session_factory() as session:
        begin_write(session)
        session.execute(update(Rater).where(Rater.platform_rater_id == rater.pid).values(
            last_seen_at=utc_now() - timedelta(minutes=minutes)))
        session.commit()


def stimulus_of(client, assignment_id: int) -> int:
    with client.app.state.session_factory() as session:
        return session.get(Assignment, assignment_id).stimulus_id


def monitor(client, study_id: int) -> dict:
    return client.get(f"/api/studies/{study_id}", headers=ADMIN).json()


def assigned_counts(client, study_id: int) -> dict[int, int]:
    return {s["id"]: s["assigned_count"] for s in monitor(client, study_id)["stimuli"]}


# ---- session expiry

@pytest.mark.parametrize("minutes", [4, 1441])
def test_session_timeout_outside_5_to_1440_minutes_is_422(client, minutes):
    response = client.post("/api/studies", json=study_body(session_timeout_minutes=minutes), headers=ADMIN)
    assert response.status_code == 422 and "session_timeout_minutes" in response.text
    assert count(client, Study) == 0


def test_session_timeout_defaults_to_an_hour_and_takes_5_to_1440(client):
    created = client.post("/api/studies", json=study_body(), headers=ADMIN).json()
    assert created["session_timeout_minutes"] == 60
    bounds = [client.post("/api/studies", json=study_body(session_timeout_minutes=m), headers=ADMIN).json()
              for m in (5, 1440)]
    assert [study["session_timeout_minutes"] for study in bounds] == [5, 1440]


def test_idle_session_expires_when_another_rater_claims_and_its_stimulus_goes_to_them(client):
    # One stimulus that needs one rater: only the idle rater's expiry can free it for another.
    study_id = new_study(client, n_humans=1, ratings_per_stimulus=1, stimuli_per_rater=1, attention_checks=[])
    idle, other = join(client, study_id), join(client, study_id)
    held = answer_questions(client, idle, 1)["task"]
    [stimulus_id] = assigned_counts(client, study_id)
    idle_for(client, idle, 61)

    step = next_step(client, other)
    assert step["task"]["kind"] == "character_label"
    assert step["task"]["assignment_id"] != held["assignment_id"]
    assert stimulus_of(client, step["task"]["assignment_id"]) == stimulus_of(client, held["assignment_id"])
    assert assigned_counts(client, study_id) == {stimulus_id: 1}  # released by the idle one, claimed by the other
    expired = rater_row(client, idle)
    assert (expired.status, expired.open_assignment_id, expired.open_answered) == ("expired", None, 0)
    assert expired.finished_at is not None
    assert count(client, Response) == 1  # the idle rater's partial answer stays


def test_a_rater_within_the_timeout_is_never_expired(client):
    # Two stimuli needing one rater each, both held: another rater gets one only if a session expires.
    study_id = new_study(client, n_humans=2, ratings_per_stimulus=1, stimuli_per_rater=1, attention_checks=[],
                         session_timeout_minutes=15)
    finished, slow, other = join(client, study_id), join(client, study_id), join(client, study_id)
    assert answer_questions(client, finished, 3)["finish"]["status"] == "completed"
    idle_for(client, finished, 600)  # finished long ago: stays completed, its rating counts
    held = answer_questions(client, slow, 1)["task"]
    idle_for(client, slow, 14)

    step = next_step(client, other)
    assert step["task"] is None and step["finish"]["status"] == "completed"  # nothing was freed
    assert list(assigned_counts(client, study_id).values()) == [1, 1]
    assert rater_row(client, slow).status == "active" and rater_row(client, finished).status == "completed"
    assert answer(client, slow, held)["task"]["kind"] == "closeness"  # the slow rater goes on


@pytest.mark.parametrize("comes_back_with", ["next", "answer"])
def test_expired_rater_coming_back_is_told_and_cannot_answer(client, comes_back_with):
    study_id = new_study(client, n_humans=1, attention_checks=[], session_timeout_minutes=15)
    rater = join(client, study_id)
    pending = answer_questions(client, rater, 1)["task"]
    idle_for(client, rater, 16)

    if comes_back_with == "answer":  # the expiry is found by the answer, refused, and kept
        late = client.post("/api/answers", json=answer_for(pending), headers=rater.headers)
        assert late.status_code == 409
        assert "This session has ended; no more answers are taken." in late.json()["detail"]
        assert "no answer for 15 minutes" in late.json()["detail"]
    step = next_step(client, rater)
    assert step["task"] is None
    assert step["finish"]["status"] == "expired" and step["finish"]["completion_code"] is None
    assert step["finish"]["redirect"] is None
    assert "no answer for 15 minutes" in step["finish"]["message"]
    late = client.post("/api/answers", json=answer_for(pending), headers=rater.headers)
    assert late.status_code == 409 and "session has ended" in late.json()["detail"]
    assert count(client, Response) == 1
    assert list(assigned_counts(client, study_id).values()) == [0]  # given back on the rater's own return
    assert rater_row(client, rater).status == "expired"


def expired_after_one_stimulus(client):
    """Two stimuli needing one rater each; a rater finishes the first, answers one question of the second and
    goes idle; another rater then claims, expiring them and taking the second. (study, expired, other, the
    two stimulus ids in the order the expired rater had them)."""
    study_id = new_study(client, n_humans=2, ratings_per_stimulus=1, stimuli_per_rater=2, attention_checks=[])
    expired, other = join(client, study_id), join(client, study_id)
    first = next_step(client, expired)["task"]["assignment_id"]
    second = answer_questions(client, expired, 3)["task"]["assignment_id"]
    answer_questions(client, expired, 1)
    idle_for(client, expired, 61)
    taken = next_step(client, other)["task"]
    assert stimulus_of(client, taken["assignment_id"]) == stimulus_of(client, second)
    return study_id, expired, other, (stimulus_of(client, first), stimulus_of(client, second))


def test_expired_raters_finished_stimuli_still_count_and_their_answers_stay(client):
    study_id, expired, _, (done, released) = expired_after_one_stimulus(client)
    state = monitor(client, study_id)
    stimuli = {s["id"]: s for s in state["stimuli"]}
    assert (stimuli[done]["completed_count"], stimuli[done]["assigned_count"]) == (1, 1)
    assert (stimuli[released]["completed_count"], stimuli[released]["assigned_count"]) == (0, 1)  # the other's
    assert state["ratings_completed"] == 1 and state["responses"] == 4
    assert state["raters"] == {"active": 1, "completed": 0, "screened_out": 0, "expired": 1}
    rows = client.get(f"/api/studies/{study_id}/responses.json", headers=ADMIN).json()["responses"]
    assert len(rows) == 4 and {r["platform_rater_id"] for r in rows} == {expired.pid}
    assert all(r["rater_status"] == "expired" and not r["excluded"] for r in rows)


def test_deleting_an_expired_rater_releases_only_what_they_still_hold(client):
    study_id, expired, other, (done, released) = expired_after_one_stimulus(client)
    deleted = client.delete(f"/api/studies/{study_id}/raters/prolific/{expired.pid}", headers=ADMIN)
    assert deleted.status_code == 200 and deleted.json() == {"deleted": True, "responses_deleted": 4}
    # The open stimulus was given back at expiry; it is the other rater's now and must stay counted once.
    assert assigned_counts(client, study_id) == {done: 0, released: 1}
    assert rater_row(client, other).status == "active"


# ---- starting a session with a session_key

def session_key() -> str:
    return secrets.token_urlsafe(32)  # what the rater page draws: 43 characters


def join_as(token: str, pid: str) -> SimpleNamespace:
    """A rater as `join` gives one, for a token got otherwise."""
    return SimpleNamespace(pid=pid, headers={"X-Rater-Token": token})


def test_the_same_start_again_resumes_the_session(client):
    study_id = new_study(client, n_humans=1, attention_checks=[])
    key = session_key()
    first = start_session(client, study_id, "p1", session_key=key)
    assert first.status_code == 201
    assert (first.json()["token"], first.json()["resumed"]) == (key, False)
    rater = join_as(key, "p1")
    task = answer_questions(client, rater, 1)["task"]

    again = start_session(client, study_id, "p1", session_key=key)
    assert again.status_code == 200
    assert (again.json()["token"], again.json()["resumed"]) == (key, True)
    assert again.json()["study"] == first.json()["study"]
    assert count(client, Rater) == 1
    assert next_step(client, join_as(again.json()["token"], "p1"))["task"] == task  # the same session goes on


def test_a_participant_starts_once_and_a_session_key_is_theirs_alone(client):
    study_id = new_study(client, n_humans=1)
    key = session_key()
    assert start_session(client, study_id, "p1", session_key=key).status_code == 201

    someone_else = start_session(client, study_id, "p2", session_key=key)
    assert someone_else.status_code == 409 and "belongs to another session" in someone_else.json()["detail"]
    other_key = start_session(client, study_id, "p1", session_key=session_key())
    assert other_key.status_code == 409 and "already started" in other_key.json()["detail"]
    no_key = start_session(client, study_id, "p1")
    assert no_key.status_code == 409 and "already started" in no_key.json()["detail"]
    assert count(client, Rater) == 1

    join(client, study_id, pid="p3")  # without a key, as before: a second start is refused
    retry = start_session(client, study_id, "p3")
    assert retry.status_code == 409 and "already started" in retry.json()["detail"]
    assert count(client, Rater) == 2


def test_a_session_key_in_another_study_is_refused(client):
    one, two = new_study(client, n_humans=1), new_study(client, n_humans=1)
    key = session_key()
    assert start_session(client, one, "p1", session_key=key).status_code == 201
    elsewhere = start_session(client, two, "p1", session_key=key)
    assert elsewhere.status_code == 409 and "belongs to another session" in elsewhere.json()["detail"]
    assert count(client, Rater) == 1


@pytest.mark.parametrize("key", ["a" * 42, "a" * 129, "a" * 42 + "=", "a" * 42 + ".", "a" * 20 + " " + "a" * 22,
                                 "é" * 43])
def test_bad_session_key_is_422_and_stores_nothing(client, key):
    study_id = new_study(client, n_humans=1)
    response = start_session(client, study_id, "p1", session_key=key)
    assert response.status_code == 422 and "session_key" in response.text
    assert count(client, Rater) == 0


def test_session_keys_of_43_to_128_characters_are_taken(client):
    study_id = new_study(client, n_humans=1)
    for pid, key in (("p1", "A-_9" * 10 + "abc"), ("p2", "z" * 128)):
        response = start_session(client, study_id, pid, session_key=key)
        assert response.status_code == 201 and response.json()["token"] == key


# ---- new sessions per client address

def test_new_sessions_per_address_are_limited_and_a_resumed_start_is_not(database_url, tmp_path):
    settings = make_settings(database_url, tmp_path, session_starts_per_ip_per_minute=2)
    with app_client(settings) as client, app_client(settings) as other_server:  # over one database
        study_id = new_study(client, n_humans=1)
        key = session_key()
        assert start_session(client, study_id, "p1", session_key=key).status_code == 201
        assert start_session(other_server, study_id, "p2").status_code == 201
        assert start_session(other_server, study_id, "p5").status_code == 429  # the count is the database's
        refused = start_session(client, study_id, "p3", session_key=session_key())
        assert refused.status_code == 429 and "Too many new sessions" in refused.json()["detail"]
        assert 1 <= int(refused.headers["retry-after"]) <= 30  # two a minute: one more within 30 s
        assert count(client, Rater) == 2

        # A start sent again resumes before the limit is looked at: a lost reply can always be retried.
        resumed = start_session(client, study_id, "p1", session_key=key)
        assert resumed.status_code == 200 and resumed.json()["resumed"] is True
        assert start_session(client, study_id, "p4").status_code == 429
        assert next_step(client, join_as(key, "p1"))["task"] is not None  # rater requests have their own limit
        assert count(client, Rater) == 2


def guess(client):
    """A rater request with a token nobody has."""
    return client.post("/api/tasks/next", headers={"X-Rater-Token": secrets.token_urlsafe(32)})


def test_unknown_tokens_are_limited_per_address_across_servers_before_their_token_is_looked_up(database_url,
                                                                                             tmp_path):
    settings = make_settings(database_url, tmp_path, unknown_tokens_per_ip_per_minute=3)
    with app_client(settings) as one, app_client(settings) as two:  # two servers over one database
        flood_one, flood_two = (TestClient(app, client=("203.0.113.9", 40000)) for app in (one.app, two.app))
        elsewhere = TestClient(two.app, client=("198.51.100.4", 40000))
        study_id = new_study(one, n_humans=1)
        rater, flooded_rater = join(elsewhere, study_id), join(flood_one, study_id)
        with one.app.state.session_factory() as session:  # a bucket last counted over a minute ago
            session.execute(insert(RateBucket).values(key="unknown-token:192.0.2.1", tokens=0,
                                                      counted_at=time.time() - 61))
            session.commit()

        assert [guess(client).status_code for client in (flood_one, flood_two, flood_one)] == [401, 401, 401]
        refused = guess(flood_two)  # the fourth, at the other server
        assert refused.status_code == 429 and "unknown rater tokens" in refused.json()["detail"]
        assert 1 <= int(refused.headers["retry-after"]) <= 20  # three a minute: one more within 20 s
        with one.app.state.session_factory() as session:  # the stale bucket was deleted by a later take
            assert sorted(session.scalars(select(RateBucket.key))) == [
                "session-start:198.51.100.4", "session-start:203.0.113.9", "unknown-token:203.0.113.9"]

        # Refused now at once, from the server's memory: no statement reaches the database.
        statements = []

        def record(_connection, _cursor, statement, *_args):
            statements.append(statement)

        event.listen(two.app.state.engine, "before_cursor_execute", record)
        try:
            assert {guess(flood_two).status_code for _ in range(20)} == {429}
            assert flood_two.get("/api/tasks/1/images/character",
                                 headers={"X-Rater-Token": "x" * 43}).status_code == 429
        finally:
            event.remove(two.app.state.engine, "before_cursor_execute", record)
        assert statements == []
        # One address, one budget: a rater behind it waits too. A rater elsewhere goes on, at either server.
        assert flood_one.post("/api/tasks/next", headers=flooded_rater.headers).status_code == 429
        for client in (elsewhere, TestClient(one.app, client=("198.51.100.4", 40000))):
            assert client.post("/api/tasks/next", headers=rater.headers).status_code == 200
        exported = [one.get(f"/api/studies/{study_id}/responses.{kind}", headers=ADMIN).text
                    for kind in ("json", "csv")]
        assert not any(address in text for text in exported for address in ("203.0.113", "198.51.100"))


def test_an_ipv6_client_counts_as_its_64_network_and_an_ipv4_one_as_its_address():
    assert address_of("2001:db8:0:1::7") == address_of("2001:db8:0:1:ffff:1:2:3") == "2001:db8:0:1::/64"
    assert address_of("2001:db8:0:2::7") == "2001:db8:0:2::/64"
    assert address_of("::ffff:203.0.113.9") == address_of("203.0.113.9") == "203.0.113.9"


# ---- the order of stimuli

def test_stimuli_added_after_a_rater_started_are_assigned_and_positions_follow_the_order_met(client):
    study_id = new_study(client, n_humans=1, ratings_per_stimulus=5, stimuli_per_rater=3, attention_checks=[])
    rater = join(client, study_id)
    step = next_step(client, rater)
    late = [upload(client, study_id).json()["stimuli"][0]["id"] for _ in range(2)]
    met = []
    while step["task"] is not None:
        if step["task"]["assignment_id"] not in met:
            met.append(step["task"]["assignment_id"])
        step = answer(client, rater, step["task"])
    assert step["finish"]["status"] == "completed"
    assert set(late) <= {stimulus_of(client, assignment_id) for assignment_id in met} and len(met) == 3
    with client.app.state.session_factory() as session:
        rows = session.scalars(select(Assignment).where(Assignment.rater_id == rater_row(client, rater).id)
                               .order_by(Assignment.position)).all()
    assert [(a.id, a.position) for a in rows] == [(assignment_id, i) for i, assignment_id in enumerate(met)]


def test_ties_go_in_each_raters_own_random_order_late_stimuli_included(database_url, tmp_path):
    # Every rater meets all stimuli equally assigned (each claim is given back before the next rater's), so
    # only the rater's own order picks among them: one shared order would give them all the same stimulus.
    with app_client(make_settings(database_url, tmp_path, session_starts_per_ip_per_minute=30)) as client:
        study_id = new_study(client, n_humans=6, ratings_per_stimulus=1000, stimuli_per_rater=1,
                             attention_checks=[])
        early = set(assigned_counts(client, study_id))
        raters = [join(client, study_id) for _ in range(30)]
        late = {upload(client, study_id).json()["stimuli"][0]["id"] for _ in range(6)}
        firsts = []
        for rater in raters:
            assert set(assigned_counts(client, study_id).values()) == {0}
            firsts.append(stimulus_of(client, next_step(client, rater)["task"]["assignment_id"]))
            client.delete(f"/api/studies/{study_id}/raters/prolific/{rater.pid}", headers=ADMIN)
    # 30 uniform draws of 12: at most 5 distinct has odds about 3e-9; no late (or no early) one, 2^-30.
    assert len(set(firsts)) >= 6
    assert set(firsts) & late and set(firsts) & early


# The third seed gives b = 2^30 - 2, where (id + b)^2 would tie ids 1 and 2 (their sum with 2b is p).
SEEDS = (0x0123_4567_89AB_CDEF, 0x1FED_CBA9_8765_4321, 2_305_843_003_844_984_839)


def test_order_params_stay_in_range():
    for seed in (1, *SEEDS, (1 << 61) - 1):
        params = order_params(seed)
        assert 1 <= params["a"] < ORDER_MODULUS and 0 <= params["b"] < 1 << 30


def test_order_key_is_a_permutation_per_seed_the_same_in_sql_as_in_python(client):
    study_id = new_study(client, n_humans=1)
    with client.app.state.session_factory() as session:
        begin_write(session)
        template = session.scalars(select(Stimulus)).one()
        session.execute(insert(STIMULI), [
            {"id": stimulus_id, "study_id": study_id, "human_image_id": template.human_image_id,
             "character": f"c{stimulus_id}", "method": "exprgen", "render_image_id": template.render_image_id,
             "rig": {}, "assigned_count": 0}
            for stimulus_id in range(template.id + 1, 201)])
        session.commit()
        orders = []
        for seed in SEEDS:
            params = order_params(seed)
            in_sql = dict(session.execute(select(STIMULI.c.id, order_key()), params).all())
            a, b = params["a"], params["b"]
            assert in_sql == {i: pow(i + b, 5, ORDER_MODULUS) * a % ORDER_MODULUS for i in range(1, 201)}
            assert len(set(in_sql.values())) == 200  # no ties: the order is a permutation of the ids
            orders.append(sorted(in_sql, key=in_sql.get))
    assert len({tuple(order) for order in orders}) == len(SEEDS)


# ---- the same picture twice

def noisy_picture(size=(24, 16)) -> PILImage.Image:
    return PILImage.frombytes("RGB", size, os.urandom(size[0] * size[1] * 3))


def encoded(picture: PILImage.Image, kind: str, **options) -> bytes:
    buffer = io.BytesIO()
    picture.save(buffer, kind, **options)
    return buffer.getvalue()


def png(picture):
    return encoded(picture, "PNG")


def png_with_a_comment(picture):
    info = PngImagePlugin.PngInfo()
    info.add_text("Comment", "saved again by a photo editor")
    return encoded(picture, "PNG", pnginfo=info, compress_level=0)


def lossless_webp(picture):
    return encoded(picture, "WEBP", lossless=True)


def stored_sideways(picture):
    """The picture stored rotated, with the EXIF orientation that shows it upright."""
    metadata = PILImage.Exif()
    metadata[0x0112] = 6  # Orientation: rotate 90 degrees clockwise to show
    return encoded(picture.transpose(PILImage.Transpose.ROTATE_90), "PNG", exif=metadata.tobytes())


@pytest.mark.parametrize("again", [png, png_with_a_comment, lossless_webp, stored_sideways])
def test_the_same_picture_twice_in_a_study_is_409_and_stores_nothing(client, again):
    study_id = new_study(client, n_humans=0)
    picture = noisy_picture()
    first = upload(client, study_id, human=png(picture))
    assert first.status_code == 201
    stored = (count(client, Image), count(client, HumanImage), count(client, Stimulus))
    second = again(picture)
    assert (second == png(picture)) is (again is png)  # other files of the same pixels, but for the first

    duplicate = upload(client, study_id, human=second)
    assert duplicate.status_code == 409
    detail = duplicate.json()["detail"]
    assert f"in study {study_id} already, as human image {first.json()['human_image_id']}" in detail
    assert "nothing was stored" in detail
    assert (count(client, Image), count(client, HumanImage), count(client, Stimulus)) == stored


def test_the_same_picture_in_another_study_and_another_picture_are_stored(client):
    one, two = new_study(client, n_humans=0), new_study(client, n_humans=0)
    photo = png(noisy_picture())
    assert upload(client, one, human=photo).status_code == 201
    assert upload(client, two, human=photo).status_code == 201
    assert upload(client, one, human=png(noisy_picture())).status_code == 201
    assert count(client, HumanImage) == 3


# ---- migration 0002 over a study of revision 0001

def upgrade_to(engine, revision: str) -> None:
    with engine.begin() as connection:
        upgrade(connection, revision)


def test_migration_0002_carries_raters_and_pictures_over_from_0001(database_url, tmp_path):
    engine = create_db_engine(database_url)
    upgrade_to(engine, "0001")
    tables = MetaData()
    tables.reflect(engine)
    now = utc_now()
    token = session_key()
    face, other_face = noisy_picture(), noisy_picture()
    with engine.begin() as connection:
        def add(table: str, **row) -> int:
            return connection.execute(insert(tables.tables[table]).values(**row)).inserted_primary_key[0]

        study = add("studies", title="Legacy", instructions="Pick.", consent_text="I agree.", ratings_per_stimulus=2,
                    stimuli_per_rater=3, attention_check_every=1, attention_failures_allowed=1,
                    attention_checks=[{"prompt": "Select Surprise.", "answer": "surprise"},
                                      {"prompt": "Select Fear.", "answer": "fear"}],
                    completion_code="LEGACY01", created_at=now - timedelta(days=2))

        def add_human(data: bytes) -> int:
            image = add("images", study_id=study, media_type="image/png", width=24, height=16,
                        sha256=hashlib.sha256(data).hexdigest(), data=data)
            return add("human_images", study_id=study, image_id=image, known_label="joy", source="legacy",
                       consent=CONSENT, created_at=now - timedelta(days=1))

        # The same picture twice (identical pixels, saved differently), as a study could hold before 0002.
        humans = [add_human(png(face)), add_human(png_with_a_comment(face)), add_human(png(other_face))]
        render = png(noisy_picture())
        stimuli = [add("stimuli", study_id=study, human_image_id=human, character="mira", method="exprgen",
                       render_image_id=add("images", study_id=study, media_type="image/png", width=24, height=16,
                                           sha256=hashlib.sha256(render).hexdigest(), data=render),
                       rig={}, assigned_count=assigned)
                   for human, assigned in zip(humans, (1, 0, 1))]
        rater = add("raters", study_id=study, token_hash=hashlib.sha256(token.encode()).hexdigest(),
                    platform="prolific", platform_rater_id="legacy",
                    platform_params={"PROLIFIC_PID": "legacy", "STUDY_ID": "s1", "SESSION_ID": "x1"},
                    stimulus_order=[stimuli[0], stimuli[2], stimuli[1]], status="active",
                    consented_at=now - timedelta(minutes=30), started_at=now - timedelta(minutes=30))
        done = add("assignments", rater_id=rater, stimulus_id=stimuli[0], position=0,
                   assigned_at=now - timedelta(minutes=29), completed_at=now - timedelta(minutes=26))
        open_ = add("assignments", rater_id=rater, stimulus_id=stimuli[2], position=1,
                    assigned_at=now - timedelta(minutes=24))
        for minutes, question, label, closeness in ((28, "character_label", "joy", None),
                                                    (27, "human_label", "joy", None),
                                                    (26, "closeness", None, 4)):
            add("responses", rater_id=rater, assignment_id=done, question=question, label=label,
                closeness=closeness, idempotency_key=f"key{minutes}", answered_at=now - timedelta(minutes=minutes))
        add("attention_check_outcomes", rater_id=rater, check_index=0, answer="joy", passed=False,
            idempotency_key="check0", answered_at=now - timedelta(minutes=25))
        latest = now - timedelta(minutes=10)
        add("responses", rater_id=rater, assignment_id=open_, question="character_label", label="fear",
            idempotency_key="key10", answered_at=latest)

    def row_counts() -> dict[str, int]:
        with engine.connect() as connection:
            return {name: connection.scalar(select(func.count()).select_from(table))
                    for name, table in tables.tables.items()}

    before = row_counts()
    migrate(engine)

    assert row_counts() == before  # every row is carried over
    with engine.connect() as connection:
        assert connection.exec_driver_sql("SELECT version_num FROM alembic_version").scalar_one() == newest_revision()
    with app_client(make_settings(database_url, tmp_path)) as client:
        with client.app.state.session_factory() as session:
            carried = session.get(Rater, rater)
            assert (carried.open_assignment_id, carried.open_answered, carried.stimuli_done) == (open_, 1, 1)
            assert (carried.checks_done, carried.checks_failed) == (1, 1)
            assert as_utc(carried.last_seen_at) == latest
            assert 1 < carried.order_seed < 1 << 61  # drawn, not the column's placeholder default
            assert session.get(Study, study).session_timeout_minutes == 60
            assert session.get(Study, study).status == "open"  # 0003: every study took raters before
            digests = [session.get(HumanImage, human).pixel_sha256 for human in humans]
        assert digests == [pixel_digest(face), None, pixel_digest(other_face)]  # the later copy keeps NULL

        legacy = join_as(token, "legacy")
        step = next_step(client, legacy)
        assert (step["task"]["kind"], step["task"]["assignment_id"]) == ("human_label", open_)
        assert answer(client, legacy, step["task"])["task"]["kind"] == "closeness"
        again = upload(client, study, human=lossless_webp(face))
        assert again.status_code == 409 and f"as human image {humans[0]}" in again.json()["detail"]
    engine.dispose()
