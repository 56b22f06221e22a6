// Builds dist/viewer.html: one self-contained page, JS (three.js included) and CSS inlined.
//   node build.mjs [--dev] [--out FILE]   (--dev: not minified, for debugging; --out: write the
//   page there instead of dist/viewer.html, as the CMake build does)
import { build } from 'esbuild';
import { readFileSync, writeFileSync, mkdirSync } from 'node:fs';
import { dirname, join, resolve } from 'node:path';
import { fileURLToPath } from 'node:url';
import { checkViewerHtml } from './inline.mjs';

const here = dirname(fileURLToPath(import.meta.url));
const argv = process.argv.slice(2);
const dev = argv.includes('--dev');
const outArg = argv.indexOf('--out');
if (outArg >= 0 && !argv[outArg + 1]) {
  console.error('build.mjs: --out needs a file name');
  process.exit(2);
}
const out = outArg >= 0 ? resolve(argv[outArg + 1]) : join(here, 'dist/viewer.html');

const js = await build({
  entryPoints: [join(here, 'src/main.js')],
  bundle: true,
  format: 'iife',
  target: ['es2020', 'chrome90', 'firefox90', 'safari15'],
  minify: !dev,
  legalComments: 'eof',
  write: false,
  logLevel: 'warning',
  // platform "browser" (the default): esbuild escapes "</script" inside strings, since the
  // bundle goes inside <script>...</script>; checked below anyway.
});
const jsText = js.outputFiles[0].text;
const css = readFileSync(join(here, 'src/style.css'), 'utf8');
const template = readFileSync(join(here, 'src/index.html'), 'utf8');

for (const [what, text] of [
  ['JS bundle', jsText],
  ['CSS', css],
]) {
  // Inside a <script>/<style> element these would end it early or change how it is parsed.
  const bad = [/<\/script/i, /<\/style/i, /<!--/, /<script/i].find((re) => re.test(text));
  if (bad) throw new Error(`${what} contains ${bad}: cannot be inlined safely`);
}

// function replacers: the bundle contains "$&"-like sequences that string replacement would expand
let html = template.replace('/*@APP_CSS@*/', () => css).replace('/*@APP_JS@*/', () => jsText);
checkViewerHtml(html); // exactly one empty data element of each kind

mkdirSync(dirname(out), { recursive: true });
writeFileSync(out, html);
console.log(`wrote ${out} (${(html.length / 1024).toFixed(0)} KiB; JS ${(jsText.length / 1024).toFixed(0)} KiB)`);
