#!/usr/bin/env node
// End-to-end test of the replay viewer in a real headless Chromium (software WebGL).
//
//   node viewer/test/e2e.mjs --dynfly PATH_TO_DYNFLY --out ARTIFACT_DIR
//        [--view-cmd auto|on|off] [--scene S] [--seed N] [--docs-shot PNG] [--no-fps]
//
// Records short flights with the given dynfly binary, opens them in the viewer from every page
// source available (the pasted self-contained page, a page served by this test, and, when the
// binary has a `view` subcommand, `dynfly view --port 0` and `dynfly view --html`), drives the
// page through its test hook and real input events, checks malformed inputs, and measures the
// playback frame rate. One line per check; exit code 0 only if every check passed.

import { spawn, spawnSync } from 'node:child_process';
import { createServer } from 'node:http';
import { connect } from 'node:net';
import { mkdirSync, readFileSync, writeFileSync, existsSync, statSync, rmSync, readdirSync } from 'node:fs';
import { dirname, join, resolve } from 'node:path';
import { fileURLToPath, pathToFileURL } from 'node:url';
import { decodePng, imageStats, diffFraction } from './png.mjs';
import { inlineRun, escapeForScript, extractPasted, REPLAY_OPEN, SUMMARY_OPEN, REPLAY_TAG, SUMMARY_TAG } from '../inline.mjs';

// paper_scene2 seed 1 by default (--scene/--seed pick another); the failure marker is checked
// on the real run when it fails and always on a copy whose end record says it failed.
let SCENE = 'paper_scene2';
let SEED = '1';
const VIEWER = resolve(dirname(fileURLToPath(import.meta.url)), '..');
const T0 = Date.now();

// ------------------------------------------------------------------ arguments
function parseArgs(argv) {
  const a = { viewCmd: 'auto', fps: true };
  for (let i = 0; i < argv.length; i++) {
    const k = argv[i];
    const next = () => {
      if (i + 1 >= argv.length) usage(`${k} needs a value`);
      return argv[++i];
    };
    if (k === '--dynfly') a.dynfly = resolve(next());
    else if (k === '--out') a.out = resolve(next());
    else if (k === '--view-cmd') a.viewCmd = next();
    else if (k === '--docs-shot') a.docsShot = resolve(next());
    else if (k === '--no-fps') a.fps = false;
    else if (k === '--scene') a.scene = next();
    else if (k === '--seed') a.seed = next();
    else if (k === '--help' || k === '-h') usage();
    else usage(`unknown argument ${k}`);
  }
  if (!a.dynfly || !a.out) usage('--dynfly and --out are required');
  if (!['auto', 'on', 'off'].includes(a.viewCmd)) usage('--view-cmd is auto, on or off');
  return a;
}

function usage(msg) {
  if (msg) console.error(`e2e: ${msg}`);
  console.error('usage: node viewer/test/e2e.mjs --dynfly PATH --out DIR [--view-cmd auto|on|off] [--scene S] [--seed N] [--docs-shot PNG] [--no-fps]');
  process.exit(2);
}

const args = parseArgs(process.argv.slice(2));
if (args.scene) SCENE = args.scene;
if (args.seed) SEED = args.seed;
mkdirSync(args.out, { recursive: true });

// ------------------------------------------------------------------ reporting
const results = [];
function check(name, ok, detail = '') {
  results.push({ name, ok: !!ok });
  console.log(`${ok ? 'PASS' : 'FAIL'} ${name}${detail ? ' \u2014 ' + detail : ''}`);
  return !!ok;
}
function info(msg) {
  console.log(`INFO ${msg}`);
}
/** Run a group of checks; an exception fails the group instead of stopping the test. */
async function group(name, fn) {
  const t = Date.now();
  try {
    await fn();
    info(`${name}: ${((Date.now() - t) / 1000).toFixed(1)} s`);
  } catch (err) {
    check(name, false, `threw: ${(err && err.stack ? err.stack.split('\n').slice(0, 3).join(' | ') : err)}`);
  }
}

const watchdog = setTimeout(() => {
  check('watchdog', false, 'test took longer than 170 s');
  finish();
}, 170000);

// ------------------------------------------------------------------ helpers
function run(cmd, argv, opts = {}) {
  return new Promise((resolvePromise) => {
    const t = Date.now();
    const child = spawn(cmd, argv, { stdio: ['ignore', 'pipe', 'pipe'], ...opts });
    let out = '';
    child.stdout.on('data', (d) => (out += d));
    child.stderr.on('data', (d) => (out += d));
    const timer = setTimeout(() => child.kill('SIGKILL'), opts.timeoutMs || 90000);
    child.on('error', (err) => {
      clearTimeout(timer);
      resolvePromise({ code: -1, out: out + String(err), ms: Date.now() - t });
    });
    child.on('close', (code) => {
      clearTimeout(timer);
      resolvePromise({ code, out, ms: Date.now() - t });
    });
  });
}

function readRun(dir) {
  const sp = join(dir, 'summary.json');
  return runFromText(readFileSync(join(dir, 'replay.jsonl'), 'utf8'), existsSync(sp) ? readFileSync(sp, 'utf8') : null, dir);
}

function runFromText(replay, summaryText, dir = null) {
  const lines = replay.split('\n').filter((l) => l.trim() !== '');
  const frames = lines.filter((l) => l.includes('"type":"frame"')).length;
  return { dir, replay, summaryText, summary: summaryText ? JSON.parse(summaryText) : null, lines, frames };
}

/** The failure marker exists at end_p and is inside the view (overview camera, last frame). */
async function checkFailureMarker(label, page, want) {
  await page.evaluate(() => {
    window.dynflyViewer.setFrame(window.dynflyViewer.frameCount - 1);
    window.dynflyViewer.camera('overview');
  });
  await settle(page);
  const m = await page.evaluate(() => window.dynflyViewer.endMarker());
  const inside = m && m.visible && Math.abs(m.ndc[0]) < 1 && Math.abs(m.ndc[1]) < 1 && m.ndc[2] < 1;
  const near = m && want && Math.hypot(m.world[0] - want[0], m.world[1] - want[1], m.world[2] - want[2]) < 0.01;
  check(`${label}: failure marker at end_p, in view`, inside && near, m ? `world ${m.world.map((x) => x.toFixed(3))}, ndc ${m.ndc.map((x) => x.toFixed(2))}` : 'no marker');
}

