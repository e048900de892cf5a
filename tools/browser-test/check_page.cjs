// Opens a snug fit-report page (index.html) from disk in Debian's chromium, headless, and checks
// what a person would see: no console errors, the 3-D model loads and is drawn (the viewer's
// pixels differ from its background over a fraction of its area), the play button advances
// the animation and the scrubber sets its time, each colour map of the switch loads, changes
// the picture and shows its legend, the figures table, the SVG plots and the PNG maps are there.
// A comparison page of `snug compare` (body data-page="compare") gets the checks of
// checkCompare instead. Prints a JSON report; exit status 0 when every check passed, 1 when
// one failed, 2 when the browser could not be run.
// Usage: node check_page.cjs PAGE.html [--screenshot OUT.png [--map KEY]]
//        (--map: the screenshot shows that colour map, e.g. pressure; a comparison page's
//        screenshot shows its two views with the pressure map and the difference map)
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

// Waits until each model-viewer of `ids` has fired `load` (or `error`) more often than in
// `before` (id -> count); returns the counts, or null on timeout.
async function waitForViewers(page, ids, before) {
  const counts = await page
    .waitForFunction(
      ([ids, before]) =>
        ids.every((id) => {
          const c = window.__viewers[id] || { load: 0, error: 0 };
          return c.load + c.error > (before[id] || 0);
        }),
      [ids, before],
      { timeout: 120000 },
    )
    .then(() => page.evaluate(() => JSON.parse(JSON.stringify(window.__viewers))))
    .catch(() => null);
  await page.waitForTimeout(1000);
  return counts;
}

// The load + error counts of each viewer.
async function viewerCounts(page) {
  return page.evaluate(() => {
    const out = {};
    for (const [id, c] of Object.entries(window.__viewers)) out[id] = c.load + c.error;
    return out;
  });
}

// The camera orbit (theta, phi, radius) of each viewer.
async function orbits(page) {
  return page.evaluate(() => {
    const out = {};
    for (const v of document.querySelectorAll('model-viewer')) {
      const o = v.getCameraOrbit();
      out[v.id] = { theta: o.theta, phi: o.phi, radius: o.radius };
    }
    return out;
  });
}

