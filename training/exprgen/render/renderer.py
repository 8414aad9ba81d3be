"""Renders characters at given rigs with the viewer's own three.js stage, in headless Chromium."""

from __future__ import annotations

import base64
import io
import posixpath
import re
from collections.abc import Iterator, Mapping, Sequence
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from types import TracebackType
from urllib.parse import unquote, urlsplit

import numpy as np
from PIL import Image
from playwright.sync_api import Browser, Error as PlaywrightError, Page, Playwright, Route, sync_playwright

from exprgen_core import paths
from exprgen_core.errors import UserError

CHROMIUM = "/usr/bin/chromium"
# SwiftShader (software WebGL) on a machine without a GPU; nothing that phones home or updates itself.
CHROMIUM_ARGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
]

# The page is served on a made-up origin through `page.route`, answered from web/dist and models/ in this
# process: no port to pick or leak, no server process to start or wait for, nothing listening on the
# machine, and the renderer works without the FastAPI app. The origin only has to be one the page never
# reaches for real.
ORIGIN = "http://exprgen-render.invalid"

# Pixels per round trip to the page (32 frames at 128 x 128, 2 MiB of RGBA): large enough that the call's
# overhead is small, small enough that PNG encoding of one batch overlaps the drawing of the next.
MAX_BATCH_PIXELS = 32 * 128 * 128

# Fast zlib level: rendered frames are smooth images that compress nearly as well at level 1 as at 6,
# and encoding is a large share of the time per image.
PNG_COMPRESS_LEVEL = 1


class _Driver:
    """One Playwright driver per process, shared by every open renderer: the sync API allows only one
    per thread, and each renderer still gets a browser of its own."""

    playwright: Playwright | None = None
    users = 0

    @classmethod
    def acquire(cls) -> Playwright:
        if cls.playwright is None:
            cls.playwright = sync_playwright().start()
        cls.users += 1
        return cls.playwright

    @classmethod
    def release(cls) -> None:
        cls.users -= 1
        if cls.users == 0 and cls.playwright is not None:
            cls.playwright.stop()
            cls.playwright = None