function viewSupported(dynfly) {
  const r = spawnSync(dynfly, ['view', '--help'], { encoding: 'utf8', timeout: 15000 });
  const out = `${r.stdout || ''}${r.stderr || ''}`;
  // The binary without `view` answers with its main help (and exit 0), so the exit code alone
  // does not tell: the usage line must name the subcommand.
  return r.status === 0 && /Usage:\s*\S+\s+view\b/.test(out);
}

// ------------------------------------------------------------------ page sources
// Each returns {url, close()} for a page that shows the run in runDir (or the given texts).
const servers = [];
const children = [];

/** The self-contained page, made with the same pasting contract as `dynfly view --html`. */
async function sourceInlined(viewerHtml, replayText, summaryText, name) {
  const file = join(args.out, `${name}.html`);
  writeFileSync(file, inlineRun(viewerHtml, replayText, summaryText));
  return { url: pathToFileURL(file).href, file, close: async () => {} };
}

/** The page served the way `dynfly view RUN_DIR` serves it, by a small server of this test. */
async function sourceServedByTest(viewerHtml, files) {
  const server = createServer((req, res) => {
    const path = new URL(req.url, 'http://x').pathname;
    const body = path === '/' || path === '/viewer.html' ? viewerHtml : files[path.slice(1)];
    if (body === undefined || body === null) {
      res.writeHead(404, { 'content-type': 'text/plain' });
      res.end('not found');
      return;
    }
    res.writeHead(200, { 'content-type': path === '/' ? 'text/html; charset=utf-8' : 'text/plain; charset=utf-8' });
    res.end(body);
  });
  await new Promise((r) => server.listen(0, '127.0.0.1', r));
  servers.push(server);
  return {
    url: `http://127.0.0.1:${server.address().port}/`,
    close: () => new Promise((r) => server.close(r)),
  };
}

/** Sends raw bytes to host:port and resolves with everything the server sent back before closing. */
function rawExchange(port, bytes, timeoutMs = 15000) {
  return new Promise((resolveRaw) => {
    const sock = connect(port, '127.0.0.1');
    const chunks = [];
    const timer = setTimeout(() => {
      sock.destroy();
      resolveRaw({ text: Buffer.concat(chunks).toString('latin1'), timedOut: true });
    }, timeoutMs);
    sock.on('connect', () => sock.write(bytes));
    sock.on('data', (d) => chunks.push(d));
    sock.on('error', () => {});
    sock.on('close', () => {
      clearTimeout(timer);
      resolveRaw({ text: Buffer.concat(chunks).toString('latin1'), timedOut: false });
    });
  });
}

/** `dynfly view RUN_DIR --port 0`: waits for the line with the URL it serves on. */
async function sourceViewServe(runDir) {
  const child = spawn(args.dynfly, ['view', runDir, '--port', '0'], { stdio: ['ignore', 'pipe', 'pipe'] });
  children.push(child);
  let out = '';
  const url = await new Promise((resolveUrl, reject) => {
    const timer = setTimeout(() => reject(new Error(`no http://127.0.0.1:PORT/ line within 15 s; output: ${out.slice(0, 400)}`)), 15000);
    const onData = (d) => {
      out += d;
      const m = out.match(/http:\/\/127\.0\.0\.1:(\d+)\/\S*/);
      if (m) {
        clearTimeout(timer);
        resolveUrl(m[0]);
      }
    };
    child.stdout.on('data', onData);
    child.stderr.on('data', onData);
    child.on('exit', (code) => {
      clearTimeout(timer);
      reject(new Error(`dynfly view exited with ${code} before printing a URL; output: ${out.slice(0, 400)}`));
    });
  });
  return {
    url,
    close: async () => {
      if (child.exitCode !== null) return;
      child.kill('SIGTERM');
      await new Promise((r) => {
        const t = setTimeout(() => {
          child.kill('SIGKILL');
          r();
        }, 3000);
        child.on('exit', () => {
          clearTimeout(t);
          r();
        });
      });
    },
  };
}

/** `dynfly view RUN_DIR --html FILE`: the C++ side's self-contained page. */
async function sourceViewHtml(runDir, file) {
  const r = await run(args.dynfly, ['view', runDir, '--html', file], { timeoutMs: 30000 });
  if (r.code !== 0) throw new Error(`dynfly view --html exited with ${r.code}: ${r.out.slice(0, 400)}`);
  if (!existsSync(file)) throw new Error(`dynfly view --html did not write ${file}`);
  return { url: pathToFileURL(file).href, file, close: async () => {} };
}

// ------------------------------------------------------------------ browser helpers
const CHROMIUM_ARGS = [
  '--headless=new',
  '--no-sandbox',
  '--disable-gpu',
  '--disable-quic',
  '--no-first-run',
  '--disable-background-networking',
  '--disable-component-update',
  '--disable-sync',
  '--use-angle=swiftshader',
  '--enable-unsafe-swiftshader',
];

const pageErrors = [];
const externalRequests = [];
let context = null;

/** A page showing url, ready or failed; `reuse` navigates that page instead of opening one. */
async function openPage(url, label, reuse = null) {
  const page = reuse || (await context.newPage());
  page.__label = label;
  if (!reuse) page.on('pageerror', (err) => pageErrors.push(`${page.__label}: ${err.message}`));
  await page.goto(url, { waitUntil: 'load', timeout: 60000 });
  await page.waitForFunction(() => window.dynflyViewer && window.dynflyViewer.state !== 'loading', null, { timeout: 60000 });
  return page;
}

const hookState = (page) =>
  page.evaluate(() => {
    const h = window.dynflyViewer;
    return {
      state: h.state,
      error: h.error,
      warnings: h.warnings,
      frameCount: h.frameCount,
      currentFrame: h.currentFrame,
      playing: h.playing,
      layers: h.layers,
      webgl: h.webgl,
      source: h.source,
      metricsSource: h.metrics && h.metrics.source,
    };
  });

