// Unit tests of the viewer's pure parts (no browser): node --test viewer/test/unit.mjs
import { test } from 'node:test';
import assert from 'node:assert/strict';
import { parseReplay, parseSummary, runMetrics, ReplayError, quantile } from '../src/parse.js';
import { polytope, polytopeBuffers } from '../src/polytope.js';
import { inlineRun, escapeForScript, extractPasted, REPLAY_OPEN, SUMMARY_OPEN } from '../inline.mjs';

const cube = [1, 0, 0, 1, -1, 0, 0, 0, 0, 1, 0, 1, 0, -1, 0, 0, 0, 0, 1, 1, 0, 0, -1, 0];

test('quantile: linear interpolation between order statistics, as the C++ reports', () => {
  assert.equal(quantile([], 0.5), null);
  assert.equal(quantile([7], 0.99), 7);
  assert.equal(quantile([4, 1, 3, 2], 0.5), 2.5); // the mean of the middle two
  assert.equal(quantile([4, 1, 3, 2], 0), 1);
  assert.equal(quantile([4, 1, 3, 2], 1), 4);
  const hundred = Array.from({ length: 100 }, (_, i) => 100 - i); // 1..100, reversed
  assert.ok(Math.abs(quantile(hundred, 0.99) - 99.01) < 1e-9); // h = 98.01
  assert.equal(quantile([1, 2], 2), 2); // q clamped
});

test('polytope: unit cube', () => {
  const { vertices, faces } = polytope(cube);
  assert.equal(vertices.length, 8);
  assert.equal(faces.length, 6);
  for (const f of faces) assert.equal(f.length, 4);
  const { tris, edges } = polytopeBuffers(cube);
  assert.equal(tris.length / 9, 12);
  assert.equal(edges.length / 6, 24); // each edge once per face
});

test('polytope: cube with a corner cut, duplicate and looser parallel planes', () => {
  const rows = [...cube, 1, 1, 1, 1.5, 2, 0, 0, 2 /* duplicate of x <= 1 */, 1, 0, 0, 5 /* looser */];
  const { vertices, faces } = polytope(rows);
  assert.equal(vertices.length, 10);
  assert.equal(faces.length, 7);
  assert.deepEqual(faces.map((f) => f.length).sort(), [3, 3, 3, 5, 5, 5, 6]);
});

test('polytope: empty intersection gives nothing', () => {
  const { faces } = polytope([1, 0, 0, -1, -1, 0, 0, -1, 0, 1, 0, 1, 0, -1, 0, 1, 0, 0, 1, 1, 0, 0, -1, 1]);
  assert.equal(faces.length, 0);
});

test('polytope: face vertices are ordered around the face', () => {
  const { vertices, faces } = polytope(cube);
  for (const f of faces) {
    // consecutive vertices of a square face are 1 apart, never the diagonal sqrt(2)
    for (let i = 0; i < f.length; i++) {
      const a = vertices[f[i]];
      const b = vertices[f[(i + 1) % f.length]];
      assert.ok(Math.abs(Math.hypot(a[0] - b[0], a[1] - b[1], a[2] - b[2]) - 1) < 1e-9);
    }
  }
});

const header = JSON.stringify({ type: 'header', format: 'dynfly-replay', version: 1, scene: 's', start: [0, 0, 1], goal: [5, 0, 1] });
const frame = (t, extra = {}) => JSON.stringify({ type: 'frame', t, frame_t: t, p: [t, 0, 1], v: [1, 0, 0], points: [[1, 2, 3, 2, 1]], ...extra });
const end = JSON.stringify({ type: 'end', success: false, outcome: 'collision_static', reason: 'hit', t: 0.3, end_p: [0.3, 0, 1] });

test('parse: a complete replay', () => {
  const r = parseReplay([header, frame(0.1), frame(0.2, { dyn: { res: 0.2, cells: [[1, 2, 3], [4, 5, 6]] } }), end].join('\n') + '\n');
  assert.equal(r.frames.length, 2);
  assert.equal(r.end.outcome, 'collision_static');
  assert.deepEqual(r.warnings, []);
  assert.equal(r.info.hasDyn, true);
  assert.equal(r.info.maxDyn, 2);
  assert.deepEqual(Array.from(r.frames[1].dyn.cells), [1, 2, 3, 4, 5, 6]);
  const m = runMetrics(r, null);
  assert.equal(m.source, 'replay');
  assert.equal(m.outcome, 'collision_static');
  assert.ok(Math.abs(m.path_length_m - 0.1) < 1e-12);
});

test('parse: CRLF line ends and frames with keys missing', () => {
  const r = parseReplay([header, '{"type":"frame"}', frame(0.2), end].join('\r\n'));
  assert.equal(r.frames.length, 2);
  assert.equal(r.frames[0].p, null);
  assert.equal(r.frames[0].points.count, 0);
});

test('parse: a truncated last line is a warning', () => {
  const text = [header, frame(0.1), frame(0.2), frame(0.3).slice(0, 20)].join('\n');
  const r = parseReplay(text);
  assert.equal(r.frames.length, 2);
  assert.match(r.warnings[0], /line 4: unexpected end of JSON: the file is truncated\. Showing the 2 complete frames/);
  assert.equal(r.end, null);
});

test('parse: errors', () => {
  assert.throws(() => parseReplay(''), /is empty/);
  assert.throws(() => parseReplay('\n \n'), /is empty/);
  assert.throws(() => parseReplay('garbage\n'), /line 1 is not a dynfly-replay header \(not JSON/);
  assert.throws(() => parseReplay('{"type":"header","format":"x"}\n' + frame(0.1)), /line 1 is not a dynfly-replay header/);
  assert.throws(() => parseReplay(header + '\n' + end + '\n'), /no frame records/);
  assert.throws(() => parseReplay([header, frame(0.1), '{"type":"frame",', frame(0.3), end].join('\n')), (e) => e instanceof ReplayError && /line 3: /.test(e.message));
});

test('summary: absent, malformed, present', () => {
  assert.equal(parseSummary(''), null);
  assert.equal(parseSummary(null), null);
  assert.throws(() => parseSummary('{"a":'), /summary\.json: unexpected end of JSON/);
  assert.equal(parseSummary('{"t_flight_s": 3}').t_flight_s, 3);
});

test('inlineRun: the pasting contract', () => {
  const page = '<html><script id="dynfly-replay" type="text/plain"></script><script id="dynfly-summary" type="application/json"></script></html>';
  const replay = '{"reason":"a </script> in a string"}\n';
  const out = inlineRun(page, replay, '{"x":"</"}');
  assert.equal(extractPasted(out, REPLAY_OPEN), escapeForScript(replay));
  assert.ok(!extractPasted(out, REPLAY_OPEN).includes('<'));
  assert.equal(JSON.parse(extractPasted(out, REPLAY_OPEN)).reason, 'a </script> in a string');
  const tricky = inlineRun(page, '{"reason":"<!-- <script> a"}\n', null);
  assert.equal(JSON.parse(extractPasted(tricky, REPLAY_OPEN)).reason, '<!-- <script> a');
  assert.equal(JSON.parse(extractPasted(out, SUMMARY_OPEN)).x, '</');
  assert.throws(() => inlineRun('<html></html>', '', ''), /exactly one/);
  assert.equal(inlineRun(page, 'a', null).includes(SUMMARY_OPEN + '</script>'), true);
});
