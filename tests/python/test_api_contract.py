"""The API against its own OpenAPI document, by schemathesis (property-based: up to 20 generated requests an
operation, the same ones every run): no 5xx; every status, content type, header and body a reply has is one
the document gives its operation; methods the document does not give a path get 405 with an Allow header.

Left out: positive_data_acceptance and negative_data_rejection. Three bodies have rules across their fields
that the document does not state (an answer's fields follow its `kind`; a session start names exactly one
platform; an upload's render_info has one entry per render), so requests the document allows are refused
with a 422 that names the rule; and a body over its route's cap is a 413 before it is read, which
negative_data_rejection does not count as a refusal."""

import shutil
import tempfile
from pathlib import Path

import pytest
import schemathesis
from hypothesis import HealthCheck, settings
from schemathesis.specs.openapi.checks import negative_data_rejection, positive_data_acceptance

from exprgen_server.main import create_app

from study_client import ADMIN, make_settings

# Built when the module is collected (schemathesis makes one test per operation of the document then).
FOLDER = Path(tempfile.mkdtemp(prefix="exprgen-api-contract-"))
schema = schemathesis.openapi.from_asgi(
    "/api/openapi.json", create_app(make_settings(f"sqlite:///{FOLDER / 'studies.sqlite3'}", FOLDER)))


@pytest.fixture(scope="module", autouse=True)
def _remove_the_database():
    yield
    shutil.rmtree(FOLDER, ignore_errors=True)


@schema.parametrize()
@settings(max_examples=20, deadline=None, derandomize=True, suppress_health_check=list(HealthCheck))
def test_every_reply_is_one_the_document_gives(case):
    case.call_and_validate(headers=ADMIN, excluded_checks=[positive_data_acceptance, negative_data_rejection])