/** The WebGL canvas's own pixels (preserveDrawingBuffer), after a fresh render: no HTML overlays. */
async function glImage(page) {
  const url = await page.evaluate(async () => {
    await window.dynflyViewer.nextRender();
    return document.getElementById('dv-canvas').toDataURL('image/png');
  });
  return decodePng(Buffer.from(url.slice(url.indexOf(',') + 1), 'base64'));
}

async function settle(page) {
  await page.evaluate(() => window.dynflyViewer.nextRender());
}

const text = (page, sel) => page.$eval(sel, (e) => e.textContent);
const visible = (page, sel) => page.$eval(sel, (e) => !e.hidden && e.offsetParent !== null && e.getBoundingClientRect().height > 0);

function notBlank(img) {
  const s = imageStats(img);
  return { ok: s.colours >= 150 && s.lumaStd >= 6, detail: `${s.colours} distinct colours, luma std ${s.lumaStd.toFixed(1)} (${s.width}x${s.height})` };
}

/** The checks every page that shows a good run must pass. */
async function checkRunPage(label, page, r, { expectSummary = true } = {}) {
  const st = await hookState(page);
  check(`${label}: page ready`, st.state === 'ready' && !st.error, `state ${st.state}${st.error ? ', error: ' + st.error : ''}`);
  check(`${label}: WebGL context`, st.webgl === true);
  check(`${label}: all frames parsed`, st.frameCount === r.frames, `${st.frameCount} of ${r.frames} frame records`);
  check(`${label}: no warnings`, st.warnings.length === 0, st.warnings.join(' / '));
  const img = await glImage(page);
  const nb = notBlank(img);
  check(`${label}: 3D view not blank`, nb.ok, nb.detail);
  if (expectSummary && r.summary) {
    const s = r.summary;
    check(`${label}: metrics from summary.json`, st.metricsSource === 'summary', `source ${st.metricsSource}`);
    const tf = await page.$eval('#dv-metrics tr[data-key="t_flight_s"] td', (e) => e.textContent);
    check(`${label}: metrics panel shows t_flight`, tf === `${s.t_flight_s.toFixed(2)}\u2009s`, `shows "${tf}", summary ${s.t_flight_s}`);
    const oc = await page.$eval('#dv-metrics tr[data-key="outcome"] td', (e) => e.textContent);
    check(`${label}: metrics panel shows outcome`, oc === s.outcome, `shows "${oc}", summary "${s.outcome}"`);
    const rp = await page.$eval('#dv-metrics tr[data-key="replans"] td', (e) => e.textContent);
    const qf = await page.$eval('#dv-metrics tr[data-key="qp_failures"] td', (e) => e.textContent);
    const cn = await page.$eval('#dv-metrics tr[data-key="corridor_narrowed"] td', (e) => e.textContent);
    const cd = await page.$eval('#dv-metrics tr[data-key="corridor_drops"] td', (e) => e.textContent);
    const iou = await page.$eval('#dv-metrics tr[data-key="det_iou"] td', (e) => e.textContent);
    check(
      `${label}: metrics panel shows replans, QP failures, corridor narrowed and drops, IoU`,
      rp === String(s.replans) &&
        qf === String(s.qp_failures) &&
        cn === String(s.corridor_narrowed) &&
        cd === String(s.corridor_drops) &&
        (!s.detection || iou === s.detection.iou.toFixed(3)),
      `replans ${rp}, qp_failures ${qf}, corridor narrowed ${cn} / drops ${cd}, IoU ${iou}`,
    );
    const banner = await text(page, '#dv-banner');
    const cls = await page.$eval('#dv-banner', (e) => e.className);
    check(
      `${label}: outcome banner`,
      banner.includes(s.reason) && cls.includes(s.success ? 'ok' : 'fail') && banner.includes(s.success ? 'SUCCESS' : s.outcome),
      banner.replace(/\s+/g, ' ').slice(0, 160),
    );
  }
  return img;
}

async function expectError(label, page, pattern) {
  const st = await hookState(page);
  const shown = (await visible(page, '#dv-error')) ? await text(page, '#dv-error') : '';
  check(
    `${label}: readable error shown`,
    st.state === 'error' && pattern.test(shown),
    `state ${st.state}, message: ${JSON.stringify(shown.slice(0, 200))}`,
  );
}

// ------------------------------------------------------------------ the test
let browser = null;

