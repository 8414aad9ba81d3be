"""Validation errors (422) that say what is wrong without echoing what was sent: FastAPI's default reply
repeats each invalid input whole, so a large body came back as large, and a rater's input would show up in any
log of replies."""

from fastapi import Request
from fastapi.encoders import jsonable_encoder
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse

KEPT = ("type", "loc", "msg", "ctx")


async def validation_error_reply(_request: Request, error: RequestValidationError) -> JSONResponse:
    """422 with each error's type, location, message and context (a limit it broke), not its input."""
    errors = [{key: value for key, value in item.items() if key in KEPT} for item in error.errors()]
    return JSONResponse({"detail": jsonable_encoder(errors)}, status_code=422)
