"""Writes characters as glTF 2.0 binaries with sparse morph targets.

Sparse accessors store only the vertices a control moves, which keeps a 29-control face under 2 MiB.
"""

import json
from dataclasses import dataclass, field

import numpy as np
import pygltflib as gl

FLOAT, UINT16, UINT32 = gl.FLOAT, gl.UNSIGNED_SHORT, gl.UNSIGNED_INT
MOVE_EPSILON = 1e-5  # below this a vertex counts as not moved by a target
NOISE_FLOOR = 1e-12
"""Written values smaller than this become 0. They are rounding noise where a value cancels to zero (a
vertex on the mirror plane, a delta along an axis it does not move on), and that noise depends on the CPU's
vector instructions: an AVX2-only CPU left 1e-16 where an AVX512 one left 0, so the GLBs differed in a few
hundred bytes. Flushed, a build writes the same bytes on either (a character is metres wide; float32 resolves
about 1e-7 of that)."""


def _without_noise(array: np.ndarray) -> np.ndarray:
    """`array` as contiguous float32 with |values| under NOISE_FLOOR set to 0."""
    array = np.ascontiguousarray(array, dtype=np.float32)
    return np.where(np.abs(array) < NOISE_FLOOR, np.float32(0), array)


@dataclass
class MeshData:
    name: str
    positions: np.ndarray
    normals: np.ndarray
    colours: np.ndarray
    triangles: np.ndarray
    material: int
    target_names: list[str] = field(default_factory=list)
    target_positions: np.ndarray | None = None  # [targets, vertices, 3]
    target_normals: np.ndarray | None = None


@dataclass(frozen=True)
class MaterialData:
    name: str
    roughness: float
    metalness: float
    double_sided: bool