async function main() {
  info(`dynfly ${args.dynfly}; artifacts in ${args.out}`);
  check('dynfly binary exists', existsSync(args.dynfly), args.dynfly);

  // dist/viewer.html: build it when missing or older than the sources
  const dist = join(VIEWER, 'dist/viewer.html');
  const newest = Math.max(
    ...['build.mjs', 'inline.mjs', ...readdirSync(join(VIEWER, 'src')).map((f) => 'src/' + f)].map((f) => statSync(join(VIEWER, f)).mtimeMs),
  );
  if (!existsSync(dist) || statSync(dist).mtimeMs < newest) {
    if (!existsSync(join(VIEWER, 'node_modules/esbuild'))) {
      check('viewer built', false, `no ${dist} and no node_modules: run "npm ci && npm run build" in ${VIEWER}`);
      return;
    }
    const b = await run(process.execPath, [join(VIEWER, 'build.mjs')], { cwd: VIEWER });
    check('viewer built (dist was missing or stale)', b.code === 0, b.out.trim().split('\n').pop());
  }
  const viewerHtml = readFileSync(dist, 'utf8');
  check('dist/viewer.html has one empty replay and one empty summary element', (() => {
    try {
      inlineRun(viewerHtml, '', '');
      return true;
    } catch {
      return false;
    }
  })());
  check('dist/viewer.html loads nothing from the network', !/<(script|link|img)[^>]+(src|href)=["']?(https?:)?\/\//i.test(viewerHtml));
  info(`dist/viewer.html ${(viewerHtml.length / 1024).toFixed(0)} KiB`);

  // record the flights (in parallel: 2 cores)
  const runDir = join(args.out, 'run');
  const forestDir = join(args.out, 'run_forest');
  for (const d of [runDir, forestDir]) rmSync(d, { recursive: true, force: true });
  const [r1, r2] = await Promise.all([
    run(args.dynfly, ['run', SCENE, '--seed', SEED, '--out', runDir]),
    args.fps ? run(args.dynfly, ['run', 'forest_dynamic', '--seed', '1', '--out', forestDir]) : Promise.resolve(null),
  ]);
  writeFileSync(join(args.out, 'dynfly_run.log'), r1.out + (r2 ? '\n----\n' + r2.out : ''));
  if (!check(`dynfly run ${SCENE} --seed ${SEED}`, r1.code === 0 && existsSync(join(runDir, 'replay.jsonl')), `exit ${r1.code}, ${r1.ms} ms`)) return;
  const R = readRun(runDir);
  info(`${SCENE} seed ${SEED}: ${R.frames} frames, ${(R.replay.length / 1048576).toFixed(1)} MiB, outcome ${R.summary && R.summary.outcome}`);
  // A short prefix of the run (header, 40 frames, the end record) for the checks that do not
  // need the whole flight
  const nSmall = Math.min(40, R.frames);
  const Rsmall = runFromText(R.lines.slice(0, nSmall + 1).concat(R.lines[R.lines.length - 1]).join('\n') + '\n', R.summaryText);

  let F = null;
  if (r2) {
    if (check('dynfly run forest_dynamic --seed 1', r2.code === 0 && existsSync(join(forestDir, 'replay.jsonl')), `exit ${r2.code}, ${r2.ms} ms`)) F = readRun(forestDir);
  }

  const { chromium } = await import('playwright-core');
  browser = await chromium.launch({ executablePath: '/usr/bin/chromium', args: CHROMIUM_ARGS, timeout: 60000 });
  info(`chromium ${browser.version()}`);
  context = await browser.newContext({ viewport: { width: 1600, height: 900 }, deviceScaleFactor: 1 });
  // the page must work offline: any request leaving this machine is an error
  await context.route(/^https?:\/\/(?!127\.0\.0\.1[:/])/, (route) => {
    externalRequests.push(route.request().url());
    route.abort();
  });

  // --- 1. the self-contained page: full interaction checks
  await group('inlined page', async () => {
    const src = await sourceInlined(viewerHtml, R.replay, R.summaryText, 'scene2');
    const page = await openPage(src.url, 'inlined');
    const img0 = await checkRunPage('inlined', page, R);
    const glInfo = await page.evaluate(() => {
      const gl = document.getElementById('dv-canvas').getContext('webgl2');
      const e = gl && gl.getExtension('WEBGL_debug_renderer_info');
      return gl ? gl.getParameter(e ? e.UNMASKED_RENDERER_WEBGL : gl.RENDERER) : 'none';
    });
    info(`WebGL renderer: ${glInfo}`);
    await page.screenshot({ path: join(args.out, 'scene2_frame0.png'), fullPage: true });

    const again = await glImage(page);
    check('inlined: identical renders compare equal (diff is meaningful)', diffFraction(img0, again) === 0, `diff ${diffFraction(img0, again)}`);

    // timeline through the hook
    const mid = Math.floor(R.frames / 2);
    await page.evaluate((i) => window.dynflyViewer.setFrame(i), mid);
    const imgMid = await glImage(page);
    const st = await hookState(page);
    const d1 = diffFraction(img0, imgMid);
    check('inlined: setFrame moves the view', st.currentFrame === mid && d1 > 0.01, `frame ${st.currentFrame}, ${(d1 * 100).toFixed(1)}% of pixels changed`);
    const tText = await text(page, '#dv-time');
    check('inlined: frame time shown', /t \d+\.\d\d \/ \d+\.\d\d s\s+frame \d+\/\d+/.test(tText) && tText.includes(`frame ${mid + 1}/${R.frames}`), JSON.stringify(tText));
    const drawn = await page.evaluate(() => window.dynflyViewer.drawn());
    check(
      'inlined: per-frame layers drawn',
      drawn.points > 0 && drawn.trajectorySegments > 0 && drawn.mpcSegments > 0 && drawn.pathSegments > 0 && drawn.corridorTriangles.some((n) => n > 0),
      JSON.stringify({ ...drawn, layers: undefined }),
    );
    await page.screenshot({ path: join(args.out, 'scene2_mid.png'), fullPage: true });
    if (args.docsShot) {
      // the frame in the middle half of the flight with the most going on (tracks, dynamic points)
      const fr = R.lines.map((l) => JSON.parse(l)).filter((r) => r.type === 'frame');
      let best = mid;
      let score = -1;
      for (let i = Math.floor(fr.length / 4); i < Math.floor((3 * fr.length) / 4); i++) {
        const f = fr[i];
        const sc = (f.tracks || []).length * 200 + (f.points || []).filter((p) => p[3] === 2).length;
        if (sc > score) {
          score = sc;
          best = i;
        }
      }
      await page.evaluate((i) => {
        window.dynflyViewer.setFrame(i);
        window.dynflyViewer.camera('chase');
      }, best);
      await settle(page);
      mkdirSync(dirname(args.docsShot), { recursive: true });
      await page.screenshot({ path: args.docsShot });
      info(`wrote ${args.docsShot} (frame ${best})`);
      await page.evaluate((i) => window.dynflyViewer.setFrame(i), mid);
    }

    // the slider with a real mouse click at 75 % of its width
    const box = await page.locator('#dv-slider').boundingBox();
    await page.mouse.click(box.x + 0.75 * box.width, box.y + box.height / 2);
    await settle(page);
    const st2 = await hookState(page);
    const expect = Math.round(0.75 * (R.frames - 1));
    const imgSl = await glImage(page);
    const d2 = diffFraction(imgMid, imgSl);
    check(
      'inlined: slider click scrubs the timeline',
      Math.abs(st2.currentFrame - expect) <= Math.max(2, 0.03 * R.frames) && d2 > 0.005,
      `frame ${st2.currentFrame} (expected ~${expect}), ${(d2 * 100).toFixed(1)}% changed`,
    );

    // keyboard: arrow steps, space plays/pauses
    await page.locator('#dv-hud').click({ force: true }).catch(() => {});
    await page.keyboard.press('ArrowLeft');
    const st3 = await hookState(page);
    check('inlined: ArrowLeft steps back one frame', st3.currentFrame === st2.currentFrame - 1, `${st2.currentFrame} -> ${st3.currentFrame}`);
    await page.evaluate(() => window.dynflyViewer.setFrame(0));
    await page.keyboard.press('Space');
    await page.waitForTimeout(700);
    const st4 = await hookState(page);
    await page.keyboard.press('Space');
    const st5 = await hookState(page);
    check('inlined: space plays and pauses', st4.playing && st4.currentFrame > 0 && !st5.playing, `playing ${st4.playing} at frame ${st4.currentFrame}, then playing ${st5.playing}`);
    await page.click('#dv-play');
    await page.waitForTimeout(400);
    const st6 = await hookState(page);
    await page.click('#dv-play');
    // On a slow machine a short flight can reach its end (which stops the playback) before that
    // click, which then plays it again from the start: pause for the checks that follow.
    for (let k = 0; k < 3 && (await hookState(page)).playing; k++) await page.click('#dv-play');
    check('inlined: play button', st6.playing && st6.currentFrame > st5.currentFrame, `frame ${st5.currentFrame} -> ${st6.currentFrame}`);
    check('inlined: play button pauses', !(await hookState(page)).playing);

    // a layer toggle with a real click
    await page.evaluate((i) => window.dynflyViewer.setFrame(i), mid);
    const before = await glImage(page);
    await page.click('#layer-points');
    const after = await glImage(page);
    const st7 = await hookState(page);
    const d3 = diffFraction(before, after);
    check('inlined: clicking "Points" hides the points', st7.layers.points === false && d3 > 0.001, `layers.points ${st7.layers.points}, ${(d3 * 100).toFixed(2)}% changed`);
    await page.screenshot({ path: join(args.out, 'scene2_points_off.png'), fullPage: true });
    await page.click('#layer-points');
    const back = await glImage(page);
    check('inlined: clicking "Points" again restores the view', (await hookState(page)).layers.points === true && diffFraction(before, back) === 0);
    // The MPC plan often runs along the A* path and is drawn under it: it is compared with the
    // path hidden. It is a thin line whose length on screen depends on the flight, so any changed
    // pixel counts (the view is exactly reproducible: see the "Points" check above).
    for (const [k, name, hide, minChange] of [
      ['corridors', 'Corridors', null, 0.0002],
      ['world', 'World', null, 0.0002],
      ['mpc', 'MPC prediction', 'path', 0],
    ]) {
      if (hide) await page.click(`#layer-${hide}`);
      const base = hide ? await glImage(page) : before;
      await page.click(`#layer-${k}`);
      const im = await glImage(page);
      const on = (await hookState(page)).layers[k];
      await page.click(`#layer-${k}`);
      if (hide) await page.click(`#layer-${hide}`);
      check(`inlined: toggling "${name}" changes the view`, on === false && diffFraction(base, im) > minChange, `${(diffFraction(base, im) * 100).toFixed(3)}% changed`);
    }
    // truth colouring: only differs where detector and truth disagree, so compare point colours
    await page.click('#layer-truth');
    const stT = await hookState(page);
    check('inlined: truth colouring toggle', stT.layers.truth === true);
    await page.click('#layer-truth');

    // the outcome marker at end_p (a flight that succeeds is checked with a made-up failure below)
    if (R.summary && !R.summary.success) {
      await checkFailureMarker('inlined', page, R.summary.end_p_W);
      await page.screenshot({ path: join(args.out, 'scene2_end_overview.png'), fullPage: true });
    } else info('this flight succeeded: the failure marker is checked on a copy with a failing end record');
    const plotOk = await page.$eval('#dv-plot', (c) => c.width > 100 && c.height > 50);
    check('inlined: stage timing plot drawn', plotOk);
    await page.close();
    await src.close();
  });

  // --- 2. served the way `dynfly view RUN_DIR` serves it (by this test); also without summary.json
  await group('served page', async () => {
    // (the prefix of the run: the whole flight is served by `dynfly view` below, when there)
    const src = await sourceServedByTest(viewerHtml, { 'replay.jsonl': Rsmall.replay, 'summary.json': Rsmall.summaryText });
    const page = await openPage(src.url, 'served');
    await checkRunPage('served (test server)', page, Rsmall);
    check('served (test server): data fetched, not embedded', (await hookState(page)).source === 'served');
    await src.close();

    const src2 = await sourceServedByTest(viewerHtml, { 'replay.jsonl': Rsmall.replay });
    const page2 = await openPage(src2.url, 'served-nosummary', page);
    const st = await hookState(page2);
    const oc = await page2.$eval('#dv-metrics tr[data-key="outcome"] td', (e) => e.textContent);
    const endRec = JSON.parse(Rsmall.lines[Rsmall.lines.length - 1]);
    check(
      'served without summary.json (404): metrics from the end record',
      st.state === 'ready' && !st.error && st.metricsSource === 'replay' && oc === endRec.outcome,
      `state ${st.state}, source ${st.metricsSource}, outcome "${oc}"`,
    );
    await src2.close();

    const src3 = await sourceServedByTest(viewerHtml, {});
    const page3 = await openPage(src3.url, 'served-404', page);
    await expectError('served, replay.jsonl 404', page3, /could not load replay\.jsonl .*404/);
    await src3.close();

    const src4 = await sourceServedByTest(viewerHtml, { 'replay.jsonl': '' });
    const page4 = await openPage(src4.url, 'served-empty', page);
    await expectError('served, empty replay.jsonl', page4, /replay\.jsonl is empty/);
    await page4.screenshot({ path: join(args.out, 'error_empty.png'), fullPage: true });
    await page4.close();
    await src4.close();
  });

  // --- 3. the future frame.dyn field (synthesised here: cells around the moving objects)
  await group('dynamic cells', async () => {
    const res = 0.2;
    let cellsAtMid = 0;
    const mid = Math.floor(Rsmall.frames / 2);
    let fi = 0;
    const lines = Rsmall.lines.map((l) => {
      const rec = JSON.parse(l);
      if (rec.type !== 'frame') return l;
      const cells = [];
      for (const o of rec.objects || []) {
        const v = o.v || [0, 0, 0];
        for (let s = 0; s <= 10; s++) {
          // a 3x3x3 block swept along the velocity for 1 s
          const p = o.center.map((x, k) => Math.floor((x + v[k] * 0.1 * s) / res));
          for (let dx = -1; dx <= 1; dx++) for (let dy = -1; dy <= 1; dy++) for (let dz = -1; dz <= 1; dz++) cells.push([p[0] + dx, p[1] + dy, p[2] + dz]);
        }
      }
      const uniq = [...new Map(cells.map((c) => [c.join(','), c])).values()];
      if (fi === mid) cellsAtMid = uniq.length;
      fi++;
      rec.dyn = { res, cells: uniq };
      return JSON.stringify(rec);
    });
    const src = await sourceInlined(viewerHtml, lines.join('\n') + '\n', Rsmall.summaryText, 'scene2_dyn');
    const page = await openPage(src.url, 'dyn');
    const st0 = await hookState(page);
    check('dyn: page with frame.dyn ready', st0.state === 'ready' && !st0.error, st0.error || '');
    await page.evaluate((i) => {
      window.dynflyViewer.setFrame(i);
      window.dynflyViewer.camera('overview');
    }, mid);
    const drawn = await page.evaluate(() => window.dynflyViewer.drawn());
    check('dyn: all cells of the frame drawn as instances', drawn.dynCells === cellsAtMid && cellsAtMid > 0, `${drawn.dynCells} of ${cellsAtMid}`);
    const a = await glImage(page);
    await page.screenshot({ path: join(args.out, 'scene2_dyn_cells.png'), fullPage: true });
    await page.click('#layer-dyn');
    const b = await glImage(page);
    const st1 = await hookState(page);
    check('dyn: clicking "Dynamic cells" hides them', st1.layers.dyn === false && diffFraction(a, b) > 0.0002, `${(diffFraction(a, b) * 100).toFixed(2)}% changed`);
    await page.close();
  });

  // --- 4. a failing end record (made up when the recorded flight succeeded)
  await group('failure outcome', async () => {
    const last = JSON.parse(Rsmall.lines[nSmall]);
    const end = { type: 'end', success: false, outcome: 'collision_moving', reason: 'collision made up by the e2e test at t=1.000 s', t: last.t, end_p: last.p };
    const body = Rsmall.lines.slice(0, nSmall + 1).concat(JSON.stringify(end)).join('\n') + '\n';
    const src = await sourceInlined(viewerHtml, body, null, 'failure');
    const page = await openPage(src.url, 'failure');
    const banner = await text(page, '#dv-banner');
    const cls = await page.$eval('#dv-banner', (e) => e.className);
    check('failure: banner shows the failure and its reason', cls.includes('fail') && banner.includes('FAILURE: collision_moving') && banner.includes(end.reason), banner.replace(/\s+/g, ' ').slice(0, 160));
    const oc = await page.$eval('#dv-metrics tr[data-key="outcome"] td', (e) => e.textContent);
    check('failure: metrics from the end record (no summary.json)', oc === 'collision_moving' && (await hookState(page)).metricsSource === 'replay', `outcome "${oc}"`);
    await checkFailureMarker('failure', page, end.end_p);
    await page.screenshot({ path: join(args.out, 'failure_overview.png'), fullPage: true });
    await page.close();
  });

  // --- 5. malformed inputs
  await group('malformed inputs', async () => {
    const cutAt = Math.min(21, Rsmall.lines.length - 2); // header + 20 frames, then half a line
    const truncated = Rsmall.lines.slice(0, cutAt).join('\n') + '\n' + Rsmall.lines[cutAt].slice(0, Math.floor(Rsmall.lines[cutAt].length / 2));
    const src = await sourceInlined(viewerHtml, truncated, null, 'bad_truncated');
    const page = await openPage(src.url, 'truncated');
    const st = await hookState(page);
    const warn = (await visible(page, '#dv-warning')) ? await text(page, '#dv-warning') : '';
    check(
      'truncated replay: warning shown, complete frames kept',
      st.state === 'ready' && !st.error && st.frameCount === cutAt - 1 && /truncated/i.test(warn) && warn.includes(`line ${cutAt + 1}`),
      `state ${st.state}, ${st.frameCount} frames, warning ${JSON.stringify(warn.slice(0, 160))}`,
    );
    const nb = notBlank(await glImage(page));
    check('truncated replay: still draws', nb.ok, nb.detail);
    await page.evaluate(() => window.dynflyViewer.setFrame(1e9));
    check('truncated replay: timeline covers the kept frames', (await hookState(page)).currentFrame === cutAt - 2);
    await page.screenshot({ path: join(args.out, 'bad_truncated.png'), fullPage: true });

    const cases = [
      ['garbage text', 'this is not a replay\n{{{ nor JSON\n', /line 1 is not a dynfly-replay header \(not JSON/],
      ['wrong header', JSON.stringify({ type: 'header', format: 'other-format', version: 1 }) + '\n' + Rsmall.lines.slice(1).join('\n'), /line 1 is not a dynfly-replay header \(type "header", format "other-format"/],
      ['header only', R.lines[0] + '\n' + R.lines[R.lines.length - 1] + '\n', /no frame records/],
      ['corrupt line mid-file', [...Rsmall.lines.slice(0, 10), '{"type":"frame","t":0.3,"p":"unterminated', ...Rsmall.lines.slice(11)].join('\n'), /replay\.jsonl line 11: unexpected end of JSON \(file truncated\?\)/],
      ['JSON array instead of header', '[1,2,3]\n', /line 1 is not a dynfly-replay header \(it is not a JSON object\)/],
    ];
    let p = page;
    for (const [name, body, re] of cases) {
      const s = await sourceInlined(viewerHtml, body, null, 'bad_' + name.replace(/\W+/g, '_'));
      p = await openPage(s.url, name, p);
      await expectError(name, p, re);
      await p.screenshot({ path: join(args.out, `bad_${name.replace(/\W+/g, '_')}.png`), fullPage: true });
    }
    // an exception nobody catches (thrown on purpose here) is shown, not swallowed
    p.__label = 'deliberate exception';
    await p.evaluate(() => setTimeout(() => {
      throw new Error('deliberate test exception');
    }, 0));
    await p.waitForTimeout(200);
    const ex = await text(p, '#dv-error');
    check('uncaught exception: shown in the page', /unexpected error: .*deliberate test exception/.test(ex), JSON.stringify(ex.slice(-120)));
    await p.close();

    // no WebGL (getContext answers null, as in a browser with WebGL off): an error, metrics still shown
    const srcNoGl = await sourceInlined(viewerHtml, Rsmall.replay, Rsmall.summaryText, 'nowebgl');
    const pg = await context.newPage();
    pg.on('pageerror', (err) => pageErrors.push(`no webgl: ${err.message}`));
    await pg.addInitScript(() => {
      const orig = HTMLCanvasElement.prototype.getContext;
      HTMLCanvasElement.prototype.getContext = function (type, ...rest) {
        return /webgl/i.test(type) ? null : orig.call(this, type, ...rest);
      };
    });
    await pg.goto(srcNoGl.url);
    await pg.waitForFunction(() => window.dynflyViewer && window.dynflyViewer.state !== 'loading');
    const ng = await hookState(pg);
    const ngErr = (await visible(pg, '#dv-error')) ? await text(pg, '#dv-error') : '';
    const ngT = await pg.$eval('#dv-metrics tr[data-key="t_flight_s"] td', (e) => e.textContent).catch(() => '');
    check(
      'no WebGL: readable error, metrics still shown',
      ng.webgl === false && /WebGL is not available/.test(ngErr) && ngT !== '' && ng.frameCount === Rsmall.frames,
      `webgl ${ng.webgl}, t_flight "${ngT}", error ${JSON.stringify(ngErr.slice(0, 100))}`,
    );
    await pg.screenshot({ path: join(args.out, 'no_webgl.png'), fullPage: true });
    await pg.close();

    // the bare page (nothing pasted, opened from disk): a prompt, then a file chosen by the user
    const bare = await openPage(pathToFileURL(dist).href, 'bare');
    const sb = await hookState(bare);
    check('bare dist page from file://: asks for a file', sb.state === 'empty' && !sb.error && (await visible(bare, '#dv-drop')), `state ${sb.state}`);
    await bare.screenshot({ path: join(args.out, 'bare_page.png'), fullPage: true });
    await bare.setInputFiles('#dv-file', { name: 'replay.jsonl', mimeType: 'text/plain', buffer: Buffer.from('') });
    await bare.waitForFunction(() => window.dynflyViewer.state !== 'loading' && window.dynflyViewer.state !== 'empty');
    await expectError('empty file opened by the user', bare, /replay\.jsonl is empty/);
    await bare.setInputFiles('#dv-file', [
      { name: 'replay.jsonl', mimeType: 'text/plain', buffer: Buffer.from(Rsmall.replay) },
      { name: 'summary.json', mimeType: 'application/json', buffer: Buffer.from(Rsmall.summaryText || '') },
    ]);
    await bare.waitForFunction(() => window.dynflyViewer.state === 'ready', null, { timeout: 30000 });
    await checkRunPage('files opened by the user', bare, Rsmall);
    await bare.close();
  });

  // --- 6. `dynfly view`, when the binary has it
  const hasView = args.viewCmd === 'on' || (args.viewCmd === 'auto' && viewSupported(args.dynfly));
  if (args.viewCmd === 'on' && !viewSupported(args.dynfly)) check('dynfly has a view subcommand', false, '--view-cmd on, but `dynfly view --help` does not show its usage');
  if (!hasView) info(`skipping the dynfly view checks (${args.viewCmd === 'off' ? '--view-cmd off' : 'this dynfly has no view subcommand'})`);
  else {
    await group('dynfly view --port 0', async () => {
      const src = await sourceViewServe(runDir);
      info(`dynfly view serves ${src.url}`);
      try {
        const page = await openPage(src.url, 'dynfly view');
        await checkRunPage('dynfly view --port 0', page, R);
        await page.screenshot({ path: join(args.out, 'view_served.png'), fullPage: true });
        await page.close();
      } finally {
        await src.close();
      }
    });
    await group('dynfly view server', async () => {
      // HTTP behaviour of the C++ server, without a browser: status codes, HEAD, a client that
      // never sends its request, a stop signal while one is connected.
      const child = spawn(args.dynfly, ['view', runDir, '--port', '0'], { stdio: ['ignore', 'pipe', 'pipe'] });
      children.push(child);
      let out = '';
      child.stdout.on('data', (d) => (out += d));
      child.stderr.on('data', (d) => (out += d));
      const exited = new Promise((r) => child.on('exit', (code, signal) => r({ code, signal })));
      const t0 = Date.now();
      while (!/127\.0\.0\.1:(\d+)/.test(out) && Date.now() - t0 < 15000) await new Promise((r) => setTimeout(r, 50));
      const port = Number((out.match(/127\.0\.0\.1:(\d+)/) || [])[1]);
      if (!check('dynfly view server: prints its port', port > 0, out.slice(0, 200))) return;
      const size = statSync(join(runDir, 'replay.jsonl')).size;
      const head = await rawExchange(port, 'HEAD /replay.jsonl HTTP/1.1\r\nHost: x\r\n\r\n');
      check('dynfly view server: HEAD gives the length and no body',
        head.text.startsWith('HTTP/1.1 200') && head.text.includes(`Content-Length: ${size}\r\n`) && head.text.endsWith('\r\n\r\n'),
        head.text.split('\r\n')[0]);
      const missing = await rawExchange(port, 'GET /etc/passwd HTTP/1.1\r\n\r\n');
      check('dynfly view server: other paths are 404', missing.text.startsWith('HTTP/1.1 404'), missing.text.split('\r\n')[0]);
      const post = await rawExchange(port, 'POST / HTTP/1.1\r\nContent-Length: 0\r\n\r\n');
      check('dynfly view server: POST is 405', post.text.startsWith('HTTP/1.1 405'), post.text.split('\r\n')[0]);
      const huge = await rawExchange(port, 'GET / HTTP/1.1\r\nX-Big: ' + 'a'.repeat(70000) + '\r\n\r\n');
      check('dynfly view server: a request header over 64 KiB is 431', huge.text.startsWith('HTTP/1.1 431'), huge.text.split('\r\n')[0]);
      // A client that connects and never sends must not keep the page from loading.
      const idle = rawExchange(port, '', 30000);
      await new Promise((r) => setTimeout(r, 200));
      const page = await rawExchange(port, 'GET / HTTP/1.1\r\n\r\n', 30000);
      const idleDone = await idle;
      check('dynfly view server: an idle client is dropped and the page still served',
        page.text.startsWith('HTTP/1.1 200') && !idleDone.timedOut, `${page.text.split('\r\n')[0]}; idle client closed by the server: ${!idleDone.timedOut}`);
      // SIGTERM while a client is connected: a clean exit (code 0, "stopped"), not the SIGKILL.
      const idle2 = rawExchange(port, 'GET / HTTP/1.1\r\n', 30000);
      await new Promise((r) => setTimeout(r, 300));
      child.kill('SIGTERM');
      const killer = setTimeout(() => child.kill('SIGKILL'), 4000);
      const ex = await exited;
      clearTimeout(killer);
      await idle2;
      check('dynfly view server: SIGTERM during a request stops it cleanly', ex.code === 0 && ex.signal === null && out.includes('dynfly view: stopped'),
        `exit code ${ex.code}, signal ${ex.signal}`);
    });
    await group('dynfly view --html', async () => {
      const file = join(args.out, 'view_html.html');
      const src = await sourceViewHtml(runDir, file);
      const html = readFileSync(file, 'utf8');
      const pastedReplay = extractPasted(html, REPLAY_OPEN);
      const pastedSummary = extractPasted(html, SUMMARY_OPEN);
      check('dynfly view --html: replay pasted per the contract', pastedReplay === escapeForScript(R.replay), `${pastedReplay ? pastedReplay.length : 'no'} chars pasted`);
      check('dynfly view --html: summary pasted per the contract', pastedSummary === escapeForScript(R.summaryText || ''));
      // the page around the pasted text must be a viewer.html: blank the pasted parts and
      // inlineRun must give the same bytes back
      const template = html.replace(REPLAY_OPEN + pastedReplay + '</script>', () => REPLAY_TAG).replace(SUMMARY_OPEN + pastedSummary + '</script>', () => SUMMARY_TAG);
      let same = false;
      try {
        same = inlineRun(template, R.replay, R.summaryText) === html;
      } catch (err) {
        same = false;
      }
      check('dynfly view --html: output equals inlineRun(its viewer.html, replay, summary)', same);
      info(`dynfly view --html page ${template === viewerHtml ? 'is' : 'is NOT'} byte-identical to viewer/dist/viewer.html`);
      const page = await openPage(src.url, 'dynfly view --html');
      await checkRunPage('dynfly view --html', page, R);
      await page.close();
    });
  }

  // --- 7. playback frame rate on forest_dynamic (software GL)
  if (F) {
    await group('forest playback', async () => {
      const src = await sourceInlined(viewerHtml, F.replay, F.summaryText, 'forest');
      const page = await openPage(src.url, 'forest');
      await checkRunPage('forest', page, F);
      const load = await page.evaluate(() => ({ parse: window.dynflyViewer.parseMs, build: window.dynflyViewer.buildMs }));
      await page.evaluate(() => {
        window.dynflyViewer.setSpeed(1);
        window.dynflyViewer.setFrame(0);
        window.dynflyViewer.play();
      });
      const t0 = Date.now();
      await page.waitForTimeout(4000);
      const res = await page.evaluate(() => {
        const h = window.dynflyViewer;
        return { stats: h.stats, frame: h.currentFrame, playing: h.playing };
      });
      const wall = (Date.now() - t0) / 1000;
      await page.evaluate(() => window.dynflyViewer.pause());
      const fr = F.lines.filter((l) => l.includes('"type":"frame"')).map((l) => JSON.parse(l).t);
      const tShown = fr[res.frame];
      const s = res.stats;
      info(
        `forest_dynamic playback (headless Chromium, SwiftShader software GL, 1600x900 page): ` +
          `${s.fps ? s.fps.toFixed(1) : '?'} fps over ${s.samples} frames, mean frame ${s.frameMs ? s.frameMs.toFixed(1) : '?'} ms, ` +
          `worst ${s.worstFrameMs ? s.worstFrameMs.toFixed(0) : '?'} ms, render() ${s.renderMs ? s.renderMs.toFixed(1) : '?'} ms; ` +
          `parse ${load.parse.toFixed(0)} ms, build ${load.build.toFixed(0)} ms for ${(F.replay.length / 1048576).toFixed(1)} MiB`,
      );
      // The playback clock follows wall time at 1x (a behaviour, with room for a loaded machine);
      // the frame rate is a measurement, reported above and never a pass/fail condition.
      check('forest: playback runs in real time', tShown > 0.5 * wall && tShown < 1.3 * wall + 0.3, `t ${tShown.toFixed(2)} s shown after ${wall.toFixed(2)} s at 1x`);
      check('forest: playback drew frames', s.samples > 0, `${s.samples} frames, ${s.fps ? s.fps.toFixed(1) : 'none'} fps`);
      await page.screenshot({ path: join(args.out, 'forest.png'), fullPage: true });
      await page.close();
    });
  }

  const unexpected = pageErrors.filter((e) => !e.startsWith('deliberate exception:'));
  check('no uncaught page errors (other than the deliberate one)', unexpected.length === 0 && pageErrors.length === 1, pageErrors.slice(0, 5).join(' | '));
  check('no network requests leave the machine', externalRequests.length === 0, externalRequests.slice(0, 3).join(' '));
}

let finished = false;
async function finish() {
  if (finished) return;
  finished = true;
  clearTimeout(watchdog);
  for (const c of children) if (c.exitCode === null) c.kill('SIGKILL');
  for (const s of servers) s.close();
  if (browser) await browser.close().catch(() => {});
  const passed = results.filter((r) => r.ok).length;
  const failed = results.length - passed;
  console.log(`INFO artifacts (screenshots, pages, logs) in ${args.out}; ${((Date.now() - T0) / 1000).toFixed(1)} s`);
  console.log(`${passed} passed, ${failed} failed`);
  process.exit(failed === 0 && passed > 0 ? 0 : 1);
}

main()
  .catch((err) => check('e2e', false, `threw: ${err && err.stack ? err.stack : err}`))
  .finally(finish);
