"""Photos for the viewer's browser test (tests/e2e/viewer.test.mjs), which runs this and then `exprgen transfer`.

    .venv/bin/python tests/python/viewer_photos.py OUT_DIR

Writes OUT_DIR/two-faces.png (two faces of the in-the-wild test set, the larger on the right, turned a
little), OUT_DIR/one-face.png and OUT_DIR/no-face.png (the backdrop alone), as PNG so that the browser and
Pillow decode the same pixels; and OUT_DIR/one-face.y4m, one-face.png as a one-frame video, which Chromium's
fake camera plays in a loop (`--use-file-for-fake-video-capture`). Exits 3 with the reason on stderr when
../shared/data is missing.
"""

import sys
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


def main(out_dir: Path) -> None:
    out_dir.mkdir(parents=True, exist_ok=True)
    first, second, third = faces(3)
    photo([(first, 60, 140, 180, 0.0), (second, 330, 70, 270, -6.0)]).save(out_dir / "two-faces.png")
    one_face = photo([(third, 190, 100, 250, 5.0)])
    one_face.save(out_dir / "one-face.png")
    write_y4m(one_face, out_dir / "one-face.y4m")
    Image.new("RGB", (320, 240), BACKGROUND).save(out_dir / "no-face.png")


if __name__ == "__main__":
    try:
        main(Path(sys.argv[1]))
    except MissingDataError as error:
        print(error, file=sys.stderr)
        sys.exit(3)
