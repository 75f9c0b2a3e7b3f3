// The dashboard's condition-monitoring panels in Debian's Chromium against
// running daemons: the Spectrum panel (the density drawn, the model's modes
// marked with the frequencies and damping ratios of GET /api/v1/spectrum, the
// tracked modes with their drift, the baseline and shift columns against the
// API, the window selector's request and segments, the "Relearn baseline"
// button: absent without a token, a ro token's 403 in words, the rw token's
// relearning; a channel switch, the wait for the first density), the Tracked
// modes chart (GET /api/v1/modes/history: its modes, the model's and the
// baseline's lines) and the Fatigue panel (the plant's sections with the values
// of GET /api/v1/fatigue, the largest rate marked, the "since" heading against
// counted_from, the history chart against GET /api/v1/fatigue/history, its
// range, its empty and 503 states), then a daemon with condition_monitoring =
// false, whose panels say so. Run by tests/web/test_dashboard.sh, which starts
// both daemons (the first with cm_store_s = 1, spectrum_window_s = 20,
// mode_baseline_s = 8):
//
//   RW_TOKEN=... RO_TOKEN=... node tests/web/cm.mjs URL OFF_URL SHOT_DIR
//
// Screenshots: SHOT_DIR/dashboard-spectrum.png, dashboard-modes.png,
// dashboard-fatigue.png (1400x1000), dashboard-spectrum-400x900.png,
// dashboard-fatigue-400x900.png, dashboard-modes-400x900.png, dashboard-cm-off.png.
// Environment: CHROMIUM (default /usr/bin/chromium), RW_TOKEN and RO_TOKEN (the
// first daemon's tokens). Prints "ok - ..." or
// "FAIL - ...: detail" per check, then "# N ok, M failed"; exits 1 on a failure.

import { chromium } from 'playwright-core';

const [url, offUrl, shots] = process.argv.slice(2);
if (!url || !offUrl || !shots) {
  console.error('usage: node cm.mjs URL OFF_URL SHOT_DIR');
  process.exit(2);
}
const base = url.replace(/\/+$/, '');
const offBase = offUrl.replace(/\/+$/, '');
let passed = 0;
let failed = 0;
function check(name, cond, detail = '') {
  if (cond) { passed++; console.log(`ok - ${name}`); } else { failed++; console.log(`FAIL - ${name}${detail ? `: ${detail}` : ''}`); }
  return !!cond;
}
const watchdog = setTimeout(() => {
  console.log('FAIL - the condition-monitoring test did not finish within 100 s');
  console.log(`# ${passed} ok, ${failed + 1} failed`);
  process.exit(1);
}, 100000);

async function apiGet(b, path) {
  const res = await fetch(b + path, { cache: 'no-store' });
  let json = null;
  try { json = await res.json(); } catch { /* not JSON */ }
  return { status: res.status, json };
}

// the dashboard's number formats, to compare its text with the API's numbers
const en = (v, d) => new Intl.NumberFormat('en-US', { minimumFractionDigits: d, maximumFractionDigits: d }).format(v);
const sig2 = (v) => String(Number(v.toPrecision(2)));
const SUP = '⁰¹²³⁴⁵⁶⁷⁸⁹';
// "4.86 × 10⁻²⁴" -> 4.86e-24
function parseSci(s) {
  const m = /^(-?[\d.]+)(?: × 10([⁻]?[⁰¹²³⁴⁵⁶⁷⁸⁹]+))?/.exec(s.trim());
  if (!m) return NaN;
  const e = m[2] ? Number(m[2].replace('⁻', '-').replace(/[⁰¹²³⁴⁵⁶⁷⁸⁹]/g, (c) => String(SUP.indexOf(c)))) : 0;
  return Number(m[1]) * 10 ** e;
}
const near = (a, b, rel) => Math.abs(a - b) <= rel * Math.max(Math.abs(a), Math.abs(b));

