// Reader for dynfly's replay format (docs/replay.md): JSON Lines, a header line, one "frame"
// record per sensor frame, and an "end" record last. The whole file is parsed once, and each
// frame is turned into compact typed arrays so that a 30 s flight (tens of MB of JSON) does
// not stay in memory as millions of small JS arrays.
//
// Pure JS without DOM access, so node can use it too (the tests do).

export const FORMAT = 'dynfly-replay';
export const SUPPORTED_VERSION = 1;

/** A replay that cannot be shown at all; the message is meant for the user. */
export class ReplayError extends Error {
  constructor(message) {
    super(message);
    this.name = 'ReplayError';
  }
}

const isNum = (x) => typeof x === 'number' && Number.isFinite(x);

function vec(a, n) {
  if (!Array.isArray(a) || a.length < n) return null;
  const out = new Array(n);
  for (let i = 0; i < n; i++) {
    if (!isNum(a[i])) return null;
    out[i] = a[i];
  }
  return out;
}

/** A list of [x, y, z] as a flat Float32Array; invalid entries are dropped. */
function polyline(a) {
  if (!Array.isArray(a)) return new Float32Array(0);
  const out = new Float32Array(a.length * 3);
  let n = 0;
  for (const p of a) {
    if (Array.isArray(p) && isNum(p[0]) && isNum(p[1]) && isNum(p[2])) {
      out[n++] = p[0];
      out[n++] = p[1];
      out[n++] = p[2];
    }
  }
  return n === out.length ? out : out.slice(0, n);
}

/** Short, readable form of a JSON.parse error. */
export function describeJsonError(err) {
  const m = String((err && err.message) || err);
  if (/end of JSON|Unterminated|Unexpected end/i.test(m)) return 'unexpected end of JSON';
  return m.replace(/\s+/g, ' ').slice(0, 160);
}

function compilePoints(a) {
  const n = Array.isArray(a) ? a.length : 0;
  const pos = new Float32Array(n * 3);
  const label = new Uint8Array(n);
  const truth = new Uint8Array(n);
  let k = 0;
  for (let i = 0; i < n; i++) {
    const p = a[i];
    if (!Array.isArray(p) || !isNum(p[0]) || !isNum(p[1]) || !isNum(p[2])) continue;
    pos[3 * k] = p[0];
    pos[3 * k + 1] = p[1];
    pos[3 * k + 2] = p[2];
    const l = p[3];
    label[k] = l === 1 || l === 2 ? l : 0;
    truth[k] = p[4] === 1 ? 1 : 0;
    k++;
  }
  if (k === n) return { count: n, pos, label, truth };
  return { count: k, pos: pos.slice(0, 3 * k), label: label.slice(0, k), truth: truth.slice(0, k) };
}

function compileTracks(a) {
  if (!Array.isArray(a)) return [];
  const out = [];
  for (const t of a) {
    if (!t || typeof t !== 'object') continue;
    const center = vec(t.center, 3);
    if (!center) continue;
    const half = vec(t.half_size, 3) || [0.2, 0.2, 0.2];
    out.push({
      id: isNum(t.id) ? t.id : -1,
      center,
      half,
      v: vec(t.v, 3),
      motion: isNum(t.motion) ? t.motion : 0,
      pred: polyline(t.prediction),
    });
  }
  return out;
}

function compileObjects(a) {
  if (!Array.isArray(a)) return [];
  const out = [];
  for (const o of a) {
    if (!o || typeof o !== 'object') continue;
    const center = vec(o.center, 3);
    if (!center) continue;
    out.push({ id: o.id, center, v: vec(o.v, 3) });
  }
  return out;
}

/** Corridor: a list of polytopes, each a flat Float64Array of [nx, ny, nz, d] rows. */
function compileCorridor(a) {
  if (!Array.isArray(a)) return [];
  const out = [];
  for (const poly of a) {
    if (!Array.isArray(poly)) continue;
    const rows = new Float64Array(poly.length * 4);
    let n = 0;
    for (const h of poly) {
      if (Array.isArray(h) && isNum(h[0]) && isNum(h[1]) && isNum(h[2]) && isNum(h[3])) {
        rows[n++] = h[0];
        rows[n++] = h[1];
        rows[n++] = h[2];
        rows[n++] = h[3];
      }
    }
    out.push(n === rows.length ? rows : rows.slice(0, n));
  }
  return out;
}

