"""The meshes of a character's GLB, shared by the characters (build.py) and the avatars made from them."""

import numpy as np

from exprgen.characters.actions import action_deltas
from exprgen.characters.face import FaceBuilder, FaceModel, HeadShape
from exprgen.characters.geometry import Part, merge, vertex_normals
from exprgen.characters.glb import MaterialData, MeshData
from exprgen.characters.specs import CharacterSpec


def face_model(spec: CharacterSpec) -> tuple[FaceModel, dict[str, np.ndarray]]:
    """The spec's built face and every action's displacement of it, its own extra actions included."""
    accessories = spec.accessories(HeadShape(spec.face))
    model = FaceBuilder(spec.face).build(moving_parts=accessories.moving, static_parts=accessories.static)
    return model, action_deltas(model, accessories.actions)


def part_mesh(name: str, part: Part, material: int, target_names: list[str] = (),
              targets: np.ndarray | None = None) -> MeshData:
    """A part as a mesh, with normals for its rest shape and for each morph target ([targets, vertices, 3])."""
    rest = vertex_normals(part.positions, part.triangles)
    mesh = MeshData(name, part.positions, rest, part.colours, part.triangles, material)
    if len(target_names):
        mesh.target_names = list(target_names)
        mesh.target_positions = targets
        mesh.target_normals = np.stack([vertex_normals(part.positions + t, part.triangles) - rest for t in targets])
    return mesh


def character_materials(spec: CharacterSpec) -> list[MaterialData]:
    """Skin (material 0) and eyes (material 1)."""
    return [MaterialData("skin", spec.look.roughness, spec.look.metalness, double_sided=False),
            MaterialData("eyes", spec.look.eye_roughness, 0.0, double_sided=False)]


def body_meshes(model: FaceModel) -> list[MeshData]:
    """The static parts (hair, neck, shoulders) as one `body` mesh, for the characters that have any."""
    return [part_mesh("body", merge(model.static_parts), material=0)] if model.static_parts else []
