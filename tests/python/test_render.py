"""The headless renderer (`exprgen.render`): deterministic images with the viewer's stage, clear errors."""

import io
import json
import re
import subprocess

import numpy as np
import pytest
from PIL import Image

from exprgen_core import paths
from exprgen_core.cli import main
from exprgen_core.errors import UserError
from exprgen.render.renderer import CharacterRenderer

MANIFEST = json.loads(paths.MANIFEST_PATH.read_text())
MIRA = next(entry for entry in MANIFEST["characters"] if entry["name"] == "mira")
SIZE = 64


@pytest.fixture(scope="session")
def web_dist():
    """The built web app; built here when missing, so the renderer tests never skip."""
    if not (paths.WEB_DIST_DIR / "render.html").is_file():
        vite = paths.REPO_ROOT / "node_modules" / ".bin" / "vite"
        if not vite.exists():
            pytest.fail("web/dist is missing and node_modules is not installed: run `npm test` (or `npm run build`)")
        build = subprocess.run(
            [str(vite), "build", "--config", str(paths.REPO_ROOT / "web" / "vite.config.js")],
            cwd=paths.REPO_ROOT,
            capture_output=True,
            text=True,
        )
        if build.returncode != 0:
            pytest.fail(f"web/dist is missing and `vite build` failed:\n{build.stdout}\n{build.stderr}")
    return paths.WEB_DIST_DIR


@pytest.fixture(scope="module")
def renderer(web_dist):
    with CharacterRenderer(web_dist=web_dist) as opened:
        yield opened


def pixels(png: bytes) -> np.ndarray:
    return np.asarray(Image.open(io.BytesIO(png)))


def test_renders_rgb_pngs_of_the_asked_size_that_are_not_blank(renderer):
    [png] = renderer.render("mira", [{}], size=SIZE)
    image = Image.open(io.BytesIO(png))
    assert (image.format, image.mode, image.size) == ("PNG", "RGB", (SIZE, SIZE))
    assert pixels(png).std() > 10


def test_same_rig_renders_the_same_image_twice(renderer, web_dist):
    rig = MIRA["keyPoses"][5]["rig"]
    first = renderer.render("mira", [rig], size=SIZE)[0]
    # Again in the same page, at another position in a batch, after other characters were on stage...
    renderer.render("finn", [{}], size=SIZE)
    again = renderer.render("mira", [{}, {}, rig], size=SIZE)[2]
    assert again == first
    # ...and in a fresh browser.
    with CharacterRenderer(web_dist=web_dist) as fresh:
        assert fresh.render("mira", [rig], size=SIZE)[0] == first


def test_different_rigs_render_different_images(renderer):
    rest, jaw_open = renderer.render("mira", [{}, {"jawOpen": 1.0}], size=SIZE)
    changed = np.abs(pixels(rest).astype(int) - pixels(jaw_open).astype(int)).sum(axis=2) > 12
    assert changed.sum() > 20


def test_without_antialiasing_only_the_edges_change(renderer, web_dist):
    rig = {"jawOpen": 0.5}
    smooth = pixels(renderer.render("mira", [rig], size=SIZE)[0]).astype(int)
    with CharacterRenderer(web_dist=web_dist, antialias=False) as jagged_renderer:
        jagged, again = (pixels(png).astype(int) for png in jagged_renderer.render("mira", [rig, rig], size=SIZE))
    assert np.array_equal(jagged, again)
    changed = np.abs(smooth - jagged).sum(axis=2) > 12
    # Edge pixels differ; the bulk of the image (backdrop, flat skin) does not.
    assert 0 < changed.mean() < 0.25


def test_missing_parameters_are_zero(renderer):
    rest = renderer.render("mira", [{}], size=SIZE)[0]
    explicit = renderer.render("mira", [{name["name"]: 0 for name in MIRA["parameters"]}], size=SIZE)[0]
    assert explicit == rest