function compileDyn(d) {
  if (!d || typeof d !== 'object' || !isNum(d.res) || d.res <= 0 || !Array.isArray(d.cells)) return null;
  const cells = new Int32Array(d.cells.length * 3);
  let n = 0;
  for (const c of d.cells) {
    if (Array.isArray(c) && Number.isInteger(c[0]) && Number.isInteger(c[1]) && Number.isInteger(c[2])) {
      cells[n++] = c[0];
      cells[n++] = c[1];
      cells[n++] = c[2];
    }
  }
  return { res: d.res, cells: n === cells.length ? cells : cells.slice(0, n) };
}

function compileMs(ms) {
  const out = {};
  if (ms && typeof ms === 'object') {
    for (const k of Object.keys(ms)) if (isNum(ms[k])) out[k] = ms[k];
  }
  return out;
}

function compileFrame(r, prevT) {
  let t = isNum(r.t) ? r.t : isNum(r.frame_t) ? r.frame_t : prevT;
  if (!isNum(t)) t = 0;
  const cmd = r.cmd && typeof r.cmd === 'object' ? r.cmd : null;
  return {
    t,
    frameT: isNum(r.frame_t) ? r.frame_t : t,
    p: vec(r.p, 3),
    q: vec(r.q, 4),
    v: vec(r.v, 3),
    points: compilePoints(r.points),
    objects: compileObjects(r.objects),
    tracks: compileTracks(r.tracks),
    path: polyline(r.path),
    corridor: compileCorridor(r.corridor),
    mpc: polyline(r.mpc),
    mpcStatus: typeof r.mpc_status === 'string' ? r.mpc_status : null,
    thrust: cmd && isNum(cmd.thrust_n) ? cmd.thrust_n : null,
    rates: cmd ? vec(cmd.rates, 3) : null,
    ms: compileMs(r.ms),
    dyn: compileDyn(r.dyn),
  };
}

function checkHeader(h, name) {
  const where = `${name} line 1 is not a dynfly-replay header`;
  if (!h || typeof h !== 'object' || Array.isArray(h)) throw new ReplayError(`${where} (it is not a JSON object)`);
  if (h.format !== FORMAT || (h.type !== undefined && h.type !== 'header')) {
    const got = [];
    if (h.type !== undefined) got.push(`type ${JSON.stringify(h.type)}`);
    got.push(`format ${h.format === undefined ? 'missing' : JSON.stringify(h.format)}`);
    throw new ReplayError(`${where} (${got.join(', ')}; expected type "header", format "${FORMAT}")`);
  }
}

/**
 * Parse the text of a replay.jsonl.
 * Returns {header, frames, end, warnings, info}; throws ReplayError when nothing can be shown.
 * A last line that does not parse (a file cut mid-line) is a warning, not an error, as long as
 * complete frames precede it.
 */
