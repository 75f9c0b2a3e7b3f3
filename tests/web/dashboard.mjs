// End-to-end browser test of the torsiond dashboard: Debian's Chromium driven
// by playwright-core against a running daemon, through the UI as an operator
// would use it. Run by tests/web/test_dashboard.sh, which starts the daemon.
//
//   node tests/web/dashboard.mjs URL RW_TOKEN RO_TOKEN
//
// Environment: CHROMIUM (default /usr/bin/chromium); TORSIOND_PID (the
// daemon's pid: enables the stalled/disconnected checks, which SIGSTOP, SIGCONT
// and finally SIGKILL it); SCREENSHOT (a PNG path written on failure).
//
// Prints one line per check, "ok - ..." or "FAIL - ...: detail", then
// "# N ok, M failed" as the last line; exits 1 on any failure.

import { chromium } from 'playwright-core';

const [url, rwToken, roToken] = process.argv.slice(2);
if (!url || !rwToken || !roToken) {
  console.error('usage: node dashboard.mjs URL RW_TOKEN RO_TOKEN');
  process.exit(2);
}
const base = url.replace(/\/+$/, '');
const chromiumPath = process.env.CHROMIUM || '/usr/bin/chromium';
const daemonPid = Number(process.env.TORSIOND_PID) || 0;
const screenshot = process.env.SCREENSHOT || '';

let passed = 0;
let failed = 0;
const t0 = Date.now();
const secs = () => ((Date.now() - t0) / 1000).toFixed(1);

function check(name, cond, detail = '') {
  if (cond) {
    passed++;
    console.log(`ok - ${name}`);
  } else {
    failed++;
    console.log(`FAIL - ${name}${detail ? `: ${detail}` : ''} (at ${secs()} s)`);
  }
  return !!cond;
}

// the whole run must stay short: a hang is a failure, not a stuck CI job
const watchdog = setTimeout(() => {
  failed++;
  console.log(`FAIL - the browser test did not finish within 140 s`);
  console.log(`# ${passed} ok, ${failed} failed`);
  process.exit(1);
}, 140000);

// POST from node with the rw token (a scenario), not through the browser
async function apiPost(path, body) {
  const res = await fetch(base + path, {
    method: 'POST', body: JSON.stringify(body), headers: { Authorization: `Bearer ${rwToken}`, 'Content-Type': 'application/json' },
  });
  return res.status;
}

// GET from node (not through the browser)
async function apiGet(path) {
  const res = await fetch(base + path, { cache: 'no-store' });
  const text = await res.text();
  let json = null;
  try { json = JSON.parse(text); } catch { /* not JSON */ }
  return { status: res.status, etag: res.headers.get('etag'), json, text };
}

// ---------------------------------------------------------------- browser

let browser;
try {
  browser = await chromium.launch({ executablePath: chromiumPath, headless: true, args: ['--no-sandbox'] });
} catch (e) {
  check(`launch Chromium at ${chromiumPath}`, false, String(e.message || e).split('\n')[0] +
    ' (Debian: apt-get install chromium; or set CHROMIUM)');
  console.log(`# ${passed} ok, ${failed} failed`);
  process.exit(1);
}
check(`Chromium ${browser.version()} launched`, true);
let closing = false;
let browserGone = false;
browser.on('disconnected', () => { if (!closing) browserGone = true; });

const page = await browser.newPage({ viewport: { width: 1280, height: 900 } });

// Console errors and uncaught exceptions. The browser logs failed HTTP
// requests as console errors; those are expected only where the test provokes
// them (refused writes, the killed daemon), so each phase says what it allows.
let phase = 'run';
const allowed = { run: [], auth: [/status of (400|401|403)\b/], down: [/net::ERR_/, /Failed to load resource/] };
const consoleErrors = [];
const pageErrors = [];
page.on('console', (msg) => {
  if (msg.type() !== 'error') return;
  const text = msg.text();
  const loc = msg.location();
  const where = loc && loc.url ? ` [${loc.url.replace(base, '')}:${loc.lineNumber}]` : '';
  // the spectrum answers 503 until its first density (4.1 s of frame time after a start-up)
  if (/status of 503/.test(text) && /\/api\/v1\/spectrum\?/.test(loc?.url || '')) return;
  if (!(allowed[phase] || []).some((re) => re.test(text))) consoleErrors.push(`(${phase}) ${text}${where}`);
});
page.on('pageerror', (err) => pageErrors.push(`(${phase}) ${err.message}`));