def test_render_frames_gives_top_row_first_rgb_arrays(renderer):
    frames = renderer.render_frames("mira", [{}, {"jawOpen": 1.0}], size=SIZE)
    assert frames.shape == (2, SIZE, SIZE, 3) and frames.dtype == np.uint8
    # The backdrop is lighter at the top of the image than at the bottom.
    assert frames[0, 0].mean() > frames[0, -1].mean()
    assert np.array_equal(frames[0], pixels(renderer.render("mira", [{}], size=SIZE)[0]))


def test_api_errors_name_the_problem(renderer):
    with pytest.raises(UserError, match=r"unknown character \"nobody\"; known characters: mira, bruno, finn, bolt"):
        renderer.render("nobody", [{}], size=SIZE)
    with pytest.raises(UserError, match=r'^CharacterModel: unknown parameter "grin"; known parameters: .* \(rig 1\)$'):
        renderer.render("mira", [{}, {"grin": 1}], size=SIZE)
    with pytest.raises(UserError, match=r'^CharacterModel: parameter "jawOpen" is 2, outside \[0, 1\] \(rig 0\)$'):
        renderer.render("mira", [{"jawOpen": 2}], size=SIZE)
    with pytest.raises(UserError, match="size must be a positive whole number"):
        renderer.render("mira", [{}], size=0)
    # The renderer still works after errors.
    assert len(renderer.render("mira", [{}], size=SIZE)) == 1


def test_missing_web_build_says_how_to_build_it(tmp_path):
    with pytest.raises(UserError, match=r"the web app is not built .*run `npm run build` \(or `npm start`\)"):
        CharacterRenderer(web_dist=tmp_path).open()


def test_using_a_closed_renderer_is_an_error(web_dist):
    with pytest.raises(RuntimeError, match="call open"):
        CharacterRenderer(web_dist=web_dist).render("mira", [{}])


# ---- the command line


def run_cli(capsys, *argv):
    status = main(["render", *map(str, argv)])
    captured = capsys.readouterr()
    return status, captured.out, captured.err


def test_cli_renders_one_rig(tmp_path, capsys, renderer, web_dist):
    rig_file = tmp_path / "rig.json"
    rig_file.write_text(json.dumps({"jawOpen": 0.6, "browInnerUp_L": 1}))
    out = tmp_path / "out" / "mira.png"
    status, _, err = run_cli(capsys, "--character", "mira", "--rig", rig_file, "--out", out, "--size", SIZE)
    assert (status, err) == (0, "")
    assert out.read_bytes() == renderer.render("mira", [{"jawOpen": 0.6, "browInnerUp_L": 1}], size=SIZE)[0]
    assert [path.name for path in out.parent.iterdir()] == ["mira.png"]


def test_cli_renders_a_batch_into_numbered_files(tmp_path, capsys, renderer):
    rigs = [{"jawOpen": value} for value in (0.0, 0.3, 0.6)] + [{"lipPucker": 1}]
    rigs_file = tmp_path / "rigs.jsonl"
    rigs_file.write_text("".join(json.dumps(rig) + "\n" for rig in rigs))
    out_dir = tmp_path / "batch"
    status, out, err = run_cli(capsys, "--character", "mira", "--rigs", rigs_file, "--out-dir", out_dir, "--size", SIZE)
    assert status == 0, err
    assert sorted(path.name for path in out_dir.iterdir()) == ["000000.png", "000001.png", "000002.png", "000003.png"]
    expected = renderer.render("mira", rigs, size=SIZE)
    assert [(out_dir / f"{index:06d}.png").read_bytes() for index in range(4)] == expected
    assert "4 images" in out


def test_cli_renders_every_key_pose_and_a_contact_sheet(tmp_path, capsys):
    size = 32
    status, _, err = run_cli(capsys, "--key-poses", "--out-dir", tmp_path, "--size", size)
    assert status == 0, err
    for entry in MANIFEST["characters"]:
        written = sorted(path.stem for path in (tmp_path / entry["name"]).iterdir())
        assert written == sorted(pose["name"] for pose in entry["keyPoses"])
    sheet = Image.open(tmp_path / "key-poses.png")
    assert sheet.width == len(MANIFEST["classes"]) * size
    rows = sum(max(sum(p["class"] == c for p in e["keyPoses"]) for c in MANIFEST["classes"]) for e in MANIFEST["characters"])
    assert sheet.height > rows * size