class GlbWriter:
    """Accumulates buffer views and accessors; `write` returns the GLB bytes."""

    def __init__(self):
        self.gltf = gl.GLTF2(asset=gl.Asset(version="2.0", generator="exprgen characters"))
        self.blob = bytearray()

    def _view(self, data: bytes, target: int | None = None) -> int:
        while len(self.blob) % 4:
            self.blob.append(0)
        self.gltf.bufferViews.append(
            gl.BufferView(buffer=0, byteOffset=len(self.blob), byteLength=len(data), target=target)
        )
        self.blob.extend(data)
        return len(self.gltf.bufferViews) - 1

    def _accessor(self, array: np.ndarray, kind: str, with_bounds: bool = False, target=gl.ARRAY_BUFFER) -> int:
        array = _without_noise(array)
        view = self._view(array.tobytes(), target)
        accessor = gl.Accessor(bufferView=view, componentType=FLOAT, count=len(array), type=kind)
        if with_bounds:
            accessor.min = [float(v) for v in array.min(0)]
            accessor.max = [float(v) for v in array.max(0)]
        self.gltf.accessors.append(accessor)
        return len(self.gltf.accessors) - 1

    def _indices(self, triangles: np.ndarray, vertex_count: int) -> int:
        dtype, component = (np.uint16, UINT16) if vertex_count < 65535 else (np.uint32, UINT32)
        flat = np.ascontiguousarray(triangles.ravel(), dtype=dtype)
        view = self._view(flat.tobytes(), gl.ELEMENT_ARRAY_BUFFER)
        self.gltf.accessors.append(gl.Accessor(bufferView=view, componentType=component, count=len(flat),
                                               type=gl.SCALAR))
        return len(self.gltf.accessors) - 1

    def _sparse(self, dense: np.ndarray, moved: np.ndarray, with_bounds: bool) -> int:
        """A VEC3 accessor that is zero except at `moved` vertices."""
        dense = _without_noise(dense)
        index = np.nonzero(moved)[0]
        index_type, component = (np.uint16, UINT16) if len(dense) < 65535 else (np.uint32, UINT32)
        accessor = gl.Accessor(byteOffset=None, componentType=FLOAT, count=len(dense), type=gl.VEC3)
        if len(index):
            index_view = self._view(index.astype(index_type).tobytes())
            value_view = self._view(np.ascontiguousarray(dense[index]).tobytes())
            accessor.sparse = gl.Sparse(
                count=len(index),
                indices=gl.AccessorSparseIndices(bufferView=index_view, componentType=component),
                values=gl.AccessorSparseValues(bufferView=value_view),
            )
        if with_bounds:
            accessor.min = [float(v) for v in dense.min(0)]
            accessor.max = [float(v) for v in dense.max(0)]
        self.gltf.accessors.append(accessor)
        return len(self.gltf.accessors) - 1

    def add_material(self, material: MaterialData) -> None:
        self.gltf.materials.append(
            gl.Material(
                name=material.name,
                pbrMetallicRoughness=gl.PbrMetallicRoughness(
                    baseColorFactor=[1.0, 1.0, 1.0, 1.0],
                    metallicFactor=material.metalness,
                    roughnessFactor=material.roughness,
                ),
                doubleSided=material.double_sided,
            )
        )

    def add_mesh(self, mesh: MeshData) -> int:
        attributes = gl.Attributes(
            POSITION=self._accessor(mesh.positions, gl.VEC3, with_bounds=True),
            NORMAL=self._accessor(mesh.normals, gl.VEC3),
            COLOR_0=self._accessor(mesh.colours, gl.VEC3),
        )
        primitive = gl.Primitive(
            attributes=attributes, indices=self._indices(mesh.triangles, len(mesh.positions)),
            material=mesh.material, mode=gl.TRIANGLES,
        )
        extras = {}
        weights = None
        if mesh.target_names:
            primitive.targets = []
            for dp, dn in zip(mesh.target_positions, mesh.target_normals):
                moved = np.any(np.abs(dp) > MOVE_EPSILON, axis=1)
                primitive.targets.append(
                    gl.Attributes(
                        POSITION=self._sparse(np.where(moved[:, None], dp, 0.0), moved, True),
                        NORMAL=self._sparse(np.where(moved[:, None], dn, 0.0), moved, False),
                    )
                )
            extras = {"targetNames": list(mesh.target_names)}
            weights = [0.0] * len(mesh.target_names)
        self.gltf.meshes.append(gl.Mesh(name=mesh.name, primitives=[primitive], weights=weights, extras=extras))
        self.gltf.nodes.append(gl.Node(name=mesh.name, mesh=len(self.gltf.meshes) - 1))
        return len(self.gltf.nodes) - 1

    def add_node(self, name: str, translation=None, children: list[int] = ()) -> int:
        """A node without a mesh (a bone, a root), placed relative to its parent."""
        self.gltf.nodes.append(gl.Node(name=name, children=list(children) or None,
                                       translation=None if translation is None else [float(v) for v in translation]))
        return len(self.gltf.nodes) - 1

    def write(self, scene_name: str, scene_extras: dict | None = None, roots: list[int] | None = None,
              extensions: dict | None = None) -> bytes:
        """Pack the GLB: `roots` are the scene's nodes (default: every node), `extensions` the document's
        own (VRM's), each named in extensionsUsed. The JSON is serialised here rather than by pygltflib,
        which drops empty values (an empty neutral rig `{}` must survive in the extras)."""
        roots = list(range(len(self.gltf.nodes))) if roots is None else roots
        self.gltf.scenes = [gl.Scene(name=scene_name, nodes=roots)]
        self.gltf.scene = 0
        while len(self.blob) % 4:
            self.blob.append(0)
        self.gltf.buffers = [gl.Buffer(byteLength=len(self.blob))]
        document = json.loads(self.gltf.to_json())
        if scene_extras is not None:
            document["scenes"][0]["extras"] = scene_extras
        if extensions:
            document["extensionsUsed"] = sorted(extensions)
            document["extensions"] = extensions
        text = json.dumps(document, separators=(",", ":")).encode()
        text += b" " * (-len(text) % 4)
        chunks = (
            len(text).to_bytes(4, "little") + b"JSON" + text
            + len(self.blob).to_bytes(4, "little") + b"BIN\x00" + bytes(self.blob)
        )
        return b"glTF" + (2).to_bytes(4, "little") + (12 + len(chunks)).to_bytes(4, "little") + chunks


