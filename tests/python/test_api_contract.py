"""The API against its own OpenAPI document, by schemathesis (property-based: up to 20 generated requests an
operation, the same ones every run), every check on: no 5xx; every status, content type, header and body a
reply has is one the document gives its operation; methods the document does not give a path get 405 with an
Allow header; a request the document allows is not refused as malformed, and one it does not allow is refused.

The document says what the server takes for that: a session start's platform and an answer's fields for its
kind as a `oneOf`, an upload's consent and render_info as JSON parts (the operation's `encoding`), and every
value as the JSON type it gives. Expected too are the refusals no schema can rule out: for any request, the
413 of a body over its route's cap (a cap on bytes); for an upload the document allows, a 422 that names what
its schema cannot say (a file that does not decode as an image, a character or rig parameter the manifest, as
it is then, does not have, a render_info without one entry per render)."""

import shutil
import tempfile
from pathlib import Path

import pytest
import schemathesis
from hypothesis import HealthCheck, settings
from schemathesis.config import ChecksConfig

from exprgen_server.main import create_app

from study_client import ADMIN, make_settings

DEFAULTS = ChecksConfig()
REFUSAL_OF_SIZE = "413"  # of a body over its route's cap, whether the document allows the body or not
UPLOAD = "POST /api/studies/{study_id}/stimuli"  # its 422 for what its schema cannot say (see above)
CONFIG = schemathesis.Config.from_dict({
    "checks": {
        "positive_data_acceptance": {
            "expected-statuses": [*DEFAULTS.positive_data_acceptance.expected_statuses, REFUSAL_OF_SIZE]},
        "negative_data_rejection": {
            "expected-statuses": [*DEFAULTS.negative_data_rejection.expected_statuses, REFUSAL_OF_SIZE]},
    },
    "operations": [{"include-name": UPLOAD, "checks": {"positive_data_acceptance": {"expected-statuses": [
        *DEFAULTS.positive_data_acceptance.expected_statuses, REFUSAL_OF_SIZE, "422"]}}}],
})

# Built when the module is collected (schemathesis makes one test per operation of the document then).
FOLDER = Path(tempfile.mkdtemp(prefix="exprgen-api-contract-"))
schema = schemathesis.openapi.from_asgi(
    "/api/openapi.json", create_app(make_settings(f"sqlite:///{FOLDER / 'studies.sqlite3'}", FOLDER)),
    config=CONFIG)


@pytest.fixture(scope="module", autouse=True)
def _remove_the_database():
    yield
    shutil.rmtree(FOLDER, ignore_errors=True)


@schema.parametrize()
@settings(max_examples=20, deadline=None, derandomize=True, suppress_health_check=list(HealthCheck))
def test_every_reply_is_one_the_document_gives(case):
    case.call_and_validate(headers=ADMIN)
