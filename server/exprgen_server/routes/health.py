"""`GET /api/health`: is the server up, and can it reach its database?"""

from fastapi import APIRouter, Request
from fastapi.responses import JSONResponse
from sqlalchemy.exc import SQLAlchemyError

from exprgen_server.db import ping

router = APIRouter()


@router.get("/health", responses={503: {"description": "the database cannot be reached", "content": {
    "application/json": {"example": {"status": "error", "database": "unreachable", "detail": "..."}}}}})
def health(request: Request):
    try:
        ping(request.app.state.engine)
    except (SQLAlchemyError, OSError) as error:
        return JSONResponse(
            status_code=503,
            content={
                "status": "error",
                "database": "unreachable",
                "detail": f"The database cannot be reached ({type(error).__name__}); check DATABASE_URL.",
            },
        )
    return {"status": "ok", "database": "ok"}
