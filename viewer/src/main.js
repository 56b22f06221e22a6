// dynfly replay viewer: entry point. Finds the data (pasted into the page, served next to it,
// or opened by the user), builds the 3D view once, and drives the timeline.

import * as THREE from 'three';
import { OrbitControls } from 'three/examples/jsm/controls/OrbitControls.js';
import { parseReplay, parseSummary, runMetrics, ReplayError } from './parse.js';
import { RunView, LAYERS, COLORS } from './scene.js';
import { showBanner, renderMetrics, TimingPlot, el, fmt } from './ui.js';

const $ = (id) => document.getElementById(id);

// ---------------------------------------------------------------- test hook and messages
const layerState = {};
for (const l of LAYERS) layerState[l.key] = l.key !== 'truth';

const hook = {
  state: 'loading', // loading | ready | empty | error
  ready: false,
  error: null,
  errors: [],
  warnings: [],
  webgl: null,
  source: null,
  frameCount: 0,
  currentFrame: -1,
  playing: false,
  speed: 1,
  get layers() {
    return { ...layerState };
  },
  setFrame: (i) => setFrame(i),
  setLayer: (k, on) => setLayer(k, on),
  play: () => setPlaying(true),
  pause: () => setPlaying(false),
  setSpeed: (s) => setSpeed(s),
  stats: { fps: null, frameMs: null, samples: 0, renderMs: null },
  resetStats: () => resetStats(),
  info: null,
  metrics: null,
  renderCount: 0,
  /** Resolves after the next render of the 3D view (forces one). */
  nextRender: () =>
    new Promise((resolve) => {
      if (!renderer) return resolve(false);
      renderWaiters.push(resolve);
      dirty = true;
    }),
  /** Counts of what the 3D view draws now. */
  drawn: () => (view ? view.drawnCounts() : null),
  /** The end marker (collision point) in normalised device coordinates, or null. */
  endMarker: () => {
    if (!view || !view.collision || !camera) return null;
    camera.updateMatrixWorld();
    const p = view.collision.position.clone().project(camera);
    return { visible: view.collision.visible, ndc: [p.x, p.y, p.z], world: view.collision.position.toArray() };
  },
  camera: (mode) => (mode === 'overview' ? ($('dv-follow').checked = false, overviewCamera()) : ($('dv-follow').checked = true, chaseCamera())),
};
const renderWaiters = [];
/** For profiling from a console or a test: the live three.js objects. */
hook.internals = () => ({ scene, camera, renderer, view, controls });
window.dynflyViewer = hook;

function showError(msg) {
  const text = String(msg);
  if (!hook.error) hook.error = text;
  if (!hook.errors.includes(text)) hook.errors.push(text);
  const box = $('dv-error');
  box.textContent = hook.errors.join('\n');
  box.hidden = false;
}

function showWarnings() {
  const box = $('dv-warning');
  box.textContent = hook.warnings.join('\n');
  box.hidden = hook.warnings.length === 0;
}

// errors about the browser (no WebGL) outlive loading another replay
const envErrors = [];

function clearMessages() {
  hook.error = null;
  hook.errors = [];
  hook.warnings = [];
  $('dv-error').hidden = true;
  $('dv-error').textContent = '';
  for (const e of envErrors) showError(e);
  showWarnings();
}

window.addEventListener('error', (e) => {
  const where = e.filename ? ` (${String(e.filename).split('/').pop()}:${e.lineno})` : '';
  showError(`unexpected error: ${e.message || e.error || 'unknown'}${where}`);
});
window.addEventListener('unhandledrejection', (e) => {
  const r = e.reason;
  showError(`unexpected error: ${(r && r.message) || r}`);
});

// ---------------------------------------------------------------- 3D setup
let renderer = null;
let scene = null;
let camera = null;
let controls = null;
let view = null;
let run = null;
let plot = null;
let dirty = true;
// Resolution: full while paused; during playback it drops (to half at most) while frames take
// longer than ~45 ms and comes back when they are fast again (?adaptive=0 turns this off).
let basePixelRatio = 1;
let adaptive = true;
let renderScale = 1;
let scaleCooldown = 0;
let playScale = 1; // the scale the last playback settled on: where the next one starts
let frameEma = null;