def read_glb(data: bytes) -> tuple[dict, bytes]:
    """The JSON and binary chunks of a GLB."""
    if data[:4] != b"glTF":
        raise ValueError("glb: not a glTF binary (bad magic)")
    json_length = int.from_bytes(data[12:16], "little")
    document = json.loads(data[20 : 20 + json_length])
    bin_start = 20 + json_length
    bin_length = int.from_bytes(data[bin_start : bin_start + 4], "little")
    return document, data[bin_start + 8 : bin_start + 8 + bin_length]


_COMPONENTS = {FLOAT: np.float32, UINT16: np.uint16, UINT32: np.uint32}
_WIDTH = {"SCALAR": 1, "VEC3": 3}


def _read_view(document: dict, blob: bytes, view: int, offset: int, dtype, count: int) -> np.ndarray:
    start = document["bufferViews"][view].get("byteOffset", 0) + offset
    return np.frombuffer(blob, dtype=dtype, count=count, offset=start)


def read_accessor(document: dict, blob: bytes, index: int) -> np.ndarray:
    """Decode an accessor (dense or sparse) into a float64 or integer array of shape [count, width]."""
    accessor = document["accessors"][index]
    width, count = _WIDTH[accessor["type"]], accessor["count"]
    dtype = _COMPONENTS[accessor["componentType"]]
    if "bufferView" in accessor:
        values = _read_view(document, blob, accessor["bufferView"], accessor.get("byteOffset", 0), dtype,
                            count * width).reshape(count, width).copy()
    else:
        values = np.zeros((count, width), dtype=dtype)
    sparse = accessor.get("sparse")
    if sparse:
        k = sparse["count"]
        idx = sparse["indices"]
        where = _read_view(document, blob, idx["bufferView"], idx.get("byteOffset", 0),
                           _COMPONENTS[idx["componentType"]], k)
        val = sparse["values"]
        values[where] = _read_view(document, blob, val["bufferView"], val.get("byteOffset", 0), dtype,
                                   k * width).reshape(k, width)
    return values


@dataclass
class FaceMesh:
    """The morphable `face` mesh of a character GLB, decoded: what Python code needs to pose a character."""

    positions: np.ndarray  # [vertices, 3]
    target_names: list[str]
    targets: np.ndarray  # [targets, vertices, 3] position deltas
    description: dict  # scene.extras.exprgen

    def posed(self, rig: dict[str, float]) -> np.ndarray:
        """Vertex positions under `rig` (missing parameters are 0)."""
        weights = np.array([rig.get(name, 0.0) for name in self.target_names])
        return self.positions + np.tensordot(weights, self.targets, axes=1)


def read_face_mesh(data: bytes) -> FaceMesh:
    document, blob = read_glb(data)
    mesh = next((m for m in document["meshes"] if m.get("name") == "face"), None)
    if mesh is None:
        raise ValueError("glb: no mesh named 'face'")
    primitive = mesh["primitives"][0]
    positions = read_accessor(document, blob, primitive["attributes"]["POSITION"]).astype(np.float64)
    targets = np.stack(
        [read_accessor(document, blob, t["POSITION"]).astype(np.float64) for t in primitive.get("targets", [])]
    )
    description = document["scenes"][document.get("scene", 0)].get("extras", {}).get("exprgen", {})
    return FaceMesh(positions, list(mesh.get("extras", {}).get("targetNames", [])), targets, description)
