// Opens a snug fit-report page (index.html) from disk in Debian's chromium, headless, and checks
// what a person would see: no console errors, the 3-D model loads and is drawn (the viewer's
// pixels differ from its background over a fraction of its area), the play button advances
// the animation and the scrubber sets its time, each colour map of the switch loads, changes
// the picture and shows its legend, the figures table, the SVG plots and the PNG maps are there.
// Prints a JSON report; exit status 0 when every check passed, 1 when one failed, 2 when the
// browser could not be run.
// Usage: node check_page.cjs PAGE.html [--screenshot OUT.png [--map KEY]]
//        (--map: the screenshot shows that colour map, e.g. pressure)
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
// The smallest fraction of the viewer's pixels a colour map must change.
const MIN_MAP_CHANGE = 0.001;
// A pixel differs from another when its RGB channels differ by more than this in sum.
const PIXEL_TOLERANCE = 40;

function usage() {
  console.error('usage: node check_page.cjs PAGE.html [--screenshot OUT.png [--map KEY]]');
  process.exit(2);
}

// The fraction of the pixels of PNG `a` that differ from PNG `b`, or, without `b`, from the
// most frequent colour of `a` (its background). Decoded by the page itself.
async function differing(page, a, b) {
  return page.evaluate(
    async ([a64, b64, tolerance]) => {
      const pixels = async (b64) => {
        const img = new Image();
        img.src = `data:image/png;base64,${b64}`;
        await img.decode();
        const c = document.createElement('canvas');
        c.width = img.width;
        c.height = img.height;
        const g = c.getContext('2d');
        g.drawImage(img, 0, 0);
        return g.getImageData(0, 0, c.width, c.height).data;
      };
      const d = await pixels(a64);
      let other;
      if (b64) {
        other = await pixels(b64);
        if (other.length !== d.length) return 1;
      } else {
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
        other = new Uint8ClampedArray(d.length);
        for (let i = 0; i < d.length; i += 4) {
          other[i] = (bg >> 16) & 255;
          other[i + 1] = (bg >> 8) & 255;
          other[i + 2] = bg & 255;
        }
      }
      let n = 0;
      for (let i = 0; i < d.length; i += 4) {
        const diff =
          Math.abs(d[i] - other[i]) + Math.abs(d[i + 1] - other[i + 1]) + Math.abs(d[i + 2] - other[i + 2]);
        if (diff > tolerance) n += 1;
      }
      return n / (d.length / 4);
    },
    [a.toString('base64'), b ? b.toString('base64') : null, PIXEL_TOLERANCE],
  );
}

// Waits until model-viewer has fired `load` (or `error`) more than `before` times; returns
// the event counts, or null on timeout. Then gives the first render time to reach the screen.
async function waitForModel(page, before) {
  const counts = await page
    .waitForFunction((n) => window.__viewer.load + window.__viewer.error > n, before, {
      timeout: 60000,
    })
    .then(() => page.evaluate(() => ({ ...window.__viewer })))
    .catch(() => null);
  await page.waitForTimeout(1000);
  return counts;
}

