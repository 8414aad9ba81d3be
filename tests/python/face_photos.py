"""Test photos for the face pipeline, made at test time from the research data sets in ../shared/data.

Those images are research-only and never committed; here they are read from their archives, upscaled and
pasted onto larger canvases, so the tests see photos with faces where the test put them.
"""

import functools
import io
import struct
import tarfile
import zlib

import numpy as np
import pytest
from PIL import Image

from exprgen.data.expressions import FACE_SETS
from exprgen_core.paths import SHARED_DATA_DIR, SHARED_DIR

DATA_DIR = SHARED_DIR / "data"
BACKGROUND = (96, 112, 128)


class MissingDataError(RuntimeError):
    """The face tests need ../shared/data, which CI and the developers' machines have."""


def require_data() -> None:
    if not (DATA_DIR / "effectnet" / "test.tar.gz").is_file() or not (DATA_DIR / "fer2013" / "test.tar.gz").is_file():
        raise MissingDataError(
            f"the face tests need the research data sets in {DATA_DIR} (effectnet/test.tar.gz, "
            "fer2013/test.tar.gz; CI has them beside the checkout): they are missing"
        )


# For the training tests: skipped, not failed, where the research data sets are absent.
needs_data = pytest.mark.skipif(
    not (SHARED_DATA_DIR / FACE_SETS["fer2013-train"].tarball).is_file(),
    reason=f"the research data sets are not in {SHARED_DATA_DIR}",
)


@functools.cache
def _archive_members(archive: str) -> tuple[str, ...]:
    with tarfile.open(DATA_DIR / archive) as tar:
        return tuple(sorted(member.name for member in tar.getmembers() if member.isfile()))


def data_images(archive: str, count: int, every: int = 1) -> list[Image.Image]:
    """`count` images of an archive (e.g. "effectnet/test.tar.gz"), every `every`-th by sorted name."""
    require_data()
    names = _archive_members(archive)[::every][:count]
    with tarfile.open(DATA_DIR / archive) as tar:
        return [Image.open(io.BytesIO(tar.extractfile(name).read())).convert("RGB") for name in names]


def faces(count: int) -> list[Image.Image]:
    """Colour faces from the in-the-wild test set (112x112, cut out on black), spread over its classes."""
    return data_images("effectnet/test.tar.gz", count, every=97)


def labelled_face(expression: str) -> Image.Image:
    """The first face of the in-the-wild test set labelled `expression` (its archive has a folder per class)."""
    require_data()
    archive = "effectnet/test.tar.gz"
    name = next(member for member in _archive_members(archive) if member.startswith(f"{expression}/"))
    with tarfile.open(DATA_DIR / archive) as tar:
        return Image.open(io.BytesIO(tar.extractfile(name).read())).convert("RGB")


def photo(placements: list[tuple[Image.Image, int, int, int, float]], size=(640, 480)) -> Image.Image:
    """An RGB photo with each (face, x, y, side, degrees) pasted at (x, y), scaled to side, turned
    counter-clockwise by degrees around its centre."""
    canvas = Image.new("RGBA", size, BACKGROUND + (255,))
    for image, x, y, side, degrees in placements:
        scaled = image.convert("RGBA").resize((side, side), Image.BICUBIC)
        turned = scaled.rotate(degrees, resample=Image.BICUBIC, expand=True)
        offset = (turned.width - side) // 2
        canvas.alpha_composite(turned, (x - offset, y - offset))
    return canvas.convert("RGB")


def png(width: int, height: int, bit_depth: int, color_type: int, raw_rows: bytes) -> bytes:
    """A PNG written by hand (Pillow writes neither 16-bit RGB nor lying headers): raw_rows are the
    filtered scanlines, each starting with its filter byte."""

    def chunk(kind: bytes, data: bytes) -> bytes:
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))

    header = struct.pack(">IIBBBBB", width, height, bit_depth, color_type, 0, 0, 0)
    return b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", header) + chunk(b"IDAT", zlib.compress(raw_rows)) + chunk(b"IEND", b"")


def png_16bit_rgb(rgb: np.ndarray) -> bytes:
    """8-bit RGB pixels as a 16-bit-per-channel PNG (each level times 257, so 8 bits map back exactly)."""
    height, width, _ = rgb.shape
    rows = (rgb.astype(">u2") * 257).reshape(height, width * 3)
    return png(width, height, 16, 2, b"".join(b"\x00" + row.tobytes() for row in rows))
