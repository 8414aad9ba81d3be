"""Human expression data sets, read from the tarballs in ../shared/data (see its README).

Each tarball holds `<class>/<file>` entries. Images are decoded once to 48x48 gray (BT.601 luma, as FER2013
and the face pipeline's crops), contempt is left out (ExprGen has seven classes), and the arrays are cached
as .npz under var/data so later runs start in a second. The images are research-only: the cache is
gitignored and nothing here writes them anywhere else.

    faces = load_faces("fer2013-train")
    faces.images  # (N, 48, 48) uint8, as the data set has them (not yet equalized)
    faces.labels  # (N,) int64, indices into expression_classes()

CK+ is split by subject (`ckplus_held_out`): its near-duplicate frames would otherwise put one person's face
in training and in testing. Every set named `ckplus-train*` holds the training subjects only, `ckplus-test`
the held-out ones, whichever CK+ tarball they come from.
"""

import io
import tarfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from PIL import Image
from tqdm import tqdm

from exprgen.caches import file_digest, save_npz
from exprgen_core.errors import UserError
from exprgen_core.manifest import expression_classes
from exprgen_core.paths import DATA_CACHE_DIR, SHARED_DATA_DIR

IMAGE_SIZE = 48
LEFT_OUT_CLASSES = ("contempt",)
# Bump when decoding changes, so stale caches are rebuilt rather than read.
CACHE_VERSION = 1
CKPLUS_HOLD_OUT_EVERY = 4
"""CK+ subjects whose number is a multiple of this are held out for testing (24 of the 106 with one of the seven
classes; S010, S022, ...): a rule on the subject's number, so every tarball of CK+ splits alike and a new
cropping of the same sequences cannot leak a test subject into training."""


@dataclass(frozen=True)
class FaceSet:
    """One tarball of the shared data and what it is."""

    name: str
    tarball: str  # relative to the shared data folder
    description: str
    subjects: str | None = None
    """CK+ only: "train" keeps the training subjects, "test" the held-out ones (ckplus_held_out)."""


FACE_SETS = {
    face_set.name: face_set
    for face_set in (
        FaceSet("fer2013-train", "fer2013/train.tar.gz", "FER2013 Training split, histogram-equalized by its uploader"),
        FaceSet("fer2013-test", "fer2013/test.tar.gz", "FER2013 PublicTest + PrivateTest, unmodified"),
        FaceSet("fer2013-test-equalized", "fer2013/test_equalized.tar.gz",
                "FER2013 PublicTest + PrivateTest, equalized like the train split by the uploader"),
        FaceSet("ckplus-train", "ckplus/ck48.tar.gz",
                "CK+ last three peak frames of each sequence (no neutral), training subjects", "train"),
        FaceSet("ckplus-train-sequences", "ckplus/peak_neutral.tar.gz",
                "CK+ one peak frame and the first (neutral) frame of each sequence, training subjects", "train"),
        FaceSet("ckplus-test", "ckplus/ck48.tar.gz",
                "CK+ last three peak frames of each sequence (no neutral), held-out subjects", "test"),
        FaceSet("effectnet-train", "effectnet/train.tar.gz", "in-the-wild colour faces on black, 112x112"),
        FaceSet("effectnet-test", "effectnet/test.tar.gz", "in-the-wild colour faces on black, 112x112"),
    )
}


@dataclass(frozen=True)
class Faces:
    """Decoded images of one data set, in the tarball's order."""

    images: np.ndarray  # (N, 48, 48) uint8 gray
    labels: np.ndarray  # (N,) int64 class indices
    files: np.ndarray  # (N,) str, the entry names ("anger/PrivateTest_1054527.jpg")

    def __len__(self) -> int:
        return len(self.labels)

    def subset(self, indices: np.ndarray) -> "Faces":
        """The faces at `indices`, in that order."""
        return Faces(self.images[indices], self.labels[indices], self.files[indices])

    def where_file_contains(self, text: str) -> "Faces":
        """The faces whose entry name contains `text` (FER2013 marks its splits so: "PublicTest_")."""
        return self.subset(np.flatnonzero(np.char.find(self.files.astype(str), text) >= 0))