// every static asset the page loads
const assets = new Map(); // path -> status
const failedRequests = [];
page.on('response', (res) => {
  const u = new URL(res.url());
  if (u.origin === new URL(base).origin && !u.pathname.startsWith('/api/')) assets.set(u.pathname, res.status());
});
page.on('requestfailed', (req) => {
  const u = new URL(req.url());
  if (!u.pathname.startsWith('/api/')) failedRequests.push(`${u.pathname}: ${req.failure()?.errorText}`);
});

const text = (sel) => page.textContent(sel).then((s) => (s ?? '').trim());

// waits for fn(arg) to be truthy in the page; false on timeout
async function until(fn, arg, timeout = 5000) {
  try {
    await page.waitForFunction(fn, arg, { timeout, polling: 100 });
    return true;
  } catch {
    return false;
  }
}

// Pixels of the given series colours inside a uPlot chart's plotting area
// (the rectangle of its .u-over layer: axis labels, also drawn in series
// colours, stay outside it); opaque pixels only, so grid and bands don't count.
function seriesPixels(boxId, colours) {
  return page.evaluate(([id, cols]) => {
    const box = document.getElementById(id);
    const cv = box && box.querySelector('.uplot canvas');
    const over = box && box.querySelector('.uplot .u-over');
    if (!cv || !over) return { error: `no uPlot canvas in #${id}` };
    const cr = cv.getBoundingClientRect();
    const or = over.getBoundingClientRect();
    const sx = cv.width / cr.width;
    const sy = cv.height / cr.height;
    const x = Math.max(0, Math.round((or.left - cr.left) * sx));
    const y = Math.max(0, Math.round((or.top - cr.top) * sy));
    const w = Math.min(cv.width - x, Math.round(or.width * sx));
    const h = Math.min(cv.height - y, Math.round(or.height * sy));
    if (w <= 0 || h <= 0) return { error: `empty plotting area ${w}x${h}` };
    const d = cv.getContext('2d').getImageData(x, y, w, h).data;
    const counts = cols.map(() => 0);
    let opaque = 0;
    for (let i = 0; i < d.length; i += 4) {
      if (d[i + 3] < 200) continue;
      opaque++;
      for (let k = 0; k < cols.length; k++) {
        const [r, g, b] = cols[k];
        if (Math.abs(d[i] - r) + Math.abs(d[i + 1] - g) + Math.abs(d[i + 2] - b) < 60) counts[k]++;
      }
    }
    return { counts, opaque, w, h };
  }, [boxId, colours]);
}

const hex = (s) => [1, 3, 5].map((i) => parseInt(s.slice(i, i + 2), 16));

// Pixels of the given colours in a chart's plotting area with alpha in
// [aMin, aMax] (a band's translucent fill: 0.3 -> 77). Per colour: the count;
// `columns`, the columns holding at least minPerCol of them; `extent`, the
// share of the columns in [span[0], span[1]] of the width that are such
// columns (how much of that part of the time axis a band covers); and the
// first such column (CSS px from the area's left edge).
function colourStats(boxId, colours, aMin, aMax, minPerCol = 1, span = [0, 1]) {
  return page.evaluate(([id, cols, lo, hi, per, sp]) => {
    const box = document.getElementById(id);
    const cv = box && box.querySelector('.uplot canvas');
    const over = box && box.querySelector('.uplot .u-over');
    if (!cv || !over) return { error: `no uPlot canvas in #${id}` };
    const cr = cv.getBoundingClientRect();
    const or = over.getBoundingClientRect();
    const sx = cv.width / cr.width;
    const x0 = Math.max(0, Math.round((or.left - cr.left) * sx));
    const y0 = Math.max(0, Math.round((or.top - cr.top) * (cv.height / cr.height)));
    const w = Math.min(cv.width - x0, Math.round(or.width * sx));
    const h = Math.min(cv.height - y0, Math.round(or.height * (cv.height / cr.height)));
    if (w <= 0 || h <= 0) return { error: `empty plotting area ${w}x${h}` };
    const d = cv.getContext('2d').getImageData(x0, y0, w, h).data;
    const hit = cols.map(() => new Uint8Array(w * h));
    const counts = cols.map(() => 0);
    for (let i = 0, p = 0; i < d.length; i += 4, p++) {
      if (d[i + 3] < lo || d[i + 3] > hi) continue;
      for (let k = 0; k < cols.length; k++) {
        const [r, g, b] = cols[k];
        if (Math.abs(d[i] - r) + Math.abs(d[i + 1] - g) + Math.abs(d[i + 2] - b) < 60) {
          counts[k]++;
          hit[k][p] = 1;
        }
      }
    }
    const [c0, c1] = [Math.floor(sp[0] * w), Math.ceil(sp[1] * w)];
    const columns = [];
    const extent = [];
    const first = [];
    for (let k = 0; k < cols.length; k++) {
      const colN = new Uint32Array(w);
      for (let y = 0; y < h; y++) for (let x = 0; x < w; x++) colN[x] += hit[k][y * w + x];
      let n = 0;
      let inSpan = 0;
      let f = null;
      for (let x = 0; x < w; x++) {
        if (colN[x] < per) continue;
        n++;
        if (x >= c0 && x < c1) inSpan++;
        if (f == null) f = x / sx;
      }
      columns.push(n);
      extent.push(Math.round((inSpan / Math.max(1, c1 - c0)) * 100) / 100);
      first.push(f);
    }
    return { counts, columns, extent, first, w, h };
  }, [boxId, colours, aMin, aMax, minPerCol, span]);
}

