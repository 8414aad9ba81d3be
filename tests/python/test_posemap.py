"""The pose map in Python (exprgen.transfer.posemap): a rig of the user's own from a few poses, as the viewer
makes it (tests/e2e checks the two against each other), and `exprgen transfer --pose-map`."""

import json
import subprocess

import pytest
from face_photos import needs_data

from exprgen.transfer.posemap import FORMAT, PoseMap
from exprgen_core.errors import UserError
from exprgen_core.manifest import read_manifest
from exprgen_core.paths import MANIFEST_PATH

MANIFEST = read_manifest(MANIFEST_PATH)
PRIMARY = next(entry for entry in MANIFEST["characters"] if entry["role"] == "primary")
ROBOT = ["Angry", "Surprised", "Sad"]
POSES = {"anger": {"Angry": 1}, "surprise": {"Surprised": 1}, "sadness": {"Sad": 0.8}}


def key_pose(name: str) -> dict:
    return next(pose["rig"] for pose in PRIMARY["keyPoses"] if pose["name"] == name)


def saved(**changes) -> dict:
    return {"format": FORMAT, "primary": PRIMARY["name"], "parameters": ROBOT, "poses": POSES, **changes}


def test_each_posed_expression_gets_its_pose_and_the_others_rest():
    pose_map = PoseMap.from_json(saved(), PRIMARY, ROBOT)
    for pose, parameter, value in [("anger-3", "Angry", 1), ("surprise-3", "Surprised", 1), ("sadness-3", "Sad", 0.8)]:
        rig = pose_map.rig_from_primary(key_pose(pose))
        assert rig[parameter] == pytest.approx(value, abs=1e-6), pose
        assert all(rig[other] < 1e-6 for other in ROBOT if other != parameter), (pose, rig)
    assert 0.2 < pose_map.rig_from_primary(key_pose("anger-1"))["Angry"] < 0.7
    for unposed in ("joy-3", "disgust-3", "neutral-1"):
        assert all(value < 0.15 for value in pose_map.rig_from_primary(key_pose(unposed)).values()), unposed
    assert pose_map.rig_from_primary({}) == {"Angry": 0.0, "Surprised": 0.0, "Sad": 0.0}


@pytest.mark.parametrize("changes, message", [
    ({"format": "other"}, 'not a saved pose map (its "format" is not "exprgen-pose-map/1")'),
    ({"primary": "bruno"}, "this map reads 'bruno''s rig, not mira's"),
    ({"parameters": ["Angry", "Happy"]}, "this map is for another rig (it has Happy; it lacks Surprised, Sad)"),
    ({"poses": {}}, "pose the character for at least one expression first"),
    ({"poses": {"happiness": {"Angry": 1}}}, '"happiness" is not an expression of mira\'s'),
    ({"poses": {"joy": {"Smile": 1}}}, 'the pose for joy names "Smile", which this character does not have'),
    ({"poses": {"joy": {"Angry": 2}}}, 'the pose for joy gives "Angry" 2, not a number in [0, 1]'),
])
def test_a_map_it_cannot_use_is_refused_with_the_reason(changes, message):
    with pytest.raises(UserError) as raised:
        PoseMap.from_json(saved(**changes), PRIMARY, ROBOT)
    assert message in str(raised.value)


@needs_data
def test_transfer_prints_the_rig_of_each_pose_map_beside_the_characters(tmp_path, exprgen_command):
    from face_photos import faces, photo

    photo([(faces(1)[0], 200, 80, 260, 0.0)]).save(tmp_path / "face.jpg")
    (tmp_path / "robot.json").write_text(json.dumps(saved()))
    result = subprocess.run([*exprgen_command, "transfer", "--json", "--pose-map", str(tmp_path / "robot.json"),
                             str(tmp_path / "face.jpg")], capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr
    rigs = json.loads(result.stdout)["rigs"]
    assert set(rigs) == {entry["name"] for entry in MANIFEST["characters"]} | {"robot"}
    expected = PoseMap.from_json(saved(), PRIMARY).rig_from_primary(rigs[PRIMARY["name"]])
    assert rigs["robot"] == pytest.approx(expected, abs=1e-3)

    (tmp_path / "mira.json").write_text(json.dumps(saved()))
    (tmp_path / "broken.json").write_text("{")
    for args, message in [(["--pose-map", str(tmp_path / "mira.json")], "its name 'mira' is taken"),
                          (["--pose-map", str(tmp_path / "broken.json")], "not a JSON file"),
                          (["--pose-map", str(tmp_path / "robot.json"), "--method", "geometric"],
                           "--pose-map reads the networks' primary rig; leave out --method geometric")]:
        refused = subprocess.run([*exprgen_command, "transfer", *args, str(tmp_path / "face.jpg")],
                                 capture_output=True, text=True, timeout=300)
        assert refused.returncode == 2 and message in refused.stderr, refused.stderr
