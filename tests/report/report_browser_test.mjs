// The report page in a real browser (issue 18): Debian's chromium, headless, driven by
// playwright-core (package-lock.json). Builds a tiny run of the bundled example (degrade, refine
// at 64 px with 2 views, eval at 64 px), writes its report, opens it from file:// and checks:
//   1. no console error, page error or failed request;
//   2. three viewers load and each canvas is not blank (luminance variance above a threshold);
//   3. dragging on one viewer orbits it and the other two follow (same camera, new pixels);
//   4. every number of the metrics table equals metrics.json (data-value exactly, the text to its
//      4 significant digits), and every numeric field of metrics.json is in the table;
//   5. the view strips show the run's refined views with their images loaded.
// Saves OUT/screenshot.png. Exit 0 when every check passes, 1 otherwise.
//
//   node report_browser_test.mjs --cli build/apps/elevate3d --example examples/spot/spot.obj
//        --out DIR
import { execFileSync } from 'node:child_process';
import { existsSync, mkdirSync, readFileSync, rmSync } from 'node:fs';
import { join, resolve } from 'node:path';
import { pathToFileURL } from 'node:url';
import { chromium } from 'playwright-core';

const args = Object.fromEntries(
  process.argv.slice(2).reduce((pairs, a, i, all) => {
    if (a.startsWith('--')) pairs.push([a.slice(2), all[i + 1]]);
    return pairs;
  }, []),
);
for (const key of ['cli', 'example', 'out']) {
  if (!args[key]) {
    console.error(`usage: report_browser_test.mjs --cli ELEVATE3D --example MODEL --out DIR (no --${key})`);
    process.exit(2);
  }
}
const out = resolve(args.out);
const failures = [];
let passed = 0;
function check(ok, what) {
  if (ok) {
    passed += 1;
    console.log(`ok: ${what}`);
  } else {
    failures.push(what);
    console.log(`FAILED: ${what}`);
  }
}

// ---- The fixture: a tiny but complete run (seconds of CPU).
function cli(...argv) {
  console.log(`$ elevate3d ${argv.join(' ')}`);
  execFileSync(args.cli, argv, { stdio: ['ignore', 'ignore', 'inherit'] });
}
rmSync(out, { recursive: true, force: true });
mkdirSync(out, { recursive: true });
const lq = join(out, 'lq.glb');
const refined = join(out, 'refined.glb');
cli('degrade', args.example, '-o', lq, '--faces', '0.2', '--blur', '8');
cli('refine', lq, '-o', refined, '--run-dir', join(out, 'run'), '--quiet', '--resolution', '64',
  '--max-views', '2', '--set', 'fusion.points=20000', '--set', 'fusion.octree_depth=6',
  '--set', 'sampler.steps=6', '--export-faces', '1500', '--set', 'export.resolution=256');
cli('eval', '--hq', args.example, '--lq', lq, '--refined', refined, '-o', join(out, 'eval'),
  '--views', '2', '--resolution', '64', '--samples', '2000');
cli('report', join(out, 'run'), '--eval', join(out, 'eval'), '-o', join(out, 'report'));
const metrics = JSON.parse(readFileSync(join(out, 'eval', 'metrics.json'), 'utf8'));