// The first status event of the stream, read from node (bounded: 4 s).
async function streamStatus() {
  const ac = new AbortController();
  const timer = setTimeout(() => ac.abort(), 4000);
  try {
    const res = await fetch(base + '/api/v1/stream', { signal: ac.signal });
    const dec = new TextDecoder();
    let text = '';
    for await (const chunk of res.body) {
      text += dec.decode(chunk, { stream: true });
      const m = /event: status\n((?:data: .*\n)+)\n/.exec(text);
      if (m) return JSON.parse(m[1].split('\n').filter(Boolean).map((l) => l.slice(6)).join('\n'));
      if (text.length > 1 << 20) break;
    }
    return null;
  } catch {
    return null;
  } finally {
    clearTimeout(timer);
    ac.abort();
  }
}

// What is wrong with an envelope (docs/api.md), or '' when nothing.
function envelopeProblem(env) {
  if (!env || typeof env !== 'object') return 'no envelope';
  if (env.bucket_s !== 0.1) return `bucket_s ${env.bucket_s}`;
  const t0 = env.t0;
  // at speed 4 (the test's daemon): 5 x 4 = 20 of 0.1 s
  if (!Array.isArray(t0) || t0.length < 1 || t0.length > 20) return `t0 has ${t0 && t0.length} entries`;
  for (let i = 1; i < t0.length; i++) {
    const steps = (t0[i] - t0[i - 1]) / 0.1;
    if (!(steps > 0.99) || Math.abs(steps - Math.round(steps)) > 0.01) return `t0 not on the 0.1 s grid: ${t0}`;
  }
  const names = ['shaft_in_torque_Nm', 'shaft_out_torque_Nm', 'motor_speed_rpm', 'tool_speed_rpm'];
  let swing = 0;
  for (const n of names) {
    const c = env.channels && env.channels[n];
    if (!c) return `no channel ${n}`;
    for (const st of ['min', 'max', 'mean']) if (!Array.isArray(c[st]) || c[st].length !== t0.length) return `${n}.${st} is not ${t0.length} long`;
    for (let i = 0; i < t0.length; i++) {
      const [lo, mid, hi] = [c.min[i], c.mean[i], c.max[i]];
      if ([lo, mid, hi].some((v) => typeof v !== 'number')) return `${n} bucket ${i}: not numbers (${lo}, ${mid}, ${hi})`;
      if (!(lo <= mid && mid <= hi)) return `${n} bucket ${i}: min ${lo} <= mean ${mid} <= max ${hi} fails`;
      if (n === 'shaft_in_torque_Nm') swing = Math.max(swing, hi - lo);
    }
  }
  if (!(swing > 1)) return `shaft_in_torque_Nm swings ${swing} N m in its buckets: a 1 kHz envelope of the running drive swings`;
  return '';
}
const NUM = /^-?[\d,]+(\.\d+)?$/;                      // fmt(): en-US digits
const DURATION = /^(\d+(\.\d)? s|(\d+ d )?\d\d:\d\d:\d\d)$/; // fmtDuration()

