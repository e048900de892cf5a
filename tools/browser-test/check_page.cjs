// Opens a snug fit-report page (index.html) from disk in Debian's chromium, headless, and checks
// what a person would see: no console errors, the 3-D model loads and is drawn (the viewer's
// pixels differ from its background over a fraction of its area), the play button advances
// the animation and the scrubber sets its time, the figures table and the SVG plots are there.
// Prints a JSON report; exit status 0 when every check passed, 1 when one failed, 2 when the
// browser could not be run.
// Usage: node check_page.cjs PAGE.html [--screenshot OUT.png]
//        (after `npm ci --prefix tools/browser-test`; needs /usr/bin/chromium)
'use strict';
const path = require('path');
const { pathToFileURL } = require('url');
const { chromium } = require('playwright-core');

const CHROMIUM = process.env.SNUG_CHROMIUM || '/usr/bin/chromium';
const ARGS = [
  '--headless',
  '--no-sandbox',
  '--use-gl=angle',
  '--use-angle=swiftshader',
  '--enable-unsafe-swiftshader',
  '--disable-background-networking',
  '--disable-component-update',
  '--disable-sync',
  '--no-first-run',
];
// The smallest fraction of the viewer's pixels that must differ from its background.
const MIN_FIGURE_FRACTION = 0.02;

function usage() {
  console.error('usage: node check_page.cjs PAGE.html [--screenshot OUT.png]');
  process.exit(2);
}