export function parseReplay(text, name = 'replay.jsonl') {
  if (typeof text !== 'string') throw new ReplayError(`${name} could not be read`);
  const warnings = [];
  const frames = [];
  let header = null;
  let end = null;
  let lineNo = 0;
  let pos = 0;
  const len = text.length;
  // Find the last non-blank line so a parse failure there can be called a truncation.
  let lastEnd = len;
  while (lastEnd > 0 && /\s/.test(text[lastEnd - 1])) lastEnd--;
  if (lastEnd === 0) throw new ReplayError(`${name} is empty: no header line (expected a dynfly-replay file)`);
  let unknownTypes = 0;
  let afterEnd = 0;
  let prevT = 0;

  while (pos < len) {
    let nl = text.indexOf('\n', pos);
    if (nl < 0) nl = len;
    lineNo++;
    let line = text.slice(pos, nl);
    pos = nl + 1;
    if (line.charCodeAt(line.length - 1) === 13) line = line.slice(0, -1);
    if (line.trim() === '') continue;
    const isLast = nl >= lastEnd;
    let rec;
    try {
      rec = JSON.parse(line);
    } catch (err) {
      const why = describeJsonError(err);
      if (header === null) {
        throw new ReplayError(`${name} line ${lineNo} is not a dynfly-replay header (not JSON: ${why})`);
      }
      if (isLast && frames.length > 0) {
        warnings.push(
          `${name} line ${lineNo}: ${why}${why === 'unexpected end of JSON' ? '' : ' (last line)'}: ` +
            `the file is truncated. Showing the ${frames.length} complete frame${frames.length === 1 ? '' : 's'} before it.`,
        );
        break;
      }
      throw new ReplayError(
        `${name} line ${lineNo}: ${why}${why === 'unexpected end of JSON' ? ' (file truncated?)' : ''}`,
      );
    }
    if (header === null) {
      checkHeader(rec, name);
      header = rec;
      if (isNum(rec.version) && rec.version > SUPPORTED_VERSION) {
        warnings.push(`${name}: format version ${rec.version} is newer than this viewer's (${SUPPORTED_VERSION}); showing what it understands.`);
      }
      continue;
    }
    if (!rec || typeof rec !== 'object' || Array.isArray(rec)) {
      throw new ReplayError(`${name} line ${lineNo}: not a JSON object`);
    }
    if (end !== null) {
      afterEnd++;
      continue;
    }
    if (rec.type === 'frame') {
      const f = compileFrame(rec, prevT);
      if (f.t < prevT) f.t = prevT; // keep the timeline monotonic
      prevT = f.t;
      f.index = frames.length;
      f.line = lineNo;
      frames.push(f);
    } else if (rec.type === 'end') {
      end = {
        success: rec.success === true,
        outcome: typeof rec.outcome === 'string' ? rec.outcome : rec.success === true ? 'success' : 'unknown',
        reason: typeof rec.reason === 'string' ? rec.reason : '',
        t: isNum(rec.t) ? rec.t : null,
        endP: vec(rec.end_p, 3),
      };
    } else {
      unknownTypes++;
    }
  }

  if (header === null) throw new ReplayError(`${name} is empty: no header line`);
  if (frames.length === 0) {
    throw new ReplayError(`${name}: no frame records (the file has a header${end ? ' and an end record' : ''} but no "frame" lines)`);
  }
  if (end === null && warnings.every((w) => !w.includes('truncated'))) {
    warnings.push(`${name} has no end record: the recording stopped early (file truncated?). The outcome is unknown.`);
  }
  if (unknownTypes > 0) warnings.push(`${name}: ignored ${unknownTypes} record(s) of unknown type.`);
  if (afterEnd > 0) warnings.push(`${name}: ignored ${afterEnd} line(s) after the end record.`);

  return { header, frames, end, warnings, info: replayInfo(header, frames) };
}

/** Capacities (to size GPU buffers once) and the extent of everything drawn. */
export function replayInfo(header, frames) {
  const info = {
    maxPoints: 0,
    maxTracks: 0,
    maxPredPoints: 0,
    maxPath: 0,
    maxMpc: 0,
    maxDyn: 0,
    maxPlanes: 0,
    maxPolytopes: 0,
    hasDyn: false,
    hasTruth: false,
    stages: [],
  };
  const stageSet = new Set();
  for (const f of frames) {
    info.maxPoints = Math.max(info.maxPoints, f.points.count);
    info.maxTracks = Math.max(info.maxTracks, f.tracks.length);
    let pred = 0;
    for (const t of f.tracks) pred += t.pred.length / 3;
    info.maxPredPoints = Math.max(info.maxPredPoints, pred);
    info.maxPath = Math.max(info.maxPath, f.path.length / 3);
    info.maxMpc = Math.max(info.maxMpc, f.mpc.length / 3);
    if (f.dyn) {
      info.hasDyn = true;
      info.maxDyn = Math.max(info.maxDyn, f.dyn.cells.length / 3);
    }
    info.maxPolytopes = Math.max(info.maxPolytopes, f.corridor.length);
    for (const c of f.corridor) info.maxPlanes = Math.max(info.maxPlanes, c.length / 4);
    for (const k of Object.keys(f.ms)) stageSet.add(k);
    if (!info.hasTruth) {
      const tr = f.points.truth;
      for (let i = 0; i < tr.length; i++) {
        if (tr[i]) {
          info.hasTruth = true;
          break;
        }
      }
    }
  }
  const order = ['detect', 'track', 'map', 'astar', 'corridor', 'qp', 'mpc', 'flatness'];
  info.stages = order.filter((k) => stageSet.has(k)).concat([...stageSet].filter((k) => !order.includes(k)).sort());
  return info;
}

