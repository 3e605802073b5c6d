/**
 * The orthographic view as a PNG for an elevation drawing (docs/viewer.md): its scale, pixels per
 * metre (or per scene unit when the asset is unscaled), is in the file name and in a PNG `tEXt`
 * chunk, so the image can be traced at 1:N without the viewer. Only an orthographic view has one
 * scale for the whole image; a perspective view is refused.
 */

import type { ScaleInfo } from './units';
import type { Viewer } from './viewer';

/** The keyword of the scale's tEXt chunk (`px_per_unit` when the asset is unscaled). */
export const PNG_KEY = 'px_per_metre';
export const MAX_EXPORT = 8192;

export interface Snapshot {
  blob: Blob;
  name: string;
  width: number;
  height: number;
  /** Pixels per world unit of the image. */
  pxPerUnit: number;
  /** Pixels per metre, null when the asset is unscaled. */
  pxPerMetre: number | null;
}

let crcTable: Uint32Array | null = null;

/** CRC-32 of PNG chunks (ISO 3309, polynomial 0xEDB88320). */
export function crc32(bytes: Uint8Array): number {
  if (!crcTable) {
    crcTable = new Uint32Array(256);
    for (let n = 0; n < 256; n++) {
      let c = n;
      for (let k = 0; k < 8; k++) c = c & 1 ? 0xedb88320 ^ (c >>> 1) : c >>> 1;
      crcTable[n] = c >>> 0;
    }
  }
  let c = 0xffffffff;
  for (const b of bytes) c = crcTable[(c ^ b) & 0xff] ^ (c >>> 8);
  return (c ^ 0xffffffff) >>> 0;
}

/** `png` with a `tEXt` chunk `keyword`\0`text` (Latin-1) right after its IHDR chunk. */
export function withTextChunk(png: Uint8Array, keyword: string, text: string): Uint8Array {
  const sig = [137, 80, 78, 71, 13, 10, 26, 10];
  if (png.length < 33 || sig.some((b, i) => png[i] !== b)) throw new Error('not a PNG');
  const body = new TextEncoder().encode(`tEXt${keyword}\0${text}`); // ASCII only here
  const chunk = new Uint8Array(12 + body.length - 4);
  const dv = new DataView(chunk.buffer);
  dv.setUint32(0, body.length - 4);
  chunk.set(body, 4);
  dv.setUint32(chunk.length - 4, crc32(body));
  const end = 8 + 25; // signature + IHDR (length, type, 13 bytes, crc)
  const out = new Uint8Array(png.length + chunk.length);
  out.set(png.subarray(0, end), 0);
  out.set(chunk, end);
  out.set(png.subarray(end), end + chunk.length);
  return out;
}

function dataUrlBytes(url: string): Uint8Array {
  const bin = atob(url.slice(url.indexOf(',') + 1));
  const out = new Uint8Array(bin.length);
  for (let i = 0; i < bin.length; i++) out[i] = bin.charCodeAt(i);
  return out;
}

/**
 * The current orthographic view drawn at `width × height` pixels (default: the view's drawing
 * buffer) as a PNG with its scale. `label` starts the file name (`front-512.3px-per-m.png`).
 * Throws, with what to do, for a perspective view or a size under 1 px (a hidden view) or over
 * `MAX_EXPORT`; nothing is made then.
 */
export function orthoSnapshot(viewer: Viewer, scale: ScaleInfo, label: string,
  size?: { width: number; height: number }): Snapshot {
  const half = viewer.orthoHalfHeight();
  if (half === null) throw new Error('Only an orthographic view has one scale: choose front, side or top first. Nothing was exported.');
  const [nw, nh] = viewer.naturalBufferSize();
  const width = size ? size.width : nw;
  const height = size ? size.height : nh;
  if (!(Number.isInteger(width) && Number.isInteger(height) && width >= 1 && height >= 1)) {
    throw new Error(`The export would be ${width} × ${height} px: show the view (or give a width and height of at least 1 px). Nothing was exported.`);
  }
  if (width > MAX_EXPORT || height > MAX_EXPORT) {
    throw new Error(`${width} × ${height} px is over the ${MAX_EXPORT} px limit: ask for a smaller image. Nothing was exported.`);
  }
  const pxPerUnit = height / (2 * half);
  const mpu = scale.metres_per_unit;
  const pxPerMetre = mpu ? pxPerUnit / mpu : null;
  const url = viewer.renderAt(width, height, () => viewer.canvas.toDataURL('image/png'));
  const key = pxPerMetre === null ? 'px_per_unit' : PNG_KEY;
  const value = pxPerMetre ?? pxPerUnit;
  const png = withTextChunk(dataUrlBytes(url), key, value.toPrecision(10));
  const name = `${label}-${value.toFixed(1)}px-per-${pxPerMetre === null ? 'unit' : 'm'}.png`;
  return { blob: new Blob([png as BlobPart], { type: 'image/png' }), name, width, height, pxPerUnit, pxPerMetre };
}