async function main() {
  const argv = process.argv.slice(2);
  if (argv.length === 0) usage();
  const page_file = path.resolve(argv[0]);
  const shot_at = argv.indexOf('--screenshot');
  const screenshot = shot_at >= 0 ? argv[shot_at + 1] : null;
  if (shot_at >= 0 && !screenshot) usage();

  let browser;
  try {
    browser = await chromium.launch({ executablePath: CHROMIUM, args: ARGS, headless: true });
  } catch (e) {
    console.error(`cannot start ${CHROMIUM}: ${e.message}`);
    process.exit(2);
  }
  const checks = [];
  const check = (name, ok, detail) => checks.push({ name, ok: Boolean(ok), detail });
  try {
    const page = await browser.newPage({ viewport: { width: 1280, height: 900 } });
    const errors = [];
    page.on('console', (m) => {
      if (m.type() === 'error') errors.push(`console: ${m.text()}`);
    });
    page.on('pageerror', (e) => errors.push(`page error: ${e.message}`));
    page.on('requestfailed', (r) => errors.push(`request failed: ${r.url().slice(0, 120)}`));
    // model-viewer's `load` and `error` events do not bubble: catch them on the way down.
    await page.addInitScript(() => {
      window.__viewer = { load: 0, error: 0, visible: false };
      document.addEventListener('load', (e) => {
        if (e.target && e.target.tagName === 'MODEL-VIEWER') window.__viewer.load += 1;
      }, true);
      document.addEventListener('error', (e) => {
        if (e.target && e.target.tagName === 'MODEL-VIEWER') window.__viewer.error += 1;
      }, true);
      document.addEventListener('model-visibility', (e) => {
        if (e.detail && e.detail.visible) window.__viewer.visible = true;
      }, true);
    });
    await page.goto(pathToFileURL(page_file).href, { waitUntil: 'load' });

    const loaded = await page
      .waitForFunction(() => window.__viewer.load > 0 || window.__viewer.error > 0, null, {
        timeout: 60000,
      })
      .then(() => page.evaluate(() => window.__viewer))
      .catch(() => null);
    check('model-viewer fired load', loaded && loaded.load > 0 && loaded.error === 0, loaded);
    await page
      .waitForFunction(() => window.__viewer.visible, null, { timeout: 20000 })
      .catch(() => {});
    // A few frames for the first render to reach the screen.
    await page.waitForTimeout(1000);

    const viewer = await page.$('model-viewer');
    if (viewer) {
      const png = await viewer.screenshot();
      const fraction = await page.evaluate(async (b64) => {
        const img = new Image();
        img.src = `data:image/png;base64,${b64}`;
        await img.decode();
        const c = document.createElement('canvas');
        c.width = img.width;
        c.height = img.height;
        const g = c.getContext('2d');
        g.drawImage(img, 0, 0);
        const d = g.getImageData(0, 0, c.width, c.height).data;
        // The background is the most frequent colour.
        const counts = new Map();
        for (let i = 0; i < d.length; i += 4) {
          const key = (d[i] << 16) | (d[i + 1] << 8) | d[i + 2];
          counts.set(key, (counts.get(key) || 0) + 1);
        }
        let bg = 0;
        let most = 0;
        for (const [key, n] of counts) {
          if (n > most) [bg, most] = [key, n];
        }
        const [r0, g0, b0] = [(bg >> 16) & 255, (bg >> 8) & 255, bg & 255];
        let differ = 0;
        for (let i = 0; i < d.length; i += 4) {
          if (Math.abs(d[i] - r0) + Math.abs(d[i + 1] - g0) + Math.abs(d[i + 2] - b0) > 40) {
            differ += 1;
          }
        }
        return differ / (d.length / 4);
      }, png.toString('base64'));
      check(
        'the viewer shows the figure',
        fraction > MIN_FIGURE_FRACTION,
        { fraction_differing_from_background: fraction, at_least: MIN_FIGURE_FRACTION },
      );
    } else {
      check('the viewer shows the figure', false, 'no <model-viewer> on the page');
    }

    const model_loaded = Boolean(loaded && loaded.load > 0);
    if (model_loaded) {
      const duration = await page.evaluate(() => document.querySelector('model-viewer')?.duration);
      check('the animation has a duration', duration > 0, { duration });
      const t0 = await page.evaluate(() => document.querySelector('model-viewer')?.currentTime);
      await page.click('#play', { timeout: 5000 });
      await page.waitForTimeout(Math.min(800, Math.max(200, 400 * (duration || 1))));
      const playing = await page.evaluate(() => {
        const mv = document.querySelector('model-viewer');
        return { t: mv.currentTime, paused: mv.paused, label: document.getElementById('play').textContent };
      });
      check('play advances the time', !playing.paused && playing.t > t0, { t0, ...playing });
      await page.click('#play', { timeout: 5000 });
      const paused = await page.evaluate(() => document.querySelector('model-viewer').paused);
      check('pause stops it', paused, { paused });
      const target = (duration || 0) / 2;
      const scrubbed = await page.evaluate((v) => {
        const s = document.getElementById('scrub');
        s.value = String(v);
        s.dispatchEvent(new Event('input'));
        return document.querySelector('model-viewer').currentTime;
      }, target);
      check('the scrubber sets the time', Math.abs(scrubbed - target) < 1e-3 && target > 0, {
        target,
        currentTime: scrubbed,
      });
    } else {
      check('play advances the time', false, 'the model did not load');
    }

    const table = await page.evaluate(() => {
      const rows = [...document.querySelectorAll('#figures tr')].map((r) => r.textContent);
      return { rows: rows.length, has_kpa: rows.some((r) => r.includes('kPa')) };
    });
    check('the figures table is there, with units', table.rows >= 10 && table.has_kpa, table);
    const plots = await page.evaluate(() =>
      [...document.querySelectorAll('#plots svg')].map((s) => s.querySelectorAll('polyline').length),
    );
    check('the SVG plots are there, each with a line', plots.length >= 1 && plots.every((n) => n > 0), {
      plots,
    });
    const maps = await page.evaluate(() =>
      [...document.querySelectorAll('#maps img')].map((i) => i.complete && i.naturalWidth > 0),
    );
    check('the PNG maps decode', maps.length >= 1 && maps.every((m) => m), { maps: maps.length });

    if (screenshot && model_loaded) {
      await page.evaluate(() => {
        const mv = document.querySelector('model-viewer');
        mv.currentTime = mv.duration;
      });
      await page.waitForTimeout(500);
      await page.screenshot({ path: screenshot, fullPage: false });
    }
    check('no console errors', errors.length === 0, errors);
  } finally {
    await browser.close();
  }
  const ok = checks.every((c) => c.ok);
  console.log(JSON.stringify({ page: page_file, ok, checks }, null, 2));
  process.exit(ok ? 0 : 1);
}

main().catch((e) => {
  console.error(`check_page failed: ${e.stack || e}`);
  process.exit(2);
});
