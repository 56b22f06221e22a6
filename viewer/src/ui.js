// DOM side of the viewer: outcome banner, metrics panel, per-stage timing plot.

const STAGE_COLORS = {
  detect: '#4e79a7',
  track: '#76b7b2',
  map: '#59a14f',
  astar: '#edc948',
  corridor: '#f28e2b',
  qp: '#e15759',
  mpc: '#b07aa1',
  flatness: '#9c755f',
};
const EXTRA_COLORS = ['#ff9da7', '#bab0ac', '#86bcb6', '#d4a6c8'];

export function stageColor(k, i) {
  return STAGE_COLORS[k] || EXTRA_COLORS[i % EXTRA_COLORS.length];
}

export function el(tag, attrs = {}, ...kids) {
  const e = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs)) {
    if (v === undefined || v === null) continue;
    if (k === 'class') e.className = v;
    else if (k === 'text') e.textContent = v;
    else if (k.startsWith('on')) e.addEventListener(k.slice(2), v);
    else e.setAttribute(k, v);
  }
  for (const c of kids) if (c !== null && c !== undefined) e.append(c);
  return e;
}

const isNum = (x) => typeof x === 'number' && Number.isFinite(x);

export function fmt(x, digits = 2, unit = '') {
  if (!isNum(x)) return '\u2014';
  return x.toFixed(digits) + (unit ? '\u2009' + unit : '');
}

export function showBanner(node, run) {
  const end = run.end;
  node.className = 'banner';
  node.replaceChildren();
  const h = run.header;
  const what = `${h.scene ?? 'unknown scene'} \u00b7 ${h.planner ?? '?'} \u00b7 seed ${h.seed ?? '?'} \u00b7 ${h.sensor ?? '?'}`;
  if (!end) {
    node.classList.add('unknown');
    node.append(el('span', { class: 'verdict', text: 'OUTCOME UNKNOWN' }), el('span', { class: 'reason', text: 'the replay has no end record' }));
  } else if (end.success) {
    node.classList.add('ok');
    node.append(el('span', { class: 'verdict', text: '\u2714 SUCCESS' }), el('span', { class: 'reason', text: end.reason || 'reached the goal' }));
  } else {
    node.classList.add('fail');
    node.append(
      el('span', { class: 'verdict', text: `\u2716 FAILURE: ${end.outcome}` }),
      el('span', { class: 'reason', text: end.reason || '' }),
    );
  }
  node.append(el('span', { class: 'what', text: what }));
  node.dataset.outcome = end ? end.outcome : 'unknown';
}

