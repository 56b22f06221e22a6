// The data contract between viewer.html and `dynfly view RUN_DIR --html FILE`:
// viewer.html has exactly one empty
//     <script id="dynfly-replay" type="text/plain"></script>
// and exactly one empty
//     <script id="dynfly-summary" type="application/json"></script>
// and a self-contained page for a run is made by pasting the raw replay.jsonl text into the
// first and summary.json into the second, with every "<" replaced by "\u003c" (in valid JSON
// a "<" can only stand inside a string, where the escape is the same character; with no "<"
// left, no "</script", "<!--" or "<script" can end or change the element).
//
// inlineRun() is that operation in JS; the C++ side does the same, and the e2e test compares the
// two. Usable as a CLI as well:
//     node viewer/inline.mjs viewer/dist/viewer.html RUN_DIR OUT.html

import { readFileSync, writeFileSync, existsSync } from 'node:fs';
import { join, resolve } from 'node:path';
import { fileURLToPath } from 'node:url';

export const REPLAY_TAG = '<script id="dynfly-replay" type="text/plain"></script>';
export const SUMMARY_TAG = '<script id="dynfly-summary" type="application/json"></script>';
export const REPLAY_OPEN = '<script id="dynfly-replay" type="text/plain">';
export const SUMMARY_OPEN = '<script id="dynfly-summary" type="application/json">';

/** The escaping applied to pasted text. */
export function escapeForScript(text) {
  return String(text).split('<').join('\\u003c');
}

function count(hay, needle) {
  let n = 0;
  for (let i = hay.indexOf(needle); i >= 0; i = hay.indexOf(needle, i + needle.length)) n++;
  return n;
}

/** Throws unless html has exactly one empty replay element and one empty summary element. */
export function checkViewerHtml(html) {
  const r = count(html, REPLAY_TAG);
  const s = count(html, SUMMARY_TAG);
  if (r !== 1) throw new Error(`viewer.html must contain exactly one ${REPLAY_TAG} (found ${r})`);
  if (s !== 1) throw new Error(`viewer.html must contain exactly one ${SUMMARY_TAG} (found ${s})`);
  if (count(html, 'id="dynfly-replay"') !== 1 || count(html, 'id="dynfly-summary"') !== 1) {
    throw new Error('viewer.html mentions the data element ids more than once');
  }
}

/**
 * viewerHtml with replayText and summaryText (may be null/undefined: left empty) pasted in.
 * Only the first occurrence of each tag is filled, as the C++ side does.
 */
export function inlineRun(viewerHtml, replayText, summaryText) {
  checkViewerHtml(viewerHtml);
  const fill = (html, tag, open, text) => {
    const at = html.indexOf(tag);
    return html.slice(0, at) + open + escapeForScript(text) + '</script>' + html.slice(at + tag.length);
  };
  let out = fill(viewerHtml, REPLAY_TAG, REPLAY_OPEN, replayText ?? '');
  out = fill(out, SUMMARY_TAG, SUMMARY_OPEN, summaryText ?? '');
  return out;
}

/** The text pasted into a filled page's element, as it stands in the HTML (still escaped). */
export function extractPasted(html, open) {
  const a = html.indexOf(open);
  if (a < 0) return null;
  const b = html.indexOf('</script>', a + open.length);
  if (b < 0) return null;
  return html.slice(a + open.length, b);
}

// CLI
if (process.argv[1] && resolve(process.argv[1]) === fileURLToPath(import.meta.url)) {
  const [viewer, runDir, out] = process.argv.slice(2);
  if (!viewer || !runDir || !out) {
    console.error('usage: node inline.mjs VIEWER_HTML RUN_DIR OUT_HTML');
    process.exit(2);
  }
  const summaryPath = join(runDir, 'summary.json');
  const html = inlineRun(
    readFileSync(viewer, 'utf8'),
    readFileSync(join(runDir, 'replay.jsonl'), 'utf8'),
    existsSync(summaryPath) ? readFileSync(summaryPath, 'utf8') : null,
  );
  writeFileSync(out, html);
  console.log(`wrote ${out} (${(html.length / 1048576).toFixed(1)} MiB)`);
}
