// Layout of the torsiond dashboard at a desktop and a phone width: screenshots
// for people to look at, and checks that no label box overlaps another and no
// label of a card's key/value list is cut (getBoundingClientRect, scrollWidth);
// the Engine timing card's rows; the figures the daemon states (M_n in N m,
// the actuator's c_min..c_max beside the damping fields). Run by
// tests/web/test_dashboard.sh against a running daemon:
//
//   node tests/web/layout.mjs URL SHOT_PREFIX
//
// writes SHOT_PREFIX-1400x1000.png and SHOT_PREFIX-400x900.png (full pages).
// Environment: CHROMIUM (default /usr/bin/chromium). Prints "ok - ..." or
// "FAIL - ...: detail" per check, then "# N ok, M failed"; exits 1 on a failure.

import { chromium } from 'playwright-core';

const [url, prefix] = process.argv.slice(2);
if (!url || !prefix) {
  console.error('usage: node layout.mjs URL SHOT_PREFIX');
  process.exit(2);
}
let passed = 0;
let failed = 0;
function check(name, cond, detail = '') {
  if (cond) { passed++; console.log(`ok - ${name}`); } else { failed++; console.log(`FAIL - ${name}${detail ? `: ${detail}` : ''}`); }
}
const watchdog = setTimeout(() => {
  console.log('FAIL - the layout test did not finish within 40 s');
  console.log(`# ${passed} ok, ${failed + 1} failed`);
  process.exit(1);
}, 40000);

const browser = await chromium.launch({ executablePath: process.env.CHROMIUM || '/usr/bin/chromium', headless: true, args: ['--no-sandbox'] });
const page = await browser.newPage({ viewport: { width: 1400, height: 1000 } });
await page.goto(url.replace(/\/+$/, '') + '/');
// live values in (the widest texts), and the ranges from the schema route
await page.waitForFunction(() => document.getElementById('periods')?.textContent !== '—', null, { timeout: 10000 }).catch(() => {});
await page.waitForFunction(() => document.getElementById('range-damping_Nspm')?.textContent !== '—', null, { timeout: 10000 }).catch(() => {});

const schema = await (await fetch(url.replace(/\/+$/, '') + '/api/v1/setpoints/schema')).json();
const status = await (await fetch(url.replace(/\/+$/, '') + '/api/v1/status')).json();
const c = schema.properties.damping_Nspm;
const wantRange = `${c.minimum.toLocaleString('en-US')}..${c.maximum.toLocaleString('en-US')}`;
const texts = await page.evaluate(() => ({
  range: document.getElementById('range-damping_Nspm').textContent,
  base: document.getElementById('range-c_base_Nspm').textContent,
  eps: document.getElementById('range-epsilon').textContent,
  max: document.getElementById('sp-damping_Nspm').max,
  mn: [...document.querySelectorAll('.mn-nm')].map((e) => e.textContent),
}));
check(`c_min..c_max beside the damping field: ${texts.range} N s/m`, texts.range === wantRange && texts.base === wantRange && texts.max === String(c.maximum), JSON.stringify(texts));
check(`epsilon's range from the schema: ${texts.eps}`, texts.eps === `${schema.properties.epsilon.minimum}..${schema.properties.epsilon.maximum}`, texts.eps);
const mn = status.shaft_torque_1s.Mn_Nm;
check(`M_n shown in N m on both torque tiles: ${texts.mn.join(', ')}`, texts.mn.length === 2 && texts.mn.every((t) => t === String(Math.round(mn))), `${texts.mn} vs ${mn}`);

for (const [w, h] of [[1400, 1000], [400, 900]]) {
  await page.setViewportSize({ width: w, height: h });
  await page.waitForTimeout(600); // charts resize on the next frame
  await page.screenshot({ path: `${prefix}-${w}x${h}.png`, fullPage: true });
  const bad = await page.evaluate(() => {
    const out = [];
    const boxes = (root, sel) => [...root.querySelectorAll(sel)].filter((e) => e.getClientRects().length);
    const hit = (a, b) => a.left < b.right - 0.5 && b.left < a.right - 0.5 && a.top < b.bottom - 0.5 && b.top < a.bottom - 0.5;
    const name = (e) => `${e.tagName.toLowerCase()}${e.id ? '#' + e.id : ''} '${e.textContent.trim().slice(0, 24)}'`;
    for (const card of document.querySelectorAll('.card, .tile')) {
      const els = boxes(card, 'h2, h3, dt, dd, label, .hint, .label, .mid, input, select');
      for (let i = 0; i < els.length; i++) {
        for (let j = i + 1; j < els.length; j++) {
          if (els[i].contains(els[j]) || els[j].contains(els[i])) continue;
          if (hit(els[i].getBoundingClientRect(), els[j].getBoundingClientRect())) out.push(`${name(els[i])} overlaps ${name(els[j])}`);
        }
      }
      for (const e of boxes(card, 'dt, dd, label, h2')) {
        if (e.scrollWidth > e.clientWidth + 1) out.push(`${name(e)} is cut: ${e.scrollWidth} > ${e.clientWidth} px`);
      }
      const r = card.getBoundingClientRect();
      for (const e of boxes(card, 'dt, dd')) {
        const b = e.getBoundingClientRect();
        if (b.right > r.right + 0.5 || b.left < r.left - 0.5) out.push(`${name(e)} sticks out of its card`);
      }
    }
    return out;
  });
  check(`${w}x${h}: no label overlaps another or is cut (screenshot ${prefix}-${w}x${h}.png)`, bad.length === 0, bad.slice(0, 6).join('; '));
  const engine = await page.evaluate(() => {
    const card = document.getElementById('h-engine').closest('.card');
    return [...card.querySelectorAll('.kv > div')].map((row) => {
      const dt = row.querySelector('dt').getBoundingClientRect(), dd = row.querySelector('dd').getBoundingClientRect();
      return { label: row.querySelector('dt').textContent, gap: dd.top >= dt.bottom - 0.5 || dd.left >= dt.right };
    });
  });
  check(`${w}x${h}: each Engine timing label is clear of its value`, engine.length >= 9 && engine.every((r) => r.gap), JSON.stringify(engine.filter((r) => !r.gap)));
}
clearTimeout(watchdog);
await browser.close();
console.log(`# ${passed} ok, ${failed} failed`);
process.exit(failed ? 1 : 0);
