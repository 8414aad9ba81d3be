"""The character expression database: rigs sampled around each character's key poses, rendered with the
viewer's stage, cropped the way human photos are, and labelled with their class, rig and geometric features.

    database = build_character_database(CharacterDatabaseConfig())  # {name: CharacterImages}
    mira = database["mira"]
    mira.images    # (N, 48, 48) uint8 gray aligned crops, not yet equalized (networks.preprocess.equalize)
    mira.labels    # (N,) int64, indices into expression_classes()
    mira.rigs      # (N, len(mira.parameters)) float32 in [0, 1], in the manifest's parameter order
    mira.features  # (N, len(geometry.features.FEATURES)) float32, measured from the landmark vertices
    mira.rest      # (48, 48) uint8 the rest pose's crop (every parameter 0), what the SCNN reads against

Each character is cached as .npz under var/data/characters, keyed by its GLB, its rig, key poses and camera
(from the manifest), the config and CACHE_VERSION: a rerun with the same inputs loads in a second.

A render of a character is cropped with a matrix fixed per character and render size (character_crop):
the rest pose's eyes and mouth, projected through the viewer's camera, go where a FER2013 face has them.
Expressions move the eyes and mouth little, and a fixed crop keeps the head still from image to image, as
the camera keeps it in the viewer.
"""

import hashlib
import io
import json
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
from tqdm import tqdm

from exprgen_core.manifest import expression_classes
from exprgen.data.expressions import IMAGE_SIZE
from exprgen_core.errors import UserError
from exprgen.face.align import aligned_crop, crop_matrix
from exprgen.geometry.character import CharacterGeometry
from exprgen.geometry.visibility import VISIBILITY_RENDER_SIZE, VISIBLE_PIXELS, PoseVisibility
from exprgen_core.files import write_atomically
from exprgen_core.manifest import read_manifest
from exprgen_core.paths import DATA_CACHE_DIR, MANIFEST_PATH, MODELS_DIR
from exprgen.render.rigs import character_entry

CACHE_DIR = DATA_CACHE_DIR / "characters"
# Bump when sampling, rendering or cropping changes in a way the config does not show, so stale caches are
# rebuilt rather than read.
CACHE_VERSION = 3  # 2: the rest pose's crop; 3: visible expressive samples, faint ones neutral
# Rigs per render_frames call: one progress-bar step, a few seconds of rendering.
RENDER_CHUNK = 256
NEUTRAL = "neutral"


@dataclass(frozen=True)
class RigSampling:
    """How rigs are drawn around the key-pose library (see sample_rigs)."""

    # Scale applied to a key pose's rig: below 1 a fainter version of it, above 1 a stronger one (clipped).
    # A scaled pose a person would not see (exprgen.geometry.visibility) is drawn again.
    intensity: tuple[float, float] = (0.4, 1.3)
    # Chance of mixing in another key pose of the same class, and its largest weight (label unchanged).
    same_class_blend: float = 0.3
    same_class_weight: float = 0.5
    # Chance of mixing in a key pose of another (non-neutral) class, and its largest weight: at most a
    # quarter, so the labelled class keeps at least three times the weight of the one blended in.
    other_class_blend: float = 0.25
    other_class_weight: float = 0.25
    # Gaussian noise on the parameters the (blended) pose uses, on the others, and on every parameter of a
    # neutral sample: the used ones vary the expression's shape, the rest add small stray motion.
    noise_used: float = 0.08
    noise_unused: float = 0.025
    noise_neutral: float = 0.025
    # Share of the neutral samples that are an expressive pose too faint to see, scaled to between these
    # fractions of the visibility threshold: what a person calls neutral, so the SCNN learns to call it so.
    faint_neutral: float = 0.35
    faint_visibility: tuple[float, float] = (0.3, 0.9)
    # Draws of an expressive sample before giving up on a class none of whose poses can be seen.
    visible_tries: int = 100


@dataclass(frozen=True)
class CharacterDatabaseConfig:
    # 2,000 per character: 8,000 images, 2.5 minutes at the 50 to 65 images/s end to end that 128 px runs
    # reach on this machine's 2 cores when they are free (7.7 minutes measured with them shared by training).
    images_per_character: int = 2000
    # At 128 px the face is 60 to 85 px across: more than the 48 px crop needs, so it is downsampled.
    render_size: int = 128
    seed: int = 0
    sampling: RigSampling = field(default_factory=RigSampling)

    @classmethod
    def quick(cls) -> "CharacterDatabaseConfig":
        """A small database for tests: 10 images per class."""
        return cls(images_per_character=70)