/** Parse summary.json text; returns null when absent/empty, throws ReplayError when malformed. */
export function parseSummary(text, name = 'summary.json') {
  if (typeof text !== 'string' || text.trim() === '') return null;
  let s;
  try {
    s = JSON.parse(text);
  } catch (err) {
    throw new ReplayError(`${name}: ${describeJsonError(err)}`);
  }
  if (!s || typeof s !== 'object' || Array.isArray(s)) throw new ReplayError(`${name} is not a JSON object`);
  return s;
}

/**
 * Sample quantile with the definition the C++ reports use (dynfly/core/stats.hpp): linear
 * interpolation between the order statistics at h = q (n - 1); null for an empty sample.
 */
export function quantile(a, q) {
  if (a.length === 0) return null;
  const s = Float64Array.from(a).sort();
  const h = Math.min(1, Math.max(0, q)) * (s.length - 1);
  const lo = Math.floor(h);
  const hi = Math.min(lo + 1, s.length - 1);
  return s[lo] + (h - lo) * (s[hi] - s[lo]);
}

function median(a) {
  return quantile(a, 0.5);
}

/**
 * The metrics shown in the panel: summary.json where present, otherwise what the replay itself
 * tells (end record, vehicle positions, per-frame stage times). Values missing from both are null.
 */
export function runMetrics(replay, summary) {
  const { frames, end } = replay;
  let pathLen = 0;
  let vmax = 0;
  let prev = null;
  for (const f of frames) {
    if (f.p) {
      if (prev) pathLen += Math.hypot(f.p[0] - prev[0], f.p[1] - prev[1], f.p[2] - prev[2]);
      prev = f.p;
    }
    if (f.v) vmax = Math.max(vmax, Math.hypot(f.v[0], f.v[1], f.v[2]));
  }
  const tEnd = end && isNum(end.t) ? end.t : frames.length ? frames[frames.length - 1].t : null;
  const stages = {};
  for (const k of replay.info.stages) {
    const vals = [];
    for (const f of frames) if (isNum(f.ms[k])) vals.push(f.ms[k]);
    stages[k] = { median: median(vals), p99: quantile(vals, 0.99), count: vals.length };
  }
  const fromReplay = {
    success: end ? end.success : null,
    outcome: end ? end.outcome : null,
    reason: end ? end.reason : null,
    t_flight_s: tEnd,
    v_max_mps: frames.some((f) => f.v) ? vmax : null,
    mean_speed_mps: tEnd > 0 && prev ? pathLen / tEnd : null,
    path_length_m: prev ? pathLen : null,
    min_clearance_m: null,
    min_static_clearance_m: null,
    min_moving_clearance_m: null,
    replans: null,
    qp_failures: null,
    corridor_narrowed: null,
    corridor_drops: null,
    frames: frames.length,
    ticks: null,
    detection: null,
    stages,
  };
  if (!summary) return { source: 'replay', ...fromReplay };
  const pick = (k) => (summary[k] !== undefined && summary[k] !== null ? summary[k] : fromReplay[k]);
  const sStages = {};
  const ss = summary.stages_ms && typeof summary.stages_ms === 'object' ? summary.stages_ms : {};
  for (const k of new Set([...Object.keys(ss), ...Object.keys(stages)])) {
    const s = ss[k] && typeof ss[k] === 'object' ? ss[k] : null;
    sStages[k] = s
      ? { median: isNum(s.median) ? s.median : null, p99: isNum(s.p99) ? s.p99 : null, count: isNum(s.count) ? s.count : null }
      : stages[k];
  }
  const out = { source: 'summary' };
  for (const k of Object.keys(fromReplay)) out[k] = pick(k);
  out.detection = summary.detection && typeof summary.detection === 'object' ? summary.detection : null;
  out.stages = sStages;
  return out;
}
