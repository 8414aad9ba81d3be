"""Stimuli from face photos: the largest face of each, every character's rig by both methods (ExprGen's
networks and the geometric baseline, exactly as `exprgen transfer` gives them), and a render of each rig.

    with StimulusMaker() as maker:
        stimuli = maker.make(Path("photo.jpg"))   # None when the photo has no face
        stimuli.renders[0].character, .method, .rig, .png
"""

from __future__ import annotations

import io
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from PIL import Image

from exprgen_core import paths
from exprgen_core.vocabulary import METHODS

DEFAULT_SIZE = 256
JPEG_QUALITY = 92
JPEG_MAGIC = b"\xff\xd8\xff"


@dataclass(frozen=True)
class Render:
    character: str
    method: str  # one of METHODS
    rig: dict[str, float]
    png: bytes


@dataclass(frozen=True)
class Stimuli:
    """One human image and the renders made from its face, one per (character, method)."""

    image: bytes
    media_type: str
    renders: list[Render]


def human_image(pixels: np.ndarray, jpeg: bool) -> tuple[bytes, str]:
    """The photo as uploaded: encoded again from the decoded, upright pixels, so raters see it as the
    transfer saw it (EXIF orientation applied) and its metadata (a phone's GPS position, say) stays here.
    JPEG photos stay JPEG (PNG would be several times larger); anything else becomes PNG."""
    out = io.BytesIO()
    image = Image.fromarray(pixels)  # (H, W, 4) RGBA
    if jpeg:
        image.convert("RGB").save(out, "JPEG", quality=JPEG_QUALITY)
        return out.getvalue(), "image/jpeg"
    image.save(out, "PNG")
    return out.getvalue(), "image/png"


class StimulusMaker:
    """The networks, the geometric baseline, the face pipeline (with landmarks) and a renderer, loaded once."""

    def __init__(self, models_dir: Path = paths.MODELS_DIR, web_dist: Path = paths.WEB_DIST_DIR,
                 size: int = DEFAULT_SIZE) -> None:
        from exprgen.face.pipeline import FacePipeline, FacePipelineOptions
        from exprgen.render.renderer import CharacterRenderer
        from exprgen.transfer.baseline import geometric_baseline
        from exprgen.transfer.runtime import TransferNetworks

        self.networks = TransferNetworks.load(models_dir)
        self.retargeters = geometric_baseline(self.networks.manifest, models_dir)
        # Landmarks: both methods follow the face's geometry; the crop the networks see does not depend on them.
        self.detector = FacePipeline(FacePipelineOptions(landmarks=True, models_dir=models_dir))
        self.renderer = CharacterRenderer(web_dist, models_dir)
        self.size = size

    def __enter__(self) -> StimulusMaker:
        self.renderer.open()
        return self

    def __exit__(self, *_exc) -> None:
        self.renderer.close()
        self.detector.close()

    def make(self, path: Path) -> Stimuli | None:
        """The stimuli of one photo; None when it has no face. ImageError when it cannot be read."""
        from exprgen.face.images import load_image
        from exprgen.transfer.rigs import face_geometry, geometric_rigs, network_rigs

        pixels = load_image(path)
        face = self.detector.detect(pixels)
        if face is None:
            return None
        geometry = face_geometry(face.landmarks)
        rigs = {
            "exprgen": network_rigs(self.networks, self.networks.transfer(face.crop[None], geometry)),
            "geometric": geometric_rigs(self.networks, self.retargeters, geometry),
        }
        renders = []
        for character in self.networks.parameters:
            character_rigs = [rigs[method][character] for method in METHODS]
            pngs = self.renderer.render(character, character_rigs, self.size)
            renders += [Render(character, method, rig, png) for method, rig, png in zip(METHODS, character_rigs, pngs)]
        with path.open("rb") as file:
            jpeg = file.read(len(JPEG_MAGIC)) == JPEG_MAGIC
        image, media_type = human_image(pixels, jpeg)
        return Stimuli(image, media_type, renders)