def ckplus_subject(file: str) -> int:
    """The subject number of a CK+ entry ("anger/S010_004_00000017.png" -> 10)."""
    name = file.rsplit("/", 1)[-1]
    if not (name[:1] == "S" and name[1:4].isdigit()):
        raise UserError(f"{file!r} is not a CK+ file name (S<subject>_<sequence>_<frame>)")
    return int(name[1:4])


def ckplus_held_out(file: str) -> bool:
    """Whether a CK+ entry's subject is held out for testing (CKPLUS_HOLD_OUT_EVERY)."""
    return ckplus_subject(file) % CKPLUS_HOLD_OUT_EVERY == 0


def face_set_key(name: str, data_dir: Path = SHARED_DATA_DIR) -> str:
    """What caches of the data set `name` (a key of FACE_SETS) are keyed by: its tarball's SHA-256, and for a
    CK+ split the side and the hold-out rule."""
    if name not in FACE_SETS:
        raise UserError(f"unknown data set {name!r}; known: {', '.join(FACE_SETS)}")
    face_set = FACE_SETS[name]
    tarball = data_dir / face_set.tarball
    if not tarball.is_file():
        raise UserError(f"{tarball} is missing; the data sets live in {data_dir} (see its README.md)")
    if face_set.subjects is None:
        return file_digest(tarball)
    return f"{file_digest(tarball)} {face_set.subjects} subjects of every {CKPLUS_HOLD_OUT_EVERY}"


def load_faces(name: str, data_dir: Path = SHARED_DATA_DIR, cache_dir: Path = DATA_CACHE_DIR) -> Faces:
    """The data set `name` (a key of FACE_SETS), decoded from its tarball or read from the cache."""
    face_set_cache_key = face_set_key(name, data_dir)
    classes = expression_classes()
    # The cache is valid for this exact tarball (its content), split and class order only.
    face_set = FACE_SETS[name]
    key = f"v{CACHE_VERSION} {face_set_cache_key} {' '.join(classes)}"
    cache = cache_dir / f"{name}.npz"
    if cache.is_file():
        with np.load(cache) as cached:
            if str(cached["key"]) == key:
                return Faces(cached["images"], cached["labels"], cached["files"])
    faces = _decode_tarball(data_dir / face_set.tarball, classes)
    if face_set.subjects is not None:
        held_out = np.array([ckplus_held_out(file) for file in faces.files])
        faces = faces.subset(np.flatnonzero(held_out == (face_set.subjects == "test")))
    save_npz(cache, key=key, images=faces.images, labels=faces.labels, files=faces.files)
    return faces


def _decode_tarball(tarball: Path, classes: tuple[str, ...]) -> Faces:
    images, labels, files = [], [], []
    with tarfile.open(tarball, "r:gz") as archive:
        for member in tqdm(archive, desc=f"decoding {tarball.name}", unit=" files", leave=False):
            if not member.isfile():
                continue
            folder = member.name.split("/")[0]
            if folder in LEFT_OUT_CLASSES:
                continue
            if folder not in classes:
                raise UserError(f"{tarball}: entry {member.name} is in {folder!r}, not one of {', '.join(classes)}")
            with Image.open(io.BytesIO(archive.extractfile(member).read())) as image:
                gray = image.convert("L")
            if gray.size != (IMAGE_SIZE, IMAGE_SIZE):
                gray = gray.resize((IMAGE_SIZE, IMAGE_SIZE), Image.Resampling.BILINEAR)
            images.append(np.asarray(gray))
            labels.append(classes.index(folder))
            files.append(member.name)
    if not images:
        raise UserError(f"{tarball} has no images of the classes {', '.join(classes)}")
    return Faces(np.stack(images), np.array(labels, dtype=np.int64), np.array(files))
