#!/usr/bin/env node
// Playback cost of a long flight in headless Chromium (software GL here: SwiftShader).
//
//   node viewer/test/perf.mjs --run RUN_DIR [--seconds 30] [--hz 30] [--out DIR] [--play 8]
//
// Stretches the recorded run to --seconds of flight at --hz frames per second (its frames
// played forth and back, times made monotonic), which is what a 30 s flight with a 30 Hz depth
// camera weighs: ~900 frames of up to 1,500 points and up to 4,000 dynamic cells each. Then it
// loads the self-contained page and reports parse/build time, the JS heap and the frame rate of
// real-time playback with the chase camera and with the overview camera. Not a pass/fail test.
import { readFileSync, writeFileSync, mkdirSync, existsSync } from 'node:fs';
import { join, resolve, dirname } from 'node:path';
import { fileURLToPath, pathToFileURL } from 'node:url';
import { inlineRun } from '../inline.mjs';

const VIEWER = resolve(dirname(fileURLToPath(import.meta.url)), '..');
const a = { seconds: 30, hz: 30, out: '/tmp/viewer-perf', play: 8 };
const argv = process.argv.slice(2);
for (let i = 0; i < argv.length; i++) {
  const k = argv[i];
  const v = argv[++i];
  if (k === '--run') a.run = resolve(v);
  else if (k === '--seconds') a.seconds = Number(v);
  else if (k === '--hz') a.hz = Number(v);
  else if (k === '--out') a.out = resolve(v);
  else if (k === '--play') a.play = Number(v);
  else {
    console.error(`perf: unknown argument ${k}\nusage: node viewer/test/perf.mjs --run RUN_DIR [--seconds 30] [--hz 30] [--out DIR] [--play 8]`);
    process.exit(2);
  }
}
if (!a.run) {
  console.error('perf: --run RUN_DIR is required (a `dynfly run` output folder)');
  process.exit(2);
}
mkdirSync(a.out, { recursive: true });

const lines = readFileSync(join(a.run, 'replay.jsonl'), 'utf8').split('\n').filter((l) => l.trim());
const header = lines[0];
const frames = lines.filter((l) => l.includes('"type":"frame"')).map((l) => JSON.parse(l));
const end = JSON.parse(lines[lines.length - 1]);
const n = Math.round(a.seconds * a.hz);
const out = [header];
let maxPts = 0;
let maxDyn = 0;
for (let i = 0; i < n; i++) {
  // forth and back through the recorded flight, in real time
  const T = Math.max(1e-3, frames[frames.length - 1].t - frames[0].t);
  const ph = (i / a.hz) % (2 * T);
  const ts = frames[0].t + (ph <= T ? ph : 2 * T - ph);
  let k = 0;
  while (k + 1 < frames.length && frames[k + 1].t <= ts) k++;
  const src = frames[k];
  const f = { ...src, t: i / a.hz, frame_t: i / a.hz };
  maxPts = Math.max(maxPts, (f.points || []).length);
  maxDyn = Math.max(maxDyn, f.dyn ? f.dyn.cells.length : 0);
  out.push(JSON.stringify(f));
}
out.push(JSON.stringify({ ...end, t: (n - 1) / a.hz }));
const text = out.join('\n') + '\n';
const summaryPath = join(a.run, 'summary.json');
const html = inlineRun(readFileSync(join(VIEWER, 'dist/viewer.html'), 'utf8'), text, existsSync(summaryPath) ? readFileSync(summaryPath, 'utf8') : null);
const file = join(a.out, 'perf.html');
writeFileSync(file, html);
console.log(`replay: ${n} frames over ${a.seconds} s, ${(text.length / 1048576).toFixed(1)} MiB, up to ${maxPts} points and ${maxDyn} dynamic cells a frame`);

const { chromium } = await import('playwright-core');
const browser = await chromium.launch({
  executablePath: '/usr/bin/chromium',
  args: ['--headless=new', '--no-sandbox', '--disable-gpu', '--disable-quic', '--no-first-run', '--disable-background-networking',
    '--disable-component-update', '--disable-sync', '--use-angle=swiftshader', '--enable-unsafe-swiftshader', '--enable-precise-memory-info'],
});
const page = await browser.newPage({ viewport: { width: 1600, height: 900 } });
const t0 = Date.now();
await page.goto(pathToFileURL(file).href, { timeout: 120000 });
await page.waitForFunction(() => window.dynflyViewer && window.dynflyViewer.state !== 'loading', null, { timeout: 120000 });
const load = await page.evaluate(() => ({
  state: window.dynflyViewer.state,
  error: window.dynflyViewer.error,
  parse: window.dynflyViewer.parseMs,
  build: window.dynflyViewer.buildMs,
  heap: performance.memory ? performance.memory.usedJSHeapSize : null,
  gpu: window.dynflyViewer.gpu,
}));
console.log(`page: ${load.state}${load.error ? ' (' + load.error + ')' : ''}, load ${(Date.now() - t0) / 1000} s (parse ${load.parse.toFixed(0)} ms, build ${load.build.toFixed(0)} ms), JS heap ${load.heap ? (load.heap / 1048576).toFixed(0) + ' MiB' : '?'}; WebGL: ${load.gpu && load.gpu.renderer}`);

for (const cam of ['chase', 'overview']) {
  await page.evaluate((cam) => {
    const h = window.dynflyViewer;
    h.camera(cam);
    h.setSpeed(1);
    h.setFrame(0);
    h.play();
  }, cam);
  await page.waitForTimeout(a.play * 1000);
  const s = await page.evaluate(() => {
    const h = window.dynflyViewer;
    const st = h.stats;
    h.pause();
    return { ...st, frame: h.currentFrame };
  });
  console.log(
    `${cam}: ${s.fps.toFixed(1)} fps over ${s.samples} frames (mean ${s.frameMs.toFixed(1)} ms, worst ${s.worstFrameMs.toFixed(0)} ms, ` +
      `render() ${s.renderMs.toFixed(1)} ms and frame update ${s.updateMs.toFixed(1)} ms on the main thread, resolution scale ${s.renderScale}); reached frame ${s.frame}`,
  );
  await page.screenshot({ path: join(a.out, `perf_${cam}.png`) });
}
await browser.close();