async function main() {
  const argv = process.argv.slice(2);
  if (argv.length === 0) usage();
  const page_file = path.resolve(argv[0]);
  const shot_at = argv.indexOf('--screenshot');
  const screenshot = shot_at >= 0 ? argv[shot_at + 1] : null;
  if (shot_at >= 0 && !screenshot) usage();
  const map_at = argv.indexOf('--map');
  const shot_map = map_at >= 0 ? argv[map_at + 1] : null;
  if (map_at >= 0 && (!shot_map || !screenshot)) usage();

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
      window.__viewer = { load: 0, error: 0 };
      document.addEventListener('load', (e) => {
        if (e.target && e.target.tagName === 'MODEL-VIEWER') window.__viewer.load += 1;
      }, true);
      document.addEventListener('error', (e) => {
        if (e.target && e.target.tagName === 'MODEL-VIEWER') window.__viewer.error += 1;
      }, true);
    });
    await page.goto(pathToFileURL(page_file).href, { waitUntil: 'load' });

    const loaded = await waitForModel(page, 0);
    const model_loaded = Boolean(loaded && loaded.load > 0 && loaded.error === 0);
    check('model-viewer fired load', model_loaded, loaded);
    const viewer = await page.$('model-viewer');
    if (!viewer || !model_loaded) {
      check('the viewer shows the figure', false, 'the model did not load');
    } else {
      const animation_png = await viewer.screenshot();
      const fraction = await differing(page, animation_png, null);
      check('the viewer shows the figure', fraction > MIN_FIGURE_FRACTION, {
        fraction_differing_from_background: fraction,
        at_least: MIN_FIGURE_FRACTION,
      });

      const mv = () => page.evaluate(() => {
        const m = document.querySelector('model-viewer');
        return { t: m.currentTime, paused: m.paused, duration: m.duration };
      });
      const { duration, t: t0 } = await mv();
      check('the animation has a duration', duration > 0, { duration });
      await page.click('#play', { timeout: 5000 });
      await page.waitForTimeout(Math.min(800, Math.max(200, 400 * (duration || 1))));
      const playing = await mv();
      check('play advances the time', !playing.paused && playing.t > t0, { t0, ...playing });
      await page.click('#play', { timeout: 5000 });
      check('pause stops it', (await mv()).paused, {});
      const target = duration / 2;
      const scrubbed = await page.evaluate((v) => {
        const s = document.getElementById('scrub');
        s.value = String(v);
        s.dispatchEvent(new Event('input'));
        return document.querySelector('model-viewer').currentTime;
      }, target);
      check('the scrubber sets the time', target > 0 && Math.abs(scrubbed - target) < 1e-3, {
        target,
        currentTime: scrubbed,
      });

      // The maps show the end state: compare them with the animation's last frame.
      await page.evaluate((t) => {
        document.querySelector('model-viewer').currentTime = t;
      }, duration);
      await page.waitForTimeout(500);
      const end_png = await viewer.screenshot();
      const options = await page.$$eval('#map option', (os) => os.map((o) => o.value));
      check('the colour-map switch offers maps', options.length >= 2, { options });
      for (const key of options.filter((o) => o !== 'animation')) {
        const before = await page.evaluate(() => window.__viewer.load + window.__viewer.error);
        await page.selectOption('#map', key);
        const counts = await waitForModel(page, before);
        const ok = Boolean(counts && counts.error === 0);
        const map_png = ok ? await viewer.screenshot() : null;
        if (map_png && process.env.SNUG_MAP_SHOTS) {
          require('fs').writeFileSync(path.join(process.env.SNUG_MAP_SHOTS, `${key}.png`), map_png);
        }
        const change = map_png ? await differing(page, map_png, end_png) : 0;
        const legend = await page.evaluate(() => ({
          shown: !document.getElementById('legend').hidden,
          text: document.getElementById('legend').textContent,
        }));
        check(`the ${key} map loads, changes the picture and shows its legend`,
          ok && change > MIN_MAP_CHANGE && legend.shown && /\d/.test(legend.text), {
            counts,
            fraction_changed: change,
            at_least: MIN_MAP_CHANGE,
            legend,
          });
      }
      if (options.length >= 2) {
        const before = await page.evaluate(() => window.__viewer.load + window.__viewer.error);
        await page.selectOption('#map', 'animation');
        await waitForModel(page, before);
        const back = await page.evaluate(() => ({
          duration: document.querySelector('model-viewer').duration,
          legend_hidden: document.getElementById('legend').hidden,
        }));
        check('switching back restores the animation', back.duration > 0 && back.legend_hidden, back);
      }
      if (screenshot) {
        if (shot_map) {
          const before = await page.evaluate(() => window.__viewer.load + window.__viewer.error);
          await page.selectOption('#map', shot_map);
          await waitForModel(page, before);
        } else {
          await page.evaluate((t) => {
            document.querySelector('model-viewer').currentTime = t;
          }, duration);
          await page.waitForTimeout(500);
        }
        await page.screenshot({ path: screenshot });
      }
    }

    const table = await page.evaluate(() => {
      const rows = [...document.querySelectorAll('#figures tr')].map((r) => r.textContent);
      return { rows: rows.length, has_kpa: rows.some((r) => r.includes('kPa')) };
    });
    check('the figures table is there, with units', table.rows >= 10 && table.has_kpa, table);
    // A still figure has no per-step series: its page says so instead of plotting.
    const plots = await page.evaluate(() => ({
      lines: [...document.querySelectorAll('#plots svg')].map((s) => s.querySelectorAll('polyline').length),
      still: document.body.textContent.includes('A still figure: no per-step series.'),
    }));
    check(
      'the SVG plots are there, each with a line',
      plots.still ? plots.lines.length === 0 : plots.lines.length >= 1 && plots.lines.every((n) => n > 0),
      plots,
    );
    const maps = await page.evaluate(() =>
      [...document.querySelectorAll('#maps img')].map((i) => i.complete && i.naturalWidth > 0),
    );
    check('the PNG maps decode', maps.length >= 1 && maps.every((m) => m), { maps: maps.length });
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
