"""Fixtures shared by the Python tests."""

import shutil
import socket
import sys
from pathlib import Path

import pytest


def pytest_configure(config):
    # Starlette's TestClient still works with httpx; its nudge toward httpx2 is not ours to act on.
    config.addinivalue_line("filterwarnings", "ignore:Using `httpx` with `starlette.testclient`")


@pytest.fixture
def free_port() -> int:
    """A TCP port on 127.0.0.1 that nothing listens on right now."""
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


@pytest.fixture(scope="session")
def exprgen_command() -> list[str]:
    """How to run the `exprgen` command line of this environment (the console script when installed)."""
    script = Path(sys.executable).parent / "exprgen"
    if script.exists():
        return [str(script)]
    found = shutil.which("exprgen")
    return [found] if found else [sys.executable, "-m", "exprgen.cli"]
