/**
 * The width and height an image file declares, read from its first bytes without decoding it, so that a
 * decompression bomb (a small file of a huge image) is refused before anything allocates its pixels, and
 * without an <img> load, which waits behind the page's other work.
 */

/** Enough for every header read here but a JPEG's, whose frame header may follow large metadata. */
const HEAD_BYTES = 64 * 1024;

const PNG_SIGNATURE = [0x89, 0x50, 0x4e, 0x47, 0x0d, 0x0a, 0x1a, 0x0a];

/**
 * @param {Blob} blob - An image file.
 * @returns {Promise<?{width: number, height: number}>} The size a PNG (IHDR), JPEG (SOFn), WebP (VP8, VP8L,
 *   VP8X) or GIF (logical screen) declares; null for another format, a file cut short of its size, or a size
 *   of zero (the decoder then says what is wrong).
 */
export async function declaredImageSize(blob) {
  const head = new Uint8Array(await blob.slice(0, HEAD_BYTES).arrayBuffer());
  if (startsWith(head, 0, PNG_SIGNATURE)) return png(head);
  if (startsWith(head, 0, [0xff, 0xd8])) return jpeg(blob, head);
  if (ascii(head, 0, 4) === 'RIFF' && ascii(head, 8, 4) === 'WEBP') return webp(head);
  if (ascii(head, 0, 6) === 'GIF87a' || ascii(head, 0, 6) === 'GIF89a') return gif(head);
  return null;
}

/** The IHDR chunk, which a PNG must have first: width and height, big-endian, at bytes 16 and 20. */
function png(head) {
  if (head.length < 24 || ascii(head, 12, 4) !== 'IHDR') return null;
  const view = viewOf(head);
  return size(view.getUint32(16), view.getUint32(20));
}

/** The logical screen, which every frame is drawn in: little-endian width and height at bytes 6 and 8. */
function gif(head) {
  if (head.length < 10) return null;
  const view = viewOf(head);
  return size(view.getUint16(6, true), view.getUint16(8, true));
}

/** The first chunk, at byte 12: a lossy (VP8), lossless (VP8L) or extended (VP8X) image's size. */
function webp(head) {
  const view = viewOf(head);
  const chunk = ascii(head, 12, 4);
  if (chunk === 'VP8X' && head.length >= 30) {
    // The canvas, each side less one in 24 bits.
    return size(uint24(head, 24) + 1, uint24(head, 27) + 1);
  }
  if (chunk === 'VP8L' && head.length >= 25 && head[20] === 0x2f) {
    // After the signature byte, 14 bits of width less one, then 14 of height less one.
    const bits = view.getUint32(21, true);
    return size((bits & 0x3fff) + 1, ((bits >>> 14) & 0x3fff) + 1);
  }
  if (chunk === 'VP8 ' && head.length >= 30 && startsWith(head, 23, [0x9d, 0x01, 0x2a])) {
    // A key frame's start code, then 14 bits of width and of height (the top two bits scale, not size).
    return size(view.getUint16(26, true) & 0x3fff, view.getUint16(28, true) & 0x3fff);
  }
  return null;
}

/**
 * A JPEG's markers up to its frame header (SOF0 to SOF15, not DHT, JPG or DAC, which share the range): each
 * segment's length says where the next begins. Segments past the head are read from the file as needed.
 */
async function jpeg(blob, head) {
  const bytes = async (offset, length) => (offset + length <= head.length
    ? head.subarray(offset, offset + length)
    : new Uint8Array(await blob.slice(offset, offset + length).arrayBuffer()));
  let offset = 2;
  for (;;) {
    const marker = await bytes(offset, 4);
    if (marker.length < 2 || marker[0] !== 0xff) return null;
    const code = marker[1];
    // A fill byte before the marker, or a marker that stands alone (TEM, RSTn): no length follows.
    if (code === 0xff) {
      offset += 1;
      continue;
    }
    if (code === 0x01 || (code >= 0xd0 && code <= 0xd7)) {
      offset += 2;
      continue;
    }
    // The end of the image, or the start of its scan, before any frame header: nothing declares the size.
    if (code === 0xd9 || code === 0xda || marker.length < 4) return null;
    if (code >= 0xc0 && code <= 0xcf && code !== 0xc4 && code !== 0xc8 && code !== 0xcc) {
      // The frame header: length, precision, then height and width, big-endian.
      const frame = await bytes(offset + 4, 5);
      if (frame.length < 5) return null;
      const view = viewOf(frame);
      return size(view.getUint16(3), view.getUint16(1));
    }
    offset += 2 + viewOf(marker).getUint16(2);
  }
}

function size(width, height) {
  return width > 0 && height > 0 ? { width, height } : null;
}

function viewOf(bytes) {
  return new DataView(bytes.buffer, bytes.byteOffset, bytes.byteLength);
}

function uint24(bytes, offset) {
  return bytes[offset] | (bytes[offset + 1] << 8) | (bytes[offset + 2] << 16);
}

function startsWith(bytes, offset, expected) {
  return bytes.length >= offset + expected.length && expected.every((byte, index) => bytes[offset + index] === byte);
}

function ascii(bytes, offset, length) {
  return bytes.length >= offset + length ? String.fromCharCode(...bytes.subarray(offset, offset + length)) : '';
}
