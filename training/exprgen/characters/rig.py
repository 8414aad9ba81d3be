"""Rig controls: each one a weighted sum of facial actions, and the key poses expressed in them."""

from dataclasses import dataclass

import numpy as np
from scipy.optimize import lsq_linear

from exprgen.characters.poses import PROTOTYPES
from exprgen_core.vocabulary import EXPRESSIONS


@dataclass(frozen=True)
class Control:
    """One rig parameter in [0, 1]: its name, the action unit(s) it approximates, and what it drives."""

    name: str
    au: str
    description: str
    region: str
    actions: tuple[tuple[str, float], ...]  # (action name, weight at value 1)

    def as_manifest(self) -> dict:
        return {"name": self.name, "au": self.au, "description": self.description, "region": self.region,
                "range": [0.0, 1.0]}


def control(name: str, au: str, description: str, region: str, **actions: float) -> Control:
    return Control(name, au, description, region, tuple(sorted(actions.items())))


def morph_targets(controls: list[Control], deltas: dict[str, np.ndarray]) -> np.ndarray:
    """[controls, vertices, 3] position deltas: each control's weighted sum of its actions."""
    unknown = {a for c in controls for a, _ in c.actions} - deltas.keys()
    if unknown:
        raise ValueError(f"rig: controls name unknown actions {sorted(unknown)}")
    return np.stack([sum(w * deltas[a] for a, w in c.actions) for c in controls])


def action_matrix(controls: list[Control], action_names: list[str]) -> np.ndarray:
    """[actions, controls]: how much of each action a control contributes at value 1."""
    column = {name: i for i, name in enumerate(action_names)}
    matrix = np.zeros((len(action_names), len(controls)))
    for j, c in enumerate(controls):
        for a, w in c.actions:
            matrix[column[a], j] = w
    return matrix


@dataclass(frozen=True)
class KeyPose:
    name: str
    expression: str
    intensity: float
    rig: dict[str, float]

    def as_manifest(self) -> dict:
        return {"name": self.name, "class": self.expression, "intensity": self.intensity, "rig": self.rig}


def key_poses(controls: list[Control], deltas: dict[str, np.ndarray],
              extras: dict[str, list[dict[str, float]]] | None = None) -> list[KeyPose]:
    """Express every action-level prototype pose in this rig's controls.

    The prototypes (poses.py) are written once, in action units, like an animator's expression sheet.
    Each rig gets the bounded least-squares fit of its controls to a prototype's *displacements*, so that a
    rig whose controls combine actions still reproduces the shape as closely as it can. `extras` adds a
    character's own controls (fins, antennas) per class and variant.
    """
    names = sorted(deltas)
    # Each action's displacement field, flattened: fitting in vertex space weighs actions by how much
    # they actually move the face, not by their count.
    basis = np.stack([deltas[n].ravel() for n in names], 1)  # [vertices * 3, actions]
    targets = morph_targets(controls, deltas).reshape(len(controls), -1).T  # [vertices * 3, controls]
    # min ||T c - B a|| over c in [0, 1] equals min ||L^T c - L^-1 T^T B a|| with T^T T = L L^T, a system
    # of size [controls, controls] instead of [vertices * 3, controls].
    gram = np.linalg.cholesky(targets.T @ targets)
    project = np.linalg.solve(gram, targets.T @ basis)  # [controls, actions]
    poses = []
    for expression in EXPRESSIONS:
        for variant, prototype in enumerate(PROTOTYPES[expression], start=1):
            wanted = project @ np.array([prototype["actions"].get(n, 0.0) for n in names])
            fit = lsq_linear(gram.T, wanted, bounds=(0.0, 1.0)).x if wanted.any() else np.zeros(len(controls))
            rig = {c.name: round(float(v), 3) for c, v in zip(controls, fit) if v >= 0.005}
            for name, value in (extras or {}).get(expression, [{}] * 3)[variant - 1].items():
                rig[name] = value
            poses.append(KeyPose(f"{expression}-{variant}", expression, prototype["intensity"], dict(sorted(rig.items()))))
    return poses
