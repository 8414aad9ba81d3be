"""The Python twins of the page's avatar drivers (exprgen.transfer.avatar_rigs) give what the page gives:
tests/fixtures/avatar-drivers.json holds the JS drivers' outputs for fixed rigs of the primary (its
description says how it is made; tests/web/avatarDrivers.test.js checks the JS against the same values)."""

import json

import pytest

from exprgen.transfer.avatar_rigs import ArkitRig, VrmRig
from exprgen_core.errors import UserError
from exprgen_core.manifest import read_manifest
from exprgen_core.paths import MANIFEST_PATH, REPO_ROOT

FIXTURE = json.loads((REPO_ROOT / "tests" / "fixtures" / "avatar-drivers.json").read_text())
PRIMARY = next(entry for entry in read_manifest(MANIFEST_PATH)["characters"] if entry["name"] == FIXTURE["primary"])
# The page's coordinate descent stops after 200 sweeps where NNLS solves exactly; they differ by less than this.
TOLERANCE = 1e-6


def test_every_key_pose_and_mix_exercises_the_drivers():
    """The fixture is a test only if its rigs move the drivers: each class's expression reaches 1 somewhere."""
    vrm = FIXTURE["expected"]["vrm"]["mira.vrm"]
    for expression in ("happy", "angry", "sad", "surprised", "disgust", "fear", "blinkLeft", "aa", "ou"):
        assert max(rig[expression] for rig in vrm.values()) > 0.5, expression
    assert max(max(rig.values()) for rig in FIXTURE["expected"]["arkit"].values()) == 1  # one rig clips


@pytest.mark.parametrize("rig_name", list(FIXTURE["rigs"]))
def test_arkit_twin_gives_the_pages_shape_weights(rig_name):
    rig = ArkitRig.bind(FIXTURE["arkitParameters"]).rig_from_primary(FIXTURE["rigs"][rig_name])
    assert rig == pytest.approx(FIXTURE["expected"]["arkit"][rig_name], abs=TOLERANCE)


@pytest.mark.parametrize("binding", list(FIXTURE["vrmExpressions"]))
def test_vrm_twin_gives_the_pages_expression_weights(binding):
    vrm = VrmRig.bind(FIXTURE["vrmExpressions"][binding], PRIMARY)
    for rig_name, rig in FIXTURE["rigs"].items():
        assert vrm.rig_from_primary(rig) == pytest.approx(FIXTURE["expected"]["vrm"][binding][rig_name],
                                                          abs=TOLERANCE), (binding, rig_name)


def test_vrm_twin_drives_the_blink_and_mouth_by_the_primarys_own_moves():
    assert VrmRig.bind(FIXTURE["vrmExpressions"]["mira.vrm"], PRIMARY).own_moves == ("blinkLeft", "blinkRight", "aa",
                                                                                       "ou")
    assert VrmRig.bind(FIXTURE["vrmExpressions"]["presets only, one blink"], PRIMARY).own_moves == ("blink", "aa",
                                                                                                     "ou")


def test_a_file_the_drivers_cannot_drive_is_refused_with_the_reason():
    with pytest.raises(UserError, match="none of the avatar's parameters is an ARKit shape"):
        ArkitRig.bind(["Angry", "Surprised", "eyeLookUpLeft"])  # a gaze shape: the primary drives none
    with pytest.raises(UserError, match="the avatar has none of the expressions vrm.json drives"):
        VrmRig.bind(["lookUp", "neutral"], PRIMARY)
    with pytest.raises(UserError, match="vrm.json reads mira's rig, not bolt's"):
        VrmRig.bind(["happy"], {**PRIMARY, "name": "bolt"})
