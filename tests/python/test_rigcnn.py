"""The 3D-CNN's pieces on their own: class experts, matching within a class, the geometric following and the
exported graph that joins them with the HCNN. The trained pipeline is in test_transfer.py."""

import numpy as np
import pytest
import torch

from exprgen.data.characters import KeyPoseLibrary
from exprgen_core.manifest import expression_classes
from exprgen.geometry.character import CharacterGeometry
from exprgen.geometry.space import GeometrySpace
from exprgen_core.manifest import read_manifest
from exprgen.networks.cmlp import Cmlp, CmlpConfig
from exprgen.networks.expressive import ExpressiveConfig, ExpressiveRig, Intensity
from exprgen.networks.fcnn import FcnnConfig, FusedSimilarity
from exprgen.networks.follow import FollowConfig, GeometricFollow, linear_features
from exprgen.networks.hcnn import Hcnn, HcnnConfig
from exprgen.networks.rigcnn import RigCnn
from exprgen_core.paths import MANIFEST_PATH, MODELS_DIR
from exprgen.transfer.export import FacePass, TransferGraph
from exprgen.stages.fcnn import best_matches

SMALL = HcnnConfig(widths=(4, 8, 8, 8), hidden=8)


@pytest.fixture(scope="module")
def mira():
    entry = next(e for e in read_manifest(MANIFEST_PATH)["characters"] if e["role"] == "primary")
    geometry = CharacterGeometry.load(entry, MODELS_DIR)
    key_poses = KeyPoseLibrary.from_entry(entry, expression_classes()).rigs
    return geometry, GeometrySpace.character(geometry, key_poses), key_poses


def expressions(key_poses: np.ndarray, count: int, seed: int) -> np.ndarray:
    """Rigs like the character database's: a key pose at some intensity, blended with a little of another."""
    rng = np.random.default_rng(seed)
    first, second = rng.integers(0, len(key_poses), (2, count))
    blend = rng.uniform(0, 0.3, (count, 1))
    rigs = rng.uniform(0.4, 1.3, (count, 1)) * ((1 - blend) * key_poses[first] + blend * key_poses[second])
    return np.clip(rigs + rng.normal(0, 0.03, rigs.shape), 0, 1)


def test_select_gives_each_face_the_expert_of_its_class():
    experts = torch.arange(2 * 3 * 4, dtype=torch.float32).view(2, 3, 4)  # (faces, classes, parameters)
    chosen = RigCnn.select(experts, torch.tensor([2, 0]))
    assert torch.equal(chosen, torch.stack([experts[0, 2], experts[1, 0]]))


def test_experts_start_at_their_class_rig():
    model = RigCnn.from_hcnn(Hcnn(SMALL), "mira", ("a", "b"), seed=0)
    class_rigs = torch.linspace(0.1, 0.9, 7 * 2).view(7, 2)
    model.start_experts_at(class_rigs)
    with torch.no_grad():
        model.head[-1].weight.zero_()  # no feature reaches the output: only the biases speak
        experts = model.eval()(torch.rand(3, 1, 48, 48))
    assert experts.shape == (3, 7, 2)
    assert torch.allclose(experts, class_rigs.expand(3, 7, 2), atol=1e-5)


def test_the_3d_cnn_trains_its_head_only():
    hcnn = Hcnn(SMALL)
    model = RigCnn.from_hcnn(hcnn, "mira", ("a",), seed=0)
    assert not any(p.requires_grad for p in model.trunk.parameters())
    assert all(p.requires_grad for p in model.head.parameters())
    for name, value in hcnn.stages.state_dict().items():
        assert torch.equal(model.trunk.stages.state_dict()[name], value)


def test_best_matches_within_a_class_never_cross_it():
    torch.manual_seed(0)
    model = FusedSimilarity(FcnnConfig(6, 6)).eval()
    humans, characters = torch.randn(40, 6), torch.randn(30, 6)
    human_classes, character_classes = torch.randint(0, 3, (40,)), torch.randint(0, 3, (30,))
    human_classes[0] = 5  # a class no character image has: the nearest overall
    anywhere = best_matches(model, humans, characters)
    within = best_matches(model, humans, characters, (human_classes, character_classes))
    assert torch.equal(character_classes[within[1:]], human_classes[1:])
    assert within[0] == anywhere[0]
    distances = model.pairwise(humans, characters).detach()
    for i in range(1, 40):
        same = character_classes == human_classes[i]
        assert distances[i, within[i]] == distances[i][same].min()


def test_a_characters_features_are_linear_in_its_expressions_rigs(mira):
    geometry, space, key_poses = mira
    rigs = expressions(key_poses, 400, seed=0)
    _, _, r2 = linear_features(rigs, space(geometry.features(rigs)))
    assert r2.min() > 0.99, r2


def follow_for(mira, config: FollowConfig) -> tuple[GeometricFollow, GeometrySpace]:
    geometry, space, key_poses = mira
    rng = np.random.default_rng(1)
    rigs = expressions(key_poses, 400, seed=1)
    human_space = GeometrySpace(np.array([0.4, 0.5, 0.3, 0.2, 0.9, 0.05, 0.0, -0.3, 1.2]), np.full(9, 0.05))
    classes = torch.from_numpy(rng.integers(0, 7, 200))
    targets = torch.from_numpy(rigs[:200]).float()
    humans = torch.from_numpy(human_space.inverse(rng.normal(0, 1, (200, 9)))).float()
    follow = GeometricFollow.fit(config, rigs, space(geometry.features(rigs)), human_space, classes, targets,
                                 humans, 7)
    return follow, human_space


