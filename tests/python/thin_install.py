"""Run Python as the thin install of `npm start` would: the packages that only requirements.lock adds (torch,
playwright, pytest, ...) cannot be imported, though this environment has them. The training package `exprgen`
is in the thin install too (the project installs as one), but the server must not need it: `without_training`
blocks it as well."""

import re
import subprocess
import sys
from importlib.metadata import packages_distributions
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
SERVE_LOCK = ROOT / "requirements-serve.lock"
FULL_LOCK = ROOT / "requirements.lock"


def distribution_key(name: str) -> str:
    """A distribution's name as pip compares them (PEP 503)."""
    return re.sub(r"[-_.]+", "-", name).lower()


def pins(lock: Path) -> dict[str, str]:
    """{distribution key: version} of a lock file's `name==version` lines (comments and -r lines skipped)."""
    found = {}
    for line in lock.read_text().splitlines():
        line = line.split("#")[0].strip()
        if line and not line.startswith("-"):
            name, version = line.split("==")
            found[distribution_key(name)] = version
    return found


def full_install_modules() -> set[str]:
    """Top-level modules of the distributions that requirements.lock has and requirements-serve.lock has not."""
    only_full = set(pins(FULL_LOCK)) - set(pins(SERVE_LOCK))
    modules = {module for module, dists in packages_distributions().items()
               if any(distribution_key(d) in only_full for d in dists)}
    return modules


BOOTSTRAP = """
import importlib.abc, sys
class ThinInstall(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path=None, target=None):
        if name.partition(".")[0] in BLOCKED:
            raise ModuleNotFoundError(f"No module named {name!r} (not in the thin install)", name=name)
        return None
sys.meta_path.insert(0, ThinInstall())
"""


def thin_python(program: str, without_training: bool = False) -> list[str]:
    """The command line that runs `program` in this interpreter as the thin install would."""
    blocked = full_install_modules() | ({"exprgen"} if without_training else set())
    return [sys.executable, "-c", f"BLOCKED = {sorted(blocked)!r}\n{BOOTSTRAP}\n{program}"]


def run_thin(program: str, without_training: bool = False, **kwargs) -> subprocess.CompletedProcess:
    """`program` run to its end as the thin install would; its output captured as text."""
    return subprocess.run(thin_python(program, without_training), capture_output=True, text=True, timeout=120,
                          **kwargs)
