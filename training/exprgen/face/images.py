"""Photos as users have them, decoded to the RGBA pixels a browser canvas would give.

EXIF orientation is applied; every mode (gray, palette, RGB, RGBA, CMYK, 16-bit) becomes 8-bit RGBA; only
formats browsers decode too are read, so Python and the browser see the same photos. Anything else (not an
image, truncated, over the pixel limit) is an `ImageError` whose message names the fix.
"""

import io
import warnings
from pathlib import Path

import numpy as np
from PIL import Image, ImageOps

from exprgen_core.errors import UserError

FORMATS = ("JPEG", "PNG", "WEBP", "GIF", "BMP")
# 50 megapixels: more than any phone camera gives; a larger image is far more likely a decompression bomb
# (a few KB of file that decodes to gigabytes) than a face photo, and the detector sees 128x128 anyway.
MAX_PIXELS = 50_000_000
# Larger files are refused before they are read; a 50-megapixel photo is well under this.
MAX_BYTES = 200_000_000


class ImageError(UserError):
    """An input that is not a photo this pipeline can read."""


def load_image(source: str | Path | bytes, max_pixels: int = MAX_PIXELS) -> np.ndarray:
    """Decode a photo file (a path, or its bytes) to an (H, W, 4) uint8 RGBA array, upright."""
    name = "the image" if isinstance(source, bytes) else str(source)
    if isinstance(source, bytes):
        data = source
    else:
        try:
            size = Path(source).stat().st_size
            if size > MAX_BYTES:
                raise ImageError(f"{name} is {size / 1e6:.0f} MB, over the limit of {MAX_BYTES / 1e6:.0f} MB; "
                                 "scale it down or compress it")
            data = Path(source).read_bytes()
        except OSError as error:
            raise ImageError(f"cannot read {name}: {error.strerror}; check the path") from error
    if not data:
        raise ImageError(f"{name} is empty; give a JPEG, PNG or WebP photo")
    with warnings.catch_warnings():
        # Pillow warns at 89 megapixels and refuses at twice that; the limit checked below is lower.
        warnings.simplefilter("ignore", Image.DecompressionBombWarning)
        try:
            image = Image.open(io.BytesIO(data), formats=FORMATS)
        except Image.DecompressionBombError as error:
            raise ImageError(f"{name} is too large to decode safely ({error}); scale it down") from error
        except Image.UnidentifiedImageError as error:
            raise ImageError(f"{name} is not a JPEG, PNG, WebP, GIF or BMP image; give a photo in one of "
                             "those formats") from error
        except Exception as error:  # a known format whose header is broken: Pillow raises many types
            raise ImageError(f"{name} has a broken header ({error}); export the photo again") from error
    width, height = image.size
    if width * height > max_pixels:
        raise ImageError(f"{name} is {width}x{height} pixels, over the limit of {max_pixels / 1e6:g} megapixels; "
                         "scale it down")
    try:
        image.load()
        image = ImageOps.exif_transpose(image)
        return to_rgba(image)
    except Exception as error:  # truncated or corrupt data surfaces here, as any of Pillow's error types
        raise ImageError(f"{name} is truncated or corrupt ({error}); export the photo again") from error


def to_rgba(image: Image.Image) -> np.ndarray:
    """Any Pillow mode as (H, W, 4) uint8 RGBA; 16-bit gray (modes I and I;16) is rescaled, not clipped."""
    if image.mode in ("I", "I;16", "I;16B", "I;16L", "I;16N"):
        # 16-bit PNGs open in these modes; Pillow's own conversion to 8 bits clips at 255 instead of scaling.
        levels = np.asarray(image).astype(np.int64)
        gray = np.clip((levels * 255 + 32767) // 65535, 0, 255).astype(np.uint8)
        image = Image.fromarray(gray)
    return np.asarray(image.convert("RGBA"), dtype=np.uint8).copy()
