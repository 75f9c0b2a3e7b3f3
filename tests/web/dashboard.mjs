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
const NUM = /^-?[\d,]+(\.\d+)?$/;                      // fmt(): en-US digits
const DURATION = /^(\d+(\.\d)? s|(\d+ d )?\d\d:\d\d:\d\d)$/; // fmtDuration()

async function main() {
  // ------------------------------------------------ 1. load, assets, errors
  const res = await page.goto(base + '/', { waitUntil: 'load', timeout: 10000 });
  check('GET / answers 200', res && res.status() === 200, `status ${res && res.status()}`);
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
    await page.screenshot({ path: file, fullPage: true });
    console.log(`# screenshot: ${file}`);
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
