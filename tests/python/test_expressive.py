"""The primary rig from the class experts (`exprgen.networks.expressive`): blends that change smoothly with the
HCNN's logits, a clear expression its own class's expert, and rigs as strong as the expression."""

import pytest
import torch

from exprgen_core.manifest import expression_classes
from exprgen_core.manifest import read_manifest
from exprgen.networks.expressive import ExpressiveConfig, ExpressiveRig, Intensity, middle_strengths
from exprgen.networks.follow import FollowConfig, GeometricFollow

CLASSES = expression_classes()
NEUTRAL = CLASSES.index("neutral")
JOY, SURPRISE = CLASSES.index("joy"), CLASSES.index("surprise")
PARAMETERS = 4


def unmoving_follow() -> GeometricFollow:
    """A following so stiff that it keeps the rig it is given."""
    follow = GeometricFollow(FollowConfig(stiffness=1e6), PARAMETERS, 9, len(CLASSES))
    follow.solve.copy_(torch.eye(PARAMETERS) / 1e6)
    return follow


def primary(config: ExpressiveConfig = ExpressiveConfig()) -> ExpressiveRig:
    middle = torch.full((len(CLASSES),), 1.0)
    middle[NEUTRAL] = 0.1
    return ExpressiveRig(config, unmoving_follow(), middle, NEUTRAL)


def logits_for(**values: float) -> torch.Tensor:
    logits = torch.zeros(1, len(CLASSES))
    for name, value in values.items():
        logits[0, CLASSES.index(name)] = value
    return logits


WIDE = ExpressiveConfig(blend_temperature=3.0, blend_floor=0.2)
"""A wide blend, for the blending's behaviour (the defaults blend near-ties only)."""


def test_a_clear_expression_weighs_its_own_class_only():
    assert primary().weights(logits_for(joy=1.0, surprise=0.5))[0, JOY] == 1.0
    weights = primary(WIDE).weights(logits_for(joy=6.0))
    assert weights[0, JOY] == 1.0 and float(weights.sum()) == pytest.approx(1.0)


def test_a_face_between_two_classes_weighs_both_equally_and_no_other():
    weights = primary(WIDE).weights(logits_for(fear=8.0, surprise=8.0))
    assert float(weights[0, SURPRISE]) == pytest.approx(0.5) and float(weights[0, CLASSES.index("fear")]) == \
        pytest.approx(0.5)


def test_weights_change_smoothly_as_the_logits_cross_from_one_class_to_another():
    # Joy's logit falls and surprise's rises through 200 small steps: the weights never jump.
    rig = primary(WIDE)
    steps = torch.linspace(0, 1, 201)
    logits = torch.zeros(201, len(CLASSES))
    logits[:, JOY] = 6 * (1 - steps)
    logits[:, SURPRISE] = 6 * steps
    weights = rig.weights(logits)
    assert float(weights.diff(dim=0).abs().max()) < 0.02
    assert weights[0, JOY] == 1.0 and weights[-1, SURPRISE] == 1.0
    # The defaults too, only faster: the weight moves from one class to the other where the logits tie.
    narrow = primary().weights(logits).diff(dim=0).abs().max()
    assert 0.02 < float(narrow) < 0.5
    # In ten steps, the HCNN's own sharpness (temperature 1) moves a weight half as far again in one step.
    coarse = logits[::20]
    tempered = float(rig.weights(coarse).diff(dim=0).abs().max())
    sharp = float(primary(ExpressiveConfig(blend_temperature=1.0)).weights(coarse).diff(dim=0).abs().max())
    assert tempered < 0.3 and sharp > 1.4 * tempered


