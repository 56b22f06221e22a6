// Minimal PNG decoder (8-bit greyscale/RGB/RGBA, with or without alpha, non-interlaced): all
// the e2e test needs to look at screenshots and canvas read-backs. Uses node's zlib.
import { inflateSync } from 'node:zlib';

const SIG = [137, 80, 78, 71, 13, 10, 26, 10];

export function decodePng(buf) {
  for (let i = 0; i < 8; i++) if (buf[i] !== SIG[i]) throw new Error('not a PNG');
  let off = 8;
  let width = 0;
  let height = 0;
  let depth = 0;
  let ctype = 0;
  let interlace = 0;
  const idat = [];
  while (off + 8 <= buf.length) {
    const len = buf.readUInt32BE(off);
    const type = buf.toString('latin1', off + 4, off + 8);
    const data = buf.subarray(off + 8, off + 8 + len);
    off += 12 + len;
    if (type === 'IHDR') {
      width = data.readUInt32BE(0);
      height = data.readUInt32BE(4);
      depth = data[8];
      ctype = data[9];
      interlace = data[12];
    } else if (type === 'IDAT') idat.push(data);
    else if (type === 'IEND') break;
  }
  const channels = { 0: 1, 2: 3, 4: 2, 6: 4 }[ctype];
  if (depth !== 8 || !channels || interlace !== 0) {
    throw new Error(`unsupported PNG (bit depth ${depth}, colour type ${ctype}, interlace ${interlace})`);
  }
  const raw = inflateSync(Buffer.concat(idat));
  const stride = width * channels;
  const out = new Uint8Array(width * height * 4);
  const prev = new Uint8Array(stride);
  const cur = new Uint8Array(stride);
  for (let y = 0; y < height; y++) {
    const base = y * (stride + 1);
    const filter = raw[base];
    for (let x = 0; x < stride; x++) {
      const v = raw[base + 1 + x];
      const a = x >= channels ? cur[x - channels] : 0;
      const b = prev[x];
      const c = x >= channels ? prev[x - channels] : 0;
      let r;
      switch (filter) {
        case 0: r = v; break;
        case 1: r = v + a; break;
        case 2: r = v + b; break;
        case 3: r = v + ((a + b) >> 1); break;
        case 4: {
          const p = a + b - c;
          const pa = Math.abs(p - a);
          const pb = Math.abs(p - b);
          const pc = Math.abs(p - c);
          r = v + (pa <= pb && pa <= pc ? a : pb <= pc ? b : c);
          break;
        }
        default: throw new Error(`bad PNG filter ${filter} on row ${y}`);
      }
      cur[x] = r & 255;
    }
    for (let x = 0; x < width; x++) {
      const o = (y * width + x) * 4;
      const i = x * channels;
      if (channels >= 3) {
        out[o] = cur[i];
        out[o + 1] = cur[i + 1];
        out[o + 2] = cur[i + 2];
        out[o + 3] = channels === 4 ? cur[i + 3] : 255;
      } else {
        out[o] = out[o + 1] = out[o + 2] = cur[i];
        out[o + 3] = channels === 2 ? cur[i + 1] : 255;
      }
    }
    prev.set(cur);
  }
  return { width, height, data: out };
}

/** Distinct colours (5 bits per channel) and the standard deviation of luminance. */
export function imageStats(img) {
  const seen = new Set();
  let s = 0;
  let s2 = 0;
  const n = img.width * img.height;
  const d = img.data;
  for (let i = 0; i < n; i++) {
    const r = d[4 * i];
    const g = d[4 * i + 1];
    const b = d[4 * i + 2];
    seen.add(((r >> 3) << 10) | ((g >> 3) << 5) | (b >> 3));
    const l = 0.2126 * r + 0.7152 * g + 0.0722 * b;
    s += l;
    s2 += l * l;
  }
  const mean = s / n;
  return { colours: seen.size, lumaStd: Math.sqrt(Math.max(0, s2 / n - mean * mean)), width: img.width, height: img.height };
}

/** Fraction of pixels whose colour differs by more than tol in any channel. */
export function diffFraction(a, b, tol = 16) {
  if (a.width !== b.width || a.height !== b.height) return 1;
  const n = a.width * a.height;
  let k = 0;
  for (let i = 0; i < n; i++) {
    const o = 4 * i;
    if (
      Math.abs(a.data[o] - b.data[o]) > tol ||
      Math.abs(a.data[o + 1] - b.data[o + 1]) > tol ||
      Math.abs(a.data[o + 2] - b.data[o + 2]) > tol
    ) k++;
  }
  return k / n;
}