export function renderMetrics(node, metrics) {
  node.replaceChildren();
  const rows = [
    ['outcome', metrics.outcome ?? '\u2014', 'outcome'],
    ['success', metrics.success === null || metrics.success === undefined ? '\u2014' : metrics.success ? 'yes' : 'no', 'success'],
    ['flight time', fmt(metrics.t_flight_s, 2, 's'), 't_flight_s'],
    ['max speed', fmt(metrics.v_max_mps, 2, 'm/s'), 'v_max_mps'],
    ['mean speed', fmt(metrics.mean_speed_mps, 2, 'm/s'), 'mean_speed_mps'],
    ['path length', fmt(metrics.path_length_m, 2, 'm'), 'path_length_m'],
    ['min clearance', fmt(metrics.min_clearance_m, 3, 'm'), 'min_clearance_m'],
    ['\u2003static', fmt(metrics.min_static_clearance_m, 3, 'm'), 'min_static_clearance_m'],
    ['\u2003moving', fmt(metrics.min_moving_clearance_m, 3, 'm'), 'min_moving_clearance_m'],
    ['replans', isNum(metrics.replans) ? String(metrics.replans) : '\u2014', 'replans'],
    ['QP fallbacks', isNum(metrics.qp_failures) ? String(metrics.qp_failures) : '\u2014', 'qp_failures'],
    ['corridor narrowed', isNum(metrics.corridor_narrowed) ? String(metrics.corridor_narrowed) : '\u2014', 'corridor_narrowed'],
    ['corridor drops', isNum(metrics.corridor_drops) ? String(metrics.corridor_drops) : '\u2014', 'corridor_drops'],
    ['frames / ticks', `${metrics.frames ?? '\u2014'} / ${metrics.ticks ?? '\u2014'}`, 'frames'],
  ];
  const det = metrics.detection;
  if (det) {
    rows.push(['detection IoU', fmt(det.iou, 3), 'det_iou']);
    rows.push(['\u2003precision', fmt(det.precision, 3), 'det_precision']);
    rows.push(['\u2003recall', fmt(det.recall, 3), 'det_recall']);
  } else rows.push(['detection', '\u2014', 'det_iou']);

  const t = el('table', { class: 'kv' });
  for (const [k, v, key] of rows) {
    t.append(el('tr', { 'data-key': key }, el('th', { text: k }), el('td', { text: v })));
  }
  node.append(t);

  const st = metrics.stages || {};
  const keys = Object.keys(st);
  if (keys.length) {
    const order = ['detect', 'track', 'map', 'astar', 'corridor', 'qp', 'mpc', 'flatness', 'perception', 'replan', 'latency'];
    keys.sort((a, b) => (order.indexOf(a) + 1 || 99) - (order.indexOf(b) + 1 || 99));
    const s = el('table', { class: 'stages' });
    s.append(el('tr', {}, el('th', { text: 'stage [ms]' }), el('th', { text: 'median' }), el('th', { text: 'p99' })));
    keys.forEach((k, i) => {
      const sw = el('span', { class: 'sw' });
      sw.style.background = order.indexOf(k) >= 0 && order.indexOf(k) < 8 ? stageColor(k, i) : 'transparent';
      s.append(
        el(
          'tr',
          { 'data-stage': k },
          el('th', {}, sw, k),
          el('td', { text: fmt(st[k] && st[k].median, 3) }),
          el('td', { text: fmt(st[k] && st[k].p99, 3) }),
        ),
      );
    });
    node.append(s);
  }
  node.append(
    el('div', {
      class: 'source',
      text: metrics.source === 'summary' ? 'from summary.json' : 'from the replay (no summary.json): clearances and counters unknown',
    }),
  );
}

/** Stacked per-frame stage times over frame time, with a cursor; drawn once, cursor on top. */
export class TimingPlot {
  constructor(canvas, legend, run, onPick) {
    this.canvas = canvas;
    this.run = run;
    this.stages = run.info.stages;
    this.cursor = 0;
    this.base = document.createElement('canvas');
    legend.replaceChildren();
    this.stages.forEach((k, i) => {
      const sw = el('span', { class: 'sw' });
      sw.style.background = stageColor(k, i);
      legend.append(el('span', { class: 'item' }, sw, k));
    });
    canvas.addEventListener('pointerdown', (e) => {
      const r = canvas.getBoundingClientRect();
      const x = e.clientX - r.left;
      if (this.geom && onPick) onPick(this.timeAt(x));
    });
    this.layout();
  }

  timeAt(x) {
    const g = this.geom;
    return g.t0 + ((x - g.left) / g.w) * (g.t1 - g.t0);
  }

  layout() {
    const cssW = Math.max(100, this.canvas.clientWidth || 320);
    const cssH = Math.max(60, this.canvas.clientHeight || 150);
    const dpr = window.devicePixelRatio || 1;
    this.dpr = dpr;
    for (const c of [this.canvas, this.base]) {
      c.width = Math.round(cssW * dpr);
      c.height = Math.round(cssH * dpr);
    }
    this.cssW = cssW;
    this.cssH = cssH;
    this.drawBase();
    this.drawCursor(this.cursor);
  }