@pytest.mark.parametrize(
    ("rig_text", "message"),
    [
        ('{"jawOpen": 1.5}', r"rig\.json: parameter 'jawOpen' is 1\.5, outside \[0, 1\]"),
        ('{"jawOpen": -1}', r"rig\.json: parameter 'jawOpen' is -1, outside \[0, 1\]"),
        ('{"grin": 0.5}', r"rig\.json: unknown parameter 'grin'; known parameters: browInnerUp_L, "),
        ('{"jawOpen": "wide"}', r"rig\.json: parameter 'jawOpen' must be a number in \[0, 1\], got \"wide\""),
        ('{"jawOpen": true}', r"rig\.json: parameter 'jawOpen' must be a number in \[0, 1\], got true"),
        ('{"jawOpen": NaN}', r"rig\.json: parameter 'jawOpen' must be a number in \[0, 1\], got NaN"),
        ("[0.5]", r"rig\.json: a rig must be a JSON object of parameter name to value, got an array"),
        ('{"jawOpen": 0.5', r"rig\.json: not valid JSON"),
    ],
)
def test_cli_refuses_a_bad_rig_file(tmp_path, capsys, rig_text, message):
    rig_file = tmp_path / "rig.json"
    rig_file.write_text(rig_text)
    status, _, err = run_cli(capsys, "--character", "mira", "--rig", rig_file, "--out", tmp_path / "out.png")
    assert status == 2
    assert re.search(message, err), err
    assert not (tmp_path / "out.png").exists()


def test_cli_reports_the_line_of_a_bad_rig_line(tmp_path, capsys):
    rigs_file = tmp_path / "rigs.jsonl"
    rigs_file.write_text('{"jawOpen": 0.1}\n{"jawOpen": 0.2}\n{"jawOpen": 7}\n')
    status, _, err = run_cli(capsys, "--character", "mira", "--rigs", rigs_file, "--out-dir", tmp_path / "out")
    assert status == 2
    assert "rigs.jsonl, line 3: parameter 'jawOpen' is 7, outside [0, 1]" in err
    assert not (tmp_path / "out").exists()

    rigs_file.write_text('{"jawOpen": 0.1}\n\n{"jawOpen": 0.2}\n')
    status, _, err = run_cli(capsys, "--character", "mira", "--rigs", rigs_file, "--out-dir", tmp_path / "out")
    assert (status, "rigs.jsonl, line 2: empty line" in err) == (2, True)

    rigs_file.write_text('{"jawOpen": 0.1}\n{"jawOpen": \n')
    status, _, err = run_cli(capsys, "--character", "mira", "--rigs", rigs_file, "--out-dir", tmp_path / "out")
    assert (status, "rigs.jsonl, line 2: not valid JSON" in err) == (2, True)


def test_cli_errors_for_missing_files_unknown_characters_and_wrong_options(tmp_path, capsys):
    rig_file = tmp_path / "rig.json"
    rig_file.write_text("{}")
    cases = [
        (["--character", "mira", "--rig", tmp_path / "nope.json", "--out", tmp_path / "o.png"], "nope.json: no such file"),
        (["--character", "nobody", "--rig", rig_file, "--out", tmp_path / "o.png"], "unknown character 'nobody'; known characters: mira, bruno, finn, bolt"),
        (["--rig", rig_file, "--out", tmp_path / "o.png"], "--character NAME is required"),
        (["--character", "mira", "--rig", rig_file], "--rig needs --out OUT.png"),
        (["--character", "mira", "--rig", rig_file, "--out", tmp_path / "o.jpg"], "--out must name a .png file"),
        (["--character", "mira", "--rigs", rig_file], "--rigs needs --out-dir DIR"),
        (["--key-poses"], "--key-poses needs --out-dir DIR"),
        (["--character", "mira", "--rig", rig_file, "--out", tmp_path / "o.png", "--size", 0], "--size must be between 1 and 4096"),
    ]
    for argv, message in cases:
        status, _, err = run_cli(capsys, *argv)
        assert status == 2 and message in err, (argv, err)