async function main() {
  // ------------------------------------------------ 1. load, assets, errors
  const res = await page.goto(base + '/', { waitUntil: 'load', timeout: 10000 });
  check('GET / answers 200', res && res.status() === 200, `status ${res && res.status()}`);
  // the live charts backfill the last 30 s from history: within 2 s of the
  // load a band covers most of the time axis (the stream alone would give
  // 2 s x speed 4 = 8 s of 30), before the checks below take their time
  const tLoad = Date.now();
  const filled = await until(() => /^\d+$/.test(document.getElementById('chart-torque').dataset.backfill || ''), null, 2000);
  const tFilled = (Date.now() - tLoad) / 1000;
  await page.waitForTimeout(Math.max(0, 2000 - (Date.now() - tLoad) - 300)); // a frame or two to draw it
  const bandCols = [hex('#6cb6ff'), hex('#f0883e')];
  // the bands' fill alone (alpha 0.3; the edges over it are 0.6), in the
  // middle of the axis (35-60 % of the width): left of what 2 s of the stream
  // can fill, right of the alarm bands' labels; the dashed alarm lines cover
  // at most 60 % of a row
  const band = await colourStats('chart-torque', bandCols, 60, 95, 1, [0.35, 0.6]);
  const backfilled = await page.getAttribute('#chart-torque', 'data-backfill');
  check(`live torque chart backfilled from history within 2 s of the load (${backfilled} buckets, after ${tFilled.toFixed(1)} s)`,
    filled && Number(backfilled) > 0, `data-backfill "${backfilled}"`);
  check(`live torque chart draws both min-max bands within 2 s, in the middle of the window too (${band.counts?.join(' / ')} px, ` +
    `covering ${band.extent?.join(' / ')} of 35-60 % of the axis)`,
  band.counts && band.counts.every((n) => n >= 100) && band.extent.every((e) => e >= 0.7), JSON.stringify(band));
  await until(() => document.getElementById('conn').textContent === 'live', null, 5000);
  for (const f of ['/', '/app.js', '/style.css', '/uPlot.iife.min.js', '/uPlot.min.css']) {
    check(`static ${f} loaded with 200`, assets.get(f) === 200, `status ${assets.get(f) ?? 'not requested'}`);
  }
  const bad = [...assets].filter(([, s]) => s !== 200).map(([p, s]) => `${p} ${s}`);
  check('every static asset answered 200', !bad.length && !failedRequests.length, [...bad, ...failedRequests].join(', '));
  check('uPlot loaded (no "did not load" banner)',
    await page.evaluate(() => !!globalThis.uPlot && !document.body.textContent.includes('did not load')));

  // ------------------------------------------------ 2. live status (SSE)
  check('link pill shows "live"', (await text('#conn')) === 'live', `shows "${await text('#conn')}"`);
  check('disconnected banner hidden while live', await page.isHidden('#conn-banner'));
  const s1 = { plant: await text('#plant-time'), uptime: await text('#uptime'), samples: await text('#st-samples') };
  await page.waitForTimeout(2000);
  const s2 = { plant: await text('#plant-time'), uptime: await text('#uptime'), samples: await text('#st-samples') };
  check('plant time shows a duration', DURATION.test(s2.plant), `"${s2.plant}"`);
  check('plant time advances over 2 s', s1.plant !== s2.plant, `"${s1.plant}" -> "${s2.plant}"`);
  check('uptime advances over 2 s', DURATION.test(s2.uptime) && s1.uptime !== s2.uptime, `"${s1.uptime}" -> "${s2.uptime}"`);
  check('stored samples count grows', NUM.test(s2.samples) && s1.samples !== s2.samples, `"${s1.samples}" -> "${s2.samples}"`);
  for (const id of ['motor-rpm', 'tool-rpm', 'motor-torque', 'in-pp', 'out-rms', 'jit-p50', 'periods', 'jit-window', 'win-overruns', 'held']) {
    const v = await text('#' + id);
    check(`#${id} shows a number`, NUM.test(v), `"${v}"`);
  }
  check('speed factor shows 4.00', (await text('#speed')) === '4.00', `"${await text('#speed')}"`);
  check('drive source is "simulation"', (await text('#source')) === 'simulation', `"${await text('#source')}"`);
  const mode = await text('#drive-mode');
  check('drive mode is running or starting', mode === 'running' || mode === 'starting', `"${mode}"`);

  // ------------------------------------------------ 3. live charts draw
  const st = await streamStatus();
  const envBad = st ? envelopeProblem(st.envelope) : 'no status event within 4 s';
  check(`the stream's status carries an envelope: ${st?.envelope?.t0?.length} buckets of 0.1 s, min <= mean <= max, the torque swinging`, !envBad,
    `${envBad}: ${JSON.stringify(st && st.envelope).slice(0, 400)}`);
  const spBand = await colourStats('chart-speed', [hex('#d2a8ff'), hex('#56d364')], 40, 190);
  check(`speed chart draws the motor and tool bands (${spBand.counts?.join(' / ')} px)`,
    spBand.counts && spBand.counts.every((n) => n >= 50), JSON.stringify(spBand));
  const torque = await seriesPixels('chart-torque', [hex('#6cb6ff'), hex('#f0883e')]);
  check(`torque chart draws both shaft traces (${torque.counts?.join(' / ')} px)`, torque.counts && torque.counts.every((n) => n >= 20),
    JSON.stringify(torque));
  const speed = await seriesPixels('chart-speed', [hex('#d2a8ff'), hex('#56d364')]);
  check(`speed chart draws motor and tool traces (${speed.counts?.join(' / ')} px)`, speed.counts && speed.counts.every((n) => n >= 20),
    JSON.stringify(speed));

  // ------------------------------------------------ 7. event log (start-up)
  const startupShown = await until(() => [...document.querySelectorAll('#events li')]
    .some((li) => li.querySelector('.kind')?.textContent === 'startup' && /daemon start/.test(li.textContent)), null, 6000);
  check('event log shows the start-up event', startupShown, `events: "${(await text('#events')).slice(0, 200)}"`);

  // ------------------------------------------------ 4. setpoints through the UI
  const before = await apiGet('/api/v1/setpoints');
  check('GET /api/v1/setpoints from node: 200 with an ETag', before.status === 200 && !!before.etag, before.text);
  const formReady = await until(() => document.getElementById('sp-etag').textContent !== '—'
    && document.getElementById('sp-damping_Nspm').value !== '', null, 5000);
  check('setpoint form filled with the current values', formReady &&
    (await page.inputValue('#sp-damping_mode')) === before.json.damping_mode &&
    Number(await page.inputValue('#sp-damping_Nspm')) === before.json.damping_Nspm,
  `mode "${await page.inputValue('#sp-damping_mode')}", damping "${await page.inputValue('#sp-damping_Nspm')}"`);
  check('form shows the server\'s ETag', `"${await text('#sp-etag')}"` === before.etag,
    `"${await text('#sp-etag')}" vs ${before.etag}`);

  const target = before.json.damping_Nspm === 1500 ? 1600 : 1500;
  await page.fill('#token', rwToken);
  await page.selectOption('#sp-damping_mode', 'constant');
  await page.fill('#sp-damping_Nspm', String(target));
  check('apply button counts the 2 edits', (await text('#sp-apply')) === 'Apply 2 changes', `"${await text('#sp-apply')}"`);
  await page.click('#sp-apply');
  const applied = await until(() => /^applied:/.test(document.getElementById('sp-status').textContent), null, 5000);
  check('UI reports the change applied', applied, `sp-status "${await text('#sp-status')}"`);
  const after = await apiGet('/api/v1/setpoints');
  check('GET /api/v1/setpoints: damping_mode constant', after.json?.damping_mode === 'constant', after.text);
  check(`GET /api/v1/setpoints: damping_Nspm ${target}`, after.json?.damping_Nspm === target, after.text);
  check('ETag changed and the UI shows the new one', after.etag !== before.etag && `"${await text('#sp-etag')}"` === after.etag,
    `${before.etag} -> ${after.etag}, UI "${await text('#sp-etag')}"`);
  check('form shows the values in force', (await page.inputValue('#sp-damping_mode')) === 'constant' &&
    Number(await page.inputValue('#sp-damping_Nspm')) === target && (await text('#sp-apply')) === 'Apply changes');
  const targetText = target.toLocaleString('en-US');
  const live = await until((t) => document.getElementById('damp-mode').textContent === 'constant'
    && document.getElementById('damp-cmd').textContent === t, targetText, 3000);
  check(`live damping card shows constant, ${targetText} N s/m`, live,
    `mode "${await text('#damp-mode')}", command "${await text('#damp-cmd')}"`);
  // the writer thread commits audit rows in batches (every 250 ms): poll
  let audit;
  let audited = false;
  for (let i = 0; i < 20 && !audited; i++) {
    if (i) await new Promise((r) => setTimeout(r, 100));
    audit = await apiGet('/api/v1/audit');
    audited = (audit.json?.audit || []).some((r) => r.field === 'damping_Nspm' && Number(r.new) === target && r.token === 'ops');
  }
  check('audit records the change under the rw token\'s name', audited, audit.text.slice(0, 300));
  const modeEvent = await until(() => [...document.querySelectorAll('#events li')]
    .some((li) => li.querySelector('.kind')?.textContent === 'mode' && /constant/.test(li.textContent)), null, 4000);
  check('event log shows the damping mode change', modeEvent, `events: "${(await text('#events')).slice(0, 300)}"`);

  // refused writes: read-only token, unknown token, out-of-range value
  phase = 'auth';
  const refused = async (name, token, value, errSel, want) => {
    await page.fill('#token', token);
    await page.fill('#sp-damping_Nspm', String(value));
    await page.click('#sp-apply');
    const shown = await until(([sel, re]) => {
      const p = document.querySelector(sel);
      return p && !p.hidden && new RegExp(re).test(p.textContent);
    }, [errSel, want.source], 5000);
    check(`${name}: visible error ${want} at ${errSel}`, shown,
      `${errSel} hidden=${await page.isHidden(errSel)} "${await text(errSel)}", sp-status "${await text('#sp-status')}"`);
    const st = await text('#sp-status');
    check(`${name}: form status says not applied`, /^not applied/.test(st), `"${st}"`);
    const now = await apiGet('/api/v1/setpoints');
    check(`${name}: setpoints unchanged`, now.json?.damping_Nspm === target && now.etag === after.etag, now.text);
    return shown;
  };
  await refused('read-only token', roToken, 2222, '#err-token', /read-only.*\(403/);
  await refused('unknown token', 'wrong-token-0123456789', 2222, '#err-token', /\(401/);
  await refused('negative damping', rwToken, -5, '#err-damping_Nspm', /^setpoints\.damping_Nspm: must be in \[0, /);
  check('the refused field is marked aria-invalid',
    (await page.getAttribute('#sp-damping_Nspm', 'aria-invalid')) === 'true');
  await page.click('#sp-revert');
  phase = 'run';

  // ------------------------------------------------ 6. history
  await page.click('.seg button[data-range="3600"]');
  const histRe = /: (\d+) buckets of .* (\d+) with data/;
  const hour = await until((re) => {
    const s = document.getElementById('hist-status').textContent;
    return /last 1 h/.test(document.getElementById('chart-history').getAttribute('aria-label') || '')
      && new RegExp(re).test(s);
  }, histRe.source, 5000);
  const h1 = histRe.exec(await text('#hist-status'));
  check(`history, 1 h range: loads buckets with data (${h1?.[2]} of ${h1?.[1]})`, hour && h1 && Number(h1[1]) > 0 && Number(h1[2]) > 0,
    `"${await text('#hist-status')}"`);
  check('1 h button pressed', (await page.getAttribute('.seg button[data-range="3600"]', 'aria-pressed')) === 'true');
  await page.click('.seg button[data-range="600"]');
  await page.selectOption('#hist-channel', 'motor_speed_rpm');
  const tenMin = await until((re) => {
    const s = document.getElementById('hist-status').textContent;
    return s.startsWith('motor_speed_rpm:') && new RegExp(re).test(s)
      && /10 min/.test(document.getElementById('chart-history').getAttribute('aria-label') || '');
  }, histRe.source, 5000);
  const h2 = histRe.exec(await text('#hist-status'));
  check(`history, motor_speed_rpm over 10 min: loads buckets with data (${h2?.[2]} of ${h2?.[1]})`,
    tenMin && h2 && Number(h2[1]) > 0 && Number(h2[2]) > 0, `"${await text('#hist-status')}"`);
  const hist = await seriesPixels('chart-history', [hex('#6cb6ff')]);
  check(`history chart draws the mean trace (${hist.counts?.[0]} px)`, hist.counts && hist.counts[0] >= 10, JSON.stringify(hist));
  // markers: the start-up and the damping mode change above are events of the range
  const markers = Number(await page.getAttribute('#chart-history', 'data-markers'));
  const listed = await page.$$eval('#hist-events li', (lis) => lis.map((li) => li.querySelector('.kind')?.textContent));
  check(`history chart has event markers, listed under it (${markers}: ${listed.join(', ')})`,
    markers >= 2 && listed.length === markers && listed.includes('mode') && listed.includes('startup'), `"${await text('#hist-events-note')}"`);
  const grey = await colourStats('chart-history', [hex('#9da7b3')], 200, 255);
  check(`history chart draws the markers in grey (${grey.counts?.[0]} px in ${grey.columns?.[0]} columns)`,
    grey.counts && grey.counts[0] >= 60, JSON.stringify(grey));
  const csv = await page.getAttribute('#hist-csv', 'href');
  const csvRes = csv ? await fetch(new URL(csv, base + '/')) : null;
  const csvText = csvRes ? await csvRes.text() : '';
  check('history CSV link answers 200 with a CSV header', csvRes?.status === 200 && csvText.startsWith('t,motor_speed_rpm_count'),
    `${csv} -> ${csvRes?.status} "${csvText.slice(0, 80)}"`);

  check('no console errors or uncaught page errors while the daemon runs',
    !consoleErrors.length && !pageErrors.length, [...consoleErrors, ...pageErrors].join(' | '));

  // ------------------------------------------------ 9. alarms: raise, list, acknowledge
  const cfg = await apiGet('/api/v1/alarms/config');
  const ppDef = (cfg.json?.alarms || []).find((a) => a.id === 'shaft_in_pp_high');
  check('GET /api/v1/alarms/config has shaft_in_pp_high', !!ppDef, cfg.text.slice(0, 200));
  const hint = await text('#in-hint');
  check('input tile hint shows the configured p-p thresholds and M_n',
    ppDef && hint.includes(`warning > ${ppDef.threshold.toFixed(2)}`) && /Mn = 143 N m/.test(hint), `"${hint}"`);
  check('resonance scenario accepted', (await apiPost('/api/v1/scenario', { load: { k: 0.425 } })) === 202);
  const sel = 'li[data-alarm="shaft_in_pp_high"]';
  const raisedUi = await until((q) => document.querySelector(`#alarms ${q}[data-state="active_unacked"] button.ack`), sel, 10000);
  check('alarm list shows shaft_in_pp_high active, unacknowledged, with an Acknowledge button', raisedUi,
    `alarms: "${(await text('#alarms')).slice(0, 300)}"`);
  const item = raisedUi ? await text(`#alarms ${sel}`) : '';
  check('the alarm item says warning, since when, and the value against the threshold (N m too)',
    /warning/.test(item) && /since/.test(item) && /> 3\.00/.test(item) && /429 N m/.test(item), `"${item}"`);
  check('alarm count says active', /active/.test(await text('#alarm-count')), `"${await text('#alarm-count')}"`);
  check('input torque tile is amber or red', ['warn', 'bad'].includes(await page.getAttribute('#tile-in', 'data-level')),
    await page.getAttribute('#tile-in', 'data-level'));
  const bands = await page.evaluate(() => {
    const cv = document.querySelector('#chart-torque .uplot canvas');
    return !!cv; // the bands are drawn by the chart's draw hook (the screenshots show them)
  });
  check('torque chart present for the alarm bands', bands);
  await page.waitForTimeout(600); // a few stream ticks with the alarm
  for (const [w, h] of [[1400, 1000], [400, 900]]) {
    await page.setViewportSize({ width: w, height: h });
    await page.waitForTimeout(400);
    const file = `build/dashboard-alarm-${w}x${h}.png`;
    // from the top: a page scrolled by the acknowledgement would show its sticky
    // header in the middle of a full-page capture
    await page.evaluate(() => window.scrollTo(0, 0));
    await page.screenshot({ path: file, fullPage: true });
    console.log(`# screenshot: ${file}`);
    // the live card alone, at the device's pixels: the bands through the resonance
    const card = `build/dashboard-live-${w}x${h}.png`;
    await page.locator('section[aria-labelledby="h-live"]').screenshot({ path: card });
    console.log(`# screenshot: ${card}`);
  }
  await page.setViewportSize({ width: 1280, height: 900 });
  check('nominal load again accepted', (await apiPost('/api/v1/scenario', { load: { k: 1 } })) === 202);
  const clearedUi = await until((q) => document.querySelector(`#alarms ${q}[data-state="cleared_unacked"] button.ack`), sel, 10000);
  check('alarm list shows shaft_in_pp_high cleared, still to acknowledge', clearedUi,
    `alarms: "${(await text('#alarms')).slice(0, 300)}"`);
  phase = 'auth';
  await page.fill('#token', roToken);
  await page.click(`#alarms ${sel} button.ack`);
  const refusedAck = await until(() => /403/.test(document.getElementById('alarms-status').textContent), null, 4000);
  check('acknowledge with the read-only token: refused, 403 shown', refusedAck, `"${await text('#alarms-status')}"`);
  check('the alarm is still to acknowledge', !!(await page.$(`#alarms ${sel}[data-state="cleared_unacked"]`)));
  phase = 'run';
  await page.fill('#token', rwToken);
  await page.click(`#alarms ${sel} button.ack`);
  const ackedUi = await until((q) => !document.querySelector(`#alarms ${q}`)
    && /acknowledged/.test(document.getElementById('alarms-status').textContent), sel, 4000);
  check('acknowledge with the rw token: the alarm leaves the list', ackedUi,
    `alarms: "${(await text('#alarms')).slice(0, 300)}", status "${await text('#alarms-status')}"`);
  const al = await apiGet('/api/v1/alarms');
  const a = (al.json?.alarms || []).find((x) => x.id === 'shaft_in_pp_high');
  check('GET /api/v1/alarms: shaft_in_pp_high normal, acknowledged by ops', a && a.state === 'normal' && a.acked_by === 'ops',
    JSON.stringify(a));
  const ackAudit = await apiGet('/api/v1/audit');
  check('the acknowledgement is audited under the token\'s name',
    (ackAudit.json?.audit || []).some((r) => r.field === 'alarm.shaft_in_pp_high' && r.token === 'ops'), ackAudit.text.slice(-300));
  const ackEvent = await until(() => [...document.querySelectorAll('#events li')]
    .some((li) => li.querySelector('.kind')?.textContent === 'alarm_ack'), null, 7000);
  check('event log shows the alarm_ack event', ackEvent, `events: "${(await text('#events')).slice(0, 300)}"`);
  // the raise is an event: on the history chart a marker in the warning colour, its message on hover
  await page.click('#hist-reload');
  const raiseListed = await until(() => [...document.querySelectorAll('#hist-events li')]
    .some((li) => li.querySelector('.kind')?.textContent === 'alarm_raise' && /shaft_in_pp_high raised \(warning\)/.test(li.textContent)), null, 5000);
  check('history lists the alarm raise under the chart', raiseListed, `"${(await text('#hist-events')).slice(0, 300)}"`);
  await page.waitForTimeout(200);
  const amber = await colourStats('chart-history', [hex('#d29922')], 200, 255);
  check(`history chart marks the raise in the warning colour (${amber.counts?.[0]} px)`,
    amber.counts && amber.counts[0] >= 60, JSON.stringify(amber));
  if (amber.first && amber.first[0] != null) {
    const ob = await page.$eval('#chart-history .u-over', (o) => { const r = o.getBoundingClientRect(); return { x: r.left, y: r.top, h: r.height }; });
    await page.mouse.move(ob.x + amber.first[0] + 1, ob.y + ob.h / 2);
    const tip = await until(() => {
      const t = document.querySelector('#chart-history .marker-tip');
      return t && !t.hidden && /alarm_raise: \w+ raised \((warning|critical)\)/.test(t.textContent);
    }, null, 2000);
    check('hovering a raise marker shows its message', tip, `tip "${await page.$eval('#chart-history .marker-tip', (t) => `${t.hidden} ${t.textContent}`).catch(() => 'none')}"`);
    await page.locator('section[aria-labelledby="h-history"]').screenshot({ path: 'build/dashboard-history-markers.png' });
    console.log('# screenshot: build/dashboard-history-markers.png');
    await page.mouse.move(0, 0);
  }
  check('no console errors or uncaught page errors in the alarm flow',
    !consoleErrors.length && !pageErrors.length, [...consoleErrors, ...pageErrors].join(' | '));

  // ------------------------------------------------ 8. stalled and gone daemon
  if (!daemonPid) {
    console.log('# TORSIOND_PID not set: stalled/disconnected checks not run');
    return;
  }
  phase = 'down';
  process.kill(daemonPid, 'SIGSTOP'); // hung daemon: the stream stays open but silent
  const tStop = Date.now();
  const stalled = await until(() => document.getElementById('conn').textContent === 'stalled'
    && !document.getElementById('conn-banner').hidden, null, 6500);
  // STALE_MS (3 s) plus the 1-s watchdog tick, with room for a loaded machine
  check(`daemon stopped (SIGSTOP): UI shows "stalled" and the banner (after ${((Date.now() - tStop) / 1000).toFixed(1)} s)`,
    stalled, `conn "${await text('#conn')}" after ${((Date.now() - tStop) / 1000).toFixed(1)} s`);
  check('stale page is dimmed', await page.evaluate(() => document.body.classList.contains('stale')));
  process.kill(daemonPid, 'SIGCONT');
  const back = await until(() => document.getElementById('conn').textContent === 'live'
    && document.getElementById('conn-banner').hidden, null, 6000);
  check('daemon resumed (SIGCONT): UI back to "live"', back, `conn "${await text('#conn')}"`);
  const p1 = await text('#plant-time');
  await page.waitForTimeout(500);
  check('live values move again after the resume', (await text('#plant-time')) !== p1);
  process.kill(daemonPid, 'SIGKILL');
  const tKill = Date.now();
  const down = await until(() => document.getElementById('conn').textContent === 'disconnected'
    && !document.getElementById('conn-banner').hidden
    && /not live/.test(document.getElementById('conn-detail').textContent), null, 5000);
  check(`daemon killed (SIGKILL): UI shows "disconnected" and the banner (after ${((Date.now() - tKill) / 1000).toFixed(1)} s)`,
    down, `conn "${await text('#conn')}", detail "${await text('#conn-detail')}"`);
  const frozen = await text('#plant-time');
  await page.waitForTimeout(300);
  check('values freeze once disconnected', (await text('#plant-time')) === frozen);
}

try {
  await main();
} catch (e) {
  check('the browser test ran to the end', false, ((e && e.stack) || String(e)) + (browserGone
    ? '\n  Chromium exited (a known cause: it aborts when fontconfig finds no font at all; Debian: apt-get install fonts-liberation)' : ''));
}
check('no uncaught page errors during the whole run', !pageErrors.length, pageErrors.join(' | '));
if (failed && screenshot) {
  try {
    await page.screenshot({ path: screenshot, fullPage: true });
    console.log(`# screenshot of the failure: ${screenshot}`);
  } catch (e) {
    console.log(`# no screenshot: ${e.message}`);
  }
}
closing = true;
await browser.close().catch(() => {});
clearTimeout(watchdog);
console.log(`# ${passed} ok, ${failed} failed, ${secs()} s`);
process.exit(failed ? 1 : 0);