  drawBase() {
    const ctx = this.base.getContext('2d');
    const { frames } = this.run;
    const dpr = this.dpr;
    ctx.setTransform(dpr, 0, 0, dpr, 0, 0);
    ctx.clearRect(0, 0, this.cssW, this.cssH);
    const left = 34;
    const right = 6;
    const top = 6;
    const bottom = 18;
    const w = this.cssW - left - right;
    const h = this.cssH - top - bottom;
    const t0 = frames[0].frameT;
    const t1 = Math.max(frames[frames.length - 1].frameT, t0 + 1e-3);
    const totals = frames.map((f) => this.stages.reduce((s, k) => s + (f.ms[k] || 0), 0));
    const sorted = Float64Array.from(totals).sort();
    const maxT = sorted[sorted.length - 1] || 1;
    const p98 = sorted[Math.floor(0.98 * (sorted.length - 1))] || maxT;
    // keep a few spikes from flattening everything: clip at 1.3 x the 98th percentile
    let ymax = maxT > 2 * p98 ? 1.3 * p98 : maxT;
    ymax = niceCeil(ymax);
    this.geom = { left, top, w, h, t0, t1, ymax };
    const X = (t) => left + ((t - t0) / (t1 - t0)) * w;
    const Y = (v) => top + h - (Math.min(v, ymax) / ymax) * h;

    ctx.fillStyle = '#141820';
    ctx.fillRect(left, top, w, h);
    // stacked areas, bottom stage first
    const acc = new Float64Array(frames.length);
    this.stages.forEach((k, si) => {
      ctx.beginPath();
      for (let i = 0; i < frames.length; i++) {
        const x = X(frames[i].frameT);
        const y = Y(acc[i] + (frames[i].ms[k] || 0));
        if (i === 0) ctx.moveTo(x, y);
        else ctx.lineTo(x, y);
      }
      for (let i = frames.length - 1; i >= 0; i--) ctx.lineTo(X(frames[i].frameT), Y(acc[i]));
      ctx.closePath();
      ctx.fillStyle = stageColor(k, si);
      ctx.globalAlpha = 0.85;
      ctx.fill();
      ctx.globalAlpha = 1;
      for (let i = 0; i < frames.length; i++) acc[i] += frames[i].ms[k] || 0;
    });
    // axes
    ctx.strokeStyle = '#5b6878';
    ctx.lineWidth = 1;
    ctx.strokeRect(left + 0.5, top + 0.5, w - 1, h - 1);
    ctx.fillStyle = '#aab4c0';
    ctx.font = '10px system-ui, sans-serif';
    ctx.textAlign = 'right';
    ctx.textBaseline = 'middle';
    for (const v of [0, ymax / 2, ymax]) {
      const y = Y(v);
      ctx.fillText(trim(v), left - 4, y);
      ctx.globalAlpha = 0.25;
      ctx.beginPath();
      ctx.moveTo(left, Math.round(y) + 0.5);
      ctx.lineTo(left + w, Math.round(y) + 0.5);
      ctx.stroke();
      ctx.globalAlpha = 1;
    }
    ctx.save();
    ctx.translate(9, top + h / 2);
    ctx.rotate(-Math.PI / 2);
    ctx.textAlign = 'center';
    ctx.fillText('ms', 0, 0);
    ctx.restore();
    ctx.textAlign = 'center';
    ctx.textBaseline = 'top';
    const step = niceStep((t1 - t0) / 5);
    for (let t = Math.ceil(t0 / step) * step; t <= t1 + 1e-9; t += step) {
      ctx.fillText(trim(t) + (t + step > t1 ? ' s' : ''), X(t), top + h + 3);
    }
    if (maxT > ymax) {
      ctx.textAlign = 'right';
      ctx.fillStyle = '#ffb347';
      ctx.fillText(`clipped (max ${maxT.toFixed(1)})`, left + w - 3, top + 2);
    }
  }

  drawCursor(i) {
    this.cursor = i;
    const ctx = this.canvas.getContext('2d');
    const dpr = this.dpr;
    ctx.setTransform(1, 0, 0, 1, 0, 0);
    ctx.clearRect(0, 0, this.canvas.width, this.canvas.height);
    ctx.drawImage(this.base, 0, 0);
    const f = this.run.frames[i];
    if (!f || !this.geom) return;
    const g = this.geom;
    ctx.setTransform(dpr, 0, 0, dpr, 0, 0);
    const x = g.left + ((f.frameT - g.t0) / (g.t1 - g.t0)) * g.w;
    ctx.strokeStyle = '#ffffff';
    ctx.lineWidth = 1.5;
    ctx.beginPath();
    ctx.moveTo(x, g.top);
    ctx.lineTo(x, g.top + g.h);
    ctx.stroke();
  }
}

function niceStep(x) {
  const p = Math.pow(10, Math.floor(Math.log10(x || 1)));
  const m = x / p;
  return (m <= 1 ? 1 : m <= 2 ? 2 : m <= 5 ? 5 : 10) * p;
}

function niceCeil(x) {
  const s = niceStep(x / 4);
  return Math.ceil(x / s) * s || 1;
}

function trim(v) {
  return String(Math.round(v * 100) / 100);
}