@dataclass(frozen=True)
class CharacterImages:
    """One character's database, in sampling order."""

    images: np.ndarray  # (N, 48, 48) uint8 gray aligned crops, not equalized
    labels: np.ndarray  # (N,) int64 class indices
    rigs: np.ndarray  # (N, P) float32 in [0, 1]
    features: np.ndarray  # (N, len(FEATURES)) float32
    parameters: tuple[str, ...]  # the rig's P parameter names, in order
    name: str
    rest: np.ndarray  # (48, 48) uint8 the rest pose's aligned crop, not equalized

    def __len__(self) -> int:
        return len(self.labels)

    def subset(self, indices: np.ndarray) -> "CharacterImages":
        """The images at `indices`, in that order."""
        return CharacterImages(
            self.images[indices], self.labels[indices], self.rigs[indices], self.features[indices],
            self.parameters, self.name, self.rest,
        )


@dataclass(frozen=True)
class KeyPoseLibrary:
    """A character's key poses as arrays."""

    rigs: np.ndarray  # (K, P) float64, in parameter order
    labels: np.ndarray  # (K,) int64 class indices

    @classmethod
    def from_entry(cls, entry: dict, classes: tuple[str, ...]) -> "KeyPoseLibrary":
        """From a models/manifest.json character entry; UserError when a class has no key pose."""
        parameters = [p["name"] for p in entry["parameters"]]
        poses = entry["keyPoses"]
        missing = sorted(set(classes) - {pose["class"] for pose in poses})
        if missing:
            raise UserError(f"character {entry['name']!r} has no key pose of class {', '.join(missing)} in the "
                            "manifest; run `exprgen characters build`")
        return cls(
            np.array([[pose["rig"].get(name, 0.0) for name in parameters] for pose in poses], dtype=np.float64),
            np.array([classes.index(pose["class"]) for pose in poses], dtype=np.int64),
        )