// ---- The browser.
const browser = await chromium.launch({
  executablePath: process.env.CHROMIUM || '/usr/bin/chromium',
  headless: true,
  args: ['--no-sandbox', '--disable-gpu', '--disable-quic', '--no-first-run',
    '--disable-background-networking', '--disable-component-update', '--disable-sync',
    '--enable-unsafe-swiftshader', '--use-angle=swiftshader'],
});
let exitCode = 1;
try {
  const page = await browser.newPage({ viewport: { width: 1500, height: 1000 } });
  const problems = [];
  page.on('console', (m) => { if (m.type() === 'error') problems.push(`console: ${m.text()}`); });
  page.on('pageerror', (e) => problems.push(`page error: ${e.message}`));
  page.on('requestfailed', (r) => problems.push(`failed request: ${r.url()} (${r.failure()?.errorText})`));
  const url = pathToFileURL(join(out, 'report', 'index.html')).href;
  await page.goto(url, { waitUntil: 'load' });
  const loaded = await page.evaluate(() => window.e3dReport.ready.then((v) => v.map((x) => x.name)));
  check(JSON.stringify(loaded) === JSON.stringify(['degraded', 'refined', 'original']),
    `the three viewers load (got ${JSON.stringify(loaded)})`);

  // Pixels of every canvas: luminance variance and the share of pixels unlike the background.
  const pixels = () => page.evaluate(() => window.e3dReport.viewers.map((v) => {
    v.render();
    const c = v.renderer.domElement;
    const copy = document.createElement('canvas');
    copy.width = c.width;
    copy.height = c.height;
    const ctx = copy.getContext('2d');
    ctx.drawImage(c, 0, 0);
    const d = ctx.getImageData(0, 0, c.width, c.height).data;
    let sum = 0, sum2 = 0, object = 0;
    const lum = [];
    for (let i = 0; i < d.length; i += 4) {
      const y = 0.2126 * d[i] + 0.7152 * d[i + 1] + 0.0722 * d[i + 2];
      lum.push(y);
      sum += y;
      sum2 += y * y;
      if (Math.abs(d[i] - 244) + Math.abs(d[i + 1] - 244) + Math.abs(d[i + 2] - 244) > 12) object += 1;
    }
    const n = d.length / 4;
    return { name: v.name, variance: sum2 / n - (sum / n) ** 2, object: object / n, lum };
  }));
  const before = await pixels();
  for (const p of before) {
    check(p.variance > 50 && p.object > 0.02,
      `viewer '${p.name}' is not blank (variance ${p.variance.toFixed(1)}, ` +
      `${(100 * p.object).toFixed(1)}% model pixels)`);
  }

  // Orbit the first viewer with the mouse; the others must take its camera.
  const poses = () => page.evaluate(() => window.e3dReport.viewers.map((v) => ({
    position: v.camera.position.toArray(), quaternion: v.camera.quaternion.toArray(),
  })));
  const p0 = await poses();
  const box = await page.locator('.viewer canvas').first().boundingBox();
  await page.mouse.move(box.x + box.width / 2, box.y + box.height / 2);
  await page.mouse.down();
  for (let i = 1; i <= 10; ++i) {
    await page.mouse.move(box.x + box.width / 2 + 12 * i, box.y + box.height / 2 + 3 * i);
  }
  await page.mouse.up();
  const p1 = await poses();
  const dist = (a, b) => Math.hypot(...a.map((x, i) => x - b[i]));
  check(dist(p0[0].position, p1[0].position) > 0.05 * Math.hypot(...p0[0].position),
    `dragging orbits the first viewer (moved ${dist(p0[0].position, p1[0].position).toFixed(4)})`);
  for (let k = 1; k < p1.length; ++k) {
    check(dist(p1[k].position, p1[0].position) < 1e-9 &&
      dist(p1[k].quaternion, p1[0].quaternion) < 1e-9,
      `viewer ${k + 1} follows the orbit (camera equal to the first's)`);
  }
  const after = await pixels();
  for (let k = 0; k < after.length; ++k) {
    const changed = after[k].lum.filter((y, i) => Math.abs(y - before[k].lum[i]) > 8).length;
    check(changed > 0.005 * after[k].lum.length,
      `viewer '${after[k].name}' was redrawn from the new pose (${changed} pixels changed)`);
  }

  // The metrics table against metrics.json.
  const cells = await page.$$eval('#metrics td[data-key]', (tds) => tds.map((td) => ({
    model: td.dataset.model, key: td.dataset.key, value: td.dataset.value, text: td.textContent,
  })));
  const rowOf = (model) => (model === 'HQ' ? metrics.hq : metrics.models.find((m) => m.name === model));
  const fieldOf = (row, key) => {
    if (row === undefined) return undefined;
    if (key in row) return row[key];
    const [outer, inner] = key.split('.');
    return row[outer] && typeof row[outer] === 'object' ? row[outer][inner] : undefined;
  };
  let wrong = [];
  for (const c of cells) {
    const row = rowOf(c.model);
    // A column another row has (the HQ row has BRISQUE only): empty here.
    const want = row === undefined ? undefined : (fieldOf(row, c.key) ?? null);
    const got = c.value === 'null' ? null : Number(c.value);
    if (want === undefined || got !== want) {
      wrong.push(`${c.model}.${c.key}: table ${c.value}, json ${want}`);
    } else if (want !== null) {
      const shown = Number(c.text);
      const tolerance = 5.01e-4 * Math.abs(want) + 1e-300;
      if (!(Math.abs(shown - want) <= tolerance)) wrong.push(`${c.model}.${c.key}: shows ${c.text}, json ${want}`);
    }
  }
  check(cells.length >= 3 * 12 && wrong.length === 0,
    `the table's ${cells.length} numbers equal metrics.json${wrong.length ? ': ' + wrong.slice(0, 5).join('; ') : ''}`);
  const inTable = new Set(cells.map((c) => `${c.model}.${c.key}`));
  const absent = [];
  for (const m of [...metrics.models.map((x) => [x.name, x]), ['HQ', metrics.hq]]) {
    for (const [k, v] of Object.entries(m[1])) {
      if ((typeof v === 'number' || v === null) && !inTable.has(`${m[0]}.${k}`)) absent.push(`${m[0]}.${k}`);
    }
  }
  check(absent.length === 0, `every number of metrics.json is in the table${absent.length ? ' (missing ' + absent.join(', ') + ')' : ''}`);
  const series = await page.$$eval('#rapsd polyline', (ps) => ps.map((p) => p.dataset.series));
  check(JSON.stringify(series) === JSON.stringify(['LQ', 'refined', 'HQ']),
    `the RAPSD plot has LQ, refined and HQ (got ${JSON.stringify(series)})`);

  // The view strips: the run's refined views, each with its images loaded.
  const views = JSON.parse(readFileSync(join(out, 'run', 'views.json'), 'utf8'));
  const refinedViews = views.filter((v) => v.folder !== '').length;
  // The strips' images load lazily, as they scroll into view: load them all now.
  await page.evaluate(() => Promise.all([...document.images].map((img) => {
    img.loading = 'eager';
    return img.complete ? null : new Promise((done) => { img.onload = done; img.onerror = done; });
  })));
  const strips = await page.$$eval('#strips .strip', (ss) => ss.map((s) => ({
    images: [...s.querySelectorAll('img')].map((i) => i.complete && i.naturalWidth > 0),
  })));
  check(strips.length === views.length && strips.filter((s) => s.images.length >= 5).length === refinedViews &&
    strips.every((s) => s.images.every(Boolean)),
  `${strips.length} strips for ${views.length} views, ${refinedViews} with their images loaded`);

  await page.screenshot({ path: join(out, 'screenshot.png') });
  check(existsSync(join(out, 'screenshot.png')), `screenshot saved: ${join(out, 'screenshot.png')}`);
  check(problems.length === 0, `no console errors or failed requests${problems.length ? ': ' + problems.join('; ') : ''}`);
  exitCode = failures.length === 0 ? 0 : 1;
} finally {
  await browser.close();
}
console.log(`${passed} passed, ${failures.length} failed`);
process.exit(exitCode);
