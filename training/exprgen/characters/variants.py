"""Training variants: characters drawn at random around the SCNN's training characters, only to widen its
training database. They are never shipped, never in models/manifest.json, and never the held-out one.

    specs = variant_specs([MIRA, BRUNO, FINN], VariantConfig())
    manifest_path = write_variants(specs, out_dir)  # GLBs and a manifest of their own, for the renderer

Three characters are few faces to learn what an expression looks like on a face never seen: the SCNN
learned which pixels move on Mira, Bruno and Finn. A variant keeps one training character's rig, key poses
and accessories (so its images are labelled the way that character's are) and redraws its face: every
proportion of its FaceSpec uniform over the range the training characters span, widened by `widen` times
that span either way, and its palette and surface drawn at random. The ranges come from the training
characters alone, so what sets the held-out character apart (Bolt's boxy head, square brow bars, dark
eyes with lamp irises, metal) is in no variant unless a training character has it too.
"""

import colorsys
import json
from collections.abc import Sequence
from dataclasses import asdict, dataclass, replace
from pathlib import Path

import numpy as np

from exprgen.characters.build import MANIFEST_VERSION, build_character, manifest_entry
from exprgen_core.vocabulary import EXPRESSIONS
from exprgen.characters.specs import CharacterSpec, Look
from exprgen_core.files import write_atomically
from exprgen_core.manifest import check_manifest

# FaceSpec fields redrawn per variant: proportions (numbers or tuples of them) the face builder takes as they
# come. The view (camera) stays the base character's: the database's crop follows the face wherever it is.
PROPORTIONS = (
    "head_radii", "squareness", "jaw_narrowing", "mouth_pitch", "mouth_half_angle", "lip_height", "lip_bulge",
    "jaw_angle_deg", "eye_yaw", "eye_pitch", "eye_radius", "eye_protrusion", "iris_angle", "pupil_angle",
    "lid_open_deg", "lid_lower_deg", "lid_raise_deg", "brow_inner", "brow_outer", "brow_arch", "brow_thickness",
    "brow_travel",
)


@dataclass(frozen=True)
class VariantConfig:
    count: int = 24
    """Variants drawn; each base character gets count / bases of them, in turn."""
    images_per_variant: int = 900
    """Database images of each (the shipped characters have 2,000)."""
    widen: float = 0.5
    """How far past the training characters' span each proportion may go, as a fraction of that span."""
    seed: int = 0

    def as_dict(self) -> dict:
        return asdict(self)


def variant_specs(bases: Sequence[CharacterSpec], config: VariantConfig) -> list[CharacterSpec]:
    """`config.count` variants of `bases` (the SCNN's training characters), named variant00, variant01, ..."""
    if not bases:
        raise ValueError("variant_specs: needs at least one base character")
    rng = np.random.default_rng(config.seed)
    ranges = {name: _span([np.asarray(getattr(b.face, name), dtype=np.float64) for b in bases], config.widen)
              for name in PROPORTIONS}
    specs = []
    for index in range(config.count):
        base = bases[index % len(bases)]
        proportions = {}
        for name, (low, high) in ranges.items():
            value = np.asarray(rng.uniform(low, high))
            proportions[name] = tuple(float(v) for v in value) if value.ndim else float(value)
        face = replace(base.face, palette=_palette(base, rng), **proportions)
        look = Look(roughness=float(rng.uniform(0.4, 0.75)), metalness=base.look.metalness,
                    eye_roughness=base.look.eye_roughness)
        specs.append(replace(base, name=f"variant{index:02d}", title=f"Variant {index} of {base.title}",
                             role="variant", description=f"A training variant of {base.title}.", face=face,
                             look=look))
    return specs


def write_variants(specs: Sequence[CharacterSpec], out_dir: Path) -> Path:
    """Build `specs` into out_dir/characters/*.glb and out_dir/manifest.json (characters only, as the renderer
    and the character database read them); returns the manifest's path."""
    entries = []
    for spec in specs:
        built = build_character(spec)
        write_atomically(out_dir / built.file_name, built.glb)
        entries.append(manifest_entry(built))
    manifest_path = out_dir / "manifest.json"
    manifest = {"version": MANIFEST_VERSION, "classes": list(EXPRESSIONS), "characters": entries}
    check_manifest(manifest, manifest_path)
    write_atomically(manifest_path, json.dumps(manifest, indent=1).encode())
    return manifest_path


def _span(values: list[np.ndarray], widen: float) -> tuple[np.ndarray, np.ndarray]:
    stacked = np.stack(values)
    low, high = stacked.min(0), stacked.max(0)
    margin = widen * (high - low)
    return low - margin, high + margin


def _colour(rng: np.random.Generator, lightness: tuple[float, float], saturation: tuple[float, float]) -> str:
    red, green, blue = colorsys.hls_to_rgb(rng.random(), rng.uniform(*lightness), rng.uniform(*saturation))
    return "#" + "".join(f"{round(255 * channel):02x}" for channel in (red, green, blue))


def _palette(base: CharacterSpec, rng: np.random.Generator):
    """Any hue; skin light to dark, lips and brows darker than most skins, as the training characters have."""
    return replace(
        base.face.palette,
        skin=_colour(rng, (0.3, 0.85), (0.1, 0.7)),
        lip=_colour(rng, (0.2, 0.65), (0.2, 0.8)),
        brow=_colour(rng, (0.05, 0.35), (0.1, 0.6)),
        lash=_colour(rng, (0.05, 0.25), (0.1, 0.5)),
        iris=_colour(rng, (0.15, 0.6), (0.2, 0.8)),
    )