function applyScale(s) {
  s = Math.max(0.5, Math.min(1, s));
  if (s === renderScale) return;
  renderScale = s;
  renderer.setPixelRatio(basePixelRatio * s); // keeps the CSS size, reallocates the buffer
  dirty = true;
}

function initGL() {
  const canvas = $('dv-canvas');
  const q = new URLSearchParams(location.search);
  const gpu = probeGpu();
  hook.gpu = gpu;
  // A software rasteriser (SwiftShader, llvmpipe) pays for every sample: no MSAA there unless
  // asked for with ?aa=1. ?aa=0 turns it off on a GPU too.
  const antialias = q.has('aa') ? q.get('aa') !== '0' : !gpu.software;
  hook.antialias = antialias;
  try {
    renderer = new THREE.WebGLRenderer({ canvas, antialias, preserveDrawingBuffer: true, powerPreference: 'high-performance' });
  } catch (err) {
    hook.webgl = false;
    envErrors.push(
      `WebGL is not available in this browser, so the 3D view cannot be drawn (${(err && err.message) || err}). ` +
        'The metrics and timeline still work. Try another browser or enable hardware acceleration.',
    );
    showError(envErrors[envErrors.length - 1]);
    return false;
  }
  hook.webgl = true;
  basePixelRatio = q.has('pr') ? Number(q.get('pr')) || 1 : Math.min(window.devicePixelRatio || 1, 2);
  adaptive = q.get('adaptive') !== '0';
  renderer.setPixelRatio(basePixelRatio);
  renderer.setClearColor(COLORS.background, 1);
  scene = new THREE.Scene();
  scene.background = new THREE.Color(COLORS.background);
  scene.fog = new THREE.Fog(COLORS.background, 60, 160);
  camera = new THREE.PerspectiveCamera(50, 1, 0.1, 500);
  camera.up.set(0, 0, 1);
  camera.position.set(-8, -6, 7);
  scene.add(new THREE.HemisphereLight(0xdfe9f5, 0x3a3228, 1.9));
  const sun = new THREE.DirectionalLight(0xffffff, 1.6);
  sun.position.set(-0.4, -0.6, 1);
  scene.add(sun);
  controls = new OrbitControls(camera, canvas);
  controls.enableDamping = false;
  controls.screenSpacePanning = true;
  controls.addEventListener('change', () => {
    dirty = true;
  });
  canvas.addEventListener('webglcontextlost', (e) => {
    e.preventDefault();
    showError('the WebGL context was lost (GPU reset or out of memory); reload the page');
  });
  const ro = new ResizeObserver(() => resize());
  ro.observe($('dv-view'));
  resize();
  return true;
}

/** Which WebGL implementation this browser has, from a throw-away context. */
function probeGpu() {
  const out = { renderer: null, software: false };
  try {
    const c = document.createElement('canvas');
    const gl = c.getContext('webgl2') || c.getContext('webgl');
    if (!gl) return out;
    const ext = gl.getExtension('WEBGL_debug_renderer_info');
    out.renderer = String(gl.getParameter(ext ? ext.UNMASKED_RENDERER_WEBGL : gl.RENDERER));
    out.software = /swiftshader|llvmpipe|softpipe|software|basic render/i.test(out.renderer);
    const lose = gl.getExtension('WEBGL_lose_context');
    if (lose) lose.loseContext();
  } catch (err) {
    out.renderer = null;
  }
  return out;
}

function resize() {
  if (!renderer) return;
  const box = $('dv-view');
  const w = Math.max(1, box.clientWidth);
  const h = Math.max(1, box.clientHeight);
  renderer.setSize(w, h, false);
  camera.aspect = w / h;
  camera.updateProjectionMatrix();
  dirty = true;
  if (plot) plot.layout();
}

// ---------------------------------------------------------------- camera
function flightDir() {
  const h = run.header;
  let dx = 1;
  let dy = 0;
  if (Array.isArray(h.start) && Array.isArray(h.goal)) {
    dx = h.goal[0] - h.start[0];
    dy = h.goal[1] - h.start[1];
    const l = Math.hypot(dx, dy);
    if (l > 1e-6) {
      dx /= l;
      dy /= l;
    } else {
      dx = 1;
      dy = 0;
    }
  }
  return [dx, dy];
}