const browser = await chromium.launch({ executablePath: process.env.CHROMIUM || '/usr/bin/chromium', headless: true, args: ['--no-sandbox'] });
const page = await browser.newPage({ viewport: { width: 1400, height: 1000 } });
const pageErrors = [];
const consoleErrors = [];
let allow503 = false;
let allow403 = false;
page.on('pageerror', (e) => pageErrors.push(e.message));
page.on('console', (m) => {
  if (m.type() !== 'error') return;
  if (allow503 && /status of 503/.test(m.text())) return;
  if (allow403 && /status of 403/.test(m.text())) return;
  consoleErrors.push(m.text());
});
// an element's screenshot below the sticky page header
async function shot(sel, path) {
  await page.evaluate((q) => {
    const h = document.querySelector('header');
    const top = document.querySelector(q).getBoundingClientRect().top + window.scrollY;
    window.scrollTo(0, Math.max(0, top - (h ? h.getBoundingClientRect().height : 0) - 8));
  }, sel);
  await page.locator(sel).screenshot({ path });
  console.log(`# screenshot: ${path}`);
}
const until = (fn, arg, timeout) => page.waitForFunction(fn, arg, { timeout, polling: 100 }).then(() => true, () => false);

async function main() {
  await page.goto(base + '/');
  // ---------------------------------------------------------------- spectrum
  // the first density needs a segment of 4096 frames (4.1 s of frame time)
  const drawn = await until(() => document.getElementById('spectrum').dataset.state === 'drawn'
    && document.querySelector('#chart-spectrum .uplot canvas') && document.querySelectorAll('#chart-spectrum .spec-tag').length, null, 20000);
  check('Spectrum panel draws a uPlot chart with mode labels', drawn,
    `state ${await page.getAttribute('#spectrum', 'data-state')}, "${await page.textContent('#spec-msg')}"`);
  const api = await apiGet(base, '/api/v1/spectrum?channel=shaft_in_torque_Nm&fmax=120');
  check('GET /api/v1/spectrum?channel=shaft_in_torque_Nm&fmax=120 from node: 200 with model modes',
    api.status === 200 && api.json.model_modes?.length > 0, JSON.stringify(api.json).slice(0, 200));
  const sp = api.json || {};
  const tags = await page.$$eval('#chart-spectrum .spec-tag', (ts) => ts.map((t) => {
    const r = t.getBoundingClientRect();
    return { kind: t.dataset.kind, freq: Number(t.dataset.freq), text: t.textContent, r: { l: r.left, t: r.top, r: r.right, b: r.bottom } };
  }));
  const models = (sp.model_modes || []).filter((m) => m.freq_hz <= sp.fmax_hz);
  for (const m of models) {
    const kind = m.electrical >= 0.5 ? 'elec' : 'mech';
    const want = `${en(m.freq_hz, 1)} Hz · ζ ${sig2(m.damping_ratio)}`;
    const tag = tags.find((t) => t.kind === kind && t.text.startsWith(want));
    check(`model mode at ${m.freq_hz.toFixed(3)} Hz marked as ${kind === 'elec' ? 'electrical' : 'mechanical'}, labelled "${want}"`,
      !!tag, tags.map((t) => `${t.kind}:${t.text}`).join(' | '));
  }
  check(`one model label per model mode below ${sp.fmax_hz} Hz (${models.length})`,
    tags.filter((t) => t.kind !== 'track').length === models.length, `${tags.filter((t) => t.kind !== 'track').length} labels`);
  // the tracked frequencies move a little from one second to the next
  for (const t of (sp.tracked || []).filter((x) => x.found)) {
    const tag = tags.find((x) => x.kind === 'track' && Math.abs(x.freq - t.freq_hz) < 0.5);
    const m = tag && /^([\d.]+) Hz ([+−])([\d.]+) %$/.exec(tag.text);
    const drift = m ? (m[2] === '−' ? -1 : 1) * Number(m[3]) : NaN;
    check(`tracked mode ${t.mode} marked near ${t.freq_hz.toFixed(2)} Hz with its drift (${tag?.text})`,
      m && Math.abs(Number(m[1]) - t.freq_hz) < 0.5 && Math.abs(drift - t.drift_pct) < 1.5, tag ? tag.text : 'no tag');
  }
  const overlaps = [];
  for (let i = 0; i < tags.length; i++) {
    for (let j = i + 1; j < tags.length; j++) {
      const a = tags[i].r, b = tags[j].r;
      if (a.l < b.r - 0.5 && b.l < a.r - 0.5 && a.t < b.b - 0.5 && b.t < a.b - 0.5) overlaps.push(`${tags[i].text} / ${tags[j].text}`);
    }
  }
  check(`no mode label covers another (${tags.length} labels)`, !overlaps.length, overlaps.join('; '));
  const px = await page.evaluate(() => {
    const cv = document.querySelector('#chart-spectrum .uplot canvas');
    const d = cv.getContext('2d').getImageData(0, 0, cv.width, cv.height).data;
    let n = 0;
    for (let i = 0; i < d.length; i += 4) if (d[i + 3] > 200 && Math.abs(d[i] - 0x6c) + Math.abs(d[i + 1] - 0xb6) + Math.abs(d[i + 2] - 0xff) < 60) n++;
    return n;
  });
  check(`the density trace is drawn (${px} px of its colour)`, px >= 300, String(px));
  const status = await page.textContent('#spec-status');
  check('the panel states segments, window and df', new RegExp(`\\d+ segments? of 4,096 samples.* ${sp.window_s} s window · df ${en(sp.df_hz, 3)} Hz`).test(status), status);
  const rows = await page.$$eval('#spec-modes-body tr', (rs) => rs.map((r) => r.textContent));
  check(`the modes table has a row per model mode (${rows.length})`, rows.length === sp.model_modes.length, rows.join(' | '));

  // ---------------------------------------------------------------- baseline, shift, window
  // the test's daemon learns its baseline mode_baseline_s = 8 s after its first full window
  let learned = null;
  for (let i = 0; i < 40 && !learned; i++) {
    const b = await apiGet(base, '/api/v1/spectrum?channel=shaft_in_torque_Nm&fmax=120');
    if (b.json?.baseline && !b.json.baseline.learning && b.json.tracked?.some((t) => Number.isFinite(t.baseline_hz))) learned = b.json;
    else await page.waitForTimeout(500);
  }
  check('the daemon fixes a baseline within 20 s (spectrum_window_s 20, mode_baseline_s 8)', !!learned, '');
  if (learned) {
    await until((t) => document.getElementById('spec-baseline').textContent.startsWith('baseline of the tracked modes fixed')
      && [...document.querySelectorAll('#spec-modes-body td[data-label="Baseline f"]')].some((td) => / Hz$/.test(td.textContent)), null, 8000);
    const b = await apiGet(base, '/api/v1/spectrum?channel=shaft_in_torque_Nm&fmax=120');
    const cfg = await apiGet(base, '/api/v1/alarms/config');
    const shiftLimit = (cfg.json?.alarms || []).find((a) => a.quantity === 'mode_shift_pct' && a.direction === 'high')?.threshold;
    const cells = await page.$$eval('#spec-modes-body tr', (rs) => rs.map((r) => ({
      freq: Number(r.dataset.freq), tracked: r.dataset.tracked,
      base: r.querySelector('td[data-label="Baseline f"]')?.textContent, shift: r.querySelector('td[data-label="Shift"]')?.textContent,
      level: r.querySelector('td[data-label="Shift"]')?.dataset.level,
    })));
    for (const t of (b.json?.tracked || []).filter((x) => x.found && Number.isFinite(x.baseline_hz))) {
      const row = cells.find((c) => Math.abs(c.freq - t.model_hz) < 1e-3 * Math.max(1, t.model_hz));
      check(`mode ${t.mode}: baseline column ${row?.base} = the API's ${t.baseline_hz.toFixed(3)} Hz`, row && row.base === `${en(t.baseline_hz, 2)} Hz`, JSON.stringify(row));
      const m = row && /^([+−]?)([\d.]+) %$/.exec(row.shift || '');
      const v = m ? (m[1] === '−' ? -1 : 1) * Number(m[2]) : NaN;
      check(`mode ${t.mode}: shift column ${row?.shift} near the API's ${t.shift_pct?.toFixed(2)} % (the tracked frequency moves a little each second)`,
        Number.isFinite(t.shift_pct) && Math.abs(v - t.shift_pct) < 1.0, JSON.stringify(row));
      check(`mode ${t.mode}: shift in red exactly when at/above the mode_shift alarm's ${shiftLimit} %`,
        Number.isFinite(shiftLimit) && (row?.level === 'bad') === (Math.abs(v) >= shiftLimit), JSON.stringify(row));
    }
  }
  const fullS = sp.window_s;
  check(`the window selector offers "full (${fullS} s)" and only shorter windows`, await page.evaluate((f) => {
    const o = [...document.getElementById('spec-window').options];
    return o[0].textContent === `full (${f} s)` && o.filter((x) => x.value && !x.disabled).every((x) => Number(x.value) < f)
      && o.some((x) => x.value === '10' && !x.disabled);
  }, fullS), await page.$eval('#spec-window', (s) => s.outerHTML));
  const winReq = page.waitForRequest((r) => /\/api\/v1\/spectrum\?.*window=10/.test(r.url()), { timeout: 5000 }).then(() => true, () => false);
  await page.selectOption('#spec-window', '10');
  const sentWin = await winReq;
  const w10 = await apiGet(base, '/api/v1/spectrum?channel=shaft_in_torque_Nm&fmax=120&window=10');
  const shownWin = await until((w) => {
    const b = document.getElementById('chart-spectrum');
    return b.dataset.window === '10' && Number(b.dataset.segments) === w.segments
      && document.getElementById('spec-status').textContent.includes(`in the newest ${w.text} s of the ${w.full} s window`);
  }, { segments: w10.json?.segments, text: en(w10.json?.window_s ?? 0, 2), full: en(fullS, 0) }, 5000);
  check(`window 10 s: the request says window=10, the panel shows the API's ${w10.json?.segments} segments in ${w10.json?.window_s} s`,
    sentWin && shownWin, `${await page.textContent('#spec-status')} ${JSON.stringify(await page.$eval('#chart-spectrum', (x) => ({ ...x.dataset })))}`);
  await shot('#spectrum', `${shots}/dashboard-spectrum.png`);
  await page.selectOption('#spec-window', '');
  const backFull = await until((f) => document.getElementById('spec-status').textContent.includes(` in the ${f} s window`)
    && !document.getElementById('chart-spectrum').dataset.window, en(fullS, 0), 5000);
  check('window back to full: the whole window again, no window parameter', backFull, await page.textContent('#spec-status'));

  // ---------------------------------------------------------------- tracked modes chart
  const mDrawn = await until(() => document.getElementById('modes').dataset.state === 'drawn'
    && document.querySelector('#chart-modes .uplot canvas') && Number(document.getElementById('chart-modes').dataset.points) >= 2, null, 10000);
  check('Tracked modes chart draws the stored frequencies', mDrawn, `${await page.getAttribute('#modes', 'data-state')} ${await page.textContent('#modes-msg')}`);
  const mh = await apiGet(base, `/api/v1/modes/history?channel=shaft_in_torque_Nm&from=now-1h&to=now%2B1h`);
  const mbox = await page.$eval('#chart-modes', (x) => ({ ...x.dataset }));
  check(`the chart has the API's modes (${(mh.json?.modes || []).map((m) => m.mode).join(', ')}) on shaft_in_torque_Nm`,
    mh.status === 200 && mbox.channel === 'shaft_in_torque_Nm' && Number(mbox.modes) === mh.json.modes.length && mh.json.modes.length > 0, JSON.stringify(mbox));
  for (const m of mh.json?.modes || []) {
    check(`mode ${m.mode}: the model's ${m.model_hz.toFixed(2)} Hz drawn as a line`, (mbox.lines || '').split(',').includes(`model:${m.mode}:${m.model_hz}`), mbox.lines);
    const tb = (learned?.tracked || []).find((t) => t.mode === m.mode);
    if (tb && Number.isFinite(tb.baseline_hz)) {
      check(`mode ${m.mode}: the baseline ${tb.baseline_hz.toFixed(2)} Hz drawn as a line`, await until((want) =>
        (document.getElementById('chart-modes').dataset.lines || '').split(',').includes(want), `baseline:${m.mode}:${tb.baseline_hz}`, 12000),
      await page.getAttribute('#chart-modes', 'data-lines'));
    }
  }
  const modePx = await page.evaluate(() => {
    const cv = document.querySelector('#chart-modes .uplot canvas');
    const d = cv.getContext('2d').getImageData(0, 0, cv.width, cv.height).data;
    let n = 0;
    for (let i = 0; i < d.length; i += 4) if (d[i + 3] > 200 && Math.abs(d[i] - 0x56) + Math.abs(d[i + 1] - 0xd3) + Math.abs(d[i + 2] - 0x64) < 60) n++;
    return n;
  });
  check(`mode 1's trace is drawn (${modePx} px of its colour)`, modePx >= 40, String(modePx));
  await shot('#modes', `${shots}/dashboard-modes.png`);

  // ---------------------------------------------------------------- relearn
  check('no token: no "Relearn baseline" button', await page.isHidden('#spec-relearn'), '');
  await page.fill('#token', process.env.RO_TOKEN || 'x');
  allow403 = true; // the ro token's answer, which the page reports in words
  check('a token typed: the "Relearn baseline" button shows', await until(() => !document.getElementById('spec-relearn').hidden, null, 2000), '');
  await page.click('#spec-relearn');
  const roMsg = await until(() => /^not relearned: .*403: this token may only read/.test(document.getElementById('spec-relearn-msg').textContent), null, 5000);
  check('a ro token: the 403 in words', roMsg, await page.textContent('#spec-relearn-msg'));
  await page.fill('#token', process.env.RW_TOKEN || 'x');
  await page.click('#spec-relearn');
  const rwMsg = await until(() => /^relearning: /.test(document.getElementById('spec-relearn-msg').textContent), null, 5000);
  // the next evaluation (once a second of frame time) reports the baseline forgotten
  let after = null;
  for (let i = 0; i < 20; i++) {
    after = await apiGet(base, '/api/v1/spectrum?channel=shaft_in_torque_Nm&fmax=120');
    if (after.json?.baseline?.learning === true) break;
    await page.waitForTimeout(150);
  }
  check('the rw token: relearning reported, the API says the baseline is being learned', rwMsg && after.json?.baseline?.learning === true,
    `${await page.textContent('#spec-relearn-msg')} ${JSON.stringify(after.json?.baseline)}`);
  const learnShown = await until(() => /being learned/.test(document.getElementById('spec-baseline').textContent)
    && [...document.querySelectorAll('#spec-modes-body td[data-label="Baseline f"]')].some((td) => td.textContent === 'learning'), null, 6000);
  check('while learned anew: the panel and the baseline column say "learning"', learnShown, await page.textContent('#spec-baseline'));
  allow403 = false;
  await page.click('#token-forget');
  check('token forgotten: the button is gone again', await until(() => document.getElementById('spec-relearn').hidden, null, 2000), '');

  await page.selectOption('#spec-channel', 'housing_angle_rad');
  const rad = await until(() => {
    const b = document.getElementById('chart-spectrum');
    return b.dataset.channel === 'housing_angle_rad' && b.dataset.unit === '(rad)²/Hz' && b.querySelector('.uplot canvas');
  }, null, 5000);
  check('channel switch to the housing angle redraws in (rad)²/Hz', rad,
    JSON.stringify(await page.$eval('#chart-spectrum', (b) => ({ ...b.dataset }))));
  await page.selectOption('#spec-fmax', '60');
  const cut = await until(() => /up to 59\.\d Hz/.test(document.getElementById('spec-status').textContent)
    && ![...document.querySelectorAll('#chart-spectrum .spec-tag')].some((t) => Number(t.dataset.freq) > 60), null, 5000);
  check('range 60 Hz: the density up to 60 Hz, no label beyond', cut, await page.textContent('#spec-status'));
  await page.selectOption('#spec-fmax', '120');
  await page.selectOption('#spec-channel', 'shaft_in_torque_Nm');

  // the daemon's 503 before the first density (after a start-up), shown in words
  allow503 = true;
  await page.route('**/api/v1/spectrum?*', (r) => r.fulfill({
    status: 503, contentType: 'application/json',
    body: '{"error":{"code":"unavailable","message":"spectrum: no density of shaft_in_torque_Nm yet (the first segment takes 4096 samples)"}}',
  }));
  const waiting = await until(() => document.getElementById('spectrum').dataset.state === 'waiting'
    && !document.getElementById('spec-msg').hidden && document.getElementById('chart-spectrum').hidden, null, 8000);
  check('a 503 before the first density: the panel says it waits, with the daemon\'s reason', waiting
    && /^Not available yet: spectrum: no density of shaft_in_torque_Nm yet/.test(await page.textContent('#spec-msg')),
  await page.textContent('#spec-msg'));
  await page.unroute('**/api/v1/spectrum?*');
  const again = await until(() => document.getElementById('spectrum').dataset.state === 'drawn'
    && !document.getElementById('chart-spectrum').hidden, null, 8000);
  check('the density back: the chart again', again, await page.getAttribute('#spectrum', 'data-state'));
  allow503 = false;

  // ---------------------------------------------------------------- fatigue
  const shown = await until(() => document.getElementById('fatigue').dataset.state === 'shown'
    && document.querySelectorAll('#fat-rows tr[data-section]').length > 0, null, 10000);
  check('Fatigue panel lists sections', shown, await page.textContent('#fatigue'));
  // read the table just after a refresh (every 5 s), then the API: both of the same second
  const st0 = await page.textContent('#fat-status');
  await until((t) => document.getElementById('fat-status').textContent !== t, st0, 7000);
  const fa = await apiGet(base, '/api/v1/fatigue');
  check('GET /api/v1/fatigue from node: 200 with sections', fa.status === 200 && fa.json.sections?.length > 0, JSON.stringify(fa.json).slice(0, 200));
  const secs = fa.json?.sections || [];
  const ui = await page.$$eval('#fat-rows tr[data-section]', (rs) => rs.map((r) => ({
    name: r.dataset.section, top: r.classList.contains('worst-rate'),
    cells: [...r.children].map((td) => ({ text: td.textContent, value: td.dataset.value === undefined ? null : Number(td.dataset.value) })),
  })));
  check(`the table lists the plant's sections: ${ui.map((r) => r.name).join(', ')}`,
    ui.map((r) => r.name).join() === secs.map((s) => s.name).join(), secs.map((s) => s.name).join());
  for (const s of secs) {
    const r = ui.find((x) => x.name === s.name);
    if (!r) continue;
    const [name, material, damage, rate, life, cycles, amp] = r.cells;
    check(`${s.name}: material ${s.material}`, name.text.startsWith(s.name) && material.text === s.material, material.text);
    // the figures move between the page's read and ours: damage barely, the rate more
    check(`${s.name}: damage ${damage.text} (API ${s.damage.toExponential(2)})`,
      near(damage.value, s.damage, 0.01) && near(parseSci(damage.text), damage.value, 0.005), JSON.stringify(damage));
    check(`${s.name}: rate ${rate.text} per hour (API ${s.damage_rate_per_h?.toExponential(2)})`,
      s.damage_rate_per_h != null && near(rate.value, s.damage_rate_per_h, 0.5) && near(parseSci(rate.text), rate.value, 0.005), JSON.stringify(rate));
    const years = life.value / 8766;
    check(`${s.name}: life left ${life.text} (${s.life_h?.toExponential(2)} h)`,
      (s.life_h == null && /^(∞|—)$/.test(life.text)) || (near(life.value, s.life_h, 0.5) && (years >= 1e4
        ? / years$/.test(life.text) && near(parseSci(life.text), years, 0.05) : /( h| d| years)$/.test(life.text))), JSON.stringify(life));
    check(`${s.name}: cycles ${cycles.text} (API ${s.cycles})`, Math.abs(cycles.value - s.cycles) <= Math.max(50, 0.2 * s.cycles)
      && Number(cycles.text.replace(/,/g, '')) === cycles.value, JSON.stringify(cycles));
    check(`${s.name}: largest amplitude ${amp.text}`, near(amp.value, s.max_amplitude_Pa, 0.01) && amp.text === `${en(amp.value / 1e6, 1)} MPa`, JSON.stringify(amp));
  }
  const top = secs.reduce((a, s) => (a == null || s.damage_rate_per_h > a.damage_rate_per_h ? s : a), null);
  check(`the section with the largest rate (${top?.name}) is marked, and only it`,
    ui.filter((r) => r.top).map((r) => r.name).join() === top?.name
    && (await page.textContent(`#fat-rows tr[data-section="${top?.name}"]`)).includes('largest rate'), JSON.stringify(ui.map((r) => [r.name, r.top])));

  // ---------------------------------------------------------------- fatigue: since, history
  const sinceTxt = await page.textContent('#fat-since');
  const cf = fa.json?.counted_from;
  const d = new Date(cf * 1000);
  const p2 = (n) => String(n).padStart(2, '0');
  const cfText = `${d.getFullYear()}-${p2(d.getMonth() + 1)}-${p2(d.getDate())} ${p2(d.getHours())}:${p2(d.getMinutes())}:${p2(d.getSeconds())}`;
  check(`the header says "consumed since ${cfText}" (the API's counted_from ${cf})`,
    sinceTxt === `consumed since ${cfText}` && Number(await page.getAttribute('#fat-since', 'data-counted-from')) === cf, sinceTxt);
  const note = fa.json?.counted_from_note || '';
  check(`the counted_from_note shown when the API has one, else the heading's tooltip ("${note}")`, note
    ? await page.isVisible('#fat-since-note') && (await page.textContent('#fat-since-note')) === note
    : await page.isHidden('#fat-since-note') && (await page.getAttribute('#fat-since', 'title')).includes('counted from'), note);
  const fhDrawn = await until(() => document.getElementById('fatigue').dataset.history === 'drawn'
    && document.querySelector('#chart-fatigue .uplot canvas') && Number(document.getElementById('chart-fatigue').dataset.points) >= 2, null, 12000);
  check('the fatigue history chart draws the stored rows', fhDrawn, `${await page.getAttribute('#fatigue', 'data-history')} ${await page.textContent('#fat-hist-msg')}`);
  const fh = await apiGet(base, '/api/v1/fatigue/history?from=now-1h&to=now%2B1h');
  const fbox = await page.$eval('#chart-fatigue', (x) => ({ ...x.dataset }));
  check(`the chart has the API's sections (${(fh.json?.sections || []).map((s) => s.name).join(', ')})`,
    fh.status === 200 && fbox.sections === fh.json.sections.map((s) => s.name).join(','), JSON.stringify(fbox));
  const series = (await page.getAttribute('#chart-fatigue', 'data-series')).split('|');
  check(`two series per section: damage and rate (${series.length})`, series.length === 2 * (fh.json?.sections?.length || -1)
    && fh.json.sections.every((s) => series.includes(`${s.name} damage`) && series.includes(`${s.name} rate /h`)), series.join(', '));
  // the chart's newest damage against the API's value at the same t
  const lastPt = JSON.parse(await page.getAttribute('#chart-fatigue', 'data-last') || '{}');
  const s0 = fh.json?.sections?.[0];
  const j = s0 ? s0.t.indexOf(lastPt.t) : -1;
  check(`the chart's newest ${s0?.name} damage is the API's row at that time (${lastPt.damage})`, j >= 0 && (s0.damage[j] === lastPt.damage || (lastPt.damage === null && !(s0.damage[j] > 0))), `${JSON.stringify(lastPt)} idx ${j}`);
  const damPx = await page.evaluate(() => {
    const cv = document.querySelector('#chart-fatigue .uplot canvas');
    const d2 = cv.getContext('2d').getImageData(0, 0, cv.width, cv.height).data;
    let n = 0;
    for (let i = 0; i < d2.length; i += 4) if (d2[i + 3] > 200 && Math.abs(d2[i] - 0x6c) + Math.abs(d2[i + 1] - 0xb6) + Math.abs(d2[i + 2] - 0xff) < 60) n++;
    return n;
  });
  check(`the first section's traces are drawn (${damPx} px of its colour)`, damPx >= 40, String(damPx));
  await shot('#fatigue', `${shots}/dashboard-fatigue.png`);
  const hreq = page.waitForRequest((r) => /\/api\/v1\/fatigue\/history\?/.test(r.url()), { timeout: 5000 });
  await page.click('#fat-range button[data-cmrange="86400"]');
  const hurl = new URL((await hreq.catch(() => null))?.url() || 'http://x/');
  const span = Number(hurl.searchParams.get('to')) - Number(hurl.searchParams.get('from'));
  check(`range 24 h: the request spans 86400 s (${span})`, Math.abs(span - 86400) < 0.01, hurl.search);
  // a new daemon's empty series, and a 503, in words
  allow503 = true;
  await page.route('**/api/v1/fatigue/history?*', (r) => r.fulfill({ status: 200, contentType: 'application/json',
    body: '{"since":null,"counted_from":1,"from":0,"to":1,"sections":[{"name":"shaft_in","t":[],"damage":[],"damage_rate_per_h":[]}]}' }));
  await page.click('#fat-range button[data-cmrange="3600"]');
  const empty = await until(() => document.getElementById('fatigue').dataset.history === 'empty'
    && /^No stored figures yet .*cm_store_s/.test(document.getElementById('fat-hist-msg').textContent) && document.getElementById('chart-fatigue').hidden, null, 5000);
  check('no stored rows yet: the history says so, no chart', empty, await page.textContent('#fat-hist-msg'));
  await page.unroute('**/api/v1/fatigue/history?*');
  await page.route('**/api/v1/fatigue/history?*', (r) => r.fulfill({ status: 503, contentType: 'application/json',
    body: '{"error":{"code":"unavailable","message":"fatigue history: no storage"}}' }));
  await page.click('#fat-range button[data-cmrange="86400"]');
  const h503 = await until(() => document.getElementById('fatigue').dataset.history === 'unavailable'
    && /fatigue history: no storage/.test(document.getElementById('fat-hist-msg').textContent), null, 5000);
  check('a 503 of the history: its reason in words', h503, await page.textContent('#fat-hist-msg'));
  await page.unroute('**/api/v1/fatigue/history?*');
  await page.click('#fat-range button[data-cmrange="3600"]');
  check('the history back after the 503', await until(() => document.getElementById('fatigue').dataset.history === 'drawn'
    && !document.getElementById('chart-fatigue').hidden, null, 5000), await page.textContent('#fat-hist-msg'));
  allow503 = false;

  // ---------------------------------------------------------------- phone width
  await page.setViewportSize({ width: 400, height: 900 });
  await page.waitForTimeout(700);
  const fit = await page.evaluate(() => ['spectrum', 'modes', 'fatigue'].map((id) => {
    const c = document.getElementById(id);
    return { id, over: c.scrollWidth - c.clientWidth };
  }));
  check('400 px wide: neither panel is wider than the screen', fit.every((f) => f.over <= 1), JSON.stringify(fit));
  await page.locator('#spectrum').screenshot({ path: `${shots}/dashboard-spectrum-400x900.png` });
  await page.locator('#fatigue').screenshot({ path: `${shots}/dashboard-fatigue-400x900.png` });
  await page.locator('#modes').screenshot({ path: `${shots}/dashboard-modes-400x900.png` });
  console.log(`# screenshots: ${shots}/dashboard-spectrum-400x900.png, dashboard-fatigue-400x900.png, dashboard-modes-400x900.png`);
  check('no console errors or page errors on the running daemon', !consoleErrors.length && !pageErrors.length,
    [...consoleErrors, ...pageErrors].join(' | '));

  // ---------------------------------------------------------------- off
  await page.setViewportSize({ width: 1400, height: 1000 });
  allow503 = true;
  const off = await apiGet(offBase, '/api/v1/spectrum?channel=shaft_in_torque_Nm');
  check('the second daemon answers the spectrum 503 (condition_monitoring = false)', off.status === 503, JSON.stringify(off.json));
  await page.goto(offBase + '/');
  const offShown = await until(() => document.getElementById('spectrum').dataset.state === 'off'
    && document.getElementById('fatigue').dataset.state === 'off', null, 8000);
  const [specMsg, fatMsg] = [await page.textContent('#spec-msg'), await page.textContent('#fat-msg')];
  check('condition monitoring off: the Spectrum panel says so, no chart', offShown && /condition_monitoring = false/.test(specMsg)
    && await page.isHidden('#chart-spectrum') && await page.isVisible('#spec-msg'), specMsg);
  check('condition monitoring off: the Fatigue panel says so, no table', offShown && /condition_monitoring = false/.test(fatMsg)
    && await page.isHidden('#fat-table') && await page.isVisible('#fat-msg'), fatMsg);
  const offModes = await until(() => document.getElementById('modes').dataset.state === 'off'
    && /condition_monitoring = false/.test(document.getElementById('modes-msg').textContent) && document.getElementById('chart-modes').hidden, null, 5000);
  check('condition monitoring off: the Tracked modes panel says so, no chart', offModes, await page.textContent('#modes-msg'));
  // both panels, from the top of the page (a scrolled page puts the sticky header over them)
  await page.evaluate(() => window.scrollTo(0, 0));
  const clip = await page.evaluate(() => {
    const a = document.getElementById('spectrum').getBoundingClientRect();
    const b = document.getElementById('fatigue').getBoundingClientRect();
    return { x: 0, y: a.top - 8, width: document.documentElement.clientWidth, height: b.bottom - a.top + 16 };
  });
  await page.screenshot({ path: `${shots}/dashboard-cm-off.png`, fullPage: true, clip });
  console.log(`# screenshot: ${shots}/dashboard-cm-off.png`);
  check('no page errors on the daemon without condition monitoring', !pageErrors.length && !consoleErrors.length,
    [...consoleErrors, ...pageErrors].join(' | '));
}

try {
  await main();
} catch (e) {
  check('the condition-monitoring test ran to the end', false, (e && e.stack) || String(e));
}
clearTimeout(watchdog);
await browser.close().catch(() => {});
console.log(`# ${passed} ok, ${failed} failed`);
process.exit(failed ? 1 : 0);
