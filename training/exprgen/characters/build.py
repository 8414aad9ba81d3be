"""Builds every character's GLB and the characters' part of models/manifest.json."""

import hashlib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from exprgen.characters.actions import action_deltas
from exprgen.characters.face import FaceBuilder, HeadShape
from exprgen.characters.geometry import merge, vertex_normals
from exprgen.characters.glb import GlbWriter, MaterialData, MeshData
from exprgen.characters.landmarks import find_landmarks
from exprgen_core.vocabulary import EXPRESSIONS
from exprgen.characters.rig import key_poses, morph_targets
from exprgen.characters.specs import CHARACTERS, CharacterSpec
from exprgen_core.files import write_atomically
from exprgen_core.manifest import update_manifest

MANIFEST_VERSION = 1
MAX_GLB_BYTES = 2 * 1024 * 1024


@dataclass
class BuiltCharacter:
    spec: CharacterSpec
    glb: bytes
    description: dict  # what goes into scene.extras.exprgen and the manifest

    @property
    def file_name(self) -> str:
        return f"characters/{self.spec.name}.glb"


def build_character(spec: CharacterSpec) -> BuiltCharacter:
    accessories = spec.accessories(HeadShape(spec.face))
    model = FaceBuilder(spec.face).build(moving_parts=accessories.moving, static_parts=accessories.static)
    deltas = action_deltas(model, accessories.actions)
    controls = list(spec.controls)
    targets = morph_targets(controls, deltas)  # [controls, vertices, 3]

    face = model.face
    rest_normals = vertex_normals(face.positions, face.triangles)
    target_normals = np.stack([vertex_normals(face.positions + t, face.triangles) - rest_normals for t in targets])

    poses = key_poses(controls, deltas, spec.pose_extras)
    view = spec.face
    description = {
        "name": spec.name,
        "title": spec.title,
        "role": spec.role,
        "description": spec.description,
        "parameters": [c.as_manifest() for c in controls],
        "keyPoses": [p.as_manifest() for p in poses],
        "landmarks": find_landmarks(model),
        "view": {"target": list(view.view_target), "distance": view.view_distance, "fov": view.view_fov},
    }

    writer = GlbWriter()
    writer.add_material(MaterialData("skin", spec.look.roughness, spec.look.metalness, double_sided=False))
    writer.add_material(MaterialData("eyes", spec.look.eye_roughness, 0.0, double_sided=False))
    writer.add_mesh(
        MeshData(
            name="face",
            positions=face.positions,
            normals=rest_normals,
            colours=face.colours,
            triangles=face.triangles,
            material=0,
            target_names=[c.name for c in controls],
            target_positions=targets,
            target_normals=target_normals,
        )
    )
    eyes = model.eyes
    writer.add_mesh(MeshData("eyes", eyes.positions, vertex_normals(eyes.positions, eyes.triangles), eyes.colours,
                             eyes.triangles, material=1))
    if model.static_parts:
        body = merge(model.static_parts)
        writer.add_mesh(MeshData("body", body.positions, vertex_normals(body.positions, body.triangles),
                                 body.colours, body.triangles, material=0))
    glb = writer.write(spec.name, {"exprgen": description})
    return BuiltCharacter(spec, glb, description)


def manifest_entry(built: BuiltCharacter) -> dict:
    return {
        **built.description,
        "file": built.file_name,
        "bytes": len(built.glb),
        "sha256": hashlib.sha256(built.glb).hexdigest(),
    }


def write_characters(models_dir: Path) -> list[Path]:
    """Write every character into models_dir/characters and merge them into models_dir/manifest.json.

    Other top-level manifest entries (the networks, written by training) are kept as they are.
    Returns the paths written.
    """
    built = [build_character(spec) for spec in CHARACTERS]
    for character in built:
        if len(character.glb) > MAX_GLB_BYTES:
            raise RuntimeError(f"characters: {character.spec.name} is {len(character.glb)} bytes, over 2 MiB")
    (models_dir / "characters").mkdir(parents=True, exist_ok=True)
    written = []
    for character in built:
        path = models_dir / character.file_name
        write_atomically(path, character.glb)
        written.append(path)

    manifest_path = models_dir / "manifest.json"
    update_manifest(
        manifest_path,
        {"version": MANIFEST_VERSION, "classes": list(EXPRESSIONS), "characters": [manifest_entry(c) for c in built]},
    )
    readme = models_dir / "characters" / "README.md"
    write_atomically(readme, rig_reference(built).encode())
    return written + [manifest_path, readme]


def rig_reference(built: list[BuiltCharacter]) -> str:
    """A readable reference of every rig, for animators: written next to the GLBs by the build."""
    lines = [
        "# Character rigs",
        "",
        "Written by `exprgen characters build` from `training/exprgen/characters/specs.py`; do not edit.",
        "Every parameter ranges over [0, 1] (0 is the rest pose); a rig is `{parameter: value}`.",
        "",
    ]
    for character in built:
        d = character.description
        lines += [f"## {d['title']} (`{d['name']}`, {d['role']})", "", d["description"], "",
                  "| parameter | action units | what it does | region |", "|---|---|---|---|"]
        lines += [f"| `{p['name']}` | {p['au']} | {p['description']} | {p['region']} |" for p in d["parameters"]]
        lines += ["", "Key poses: " + ", ".join(f"`{p['name']}` ({p['intensity']})" for p in d["keyPoses"]), ""]
    return "\n".join(lines)