def sample_rigs(
    entry: dict, count: int, rng: np.random.Generator, sampling: RigSampling = RigSampling(),
    visibility: PoseVisibility | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """`count` rigs around the key poses of a manifest character entry: (count, P) float32 in [0, 1], in
    parameter order, and their (count,) int64 labels, indices into expression_classes().

    Classes are balanced (their counts differ by at most one), in random order. A sample of an expressive
    class is one of the class's key poses, maybe blended with another pose, scaled and noised (see
    RigSampling), drawn again until a person would see it (`visibility`, default: the entry's face mesh
    from models/); a neutral one is a neutral key pose (the rest pose, a slight blink, lips barely pressed)
    with small noise only, as a face at rest is never exactly still, or an expressive pose too faint to see.

    UserError when no draw of an expressive class is visible (its key poses are too faint).
    """
    classes = expression_classes()
    library = KeyPoseLibrary.from_entry(entry, classes)
    visibility = visibility if visibility is not None else PoseVisibility.load(entry)
    neutral = classes.index(NEUTRAL)
    labels = rng.permutation(np.arange(count) % len(classes))
    rigs = np.empty((count, library.rigs.shape[1]), dtype=np.float32)
    for i, label in enumerate(labels):
        if label == neutral:
            rigs[i] = _neutral_rig(library, neutral, rng, sampling, visibility)
        else:
            rigs[i] = _visible_rig(library, label, neutral, rng, sampling, visibility, entry["name"])
    return rigs, labels.astype(np.int64)


def _neutral_rig(library: KeyPoseLibrary, neutral: int, rng: np.random.Generator, sampling: RigSampling,
                 visibility: PoseVisibility) -> np.ndarray:
    if rng.random() < sampling.faint_neutral:
        expressive = np.setdiff1d(np.unique(library.labels), [neutral])
        rig = _expressive_rig(library, rng.choice(expressive), neutral, rng, sampling)
        low, high = sampling.faint_visibility
        pixels = visibility.pixels(rig)[0]
        if pixels > 0:  # scaled down to its target, never up: a draw fainter already stays as it is
            rig = rig * min(1.0, rng.uniform(low, high) * VISIBLE_PIXELS / pixels)
        # The projection is not quite linear in the rig: shrink until the pose is surely not seen.
        while visibility.pixels(rig)[0] >= high * VISIBLE_PIXELS:
            rig = rig * 0.9
        return rig.astype(np.float32)
    # Neither scaled (its poses are already within 0.15 of rest) nor blended (any expressive pose mixed in
    # would make it read as that pose's class).
    pose = rng.choice(np.flatnonzero(library.labels == neutral))
    rig = library.rigs[pose] + rng.normal(0.0, sampling.noise_neutral, library.rigs.shape[1])
    return np.clip(rig, 0.0, 1.0)


def _visible_rig(library: KeyPoseLibrary, label: int, neutral: int, rng: np.random.Generator,
                 sampling: RigSampling, visibility: PoseVisibility, name: str) -> np.ndarray:
    for _ in range(sampling.visible_tries):
        rig = _expressive_rig(library, label, neutral, rng, sampling)
        if visibility.visible(rig)[0]:
            return rig
    raise UserError(f"character {name!r}: no {expression_classes()[label]} pose drawn from its key poses moves "
                    f"{VISIBLE_PIXELS:g} px in a {VISIBILITY_RENDER_SIZE} px render; strengthen its key poses "
                    "(exprgen.characters.poses) and run `exprgen characters build`")


def _expressive_rig(
    library: KeyPoseLibrary, label: int, neutral: int, rng: np.random.Generator, sampling: RigSampling
) -> np.ndarray:
    own = np.flatnonzero(library.labels == label)
    pose = rng.choice(own)
    base = library.rigs[pose]
    # One blend at most, of either kind: a convex mix, so the blended pose takes weight from the chosen one
    # rather than piling on top of it.
    blend = rng.random()
    if blend < sampling.same_class_blend and len(own) > 1:
        other = rng.choice(own[own != pose])
        weight = rng.uniform(0.0, sampling.same_class_weight)
        base = (1 - weight) * base + weight * library.rigs[other]
    elif blend < sampling.same_class_blend + sampling.other_class_blend:
        # Neutral is left out: mixing it in is only a fainter pose, which the intensity already covers.
        others = np.flatnonzero((library.labels != label) & (library.labels != neutral))
        weight = rng.uniform(0.0, sampling.other_class_weight)
        base = (1 - weight) * base + weight * library.rigs[rng.choice(others)]
    scale = rng.uniform(*sampling.intensity)
    sigma = np.where(base > 0, sampling.noise_used, sampling.noise_unused)
    return np.clip(scale * base + rng.normal(0.0, sigma), 0.0, 1.0)


def character_crop(character: dict | CharacterGeometry, render_size: int, crop_size: int = IMAGE_SIZE) -> np.ndarray:
    """The 2x3 matrix that maps the crop_size x crop_size aligned crop to a render_size x render_size render
    of `character` (a manifest entry or its CharacterGeometry): its rest pose's eyes and mouth, through the
    viewer's camera, placed where the face pipeline places a photo's."""
    geometry = character if isinstance(character, CharacterGeometry) else CharacterGeometry.load(character)
    return crop_matrix(geometry.keypoints(render_size), crop_size)


def crop_renders(frames: np.ndarray, matrix: np.ndarray, crop_size: int = IMAGE_SIZE) -> np.ndarray:
    """(N, H, W, 3) uint8 renders -> (N, crop_size, crop_size) uint8 gray aligned crops, not equalized."""
    crops = np.empty((len(frames), crop_size, crop_size), dtype=np.uint8)
    for i, frame in enumerate(frames):
        crops[i] = aligned_crop(frame, matrix, crop_size, grayscale=True, equalize=False)
    return crops


def build_character_database(
    config: CharacterDatabaseConfig,
    characters: list[str] | None = None,
    cache_dir: Path = CACHE_DIR,
    manifest_path: Path = MANIFEST_PATH,
    models_dir: Path = MODELS_DIR,
) -> dict[str, CharacterImages]:
    """The database of `characters` (default: every character in the manifest, primary first), each read
    from the cache or rendered with one headless renderer and cached.

    UserError for an unknown character name, or (from the renderer) when the web app is not built.
    """
    manifest = read_manifest(manifest_path)
    names = characters if characters is not None else [entry["name"] for entry in manifest["characters"]]
    entries = [character_entry(manifest, name) for name in names]
    classes = expression_classes(manifest_path)
    database, to_build = {}, []
    for entry in entries:
        cached = _read_cache(entry, config, classes, cache_dir)
        if cached is None:
            to_build.append(entry)
        else:
            database[entry["name"]] = cached
    if to_build:
        # Imported here: loading from the cache needs neither Playwright nor Chromium.
        from exprgen.render.renderer import CharacterRenderer

        with CharacterRenderer(models_dir=models_dir) as renderer:
            for entry in to_build:
                images = _render_character(renderer, entry, config, models_dir)
                _write_cache(images, entry, config, classes, cache_dir)
                database[entry["name"]] = images
    return {name: database[name] for name in names}


def _render_character(renderer, entry: dict, config: CharacterDatabaseConfig, models_dir: Path) -> CharacterImages:
    name = entry["name"]
    # A generator of its own per character, so a character's samples do not depend on which others are built.
    rng = np.random.default_rng([config.seed, *name.encode()])
    rigs, labels = sample_rigs(entry, config.images_per_character, rng, config.sampling,
                               PoseVisibility.load(entry, models_dir))
    geometry = CharacterGeometry.load(entry, models_dir)
    matrix = character_crop(geometry, config.render_size)
    parameters = geometry.parameters
    images = np.empty((len(rigs), IMAGE_SIZE, IMAGE_SIZE), dtype=np.uint8)
    with tqdm(total=len(rigs), desc=f"rendering {name}", unit=" images", leave=False) as progress:
        for start in range(0, len(rigs), RENDER_CHUNK):
            chunk = rigs[start : start + RENDER_CHUNK]
            # float32 -> float: the renderer draws exactly the rig that is stored.
            frames = renderer.render_frames(
                name, [dict(zip(parameters, map(float, rig))) for rig in chunk], config.render_size)
            images[start : start + len(chunk)] = crop_renders(frames, matrix)
            progress.update(len(chunk))
    features = geometry.features(rigs).astype(np.float32)
    rest = crop_renders(renderer.render_frames(name, [{}], config.render_size), matrix)[0]
    return CharacterImages(images, labels, rigs, features, tuple(parameters), name, rest)


def _cache_key(entry: dict, config: CharacterDatabaseConfig, classes: tuple[str, ...]) -> str:
    """A digest of everything a character's images depend on: the GLB (by its sha256), its rig, key poses,
    landmarks and camera, the class order and the config."""
    inputs = {
        "version": CACHE_VERSION,
        "classes": classes,
        "config": asdict(config),
        **{field_name: entry[field_name] for field_name in ("sha256", "parameters", "keyPoses", "landmarks", "view")},
    }
    return hashlib.sha256(json.dumps(inputs, sort_keys=True).encode()).hexdigest()


def _cache_path(entry: dict, config: CharacterDatabaseConfig, classes: tuple[str, ...], cache_dir: Path) -> Path:
    # The key in the file name lets databases of several configs (the quick one, the default) live side by side.
    return cache_dir / f"{entry['name']}-{_cache_key(entry, config, classes)[:16]}.npz"


def _read_cache(entry: dict, config: CharacterDatabaseConfig, classes: tuple[str, ...],
                cache_dir: Path) -> CharacterImages | None:
    path = _cache_path(entry, config, classes, cache_dir)
    if not path.is_file():
        return None
    with np.load(path) as cached:
        if str(cached["key"]) != _cache_key(entry, config, classes):
            return None
        return CharacterImages(
            cached["images"], cached["labels"], cached["rigs"], cached["features"],
            tuple(cached["parameters"].tolist()), str(cached["name"]), cached["rest"],
        )


def _write_cache(images: CharacterImages, entry: dict, config: CharacterDatabaseConfig,
                 classes: tuple[str, ...], cache_dir: Path) -> None:
    out = io.BytesIO()
    np.savez(
        out, key=_cache_key(entry, config, classes), images=images.images, labels=images.labels, rigs=images.rigs,
        features=images.features, parameters=np.array(images.parameters), name=images.name, rest=images.rest,
    )
    write_atomically(_cache_path(entry, config, classes, cache_dir), out.getvalue())
