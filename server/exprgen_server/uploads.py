"""Checking uploaded images: a size cap, the real type from the content (Pillow), a pixel cap before any
decoding (the decompression-bomb guard), then a full decode (and for PNG every chunk to IEND) so a truncated
or corrupt file is refused."""

import hashlib
import io
import warnings
from dataclasses import dataclass

from fastapi import UploadFile
from PIL import Image, ImageOps, UnidentifiedImageError

MEDIA_TYPES = {"PNG": "image/png", "JPEG": "image/jpeg", "WEBP": "image/webp"}


class UploadRejected(ValueError):
    """An upload that is not an acceptable image; the message names the field and says why."""


@dataclass(frozen=True)
class CheckedImage:
    data: bytes
    media_type: str
    width: int
    height: int
    sha256: str
    pixel_sha256: str


def pixel_digest(image: Image.Image) -> str:
    """SHA-256 of the picture as a viewer shows it (EXIF orientation applied, RGB) and its size: the same for
    a photo saved again with other metadata or another lossless encoding."""
    shown = ImageOps.exif_transpose(image).convert("RGB")
    digest = hashlib.sha256(f"{shown.width}x{shown.height}:".encode())
    digest.update(shown.tobytes())
    return digest.hexdigest()


def check_image(upload: UploadFile, field: str, *, max_bytes: int, max_pixels: int) -> CheckedImage:
    data = upload.file.read(max_bytes + 1)
    if len(data) > max_bytes:
        raise UploadRejected(f"{field}: the file is larger than the limit of {max_bytes} bytes")
    if not data:
        raise UploadRejected(f"{field}: the file is empty")
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("error", Image.DecompressionBombWarning)
            with Image.open(io.BytesIO(data)) as image:
                kind, (width, height) = image.format, image.size
                if kind not in MEDIA_TYPES:
                    raise UploadRejected(f"{field}: a {kind} image; only PNG, JPEG and WebP are accepted")
                if width * height > max_pixels:
                    raise UploadRejected(
                        f"{field}: {width}x{height} pixels is more than the limit of {max_pixels} pixels"
                    )
                image.load()
                pixels = pixel_digest(image)
            if kind == "PNG":
                # Decoding stops after the pixels; the chunks after them (to IEND) and every CRC are checked
                # here, so a file cut after its pixels is refused as JPEG and WebP ones are by load().
                with Image.open(io.BytesIO(data)) as again:
                    again.verify()
    except UnidentifiedImageError:
        raise UploadRejected(f"{field}: not an image (only PNG, JPEG and WebP are accepted)") from None
    except (Image.DecompressionBombError, Image.DecompressionBombWarning):
        raise UploadRejected(f"{field}: the image claims more pixels than can be decoded safely") from None
    except (OSError, SyntaxError, ValueError) as error:
        if isinstance(error, UploadRejected):
            raise
        raise UploadRejected(f"{field}: the image is truncated or corrupt ({error})") from None
    return CheckedImage(data, MEDIA_TYPES[kind], width, height, hashlib.sha256(data).hexdigest(), pixels)