def test_following_moves_the_characters_features_with_the_humans(mira):
    follow, human_space = follow_for(mira, FollowConfig(follow=0.5, stiffness=0.1))
    expert = torch.full((1, follow.weight.shape[0]), 0.3)
    rest = torch.from_numpy(human_space.inverse(follow.human_means[3].numpy())).float()[None]
    wider = rest.clone()
    wider[0, 5] += 2 * human_space.scale[5]  # the mouth opens two spreads wider than the class's mean
    at_mean, opened = (follow.linear(follow(expert, torch.tensor([3]), human)) for human in (rest, wider))
    # The character's mouth opens with the human's, about follow x 2 spreads, the other features nearly stay.
    assert 0.5 < float(opened[0, 5] - at_mean[0, 5]) < 1.1
    others = [k for k in range(9) if k != 5]
    assert float((opened[0, others] - at_mean[0, others]).abs().max()) < 0.25


def test_a_stiff_following_keeps_the_experts_rig(mira):
    follow, human_space = follow_for(mira, FollowConfig(follow=0.5, stiffness=1e6))
    expert = torch.rand(4, follow.weight.shape[0]) * 0.8
    humans = torch.from_numpy(human_space.inverse(np.random.default_rng(2).normal(0, 2, (4, 9)))).float()
    assert torch.allclose(follow(expert, torch.tensor([0, 1, 2, 3]), humans), expert, atol=1e-3)


def test_followed_rigs_stay_in_range(mira):
    follow, human_space = follow_for(mira, FollowConfig(follow=3.0, stiffness=0.01))
    humans = torch.from_numpy(human_space.inverse(np.random.default_rng(3).normal(0, 10, (50, 9)))).float()
    rigs = follow(torch.rand(50, follow.weight.shape[0]), torch.randint(0, 7, (50,)), humans)
    assert float(rigs.min()) >= 0.0 and float(rigs.max()) <= 1.0


def test_the_transfer_graph_refuses_a_3d_cnn_of_another_hcnn():
    model = RigCnn.from_hcnn(Hcnn(SMALL), "mira", ("a",), seed=0)
    torch.manual_seed(5)
    with pytest.raises(ValueError, match="FacePass: the 3D-CNN's convolutions are not this HCNN's"):
        FacePass(Hcnn(SMALL), model)


def unmoving_follow(parameters: int) -> GeometricFollow:
    """A following so stiff that it keeps the rig it is given."""
    follow = GeometricFollow(FollowConfig(stiffness=1e6), parameters, 9, 7)
    follow.solve.copy_(torch.eye(parameters) / 1e6)
    return follow


def test_the_transfer_graph_gives_the_primary_rig_of_the_experts_and_the_hcnns_logits(mira):
    hcnn = Hcnn(SMALL).eval()
    parameters = ("jawOpen", "smile_L", "smile_R")
    rigcnn = RigCnn.from_hcnn(hcnn, "mira", parameters, seed=0).eval()
    primary_rig = ExpressiveRig(ExpressiveConfig(), unmoving_follow(3), torch.linspace(0.5, 1.5, 7), neutral=4)
    cmlp = Cmlp(CmlpConfig("mira", "bruno", parameters, ("x", "y"))).eval()
    intensity = Intensity(ExpressiveConfig(), torch.linspace(0.5, 1.0, 7), neutral=4)
    graph = TransferGraph(hcnn, rigcnn, primary_rig, {"bruno": cmlp}, {"bruno": intensity}).eval()
    images = torch.rand(5, 1, 48, 48)
    geometry = torch.randn(5, 9)
    with torch.no_grad():
        expression, primary, secondary = graph(images, geometry, torch.ones(5, 1))
        _, bolder, bolder_secondary = graph(images, geometry, torch.full((5, 1), 1.5))
        logits = (hcnn(images) + hcnn(images.flip(-1))) / 2
        mirrored = rigcnn(images.flip(-1))[:, :, [0, 2, 1]]  # left and right swapped
        experts = (rigcnn(images) + mirrored) / 2
        assert torch.allclose(expression, torch.softmax(logits, 1), atol=1e-6)
        assert torch.allclose(primary, primary_rig(experts, logits, geometry), atol=1e-5)
        weights = primary_rig.weights(logits)
        assert torch.allclose(secondary, intensity(cmlp(primary), weights, torch.ones(5)), atol=1e-5)
        assert torch.allclose(bolder, (1.5 * primary).clamp(0, 1), atol=1e-6)
        assert torch.allclose(bolder_secondary, intensity(cmlp(bolder), weights, torch.full((5,), 1.5)), atol=1e-5)
    # Each secondary's C-MLP rig is made at least as strong as its Intensity's target.
    assert bool((secondary.sum(1) >= cmlp(primary).sum(1) - 1e-5).all())