class CharacterRenderer:
    """Headless Chromium showing `web/dist/render.html`, which draws through the viewer's CharacterStage.

    Use it as a context manager, or call `open()` and `close()`::

        with CharacterRenderer() as renderer:
            [png] = renderer.render("mira", [{"jawOpen": 0.5}], size=256)
    """

    def __init__(
        self,
        web_dist: Path = paths.WEB_DIST_DIR,
        models_dir: Path = paths.MODELS_DIR,
        antialias: bool = True,
    ) -> None:
        """`antialias=False` skips the viewer's FXAA pass: jagged edges, a little faster; the default is the
        viewer's look."""
        self.web_dist = Path(web_dist)
        self.models_dir = Path(models_dir)
        self.antialias = antialias
        self._playwright: Playwright | None = None
        self._browser: Browser | None = None
        self._page: Page | None = None
        self._loaded: tuple[tuple[str, str], int] | None = None
        self._page_errors: list[str] = []

    def __enter__(self) -> CharacterRenderer:
        return self.open()

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        traceback: TracebackType | None,
    ) -> None:
        self.close()

    def open(self) -> CharacterRenderer:
        """Starts Chromium and loads the render page.

        Raises UserError when the web app is not built or Chromium is missing.
        """
        if self._page is not None:
            return self
        render_page = self.web_dist / "render.html"
        if not render_page.is_file():
            raise UserError(f"the web app is not built ({render_page} is missing); run `npm run build` (or `npm start`)")
        if not Path(CHROMIUM).is_file():
            raise UserError(f"{CHROMIUM} is missing; install Debian's chromium (`npm test` does it)")
        self._playwright = _Driver.acquire()
        try:
            self._browser = self._playwright.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS)
            self._page = self._browser.new_page()
            self._page.on("pageerror", lambda error: self._page_errors.append(str(error)))
            self._page.route(f"{ORIGIN}/**", self._serve)
            self._page.goto(f"{ORIGIN}/render.html?antialias={int(self.antialias)}")
            self._page.wait_for_function("() => window.exprgenRender !== undefined")
        except BaseException:
            self.close()
            raise
        if self._page_errors:
            message = "; ".join(self._page_errors)
            self.close()
            raise RuntimeError(f"the render page failed to start: {message}")
        return self

    def close(self) -> None:
        """Closes Chromium. The renderer can be opened again."""
        if self._browser is not None:
            self._browser.close()
        if self._playwright is not None:
            _Driver.release()
        self._playwright = self._browser = self._page = None
        self._loaded = None

    def load(self, character: str, size: int) -> list[str]:
        """Puts a character on stage at `size` x `size` pixels; returns its rig parameter names in order.

        Raises UserError for an unknown character (listing the known ones) or a file that does not load.
        """
        return self._load(("load", character), size)

    def load_file(self, path: Path, size: int) -> list[str]:
        """Puts a character file under models_dir that the manifest does not list (a user's avatar: an
        ARKit-named head, a VRM) on stage as the viewer's file panel opens one, in the model's own view;
        returns its parameter names (a VRM's expressions, a glTF's morph targets).

        Raises UserError for a path outside models_dir or a file that does not load.
        """
        return self._load(("loadFile", self._file_url(path)), size)

    def _load(self, source: tuple[str, str], size: int) -> list[str]:
        """`source`: the harness method ("load" or "loadFile") and its argument (a name or a URL)."""
        page = self._require_page()
        if not isinstance(size, int) or size < 1:
            raise UserError(f"size must be a positive whole number of pixels, got {size!r}")
        method, argument = source
        try:
            loaded = page.evaluate(f"([argument, size]) => window.exprgenRender.{method}(argument, size)",
                                   [argument, size])
        except PlaywrightError as error:
            raise UserError(_page_message(error)) from error
        self._loaded = (source, size)
        return loaded["parameters"]

    def _file_url(self, path: Path) -> str:
        """The URL the page fetches `path` (under models_dir) from."""
        file = Path(path).resolve()
        root = self.models_dir.resolve()
        if not file.is_relative_to(root):
            raise UserError(f"the renderer serves files under {root} only, not {path}; copy the file there")
        return f"{ORIGIN}/models/{file.relative_to(root).as_posix()}"

    def render_frames(self, character: str, rigs: Sequence[Mapping[str, float]], size: int) -> np.ndarray:
        """Renders one frame per rig: an array of shape (len(rigs), size, size, 3), uint8 sRGB, top row first.

        A rig maps parameter names to values in [0, 1]; missing parameters are 0. Raises UserError for a
        bad rig, naming its index and the problem.
        """
        return self._frames(("load", character), rigs, size)

    def render_file_frames(self, path: Path, rigs: Sequence[Mapping[str, float]], size: int) -> np.ndarray:
        """`render_frames` for a file under models_dir (see `load_file`): a VRM's rigs are its expression
        weights, an ARKit head's its shapes' weights."""
        return self._frames(("loadFile", self._file_url(path)), rigs, size)

    def _frames(self, source: tuple[str, str], rigs: Sequence[Mapping[str, float]], size: int) -> np.ndarray:
        frames = np.empty((len(rigs), size, size, 3), dtype=np.uint8)
        start = 0
        for batch in self._frame_batches(source, rigs, size):
            frames[start : start + len(batch)] = batch
            start += len(batch)
        return frames

    def render(self, character: str, rigs: Sequence[Mapping[str, float]], size: int = 256) -> list[bytes]:
        """Renders one PNG per rig (RGB, `size` x `size`). See `render_frames`."""
        return list(self.iter_render(character, rigs, size))

    def iter_render(self, character: str, rigs: Sequence[Mapping[str, float]], size: int = 256) -> Iterator[bytes]:
        """Like `render`, one PNG at a time as batches finish, so a caller can write files as they come."""
        # PNG encoding (zlib, which lets go of the GIL) of one batch runs in a thread while the page draws
        # the next one and the caller handles the one before.
        with ThreadPoolExecutor(max_workers=1) as encoder:
            pending = None
            for batch in self._frame_batches(("load", character), rigs, size):
                encoding = encoder.submit(_encode_batch, batch)
                if pending is not None:
                    yield from pending.result()
                pending = encoding
            if pending is not None:
                yield from pending.result()

    def _frame_batches(self, source: tuple[str, str], rigs: Sequence[Mapping[str, float]], size: int
                       ) -> Iterator[np.ndarray]:
        """Frames of `rigs` of `source` (see `_load`) one page round trip at a time: arrays (batch, size, size,
        3), top row first."""
        page = self._require_page()
        if self._loaded != (source, size):
            self._load(source, size)
        batch = max(1, MAX_BATCH_PIXELS // (size * size))
        for start in range(0, len(rigs), batch):
            chunk = [dict(rig) for rig in rigs[start : start + batch]]
            try:
                encoded = page.evaluate("([rigs, first]) => window.exprgenRender.render(rigs, first)", [chunk, start])
            except PlaywrightError as error:
                raise UserError(_page_message(error)) from error
            rgba = np.frombuffer(base64.b64decode(encoded), dtype=np.uint8).reshape(len(chunk), size, size, 4)
            # WebGL reads rows bottom first.
            yield rgba[:, ::-1, :, :3]

    def _require_page(self) -> Page:
        if self._page is None:
            raise RuntimeError("CharacterRenderer: call open() (or use it in a with block) before rendering")
        return self._page

    def _serve(self, route: Route) -> None:
        path = posixpath.normpath(unquote(urlsplit(route.request.url).path))
        if path.startswith("/models/"):
            root, relative = self.models_dir, path.removeprefix("/models/")
        else:
            root, relative = self.web_dist, path.lstrip("/")
        file = (root / relative).resolve()
        if file.is_file() and file.is_relative_to(root.resolve()):
            route.fulfill(path=file)
        else:
            route.fulfill(status=404, body=f"not found: {path}")


def _encode_batch(frames: np.ndarray) -> list[bytes]:
    return [encode_png(frame) for frame in frames]


def encode_png(frame: np.ndarray) -> bytes:
    """PNG bytes of an (height, width, 3) uint8 frame."""
    out = io.BytesIO()
    Image.fromarray(frame).save(out, format="PNG", compress_level=PNG_COMPRESS_LEVEL)
    return out.getvalue()


def _page_message(error: PlaywrightError) -> str:
    """The page's own error message (e.g. `CharacterModel: ...`) without Playwright's wrapping
    (`Page.evaluate: RangeError: ...`) or the stack."""
    first_line = error.message.split("\n", 1)[0]
    return re.sub(r"^(?:Page\.evaluate: )?(?:[A-Za-z]*Error: )?", "", first_line)