def test_a_faint_expressive_rig_is_made_as_strong_as_the_gain_asks():
    rig = primary(ExpressiveConfig(gain=1.2))
    experts = torch.zeros(1, len(CLASSES), PARAMETERS)
    experts[0, JOY] = torch.tensor([0.2, 0.2, 0.05, 0.05])  # strength 0.5 against a middle key pose of 1
    out = rig(experts, logits_for(joy=8.0), torch.zeros(1, 9))
    assert float(out.sum()) == pytest.approx(1.2, abs=1e-5)
    # The same shape, scaled: the expression's proportions stay.
    assert torch.allclose(out[0] / out[0].sum(), experts[0, JOY] / 0.5, atol=1e-5)


def test_a_neutral_face_and_a_rig_already_strong_enough_stay_as_they_are():
    rig = primary()
    experts = torch.zeros(2, len(CLASSES), PARAMETERS)
    experts[0, NEUTRAL] = torch.tensor([0.05, 0.0, 0.02, 0.0])
    experts[1, JOY] = torch.tensor([0.6, 0.6, 0.3, 0.3])  # 1.8, above gain x 1
    logits = torch.cat([logits_for(neutral=8.0), logits_for(joy=8.0)])
    out = rig(experts, logits, torch.zeros(2, 9))
    assert torch.allclose(out[0], experts[0, NEUTRAL]) and torch.allclose(out[1], experts[1, JOY])


def test_intensified_rigs_stay_in_range_and_a_rig_at_rest_stays_at_rest():
    rig = primary(ExpressiveConfig(gain=5.0, max_scale=10.0))
    experts = torch.zeros(2, len(CLASSES), PARAMETERS)
    experts[0, JOY] = torch.tensor([0.9, 0.2, 0.0, 0.0])
    out = rig(experts, torch.cat([logits_for(joy=8.0), logits_for(joy=8.0)]), torch.zeros(2, 9))
    assert float(out.max()) <= 1.0 and float(out.min()) >= 0.0 and out[0, 0] == 1.0
    assert torch.equal(out[1], torch.zeros(PARAMETERS))


def test_the_strength_grows_with_the_hcnns_confidence_between_neutral_and_an_expression():
    rig = primary(WIDE)
    experts = torch.zeros(5, len(CLASSES), PARAMETERS)
    experts[:, JOY] = torch.tensor([0.1, 0.1, 0.0, 0.0])
    logits = torch.zeros(5, len(CLASSES))
    logits[:, NEUTRAL] = torch.tensor([6.0, 4.0, 3.0, 2.0, 0.0])
    logits[:, JOY] = 3.0
    strength = rig(experts, logits, torch.zeros(5, 9)).sum(1)
    assert bool((strength.diff() > 0).all()), strength


def test_bad_settings_are_refused():
    with pytest.raises(ValueError, match="ExpressiveRig: blend_floor must be in"):
        primary(ExpressiveConfig(blend_floor=1.0))


def test_middle_strengths_are_the_middle_key_poses_of_the_primary():
    entry = next(e for e in read_manifest()["characters"] if e["role"] == "primary")
    parameters = [p["name"] for p in entry["parameters"]]
    strengths = middle_strengths(entry["keyPoses"], parameters, CLASSES)
    joy_2 = next(pose for pose in entry["keyPoses"] if pose["name"] == "joy-2")
    assert float(strengths[JOY]) == pytest.approx(sum(joy_2["rig"].values()))
    with pytest.raises(ValueError, match="no key pose of class 'joy'"):
        middle_strengths([p for p in entry["keyPoses"] if p["class"] != "joy"], parameters, CLASSES)


def test_an_intensitys_target_scales_with_the_expressiveness_it_is_given():
    middle = torch.full((len(CLASSES),), 1.0)
    intensity = Intensity(ExpressiveConfig(gain=1.0), middle, NEUTRAL)
    rigs = torch.tensor([[0.2, 0.2, 0.0, 0.0]]).repeat(2, 1)
    weights = torch.nn.functional.one_hot(torch.tensor([JOY, JOY]), len(CLASSES)).float()
    out = intensity(rigs, weights, torch.tensor([1.0, 0.5]))
    assert [round(float(v), 5) for v in out.sum(1)] == [1.0, 0.5]