// The checks of a comparison page (`snug compare`): both runs' views load and are drawn, one
// drag orbits every view, each colour map loads on both and changes the picture, the
// difference map (or the note why there is none) is there, loads, differs from the plain
// view and shows a legend symmetric about 0, and the table and the overlaid plots are there.
async function checkCompare(page, check, screenshot) {
  const has_diff = (await page.$('#view-diff')) !== null;
  const ids = has_diff ? ['view-a', 'view-b', 'view-diff'] : ['view-a', 'view-b'];
  const counts = await waitForViewers(page, ids, {});
  const all_loaded = Boolean(
    counts && ids.every((id) => counts[id] && counts[id].load > 0 && counts[id].error === 0),
  );
  check('every view fired load', all_loaded, {
    ids,
    counts: counts || { timed_out: await page.evaluate(() => JSON.parse(JSON.stringify(window.__viewers))) },
  });
  if (!all_loaded) return;
  const shots = {};
  for (const id of ids) {
    shots[id] = await (await page.$(`#${id}`)).screenshot();
    const fraction = await differing(page, shots[id], null);
    check(`${id} shows the figure`, fraction > MIN_FIGURE_FRACTION, {
      fraction_differing_from_background: fraction,
      at_least: MIN_FIGURE_FRACTION,
    });
  }
  if (has_diff) {
    // The same viewer with A's plain end state, on the same camera: the difference map must
    // recolour most of the figure (a map in the plain colours would change only the garment).
    const diff_view = await page.$('#view-diff');
    const figure = await differing(page, shots['view-diff'], null);
    let before = await viewerCounts(page);
    await page.evaluate(() => {
      document.getElementById('view-diff').src = VIEWS.plain.src[0];
    });
    await waitForViewers(page, ['view-diff'], before);
    const plain_png = await diff_view.screenshot();
    before = await viewerCounts(page);
    await page.evaluate(() => {
      document.getElementById('view-diff').src = DIFFS[document.getElementById('diff').value].src[0];
    });
    await waitForViewers(page, ['view-diff'], before);
    const change = await differing(page, shots['view-diff'], plain_png);
    const legend = await page.evaluate(() => {
      const l = document.getElementById('diff-legend');
      return {
        shown: !l.hidden,
        lo: Number(l.querySelector('.lo').textContent),
        hi: Number(l.querySelector('.hi').textContent),
        unit: l.querySelector('.unit').textContent,
      };
    });
    check('the difference map differs from the plain view', change > 0.5 * figure, {
      fraction_changed: change,
      at_least: 0.5 * figure,
    });
    check('the difference legend is centred on 0', legend.shown && legend.hi > 0 && legend.lo === -legend.hi && legend.unit.length > 0, legend);
    const options = await page.$$eval('#diff option', (os) => os.map((o) => o.value));
    for (const key of options.slice(1)) {
      const before = await viewerCounts(page);
      await page.selectOption('#diff', key);
      const c = await waitForViewers(page, ['view-diff'], before);
      const shown = await page.evaluate(() => document.getElementById('diff-legend').textContent);
      check(`the ${key} difference map loads`, Boolean(c && c['view-diff'].error === 0) && /\d/.test(shown), { counts: c, legend: shown });
    }
  } else {
    const note = await page.evaluate(() => {
      const n = document.getElementById('no-difference');
      return n ? n.textContent : null;
    });
    check('the page says why there is no difference map', Boolean(note && note.includes('different surface meshes')), { note });
  }

  // Each map must change view A's picture from the plain end state or from the map before
  // it (a garment map on a small garment changes few pixels of the plain view, but all of
  // the skin's colours of the map before).
  const plain_a = await (await page.$('#view-a')).screenshot();
  let previous = plain_a;
  const options = await page.$$eval('#map option', (os) => os.map((o) => o.value));
  check('the colour-map switch offers maps', options.length >= 2, { options });
  for (const key of options.filter((o) => o !== 'plain')) {
    const before = await viewerCounts(page);
    await page.selectOption('#map', key);
    const c = await waitForViewers(page, ['view-a', 'view-b'], before);
    const ok = Boolean(c && c['view-a'].error === 0 && c['view-b'].error === 0);
    const shot = ok ? await (await page.$('#view-a')).screenshot() : null;
    const change = shot
      ? Math.max(await differing(page, shot, plain_a), await differing(page, shot, previous))
      : 0;
    if (shot) previous = shot;
    const legend = await page.evaluate(() => ({
      shown: !document.getElementById('legend').hidden,
      text: document.getElementById('legend').textContent,
    }));
    check(`the ${key} map loads on both views, changes the picture and shows its legend`,
      ok && change > MIN_MAP_CHANGE && legend.shown && /\d/.test(legend.text), {
        counts: c,
        fraction_changed: change,
        legend,
      });
  }
  if (screenshot) {
    const before = await viewerCounts(page);
    await page.selectOption('#map', options.includes('pressure') ? 'pressure' : options[options.length - 1]);
    await waitForViewers(page, ['view-a', 'view-b'], before);
    // the two views and the difference map
    await page.setViewportSize({ width: 1280, height: 1480 });
    await page.evaluate(() => window.scrollTo(0, 0));
    await page.waitForTimeout(1500);
    await page.screenshot({ path: screenshot });
  }

  // One drag on view A turns every view.
  const before = await orbits(page);
  const view_a = await page.$('#view-a');
  await view_a.scrollIntoViewIfNeeded();
  const box = await view_a.boundingBox();
  const [cx, cy] = [box.x + box.width / 2, box.y + box.height / 2];
  await page.mouse.move(cx, cy);
  await page.mouse.down();
  for (let i = 1; i <= 10; i += 1) {
    await page.mouse.move(cx + 15 * i, cy + 3 * i);
    await page.waitForTimeout(30);
  }
  await page.mouse.up();
  await page.waitForTimeout(1500);
  const after = await orbits(page);
  const turned = Math.abs(after['view-a'].theta - before['view-a'].theta) > 0.05;
  const same = ids.every((id) =>
    ['theta', 'phi', 'radius'].every((k) => Math.abs(after[id][k] - after['view-a'][k]) < 1e-3 * Math.max(1, Math.abs(after['view-a'][k]))),
  );
  check('a drag on one view orbits every view', turned && same, { before, after });

  const table = await page.evaluate(() => ({
    header: document.querySelector('#figures tr').textContent,
    rows: [...document.querySelectorAll('#figures tr')].filter((r) => r.querySelectorAll('td').length === 5).length,
  }));
  check('the figures table has A, B and A − B', table.header.includes('A − B') && table.rows >= 10, table);
  // Still figures have no per-step series: the page says so instead of plotting.
  const plots = await page.evaluate(() => ({
    lines: [...document.querySelectorAll('#plots svg')].map((s) => s.querySelectorAll('polyline').length),
    still: document.body.textContent.includes('Still figures: no per-step series.'),
  }));
  check(
    'the overlaid plots are there, each with two lines',
    plots.still ? plots.lines.length === 0 : plots.lines.length >= 1 && plots.lines.every((n) => n >= 2),
    plots,
  );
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
      window.__viewers = {};
      const count = (e, kind) => {
        if (!e.target || e.target.tagName !== 'MODEL-VIEWER') return;
        window.__viewer[kind] += 1;
        const id = e.target.id || '';
        window.__viewers[id] = window.__viewers[id] || { load: 0, error: 0 };
        window.__viewers[id][kind] += 1;
      };
      document.addEventListener('load', (e) => count(e, 'load'), true);
      document.addEventListener('error', (e) => count(e, 'error'), true);
    });
    await page.goto(pathToFileURL(page_file).href, { waitUntil: 'load' });

    const is_compare = await page.evaluate(() => document.body.dataset.page === 'compare');
    if (is_compare) {
      await checkCompare(page, check, screenshot);
    } else {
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
