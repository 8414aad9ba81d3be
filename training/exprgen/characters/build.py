"""Builds every character's GLB and the characters' part of models/manifest.json."""

import hashlib
from dataclasses import dataclass
from pathlib import Path

from exprgen.characters.arkit_head import build_arkit_head
from exprgen.characters.glb import GlbWriter, MeshData
from exprgen.characters.landmarks import find_landmarks
from exprgen_core.vocabulary import EXPRESSIONS
from exprgen.characters.meshes import body_meshes, character_materials, face_model, part_mesh
from exprgen.characters.rig import key_poses, morph_targets
from exprgen.characters.specs import CHARACTERS, CharacterSpec
from exprgen.characters.vrm import build_vrm
from exprgen_core.files import write_atomically
from exprgen_core.manifest import update_manifest

MANIFEST_VERSION = 1
MAX_GLB_BYTES = 2 * 1024 * 1024


@dataclass
class BuiltCharacter:
    spec: CharacterSpec
    glb: bytes
    description: dict  # what goes into scene.extras.exprgen and the manifest
    meshes: list[MeshData]  # what the GLB holds, for the VRM avatars that re-place them

    @property
    def file_name(self) -> str:
        return f"characters/{self.spec.name}.glb"


def build_character(spec: CharacterSpec) -> BuiltCharacter:
    model, deltas = face_model(spec)
    controls = list(spec.controls)
    targets = morph_targets(controls, deltas)  # [controls, vertices, 3]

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

    meshes = [part_mesh("face", model.face, 0, [c.name for c in controls], targets),
              part_mesh("eyes", model.eyes, material=1)] + body_meshes(model)
    writer = GlbWriter()
    for material in character_materials(spec):
        writer.add_material(material)
    for mesh in meshes:
        writer.add_mesh(mesh)
    glb = writer.write(spec.name, {"exprgen": description})
    return BuiltCharacter(spec, glb, description, meshes)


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
    primary = next(c for c in built if c.spec.role == "primary")
    return written + [manifest_path, readme] + write_avatars(models_dir, primary)


def write_avatars(models_dir: Path, primary: BuiltCharacter) -> list[Path]:
    """Write the sample avatars into models_dir/avatars (not in the manifest: the app offers them as files a
    user might bring). Returns the paths written."""
    avatars = {
        "arkit-head.glb": build_arkit_head(primary.spec),
        "mira.vrm": build_vrm(primary.spec, primary.meshes, primary.description["keyPoses"], "1.0"),
        "mira-vrm0.vrm": build_vrm(primary.spec, primary.meshes, primary.description["keyPoses"], "0.x"),
    }
    (models_dir / "avatars").mkdir(parents=True, exist_ok=True)
    written = []
    for name, data in avatars.items():
        if len(data) > MAX_GLB_BYTES:
            raise RuntimeError(f"characters: avatars/{name} is {len(data)} bytes, over 2 MiB")
        path = models_dir / "avatars" / name
        write_atomically(path, data)
        written.append(path)
    return written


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