function vehicleAt(i) {
  const f = run.frames[i];
  if (f && f.p) return new THREE.Vector3().fromArray(f.p);
  const s = run.header.start;
  return Array.isArray(s) ? new THREE.Vector3().fromArray(s) : new THREE.Vector3();
}

function chaseCamera() {
  if (!camera || !run) return;
  const [dx, dy] = flightDir();
  const p = vehicleAt(Math.max(0, hook.currentFrame));
  // behind, above and a little to the side, looking a few metres ahead of the vehicle
  const target = p.clone().add(new THREE.Vector3(dx * 2.5, dy * 2.5, 0));
  camera.position.set(p.x - dx * 6 + dy * 2, p.y - dy * 6 - dx * 2, p.z + 5);
  controls.target.copy(target);
  controls.update();
  dirty = true;
}

function overviewCamera() {
  if (!camera || !view) return;
  const { lo, hi } = view.focus;
  const c = new THREE.Vector3((lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, Math.max(0, lo[2]));
  // fit the horizontal extent: half its diagonal seen under most of the vertical field of view
  const r = Math.max(4, 0.5 * Math.hypot(hi[0] - lo[0], hi[1] - lo[1]));
  const d = (0.8 * r) / Math.tan(THREE.MathUtils.degToRad(camera.fov / 2));
  const [dx, dy] = flightDir();
  const el = THREE.MathUtils.degToRad(38);
  const az = THREE.MathUtils.degToRad(28);
  const back = d * Math.cos(el) * Math.cos(az);
  const side = d * Math.cos(el) * Math.sin(az);
  camera.position.set(c.x - dx * back + dy * side, c.y - dy * back - dx * side, c.z + d * Math.sin(el));
  controls.target.copy(c);
  controls.update();
  dirty = true;
}

function follow(i) {
  if (!controls || !$('dv-follow').checked) return;
  const p = vehicleAt(i);
  const [dx, dy] = flightDir();
  const target = p.add(new THREE.Vector3(dx * 2.5, dy * 2.5, 0));
  const delta = target.clone().sub(controls.target);
  camera.position.add(delta);
  controls.target.copy(target);
  controls.update();
}

// ---------------------------------------------------------------- timeline
let playTime = 0;
let updateMsEma = null; // time to rewrite the per-frame buffers (view.update)
let lastTs = null;

function setFrame(i, { fromPlayback = false } = {}) {
  if (!run) return;
  const n = run.frames.length;
  i = Math.max(0, Math.min(n - 1, Math.round(Number(i) || 0)));
  hook.currentFrame = i;
  const f = run.frames[i];
  if (!fromPlayback) playTime = f.t;
  if (view) {
    const u0 = performance.now();
    view.update(i);
    const du = performance.now() - u0;
    updateMsEma = updateMsEma === null ? du : 0.9 * updateMsEma + 0.1 * du;
    follow(i);
  }
  const slider = $('dv-slider');
  if (Number(slider.value) !== i) slider.value = String(i);
  updateHud(i);
  if (plot) plot.drawCursor(i);
  dirty = true;
}

function setPlaying(on) {
  if (!run) return;
  if (on && hook.currentFrame >= run.frames.length - 1) setFrame(0);
  hook.playing = !!on;
  lastTs = null;
  $('dv-play').innerHTML = hook.playing ? '&#10074;&#10074; pause' : '&#9654; play';
  if (on) {
    resetStats();
    if (renderer && adaptive) applyScale(playScale);
  }
}

function setSpeed(s) {
  s = Number(s);
  if (!(s > 0)) return;
  hook.speed = s;
  const sel = $('dv-speed');
  if (Number(sel.value) !== s) sel.value = String(s);
}

function step(d) {
  setPlaying(false);
  setFrame(hook.currentFrame + d);
}

function advance(dt) {
  const frames = run.frames;
  playTime += dt * hook.speed;
  let i = Math.max(0, hook.currentFrame);
  while (i + 1 < frames.length && frames[i + 1].t <= playTime) i++;
  if (i !== hook.currentFrame) setFrame(i, { fromPlayback: true });
  if (i >= frames.length - 1 && playTime >= frames[frames.length - 1].t) setPlaying(false);
}

// ---------------------------------------------------------------- HUD, legend, layers
function updateHud(i) {
  const f = run.frames[i];
  const n = run.frames.length;
  const tEnd = run.end && run.end.t !== null ? run.end.t : run.frames[n - 1].t;
  $('dv-time').textContent = `t ${f.t.toFixed(2)} / ${tEnd.toFixed(2)} s   frame ${i + 1}/${n}`;
  const st = view ? view.frameStats(i) : null;
  const speed = f.v ? Math.hypot(f.v[0], f.v[1], f.v[2]) : null;
  const lines = [
    `<b>t ${f.t.toFixed(2)} s</b>  frame ${i + 1}/${n}`,
    `speed  ${fmt(speed, 2, 'm/s')}   alt ${f.p ? f.p[2].toFixed(2) + ' m' : '\u2014'}`,
    `thrust ${fmt(f.thrust, 2, 'N')}   MPC ${f.mpcStatus ?? '\u2014'}`,
  ];
  if (st) {
    lines.push(`points ${st.points} (${st.dynPoints} dynamic)   tracks ${st.tracks}`);
    lines.push(`corridor ${st.polytopes} polytope${st.polytopes === 1 ? '' : 's'}   dyn cells ${st.cells === null ? '\u2014' : st.cells}`);
  }
  if (hook.playing && hook.stats.fps) lines.push(`render ${hook.stats.fps.toFixed(0)} fps`);
  $('dv-hud').innerHTML = lines.join('\n');
}

function buildLegend() {
  const box = $('dv-legend');
  box.replaceChildren();
  const hx = (c) => '#' + c.toString(16).padStart(6, '0');
  const truth = layerState.truth;
  const items = [
    ['points', 'round', COLORS.pointUnknown, 'unknown', !truth],
    ['points', 'round', COLORS.pointStatic, truth ? 'static (truth)' : 'static', true],
    ['points', 'round', COLORS.pointDynamic, truth ? 'moving (truth)' : 'dynamic', true],
    ['objects', '', COLORS.moving, 'moving object'],
    ['tracks', '', COLORS.track, 'track + prediction'],
    ['dyn', '', COLORS.dyn, 'dynamic cells'],
    ['path', 'line', COLORS.path, 'A* path'],
    ['corridors', '', COLORS.corridor[0], 'corridor 1'],
    ['corridors', '', COLORS.corridor[1], 'corridor 2'],
    ['mpc', 'line', COLORS.mpc, 'MPC'],
    ['trajectory', 'line', COLORS.trajectory, 'flown'],
  ];
  for (const [layer, shape, color, text, show = true] of items) {
    if (!show) continue;
    const sw = el('span', { class: 'sw ' + shape });
    sw.style.background = hx(color);
    const it = el('span', { class: 'item' + (layerState[layer] ? '' : ' off'), 'data-layer': layer }, sw, text);
    box.append(it);
  }
}

function buildLayerControls() {
  const box = $('dv-layers');
  box.replaceChildren();
  for (const l of LAYERS) {
    const cb = el('input', { type: 'checkbox', id: `layer-${l.key}`, 'data-layer': l.key });
    cb.checked = layerState[l.key];
    cb.addEventListener('change', () => {
      setLayer(l.key, cb.checked);
      cb.blur();
    });
    const lab = el('label', { for: `layer-${l.key}`, title: l.help }, cb, l.label);
    box.append(lab);
  }
}

function markNoData() {
  const has = {
    dyn: run.info.hasDyn,
    tracks: run.info.maxTracks > 0,
    corridors: run.info.maxPolytopes > 0,
    path: run.info.maxPath > 1,
    mpc: run.info.maxMpc > 1,
    points: run.info.maxPoints > 0,
    truth: run.info.hasTruth,
  };
  for (const [k, v] of Object.entries(has)) {
    const cb = $(`layer-${k}`);
    if (cb) {
      cb.parentElement.classList.toggle('nodata', !v);
      cb.parentElement.title = v ? LAYERS.find((l) => l.key === k).help : 'none in this replay';
    }
  }
}

function setLayer(key, on) {
  if (!(key in layerState)) throw new Error(`no layer "${key}"; layers: ${Object.keys(layerState).join(', ')}`);
  layerState[key] = !!on;
  const cb = $(`layer-${key}`);
  if (cb && cb.checked !== !!on) cb.checked = !!on;
  if (view) {
    view.setLayerVisible(key, on);
    if (key === 'corridors' && on) view.refreshCorridors();
  }
  buildLegend();
  dirty = true;
}

// ---------------------------------------------------------------- loading
function setState(s) {
  hook.state = s;
  hook.ready = s === 'ready';
  document.body.dataset.state = s;
}

function showDrop(title, why) {
  $('dv-drop-title').textContent = title;
  $('dv-drop-why').textContent = why || '';
  $('dv-drop-why').hidden = !why;
  $('dv-drop').hidden = false;
}

function showEmpty(note) {
  showDrop('No replay loaded', '');
  const b = $('dv-banner');
  b.className = 'banner unknown';
  b.replaceChildren(el('span', { class: 'verdict', text: 'No replay loaded' }), el('span', { class: 'reason', text: note || '' }));
  setState('empty');
}

function teardown() {
  setPlaying(false);
  if (view) {
    view.dispose();
    view = null;
  }
  run = null;
  plot = null;
  hook.frameCount = 0;
  hook.currentFrame = -1;
  hook.info = null;
  hook.metrics = null;
}

function failLoad(msg) {
  showError(msg);
  showDrop('Cannot show this replay', msg);
  const b = $('dv-banner');
  b.className = 'banner error';
  b.replaceChildren(el('span', { class: 'verdict', text: 'Cannot show this replay' }), el('span', { class: 'reason', text: 'see the error below' }));
  $('dv-metrics').replaceChildren();
  $('dv-hud').textContent = '';
  $('dv-time').textContent = '\u2013';
  $('dv-slider').max = '0';
  setState('error');
  dirty = true;
}

/** Show a replay (text of replay.jsonl) with an optional summary.json text. */
function loadRun(replayText, summaryText, { name = 'replay.jsonl', summaryName = 'summary.json', source = 'embedded' } = {}) {
  teardown();
  clearMessages();
  $('dv-drop').hidden = true;
  hook.source = source;
  setState('loading');
  const t0 = performance.now();
  let parsed;
  try {
    parsed = parseReplay(replayText, name);
  } catch (err) {
    failLoad(err instanceof ReplayError ? err.message : `${name}: ${(err && err.message) || err}`);
    return;
  }
  let summary = null;
  try {
    summary = parseSummary(summaryText, summaryName);
  } catch (err) {
    parsed.warnings.push(`${err.message}: metrics are taken from the replay instead.`);
  }
  run = parsed;
  hook.warnings = parsed.warnings.slice();
  showWarnings();
  hook.parseMs = performance.now() - t0;
  hook.frameCount = run.frames.length;
  hook.info = run.info;
  hook.summary = !!summary;
  const metrics = runMetrics(run, summary);
  hook.metrics = metrics;
  showBanner($('dv-banner'), run);
  renderMetrics($('dv-metrics'), metrics);
  plot = new TimingPlot($('dv-plot'), $('dv-plot-legend'), run, (t) => {
    setPlaying(false);
    setFrame(frameAtTime(t));
  });
  const slider = $('dv-slider');
  slider.max = String(run.frames.length - 1);
  markNoData();
  if (scene) {
    try {
      view = new RunView(run);
      scene.add(view.group);
      for (const [k, v] of Object.entries(layerState)) view.setLayerVisible(k, v);
    } catch (err) {
      showError(`could not build the 3D scene: ${(err && err.message) || err}`);
      view = null;
    }
  }
  hook.buildMs = performance.now() - t0 - hook.parseMs;
  buildLegend();
  // start mid-way through nothing: first frame; camera behind the vehicle
  setFrame(0);
  if ($('dv-follow').checked) chaseCamera();
  else overviewCamera();
  setState('ready');
  dirty = true;
}

function frameAtTime(t) {
  const fr = run.frames;
  let lo = 0;
  let hi = fr.length - 1;
  while (lo < hi) {
    const mid = (lo + hi + 1) >> 1;
    if (fr[mid].frameT <= t) lo = mid;
    else hi = mid - 1;
  }
  return lo;
}

async function loadFiles(fileList) {
  const files = [...fileList];
  if (!files.length) return;
  let rep = files.find((f) => /\.jsonl$/i.test(f.name));
  let sum = files.find((f) => f !== rep && /\.json$/i.test(f.name));
  if (!rep) {
    rep = files.find((f) => f !== sum) || files[0];
    if (rep === sum) sum = undefined;
  }
  try {
    const [rt, st] = await Promise.all([rep.text(), sum ? sum.text() : Promise.resolve(null)]);
    loadRun(rt, st, { name: rep.name, summaryName: sum ? sum.name : 'summary.json', source: 'file' });
  } catch (err) {
    teardown();
    clearMessages();
    failLoad(`could not read ${rep.name}: ${(err && err.message) || err}`);
  }
}

async function fetchText(url) {
  const r = await fetch(url, { cache: 'no-store' });
  if (!r.ok) {
    const e = new Error(`HTTP ${r.status} ${r.statusText}`.trim());
    e.status = r.status;
    throw e;
  }
  return r.text();
}

async function start() {
  initGL();
  buildLayerControls();
  buildLegend();
  wireControls();
  requestAnimationFrame(loop);

  const repEl = $('dynfly-replay');
  const sumEl = $('dynfly-summary');
  const embedded = repEl ? repEl.textContent : '';
  if (embedded.trim() !== '') {
    const sum = sumEl ? sumEl.textContent : '';
    // the page keeps the text in the DOM otherwise: free it once parsed
    loadRun(embedded, sum, { source: 'embedded' });
    repEl.textContent = '';
    return;
  }
  if (location.protocol === 'http:' || location.protocol === 'https:') {
    const repUrl = new URL('replay.jsonl', location.href);
    let text;
    try {
      text = await fetchText(repUrl);
    } catch (err) {
      failLoad(`could not load replay.jsonl from ${repUrl.href}: ${err.message}`);
      return;
    }
    let sum = null;
    try {
      sum = await fetchText(new URL('summary.json', location.href));
    } catch (err) {
      sum = null; // optional: metrics then come from the replay's end record
    }
    loadRun(text, sum, { source: 'served' });
    return;
  }
  showEmpty('this page has no replay pasted in (open it with dynfly view RUN_DIR, or choose a file)');
}

// ---------------------------------------------------------------- controls
function wireControls() {
  $('dv-play').addEventListener('click', (e) => {
    setPlaying(!hook.playing);
    e.currentTarget.blur();
  });
  $('dv-prev').addEventListener('click', (e) => {
    step(-1);
    e.currentTarget.blur();
  });
  $('dv-next').addEventListener('click', (e) => {
    step(1);
    e.currentTarget.blur();
  });
  $('dv-speed').addEventListener('change', (e) => {
    setSpeed(e.currentTarget.value);
    e.currentTarget.blur();
  });
  $('dv-slider').addEventListener('input', (e) => {
    setPlaying(false);
    setFrame(Number(e.currentTarget.value));
  });
  $('dv-follow').addEventListener('change', (e) => {
    if (e.currentTarget.checked) chaseCamera();
    e.currentTarget.blur();
  });
  $('dv-chase').addEventListener('click', (e) => {
    $('dv-follow').checked = true;
    chaseCamera();
    e.currentTarget.blur();
  });
  $('dv-overview').addEventListener('click', (e) => {
    $('dv-follow').checked = false;
    overviewCamera();
    e.currentTarget.blur();
  });
  for (const id of ['dv-file', 'dv-file-empty']) {
    $(id).addEventListener('change', (e) => {
      loadFiles(e.currentTarget.files);
      e.currentTarget.value = '';
    });
  }
  window.addEventListener('dragover', (e) => {
    e.preventDefault();
    document.body.classList.add('dragging');
  });
  window.addEventListener('dragleave', (e) => {
    if (!e.relatedTarget) document.body.classList.remove('dragging');
  });
  window.addEventListener('drop', (e) => {
    e.preventDefault();
    document.body.classList.remove('dragging');
    if (e.dataTransfer && e.dataTransfer.files.length) loadFiles(e.dataTransfer.files);
  });
  window.addEventListener('keydown', (e) => {
    const t = e.target;
    if (t && (t.tagName === 'SELECT' || t.tagName === 'TEXTAREA' || (t.tagName === 'INPUT' && t.type !== 'range' && t.type !== 'checkbox'))) return;
    if (!run) return;
    if (e.key === ' ' || e.code === 'Space') {
      e.preventDefault();
      setPlaying(!hook.playing);
    } else if (e.key === 'ArrowRight' || e.key === 'ArrowLeft') {
      e.preventDefault();
      step((e.key === 'ArrowRight' ? 1 : -1) * (e.shiftKey ? 10 : 1));
    } else if (e.key === 'Home' || e.key === 'End') {
      e.preventDefault();
      setPlaying(false);
      setFrame(e.key === 'Home' ? 0 : run.frames.length - 1);
    }
  });
}

// ---------------------------------------------------------------- render loop and frame rate
const intervals = [];
const renderTimes = [];
let lastRenderTs = null;

function resetStats() {
  intervals.length = 0;
  renderTimes.length = 0;
  lastRenderTs = null;
  hook.stats = { fps: null, frameMs: null, samples: 0, renderMs: null };
}

function loop(ts) {
  requestAnimationFrame(loop);
  try {
    if (run && hook.playing) {
      const dt = lastTs === null ? 0 : Math.min(1, (ts - lastTs) / 1000);
      lastTs = ts;
      advance(dt);
      dirty = true;
    }
    if (renderer && !hook.playing && renderScale !== 1) {
      applyScale(1); // paused: a sharp picture
      frameEma = null;
    }
    if (!renderer || !dirty) {
      lastRenderTs = null;
      return;
    }
    const r0 = performance.now();
    if (view) {
      // obstacles between the camera and the vehicle fade out when following it
      if ($('dv-follow').checked && view.vehicle.visible) {
        const d = camera.position.distanceTo(view.vehicle.position);
        view.setNearFade(0.35 * d, 0.75 * d);
      } else view.setNearFade(0, 0);
    }
    renderer.render(scene, camera);
    const r1 = performance.now();
    dirty = false;
    hook.renderCount++;
    if (renderWaiters.length) for (const w of renderWaiters.splice(0)) w(true);
    if (hook.playing) {
      if (lastRenderTs !== null) {
        const dtMs = ts - lastRenderTs;
        frameEma = frameEma === null ? dtMs : 0.8 * frameEma + 0.2 * dtMs;
        if (adaptive && --scaleCooldown <= 0) {
          if (frameEma > 45 && renderScale > 0.5) {
            applyScale(renderScale - 0.125);
            playScale = renderScale;
            scaleCooldown = 3;
          } else if (frameEma < 22 && renderScale < 1) {
            applyScale(renderScale + 0.125);
            playScale = renderScale;
            scaleCooldown = 30;
          }
        }
        intervals.push(dtMs);
        renderTimes.push(r1 - r0);
        if (intervals.length > 600) {
          intervals.shift();
          renderTimes.shift();
        }
        const mean = intervals.reduce((a, b) => a + b, 0) / intervals.length;
        hook.stats = {
          fps: 1000 / mean,
          frameMs: mean,
          samples: intervals.length,
          renderMs: renderTimes.reduce((a, b) => a + b, 0) / renderTimes.length,
          worstFrameMs: Math.max(...intervals),
          renderScale,
          updateMs: updateMsEma,
        };
      }
      lastRenderTs = ts;
    } else lastRenderTs = null;
  } catch (err) {
    hook.playing = false;
    showError(`rendering failed: ${(err && err.message) || err}`);
  }
}

start().catch((err) => showError(`the viewer failed to start: ${(err && err.message) || err}`));
