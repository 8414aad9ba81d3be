"""Photos for the viewer's browser test (tests/e2e/viewer.test.mjs), which runs this and then `exprgen transfer`.

    .venv/bin/python tests/python/viewer_photos.py OUT_DIR

Writes OUT_DIR/two-faces.png (two faces of the in-the-wild test set, the larger on the right, turned a
little), OUT_DIR/one-face.png and OUT_DIR/no-face.png (the backdrop alone), as PNG so that the browser and
Pillow decode the same pixels; and OUT_DIR/one-face.y4m, one-face.png as a one-frame video, which Chromium's
fake camera plays in a loop (`--use-file-for-fake-video-capture`); and OUT_DIR/bomb.png, a gray PNG of
20000x20000 pixels in under a megabyte (a decompression bomb). Exits 3 with the reason on stderr when
../shared/data is missing.
"""

import struct
import sys
import zlib
from pathlib import Path

from PIL import Image

sys.path.insert(0, str(Path(__file__).parent))

from face_photos import BACKGROUND, MissingDataError, faces, photo  # noqa: E402


def write_y4m(image: Image.Image, path: Path) -> None:
    """One frame of 4:2:0 YCbCr at full range (Y4M's C420jpeg, what Pillow's JPEG conversion gives)."""
    width, height = image.size
    y, cb, cr = image.convert("YCbCr").split()
    chroma = [plane.resize((width // 2, height // 2), Image.BOX).tobytes() for plane in (cb, cr)]
    header = f"YUV4MPEG2 W{width} H{height} F30:1 Ip A1:1 C420jpeg\n".encode()
    path.write_bytes(header + b"FRAME\n" + y.tobytes() + b"".join(chroma))


def write_bomb(path: Path, side: int = 20_000) -> None:
    """A valid PNG of side x side black gray pixels, compressed row by row (never held whole in memory)."""

    def chunk(kind: bytes, data: bytes) -> bytes:
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))

    compressor = zlib.compressobj(9)
    row = b"\0" * (side + 1)  # filter byte 0, then the row
    data = b"".join(compressor.compress(row) for _ in range(side)) + compressor.flush()
    header = struct.pack(">IIBBBBB", side, side, 8, 0, 0, 0, 0)  # 8-bit gray
    path.write_bytes(b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", header) + chunk(b"IDAT", data) + chunk(b"IEND", b""))


def main(out_dir: Path) -> None:
    out_dir.mkdir(parents=True, exist_ok=True)
    first, second, third = faces(3)
    photo([(first, 60, 140, 180, 0.0), (second, 330, 70, 270, -6.0)]).save(out_dir / "two-faces.png")
    one_face = photo([(third, 190, 100, 250, 5.0)])
    one_face.save(out_dir / "one-face.png")
    write_y4m(one_face, out_dir / "one-face.y4m")
    Image.new("RGB", (320, 240), BACKGROUND).save(out_dir / "no-face.png")
    write_bomb(out_dir / "bomb.png")


if __name__ == "__main__":
    try:
        main(Path(sys.argv[1]))
    except MissingDataError as error:
        print(error, file=sys.stderr)
        sys.exit(3)
