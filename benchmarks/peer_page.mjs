// A blank page of a made-up origin whose every request is answered from the filesystem: how the benchmarks
// run a peer's bundle and weights (from node_modules, as npm installed them) in Chromium, with no server and
// nothing fetched from anywhere else.
import { existsSync, readFileSync } from 'node:fs';
import { extname } from 'node:path';

/** The made-up origin the page is served from. */
export const PEER_ORIGIN = 'http://peer.local';

const CONTENT_TYPES = {
  '.png': 'image/png',
  '.jpg': 'image/jpeg',
  '.jpeg': 'image/jpeg',
  '.js': 'text/javascript',
  '.json': 'application/json',
  '.bin': 'application/octet-stream',
};

/**
 * Opens a page at `PEER_ORIGIN/`: `/` is a blank page; any other path is the file `fileOf` names for it
 * (404 where it names none or the file does not exist).
 *
 * @param {import('playwright-core').Browser | import('playwright-core').BrowserContext} browser
 * @param {function(string): (string|undefined)} fileOf - A request's pathname to an absolute file path.
 * @returns {Promise<import('playwright-core').Page>} The page, loaded.
 */
export async function openPeerPage(browser, fileOf) {
  const page = await browser.newPage();
  await page.route(`${PEER_ORIGIN}/**`, async (route) => {
    const { pathname } = new URL(route.request().url());
    if (pathname === '/') return route.fulfill({ contentType: 'text/html', body: '<!doctype html><title>peer</title>' });
    const file = fileOf(pathname);
    if (!file || !existsSync(file)) return route.fulfill({ status: 404, body: '' });
    const contentType = CONTENT_TYPES[extname(file).toLowerCase()] ?? 'application/octet-stream';
    return route.fulfill({ contentType, body: readFileSync(file) });
  });
  await page.goto(`${PEER_ORIGIN}/`);
  return page;
}
