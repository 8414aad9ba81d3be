"""The packages depend one way (training -> server -> core), and the thin install of `npm start` serves."""

import subprocess
import sys
import tomllib
from importlib.metadata import distribution

from packaging.requirements import Requirement

from thin_install import FULL_LOCK, ROOT, SERVE_LOCK, distribution_key, full_install_modules, pins, run_thin


def test_the_core_imports_neither_the_server_nor_the_training_code():
    program = """
import sys
import exprgen_core.cli, exprgen_core.errors, exprgen_core.manifest, exprgen_core.paths, exprgen_core.vocabulary
print(" ".join(sorted(m for m in sys.modules if m.partition(".")[0] in ("exprgen", "exprgen_server"))))
"""
    result = subprocess.run([sys.executable, "-c", program], capture_output=True, text=True, check=True)
    assert result.stdout.strip() == ""


def test_the_server_imports_no_training_code_and_nothing_the_thin_install_lacks():
    program = """
import pkgutil, importlib, exprgen_server
for module in pkgutil.walk_packages(exprgen_server.__path__, "exprgen_server."):
    if ".migrations" not in module.name:  # Alembic loads those itself, as the server does at start
        importlib.import_module(module.name)
print("imported")
"""
    result = run_thin(program, without_training=True)
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == "imported"


def test_the_thin_install_blocks_what_only_the_full_one_has():
    # The check above would pass vacuously if nothing were blocked.
    assert {"torch", "playwright", "pytest", "onnx", "pygltflib"} <= full_install_modules()
    result = run_thin("import torch")
    assert result.returncode == 1
    assert "No module named 'torch'" in result.stderr


def test_every_command_is_listed_and_the_training_ones_name_the_install_they_need(tmp_path):
    listed = run_thin("from exprgen_core.cli import main; main(['--help'])")
    assert listed.returncode == 0, listed.stderr
    for command in ("serve", "db", "characters", "face", "render", "study", "train", "evaluate", "transfer"):
        assert f"    {command}" in listed.stdout, command

    result = run_thin(f"import sys; from exprgen_core.cli import main; "
                      f"sys.exit(main(['train', 'hcnn', '--quick', '--out', {str(tmp_path / 'run')!r}]))")
    assert result.returncode == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1, result.stderr
    assert lines[0].startswith("exprgen train: needs the Python package 'torch'")
    assert "`npm test`" in lines[0] and "requirements.lock" in lines[0]
    assert not (tmp_path / "run").exists()


def test_the_locks_pin_what_pyproject_asks_and_nothing_twice():
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    serve, full = pins(SERVE_LOCK), pins(FULL_LOCK)
    assert "-r requirements-serve.lock" in FULL_LOCK.read_text().splitlines()
    assert not set(serve) & set(full), "a package pinned in both locks"
    for requirement in map(Requirement, project["dependencies"]):
        assert serve.get(distribution_key(requirement.name)) == str(requirement.specifier).removeprefix("=="), \
            requirement
    for extra, requirements in project["optional-dependencies"].items():
        for requirement in map(Requirement, requirements):
            pinned = {**serve, **full}.get(distribution_key(requirement.name))
            assert pinned == str(requirement.specifier).removeprefix("=="), (extra, requirement)


def test_the_thin_lock_holds_everything_its_packages_need():
    serve = pins(SERVE_LOCK)
    for name in serve:
        for text in distribution(name).requires or []:
            requirement = Requirement(text)
            if requirement.marker is None or requirement.marker.evaluate({"extra": ""}):
                assert distribution_key(requirement.name) in serve, f"{name} needs {requirement}"
    # The extras pyproject asks for (psycopg[binary]) as well.
    assert "psycopg-binary" in serve


def test_the_study_admin_commands_run_on_the_thin_install(tmp_path, free_port):
    # A researcher who ran only `npm start` manages studies; only add-stimuli (it renders) needs the full install.
    template = run_thin("import sys; from exprgen_core.cli import main; sys.exit(main(['study', 'template']))")
    assert template.returncode == 0, template.stderr
    assert "completion_code = " in template.stdout and "[[attention_checks]]" in template.stdout
    (tmp_path / "token").write_text("x" * 24)
    listing = run_thin(f"import sys; from exprgen_core.cli import main; sys.exit(main(['study', 'list', '--server', "
                       f"'http://127.0.0.1:{free_port}', '--token-file', {str(tmp_path / 'token')!r}]))")
    assert listing.returncode == 2
    assert f"cannot reach the study server at http://127.0.0.1:{free_port}" in listing.stderr, listing.stderr
