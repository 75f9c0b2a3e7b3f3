// torsiond operator dashboard: live status from the server-sent event stream,
// uPlot charts of the last 30 s and of history, setpoints (ETag/If-Match and a
// Bearer token), the start-up scenario and the event log. Plain ES module, no
// framework; talks only to the daemon's own origin (CSP: connect-src 'self').

const API = '/api/v1';
const LIVE_WINDOW_S = 30;
const STALE_MS = 3000;          // no status for this long while "open": reconnect
const BACKOFF_MIN_MS = 1000;
const BACKOFF_MAX_MS = 30000;
const EVENTS_SHOWN = 20;
const EVENTS_PAGE = 1000;       // the API's largest page
const EVENTS_POLL_MS = 5000;
const TOKEN_KEY = 'torsiond.token';

const ALARMS_POLL_MS = 5000;

// Colour thresholds of the 1-s shaft torque figures, in multiples of M_n:
// [amber from, red from], taken from the daemon's alarm definitions
// (GET /api/v1/alarms/config: the lowest warning and the lowest critical
// threshold on each figure). null until they are loaded, or where no alarm
// watches the figure: it is then shown without a colour.
const LIMITS = {
  in: { pp: null, rms: null },
  out: { pp: null, rms: null },
};
const alarmCfg = { Mn: null, defs: [], ppBand: { in: null, out: null } }; // ppBand: N m

const $ = (id) => document.getElementById(id);

// ---------------------------------------------------------------- formatting

const nfCache = new Map();
function fmt(v, digits = 0) {
  if (typeof v !== 'number' || !Number.isFinite(v)) return '—';
  let nf = nfCache.get(digits);
  if (!nf) {
    nf = new Intl.NumberFormat('en-US', { minimumFractionDigits: digits, maximumFractionDigits: digits });
    nfCache.set(digits, nf);
  }
  return nf.format(v);
}

function fmtDuration(s) {
  if (typeof s !== 'number' || !Number.isFinite(s)) return '—';
  if (s < 60) return `${s.toFixed(1)} s`;
  const t = Math.floor(s);
  const d = Math.floor(t / 86400);
  const h = Math.floor((t % 86400) / 3600);
  const m = Math.floor((t % 3600) / 60);
  const sec = t % 60;
  const hms = `${String(h).padStart(2, '0')}:${String(m).padStart(2, '0')}:${String(sec).padStart(2, '0')}`;
  return d > 0 ? `${d} d ${hms}` : hms;
}

function fmtBytes(b) {
  if (typeof b !== 'number' || !Number.isFinite(b)) return '—';
  const units = ['B', 'KiB', 'MiB', 'GiB', 'TiB'];
  let i = 0;
  while (b >= 1024 && i < units.length - 1) { b /= 1024; i++; }
  return `${fmt(b, i === 0 ? 0 : 1)} ${units[i]}`;
}

function fmtClock(unix) {
  if (typeof unix !== 'number' || !Number.isFinite(unix)) return '—';
  return new Date(unix * 1000).toLocaleString(undefined, {
    month: 'short', day: 'numeric', hour: '2-digit', minute: '2-digit', second: '2-digit', hour12: false,
  });
}

function setText(el, text) {
  if (el && el.textContent !== text) el.textContent = text;
}

function setLevel(el, level) {
  if (el && el.dataset.level !== level) el.dataset.level = level;
}

function levelOf(v, lim) {
  if (!lim || typeof v !== 'number' || !Number.isFinite(v)) return 'none';
  const [warn, bad] = lim;
  return v >= bad ? 'bad' : v >= warn ? 'warn' : 'ok';
}

const LEVEL_RANK = { none: 0, ok: 1, warn: 2, bad: 3 };
const worst = (...ls) => ls.reduce((a, b) => (LEVEL_RANK[b] > LEVEL_RANK[a] ? b : a), 'none');
const LEVEL_TEXT = { none: '—', ok: 'normal', warn: 'elevated', bad: 'high' };

// ------------------------------------------------------------------ HTTP

class ApiError extends Error {
  constructor(status, code, message) {
    super(message);
    this.status = status;
    this.code = code;
  }
}

// Reads are open unless the daemon runs with protect_reads; a 401 on a read
// says it does, and reads then carry the token typed for setpoints.
const auth = { readsProtected: false };

function readHeaders() {
  const t = token();
  return auth.readsProtected && t ? { Authorization: `Bearer ${t}` } : {};
}

// fetch with the daemon's JSON error shape turned into ApiError.
async function request(path, opts = {}) {
  const isRead = !opts.method || opts.method === 'GET';
  try {
    return await request1(path, isRead ? { ...opts, headers: { ...readHeaders(), ...opts.headers } } : opts);
  } catch (e) {
    if (!(isRead && e.status === 401 && !auth.readsProtected)) throw e;
    readsNeedToken();
    if (!token()) throw e;
    return request1(path, { ...opts, headers: { ...readHeaders(), ...opts.headers } });
  }
}

async function request1(path, { method = 'GET', headers = {}, body, timeoutMs = 10000 } = {}) {
  const ctl = new AbortController();
  const timer = setTimeout(() => ctl.abort(), timeoutMs);
  let res;
  try {
    res = await fetch(path, { method, headers, body, cache: 'no-store', signal: ctl.signal });
  } catch (e) {
    throw new ApiError(0, 'network', e.name === 'AbortError' ? 'torsiond did not answer in time' : 'cannot reach torsiond');
  } finally {
    clearTimeout(timer);
  }
  const text = await res.text();
  let json = null;
  if (text) {
    try { json = JSON.parse(text); } catch { /* not JSON */ }
  }
  if (!res.ok) {
    const e = json && json.error;
    throw new ApiError(res.status, e && e.code ? String(e.code) : 'http_' + res.status,
      e && e.message ? String(e.message) : `${res.status} ${res.statusText || 'error'}`);
  }
  return { json, res };
}

// ------------------------------------------------------------------ charts

const css = getComputedStyle(document.documentElement);
const C = {
  text: css.getPropertyValue('--text').trim() || '#e6edf3',
  muted: css.getPropertyValue('--muted').trim() || '#9da7b3',
  grid: 'rgba(157, 167, 179, 0.14)',
  in: '#6cb6ff',
  out: '#f0883e',
  motor: '#d2a8ff',
  tool: '#56d364',
  mean: '#6cb6ff',
  band: 'rgba(108, 182, 255, 0.22)',
  edge: 'rgba(108, 182, 255, 0.55)',
};

const pad2 = (n) => String(n).padStart(2, '0');

// Clock labels for time axes: HH:MM:SS below a minute's tick spacing, else
// HH:MM, with the date on ticks at midnight (one line; uPlot's default
// two-line labels collide in narrow charts).
function timeValues(u, splits, axisIdx, space, incr) {
  return splits.map((v) => {
    const d = new Date(v * 1000);
    const hm = `${pad2(d.getHours())}:${pad2(d.getMinutes())}`;
    if (incr < 60) return `${hm}:${pad2(d.getSeconds())}`;
    if (d.getHours() === 0 && d.getMinutes() === 0) return d.toLocaleDateString(undefined, { month: 'short', day: 'numeric' });
    return hm;
  });
}

const AXIS_FONT = '12px system-ui, "DejaVu Sans", sans-serif';

// Width of a y axis from its longest tick label (uPlot's fixed default cuts
// "-1,000,000" into the axis label).
function axisSize(u, values, axisIdx, cycleNum) {
  const ax = u.axes[axisIdx];
  if (cycleNum > 1) return ax._size;
  let size = ax.ticks.size + ax.gap + 4;
  const longest = (values || []).reduce((a, v) => (String(v).length > a.length ? String(v) : a), '');
  if (longest) {
    u.ctx.font = ax.font[0];
    size += u.ctx.measureText(longest).width / devicePixelRatio;
  }
  return Math.ceil(size);
}

function axis(extra = {}) {
  const isY = extra.scale !== undefined || extra.label !== undefined;
  return {
    stroke: C.muted,
    ...(isY ? { size: axisSize } : {}),
    grid: { stroke: C.grid, width: 1 },
    ticks: { stroke: C.grid, width: 1 },
    font: AXIS_FONT,
    labelFont: AXIS_FONT,
    ...extra,
  };
}

const valueFmt = (digits, unit) => (u, v) => (v == null ? '—' : `${fmt(v, digits)} ${unit}`);

function chartHeight(el) {
  if (el.id === 'chart-spectrum') return window.innerWidth < 640 ? 240 : 300;
  return window.innerWidth < 640 ? 180 : el.id === 'chart-history' ? 280 : 220;
}

function makeChart(el, opts, data) {
  const u = new globalThis.uPlot({ width: Math.max(200, el.clientWidth), height: chartHeight(el), ...opts }, data, el);
  new ResizeObserver(() => {
    const w = Math.max(200, el.clientWidth);
    if (w !== u.width || chartHeight(el) !== u.height) u.setSize({ width: w, height: chartHeight(el) });
  }).observe(el);
  return u;
}

// Live charts: the last 30 s as an envelope, per 100-ms bucket the minimum,
// maximum and mean of the 1 kHz frames (the status's `envelope`, docs/api.md),
// drawn as a min-max band and the mean line per series, so the 40-50 Hz
// torsional oscillation shows its full swing instead of aliased 10 Hz samples.
// On open the window is backfilled from GET /api/v1/history in buckets of the
// same width; the stream's buckets continue it (de-duplicated by t0).
const LIVE_KEYS = ['in', 'out', 'motor', 'tool'];
const LIVE_CH = { in: 'shaft_in_torque_Nm', out: 'shaft_out_torque_Nm', motor: 'motor_speed_rpm', tool: 'tool_speed_rpm' };
const ENV_BUCKET_S = 0.1; // the daemon's envelope.bucket_s
const live = { t: [], dirty: false, charts: [], gen: 0, backfill: 'no' }; // backfill: no | busy | done
for (const k of LIVE_KEYS) live[k] = { min: [], max: [], mean: [] };
// A chart's uPlot series for its two keys a, b: a max, a min, b max, b min
// (the bands' edges, not in the legend), then a mean, b mean, so that the
// means are drawn over both bands.
const liveData = ([a, b]) => [live.t, live[a].max, live[a].min, live[b].max, live[b].min, live[a].mean, live[b].mean];
const MEAN_IDX = { in: 5, out: 6 }; // the torque chart's mean series

function liveRange(u, min, max) {
  const end = live.t.length ? live.t[live.t.length - 1] + ENV_BUCKET_S : (Number.isFinite(max) ? max : Date.now() / 1000);
  return [end - LIVE_WINDOW_S, end];
}

// The torque axis holds the bands and the alarm bands around their means.
function torqueRange(u, min, max) {
  let lo = Number.isFinite(min) ? min : 0;
  let hi = Number.isFinite(max) ? max : 1;
  for (const k of ['in', 'out']) {
    const h = alarmCfg.ppBand[k];
    const d = u.data[MEAN_IDX[k]] ? u.data[MEAN_IDX[k]].filter((v) => v != null) : [];
    if (!h || !d.length) continue;
    const mean = d.reduce((a, b) => a + b, 0) / d.length;
    lo = Math.min(lo, mean - h / 2);
    hi = Math.max(hi, mean + h / 2);
  }
  const pad = (hi - lo) * 0.05 || 1;
  return [lo - pad, hi + pad];
}

const alpha = (hexColour, a) => {
  const [r, g, b] = [1, 3, 5].map((i) => parseInt(hexColour.slice(i, i + 2), 16));
  return `rgba(${r}, ${g}, ${b}, ${a})`;
};

// the series of two traces in liveData's order; the bands fill between each max and min
function envSeries(traces) {
  const edges = traces.flatMap(({ label, colour, value, extra = {} }) => {
    const edge = { stroke: alpha(colour, 0.45), width: 1, class: 'env-edge', value, ...extra };
    return [{ ...edge, label: `${label} max` }, { ...edge, label: `${label} min` }];
  });
  const means = traces.map(({ label, colour, value, extra = {} }) => ({ label, stroke: colour, width: 1.5, value, ...extra }));
  return [...edges, ...means];
}

// the legend toggles a trace's mean (series 5 or 6): its band's edges follow it
function followMean(u, i) {
  if (i !== 5 && i !== 6) return;
  const show = u.series[i].show;
  const j = 2 * (i - 4) - 1;
  for (const k of [j, j + 1]) if (u.series[k].show !== show) u.setSeries(k, { show });
}

function initLiveCharts() {
  const common = {
    cursor: { drag: { x: false, y: false } },
    legend: { live: true },
  };
  // one N m axis: the output shaft carries about kappa times the input's
  // torque, so the traces sit apart instead of on top of each other
  const torque = makeChart($('chart-torque'), {
    ...common,
    hooks: { draw: [drawBands], setSeries: [followMean] },
    scales: { x: { time: true, range: liveRange }, y: { range: torqueRange } },
    series: [
      { value: (u, v) => (v == null ? '—' : fmtClock(v)) },
      ...envSeries([{ label: 'shaft in', colour: C.in, value: valueFmt(0, 'N m') },
        { label: 'shaft out', colour: C.out, value: valueFmt(0, 'N m') }]),
    ],
    bands: [{ series: [1, 2], fill: alpha(C.in, 0.3) }, { series: [3, 4], fill: alpha(C.out, 0.3) }],
    axes: [axis({ values: timeValues, space: 80 }), axis({ label: 'N m' })],
  }, liveData(['in', 'out']));
  const speed = makeChart($('chart-speed'), {
    ...common,
    hooks: { setSeries: [followMean] },
    scales: { x: { time: true, range: liveRange }, motor: {}, tool: {} },
    series: [
      { value: (u, v) => (v == null ? '—' : fmtClock(v)) },
      ...envSeries([{ label: 'motor', colour: C.motor, value: valueFmt(1, 'rpm'), extra: { scale: 'motor' } },
        { label: 'tool', colour: C.tool, value: valueFmt(1, 'rpm'), extra: { scale: 'tool' } }]),
    ],
    bands: [{ series: [1, 2], fill: alpha(C.motor, 0.3) }, { series: [3, 4], fill: alpha(C.tool, 0.3) }],
    axes: [
      axis({ values: timeValues, space: 80 }),
      axis({ scale: 'motor', stroke: C.motor, label: 'motor, rpm' }),
      axis({ scale: 'tool', side: 1, stroke: C.tool, label: 'tool, rpm', grid: { show: false } }),
    ],
  }, liveData(['motor', 'tool']));
  live.charts = [
    { u: torque, keys: ['in', 'out'] },
    { u: speed, keys: ['motor', 'tool'] },
  ];
}

const liveNum = (v) => (typeof v === 'number' && Number.isFinite(v) ? v : null);

// one bucket at t (later than every one held); stat(k, 'min'|'max'|'mean') its values
function liveAppend(t, stat) {
  const last = live.t.length ? live.t[live.t.length - 1] : null;
  if (last != null && t - last > 1) { // a gap in the data: a null point breaks the traces
    live.t.push(last + ENV_BUCKET_S);
    for (const k of LIVE_KEYS) for (const st of ['min', 'max', 'mean']) live[k][st].push(null);
  }
  live.t.push(t);
  for (const k of LIVE_KEYS) for (const st of ['min', 'max', 'mean']) live[k][st].push(liveNum(stat(k, st)));
}

function liveTrim() {
  const end = live.t[live.t.length - 1];
  let drop = 0;
  while (drop < live.t.length && live.t[drop] < end - LIVE_WINDOW_S - 1) drop++;
  if (!drop) return;
  live.t.splice(0, drop);
  for (const k of LIVE_KEYS) for (const st of ['min', 'max', 'mean']) live[k][st].splice(0, drop);
}

// The status's envelope: its buckets overlap the previous document's, so only
// those after the newest held are taken; a newest t0 behind the newest held
// means the daemon restarted or its clock stepped back: start over.
function pushEnvelope(env) {
  const t0 = env.t0.map(liveNum);
  const newest = t0.length ? t0[t0.length - 1] : null;
  if (newest == null) return;
  if (live.t.length && newest < live.t[live.t.length - 1] - ENV_BUCKET_S / 10) clearLive();
  const ch = env.channels || {};
  for (let i = 0; i < t0.length; i++) {
    const last = live.t.length ? live.t[live.t.length - 1] : -Infinity;
    if (t0[i] == null || t0[i] <= last + ENV_BUCKET_S / 10) continue;
    liveAppend(t0[i], (k, st) => (Array.isArray(ch[LIVE_CH[k]]?.[st]) ? ch[LIVE_CH[k]][st][i] : null));
  }
}

// A daemon without the envelope: the status's point samples (min = max = mean).
function pushPoint(s) {
  const t = liveNum(s.time);
  if (t == null) return;
  const last = live.t.length ? live.t[live.t.length - 1] : -Infinity;
  if (t <= last) {
    if (last - t > 5) clearLive(); // time went back (daemon restarted): start over
    else return;
  }
  const ch = s.channels || {};
  liveAppend(t, (k) => ch[LIVE_CH[k]]);
}

function livePush(s) {
  const env = s.envelope;
  if (env && typeof env === 'object' && Array.isArray(env.t0)) pushEnvelope(env);
  else pushPoint(s);
  if (!live.t.length) return;
  liveTrim();
  live.dirty = true;
  if (live.backfill === 'no') backfillLive();
}

// The window before the first bucket held, from history: buckets of 0.1 s
// (points = LIVE_WINDOW_S / 0.1) ending where the stream's begin. Empty
// buckets (not stored yet, or no data) are left out. One attempt per start.
async function backfillLive() {
  live.backfill = 'busy';
  const gen = live.gen;
  const to = live.t[0];
  const q = new URLSearchParams({
    channels: LIVE_KEYS.map((k) => LIVE_CH[k]).join(','),
    from: (to - LIVE_WINDOW_S).toFixed(3), to: to.toFixed(3), points: String(Math.round(LIVE_WINDOW_S / ENV_BUCKET_S)),
  });
  const box = $('chart-torque');
  try {
    const { json } = await request(`${API}/history?${q}`);
    if (gen !== live.gen) return; // started over meanwhile
    const t = Array.isArray(json?.t) ? json.t : [];
    const ch = json?.channels || {};
    const first = live.t.length ? live.t[0] : Infinity;
    const bt = [];
    const bv = {};
    for (const k of LIVE_KEYS) bv[k] = { min: [], max: [], mean: [] };
    for (let i = 0; i < t.length; i++) {
      const ti = liveNum(t[i]);
      if (ti == null || ti >= first - ENV_BUCKET_S / 10) continue;
      if (!LIVE_KEYS.some((k) => (ch[LIVE_CH[k]]?.count?.[i] ?? 0) > 0)) continue;
      bt.push(ti);
      for (const k of LIVE_KEYS) for (const st of ['min', 'max', 'mean']) bv[k][st].push(liveNum(ch[LIVE_CH[k]]?.[st]?.[i]));
    }
    live.t.unshift(...bt);
    for (const k of LIVE_KEYS) for (const st of ['min', 'max', 'mean']) live[k][st].unshift(...bv[k][st]);
    liveTrim();
    live.dirty = true;
    box.dataset.backfill = String(bt.length);
  } catch (e) {
    if (gen === live.gen) box.dataset.backfill = `error: ${e.message}`;
  } finally {
    if (gen === live.gen) live.backfill = 'done';
  }
}

function clearLive() {
  live.t.length = 0;
  for (const k of LIVE_KEYS) for (const st of ['min', 'max', 'mean']) live[k][st].length = 0;
  live.gen++;
  live.backfill = 'no';
  live.dirty = true;
}

function drawLive() {
  if (!live.dirty) return;
  live.dirty = false;
  for (const { u, keys } of live.charts) u.setData(liveData(keys));
}

// ------------------------------------------------------------------ status

const el = {};
for (const id of [
  'drive-mode', 'source', 'plant-time', 'uptime', 'conn', 'conn-banner', 'conn-detail', 'crash-banner',
  'motor-rpm', 'motor-torque', 'stator-current', 'tool-rpm', 'load-torque',
  'tile-in', 'in-pp', 'in-rms', 'in-level', 'in-hint', 'tile-out', 'out-pp', 'out-rms', 'out-level', 'out-hint',
  'damp-mode', 'damp-cmd', 'damp-act', 'ctl-state', 'ctl-reason', 'ctl-fallbacks', 'alarms', 'alarm-count',
  'jit-p50', 'jit-p99', 'jit-max', 'cmp-p50', 'cmp-max', 'overruns', 'periods', 'dropped', 'speed', 'startups',
  'jit-window', 'win-overruns', 'held',
  'st-samples', 'st-commits', 'st-commit-ms', 'st-lag', 'st-errors', 'st-bytes',
]) el[id] = $(id);

let latest = null;          // the newest status object
let pendingStatus = null;   // rendered on the next animation frame
let lastAlarms = '';
let lastEventTriggers = '';

function renderTorqueTile(prefix, sh, which) {
  const pp = sh[`${which}_pp_per_Mn`];
  const rms = sh[`${which}_rms_per_Mn`];
  const lim = LIMITS[prefix];
  const lp = levelOf(pp, lim.pp);
  const lr = levelOf(rms, lim.rms);
  const l = worst(lp, lr);
  setText(el[`${prefix}-pp`], fmt(pp, 2));
  setText(el[`${prefix}-rms`], fmt(rms, 2));
  setLevel(el[`${prefix}-pp`], lp);
  setLevel(el[`${prefix}-rms`], lr);
  setLevel(el[`tile-${prefix}`], l);
  setLevel(el[`${prefix}-level`], l);
  setText(el[`${prefix}-level`], LEVEL_TEXT[l]);
}

// M_n, the unit of the tiles' figures, in N m (status.shaft_torque_1s.Mn_Nm)
let shownMn = null;
function renderMn(mn) {
  if (mn === shownMn) return;
  shownMn = mn;
  for (const e of document.querySelectorAll('.mn-nm')) setText(e, fmt(mn, 0));
}

function renderStatus(s) {
  const running = s.mode === 'running';
  setText(el['drive-mode'], s.mode || '—');
  setLevel(el['drive-mode'], running ? 'ok' : s.mode ? 'warn' : 'none');
  setText(el.source, s.source || '—');
  setText(el['plant-time'], fmtDuration(s.plant_time_s));
  setText(el.uptime, fmtDuration(s.uptime_s));
  el['crash-banner'].hidden = !s.crashed_last_run;

  const ch = s.channels || {};
  setText(el['motor-rpm'], fmt(ch.motor_speed_rpm, 0));
  setText(el['tool-rpm'], fmt(ch.tool_speed_rpm, 1));
  setText(el['motor-torque'], fmt(ch.motor_torque_Nm, 0));
  setText(el['stator-current'], fmt(ch.stator_current_A, 1));
  setText(el['load-torque'], fmt(ch.load_torque_Nm, 0));

  const sh = s.shaft_torque_1s || {};
  renderMn(sh.Mn_Nm);
  renderTorqueTile('in', sh, 'input');
  renderTorqueTile('out', sh, 'output');

  const d = s.damping || {};
  setText(el['damp-mode'], d.mode || '—');
  setText(el['damp-cmd'], fmt(d.command_Nspm, 0));
  setText(el['damp-act'], fmt(d.actual_Nspm, 0));

  const c = s.controller || {};
  const fb = c.fallback === true;
  setText(el['ctl-state'], c.fallback == null ? '—' : fb ? 'fallback' : 'normal');
  setLevel(el['ctl-state'], c.fallback == null ? 'none' : fb ? 'bad' : 'ok');
  setText(el['ctl-reason'], c.reason ? c.reason : fb ? '(none given)' : '—');
  setText(el['ctl-fallbacks'], fmt(c.fallbacks, 0));

  // status.alarms: the raised alarms' ids; alarms_unacknowledged: those to acknowledge.
  // A change of either refreshes the list from GET /api/v1/alarms.
  const ids = (a) => (Array.isArray(a) ? a.map(String) : []);
  const key = JSON.stringify([ids(s.alarms), ids(s.alarms_unacknowledged)]);
  if (key !== lastAlarms) {
    lastAlarms = key;
    refreshAlarms();
  }

  const e = s.engine || {};
  setText(el['jit-p50'], fmt(e.jitter_p50_us, 1));
  setText(el['jit-p99'], fmt(e.jitter_p99_us, 1));
  setText(el['jit-max'], fmt(e.jitter_max_us, 1));
  setText(el['cmp-p50'], fmt(e.compute_p50_us, 1));
  setText(el['cmp-max'], fmt(e.compute_max_us, 1));
  setText(el['jit-window'], fmt(e.window_s, 0));
  setText(el['win-overruns'], fmt(e.window_overruns, 0));
  setLevel(el['win-overruns'], e.window_overruns > 0 ? 'warn' : 'none'); // the totals only grow
  setText(el.overruns, fmt(e.overruns, 0));
  setText(el.held, fmt(e.storage_held_s, 1));
  setText(el.periods, fmt(e.periods, 0));
  setText(el.dropped, fmt(e.frames_dropped, 0));
  setLevel(el.dropped, e.frames_dropped > 0 ? 'bad' : 'none');
  setText(el.speed, fmt(e.speed_factor, e.speed_factor >= 10 ? 0 : 2));
  setText(el.startups, fmt(e.startups, 0));

  const st = s.storage || {};
  setText(el['st-samples'], fmt(st.samples, 0));
  setText(el['st-commits'], fmt(st.commits, 0));
  setText(el['st-commit-ms'], fmt(st.last_commit_ms, 1));
  setText(el['st-lag'], fmt(st.lag_frames, 0));
  setLevel(el['st-lag'], st.lag_frames > 1000 ? 'warn' : 'none');
  setText(el['st-errors'], fmt(st.errors, 0));
  setLevel(el['st-errors'], st.errors > 0 ? 'bad' : 'none');
  setText(el['st-bytes'], fmtBytes(st.file_bytes));

  // things that write an event: refresh the event list at once
  const trig = [e.startups, c.fallbacks, d.mode, fb, e.overruns > 0].join('|');
  if (trig !== lastEventTriggers) {
    if (lastEventTriggers) setTimeout(pollEvents, 400); // the writer commits within 250 ms
    lastEventTriggers = trig;
  }
}

function onStatus(s) {
  if (!s || typeof s !== 'object') return;
  latest = s;
  livePush(s);
  pendingStatus = s;
}

function frame() {
  if (pendingStatus) {
    renderStatus(pendingStatus);
    pendingStatus = null;
  }
  drawLive();
  requestAnimationFrame(frame);
}

// --------------------------------------------------------------- the stream

const stream = {
  es: null, abort: null, attempt: 0, retryTimer: 0, countdownTimer: 0, retryAt: 0, lastMsg: 0, state: '',
};

function setConn(state, detail) {
  stream.state = state;
  const labels = { connecting: 'connecting…', live: 'live', stale: 'stalled', down: 'disconnected' };
  setText(el.conn, labels[state] || state);
  setLevel(el.conn, state === 'live' ? 'ok' : state === 'connecting' ? 'warn' : 'bad');
  const down = state === 'down' || state === 'stale';
  el['conn-banner'].hidden = !down;
  document.body.classList.toggle('stale', down);
  if (detail) setText(el['conn-detail'], detail);
}

function onStreamData(data) {
  let s;
  try { s = JSON.parse(data); } catch { return; }
  stream.lastMsg = performance.now();
  if (stream.state !== 'live') {
    stream.attempt = 0;
    setConn('live');
    pollEvents();
  }
  onStatus(s);
}

function closeStream() {
  if (stream.es) { stream.es.close(); stream.es = null; }
  if (stream.abort) { stream.abort.abort(); stream.abort = null; }
}

// The stream read with fetch(), for daemons that protect reads: EventSource
// cannot send an Authorization header. Parses text/event-stream by hand.
async function fetchStream() {
  const abort = new AbortController();
  stream.abort = abort;
  stream.lastMsg = performance.now();
  const t = token();
  if (!t) {
    scheduleReconnect('this daemon protects reads: type a token (ro is enough) under Setpoints › Bearer token');
    return;
  }
  try {
    const res = await fetch(`${API}/stream`, {
      headers: { Accept: 'text/event-stream', Authorization: `Bearer ${t}` }, cache: 'no-store', signal: abort.signal,
    });
    if (!res.ok || !res.body) throw new ApiError(res.status, 'http', res.status === 401 || res.status === 403
      ? `the token was refused (${res.status})` : `the stream answered ${res.status}`);
    const reader = res.body.pipeThrough(new TextDecoderStream()).getReader();
    let buf = '';
    let event = '';
    let data = [];
    for (;;) {
      const { value, done } = await reader.read();
      if (done) break;
      buf += value;
      let nl;
      while ((nl = buf.indexOf('\n')) >= 0) {
        const line = buf.slice(0, nl).replace(/\r$/, '');
        buf = buf.slice(nl + 1);
        if (line === '') {
          if (data.length && (event === '' || event === 'status')) onStreamData(data.join('\n'));
          else if (data.length && event === 'alarm') refreshAlarms();
          event = '';
          data = [];
        } else if (line.startsWith(':')) {
          // comment (heartbeat)
        } else {
          const c = line.indexOf(':');
          const field = c < 0 ? line : line.slice(0, c);
          const val = c < 0 ? '' : line.slice(c + 1).replace(/^ /, '');
          if (field === 'event') event = val;
          else if (field === 'data') data.push(val);
        }
      }
    }
    if (stream.abort === abort) scheduleReconnect('the stream closed');
  } catch (e) {
    if (stream.abort === abort) scheduleReconnect(e instanceof ApiError ? e.message : 'the stream closed');
  }
}

function connect() {
  clearTimeout(stream.retryTimer);
  clearInterval(stream.countdownTimer);
  closeStream();
  if (stream.state === 'down' || stream.state === 'stale') {
    clearInterval(stream.countdownTimer);
    setText(el['conn-detail'], 'the values below are not live. Reconnecting…');
  } else {
    setConn('connecting');
  }
  if (auth.readsProtected) {
    fetchStream();
    return;
  }
  const es = new EventSource(`${API}/stream`);
  stream.es = es;
  const handler = (ev) => onStreamData(ev.data);
  es.addEventListener('status', handler);
  es.addEventListener('alarm', () => refreshAlarms());
  es.onmessage = handler; // a stream without "event:" lines
  es.onopen = () => { stream.lastMsg = performance.now(); };
  // EventSource retries by itself at a fixed rate; we close it and back off.
  // It cannot tell a 401 from a dead daemon: a read of the status can.
  es.onerror = () => {
    if (stream.es !== es) return;
    scheduleReconnect('the stream closed');
    request1(`${API}/status`, { timeoutMs: 3000 }).catch((e) => {
      if (e.status === 401 && !auth.readsProtected) {
        readsNeedToken();
        stream.attempt = 0;
        connect();
      }
    });
  };
}

// Called on the first 401 to a read: from now on reads carry the token.
function readsNeedToken() {
  if (auth.readsProtected) return;
  auth.readsProtected = true;
  const forget = $('token-forget');
  setText($('hint-token'), '');
  $('hint-token').append('this daemon protects reads: the token (ro is enough) is also used to read · kept in this tab only (sessionStorage) · ',
    forget);
}

function scheduleReconnect(why) {
  closeStream();
  clearTimeout(stream.retryTimer);
  clearInterval(stream.countdownTimer);
  const base = Math.min(BACKOFF_MAX_MS, BACKOFF_MIN_MS * 2 ** stream.attempt);
  const delay = Math.round(base * (0.8 + 0.4 * Math.random()));
  stream.attempt++;
  stream.retryAt = performance.now() + delay;
  const tick = () => {
    const left = Math.max(0, Math.ceil((stream.retryAt - performance.now()) / 1000));
    setConn(stream.state === 'stale' ? 'stale' : 'down',
      `${why}; the values below are not live. Retrying in ${left} s (attempt ${stream.attempt}).`);
  };
  if (stream.state !== 'stale') stream.state = 'down';
  tick();
  stream.countdownTimer = setInterval(tick, 1000);
  stream.retryTimer = setTimeout(connect, delay);
}

function watchdog() {
  if (stream.state === 'live' && performance.now() - stream.lastMsg > STALE_MS) {
    stream.state = 'stale';
    scheduleReconnect(`no data for ${STALE_MS / 1000} s`);
  }
}

// ----------------------------------------------------------------- history

const hist = { range: 600, chart: null, seq: 0, channels: null, events: [], tip: null };

async function loadChannels() {
  try {
    const { json } = await request(`${API}/channels`);
    const list = json && Array.isArray(json.channels) ? json.channels : [];
    if (!list.length) return;
    hist.channels = new Map(list.map((c) => [String(c.name), String(c.unit || '')]));
    const sel = $('hist-channel');
    const keep = sel.value;
    sel.replaceChildren(...list.map((c) => {
      const o = document.createElement('option');
      o.value = String(c.name);
      o.textContent = c.unit ? `${c.name} (${c.unit})` : String(c.name);
      return o;
    }));
    sel.value = hist.channels.has(keep) ? keep : list[0].name;
  } catch { /* keep the built-in list */ }
}

function unitOf(name) {
  if (hist.channels && hist.channels.has(name)) return hist.channels.get(name);
  const m = /_(rpm|Nm|Nspm|rad|A)$/.exec(name);
  return m ? { rpm: 'rpm', Nm: 'N m', Nspm: 'N s/m', rad: 'rad', A: 'A' }[m[1]] : '';
}

// the history chart's range, Unix s: the last hist.range seconds of the daemon's clock
function historyRange() {
  const to = latest && Number.isFinite(latest.time) ? latest.time : Date.now() / 1000;
  return { from: to - hist.range, to };
}

function historyQuery(channel, format, range = historyRange()) {
  const box = $('chart-history');
  const points = Math.max(60, Math.min(2000, Math.round(box.clientWidth || 800)));
  const q = new URLSearchParams({
    channels: channel, from: range.from.toFixed(3), to: range.to.toFixed(3), points: String(points),
  });
  if (format) q.set('format', format);
  return `${API}/history?${q}`;
}

// The events of the shown range, for the chart's markers: newest first, at
// most one page (EVENTS_PAGE); { list, more } (more: older ones not fetched).
async function historyEvents(range) {
  const q = new URLSearchParams({ from: range.from.toFixed(3), to: range.to.toFixed(3), limit: String(EVENTS_PAGE) });
  const { json } = await request(`${API}/events?${q}`);
  const list = json && Array.isArray(json.events) ? json.events.filter((e) => Number.isFinite(Number(e.t))) : [];
  return { list, more: !!(json && json.next) };
}

const SEV_COLOUR = { warning: css.getPropertyValue('--warn').trim() || '#d29922', critical: css.getPropertyValue('--bad').trim() || '#f85149' };

// an alarm raise's severity: its definition's (the message starts with the id), else the message's "(warning)"
function raiseSeverity(e) {
  const id = String(e.message ?? '').split(' ')[0];
  const def = alarmCfg.defs.find((d) => d.id === id);
  if (def && SEV_COLOUR[def.severity]) return def.severity;
  const m = /\((warning|critical)\)/.exec(String(e.message ?? ''));
  return m ? m[1] : 'warning';
}

function markerColour(e) {
  return e.kind === 'alarm_raise' ? SEV_COLOUR[raiseSeverity(e)] : C.muted;
}

// uPlot draw hook: a vertical line per event of the range (alarm raises in
// their severity's colour and wider, the others grey, dashed)
function drawMarkers(u) {
  const list = hist.events;
  if (!list.length) return;
  const ctx = u.ctx;
  const { left, top, width, height } = u.bbox;
  ctx.save();
  for (const e of list) {
    const x = Math.round(u.valToPos(Number(e.t), 'x', true));
    if (x < left || x > left + width) continue;
    const raise = e.kind === 'alarm_raise';
    ctx.strokeStyle = markerColour(e);
    ctx.lineWidth = (raise ? 2 : 1) * devicePixelRatio;
    ctx.setLineDash(raise ? [] : [4 * devicePixelRatio, 3 * devicePixelRatio]);
    ctx.beginPath();
    ctx.moveTo(x + 0.5, top);
    ctx.lineTo(x + 0.5, top + height);
    ctx.stroke();
  }
  ctx.restore();
}

// uPlot setCursor hook: the message of the marker under the pointer (within 5 px)
function markerTip(u) {
  const tip = hist.tip;
  if (!tip) return;
  const cx = u.cursor.left;
  let best = null;
  let bestD = 6;
  if (cx != null && cx >= 0) {
    for (const e of hist.events) {
      const d = Math.abs(u.valToPos(Number(e.t), 'x') - cx);
      if (d < bestD) { bestD = d; best = e; }
    }
  }
  for (const li of document.querySelectorAll('#hist-events li.hover')) li.classList.remove('hover');
  if (!best) { tip.hidden = true; return; }
  tip.textContent = `${fmtClock(Number(best.t))} ${best.kind}: ${best.message ?? ''}`;
  tip.style.borderColor = markerColour(best);
  tip.hidden = false;
  const x = u.valToPos(Number(best.t), 'x');
  const w = u.over.clientWidth;
  tip.style.left = `${Math.max(0, Math.min(x + 8, w - tip.offsetWidth))}px`;
  const li = document.querySelector(`#hist-events li[data-id="${CSS.escape(String(best.id))}"]`);
  if (li) li.classList.add('hover');
}

// the list of the markers under the chart, newest first
function renderHistEvents(more) {
  const ol = $('hist-events');
  const note = $('hist-events-note');
  setText(note, hist.events.length
    ? `${hist.events.length} event${hist.events.length === 1 ? '' : 's'} in the range${more ? ` (the newest ${EVENTS_PAGE})` : ''}: markers on the chart, alarm raises in their severity's colour`
    : 'no events in the range');
  ol.replaceChildren(...hist.events.map((e) => {
    const li = document.createElement('li');
    li.dataset.id = String(e.id);
    const sw = document.createElement('span');
    sw.className = 'swatch';
    sw.style.background = markerColour(e);
    const time = document.createElement('time');
    time.dateTime = new Date(Number(e.t) * 1000).toISOString();
    time.textContent = fmtClock(Number(e.t));
    const kind = document.createElement('span');
    kind.className = 'badge kind';
    kind.textContent = String(e.kind ?? '');
    kind.dataset.level = e.kind === 'alarm_raise' ? (raiseSeverity(e) === 'critical' ? 'bad' : 'warn') : (EVENT_LEVEL[e.kind] || 'none');
    const msg = document.createElement('span');
    msg.className = 'msg';
    msg.textContent = String(e.message ?? '');
    li.append(sw, time, kind, msg);
    return li;
  }));
}

function drawHistory(json, channel) {
  const t = Array.isArray(json.t) ? json.t : [];
  const c = (json.channels && json.channels[channel]) || {};
  const arr = (a) => (Array.isArray(a) ? a.map((v) => (typeof v === 'number' && Number.isFinite(v) ? v : null)) : t.map(() => null));
  const data = [t, arr(c.max), arr(c.min), arr(c.mean)];
  const unit = unitOf(channel);
  const digits = /rpm|rad/.test(channel) ? 2 : 0;
  if (hist.chart) hist.chart.destroy();
  const box = $('chart-history');
  box.replaceChildren();
  hist.chart = makeChart(box, {
    cursor: { drag: { x: true, y: false } },
    hooks: { draw: [drawMarkers], setCursor: [markerTip] },
    scales: { x: { time: true, range: [json.from ?? t[0], json.to ?? t[t.length - 1]] } },
    series: [
      { value: (u, v) => (v == null ? '—' : fmtClock(v)) },
      { label: 'max', stroke: C.edge, width: 1, value: valueFmt(digits, unit) },
      { label: 'min', stroke: C.edge, width: 1, value: valueFmt(digits, unit) },
      { label: 'mean', stroke: C.mean, width: 2, value: valueFmt(digits, unit) },
    ],
    bands: [{ series: [1, 2], fill: C.band }],
    axes: [axis({ values: timeValues, space: 80 }), axis({ label: unit || channel })],
  }, data);
  hist.tip = document.createElement('div');
  hist.tip.className = 'marker-tip';
  hist.tip.hidden = true;
  hist.chart.over.append(hist.tip);
  box.dataset.markers = String(hist.events.length);
  box.setAttribute('aria-label', `History of ${channel} over the last ${rangeName(hist.range)}: minimum to maximum band and mean` +
    `, ${hist.events.length} event markers (listed below the chart)`);
}

function rangeName(s) {
  return s >= 86400 ? '24 h' : s >= 3600 ? '1 h' : `${s / 60} min`;
}

async function loadHistory() {
  const seq = ++hist.seq; // the newest request wins
  const channel = $('hist-channel').value;
  const status = $('hist-status');
  setText(status, `loading ${channel}, last ${rangeName(hist.range)}…`);
  const range = historyRange();
  $('hist-csv').href = historyQuery(channel, 'csv', range);
  const t0 = performance.now();
  // the events of the range for the markers; the chart does not wait on a failure
  const evq = historyEvents(range).catch((e) => ({ list: [], more: false, error: e }));
  try {
    const { json } = await request(historyQuery(channel, undefined, range));
    const ev = await evq;
    if (seq !== hist.seq) return;
    hist.events = ev.list;
    renderHistEvents(ev.more);
    if (ev.error) setText($('hist-events-note'), `events: ${ev.error.message}`);
    if (!json || !Array.isArray(json.t)) throw new ApiError(0, 'bad_response', 'unexpected history response');
    const n = json.t.length;
    if (!globalThis.uPlot) { // the banner says why; the numbers are still worth a line
      setText(status, `${channel}: ${n} buckets loaded, not drawn (uPlot did not load)`);
      return;
    }
    drawHistory(json, channel);
    const width = n > 0 ? (json.to - json.from) / n : 0;
    const filled = ((json.channels[channel] || {}).count || []).filter((x) => x > 0).length;
    setText(status, `${channel}: ${n} buckets of ${width >= 1 ? fmt(width, 1) + ' s' : fmt(width * 1000, 0) + ' ms'}` +
      ` from the ${json.tier || '?'} tier, ${filled} with data · ${fmt(performance.now() - t0, 0)} ms` +
      ` · loaded ${new Date().toLocaleTimeString(undefined, { hour12: false })} (drag to zoom, double-click to reset)`);
  } catch (e) {
    if (seq === hist.seq) setText(status, `history: ${e.message}`);
  }
}

function initHistory() {
  for (const b of document.querySelectorAll('.seg button[data-range]')) {
    b.addEventListener('click', () => {
      hist.range = Number(b.dataset.range);
      for (const o of document.querySelectorAll('.seg button[data-range]')) o.setAttribute('aria-pressed', String(o === b));
      loadHistory();
    });
  }
  $('hist-channel').addEventListener('change', loadHistory);
  $('hist-reload').addEventListener('click', loadHistory);
}

// --------------------------------------------------------------- setpoints

// key: path in the setpoints JSON (and in the server's error messages after
// "setpoints."); id: the form control.
const SP_FIELDS = [
  { key: 'damping_mode', kind: 'string' },
  { key: 'damping_Nspm', kind: 'number' },
  { key: 'epsilon', kind: 'number' },
  { key: 'c_base_Nspm', kind: 'number' },
  { key: 'smoothing_s', kind: 'number' },
  { key: 'load.k', kind: 'number' },
  { key: 'load.a', kind: 'number' },
  { key: 'load.kind', kind: 'string' },
  { key: 'speed_factor', kind: 'number' },
].map((f) => ({ ...f, id: 'sp-' + f.key.replace('.', '-'), err: 'err-' + f.key.replace('.', '-') }));

const sp = { current: null, etag: null, busy: false };

const getPath = (o, path) => path.split('.').reduce((x, k) => (x == null ? undefined : x[k]), o);

function setPath(o, path, v) {
  const ks = path.split('.');
  let x = o;
  for (const k of ks.slice(0, -1)) x = x[k] ??= {};
  x[ks[ks.length - 1]] = v;
}

function showFieldError(errId, inputId, msg) {
  const p = $(errId);
  const input = inputId ? $(inputId) : null;
  if (!p) return false;
  p.textContent = msg || '';
  p.hidden = !msg;
  if (input) {
    if (msg) input.setAttribute('aria-invalid', 'true');
    else input.removeAttribute('aria-invalid');
  }
  return true;
}

function clearErrors() {
  for (const f of SP_FIELDS) showFieldError(f.err, f.id, '');
  showFieldError('err-token', 'token', '');
  formStatus('sp-status', '', 'none');
}

function formStatus(id, msg, level, action) {
  const p = $(id);
  p.replaceChildren(document.createTextNode(msg));
  p.dataset.level = level;
  if (action) {
    const b = document.createElement('button');
    b.type = 'button';
    b.textContent = action.label;
    b.className = 'linklike';
    b.addEventListener('click', action.run);
    p.append(' ', b);
  }
}

function fillForm(values) {
  for (const f of SP_FIELDS) {
    const v = getPath(values, f.key);
    $(f.id).value = v == null ? '' : String(v);
  }
  markChanged();
}

function readField(f) {
  const raw = $(f.id).value.trim();
  if (f.kind === 'string') return { ok: true, value: raw };
  if (raw === '') return { ok: false, msg: 'enter a number' };
  const v = Number(raw);
  return Number.isFinite(v) ? { ok: true, value: v } : { ok: false, msg: 'must be a number' };
}

function changedFields() {
  if (!sp.current) return [];
  return SP_FIELDS.filter((f) => {
    const r = readField(f);
    return !r.ok || r.value !== getPath(sp.current, f.key);
  });
}

function markChanged() {
  const changed = new Set(changedFields().map((f) => f.key));
  for (const f of SP_FIELDS) $(f.id).closest('.field').classList.toggle('changed', changed.has(f.key));
  $('sp-apply').textContent = changed.size ? `Apply ${changed.size} change${changed.size > 1 ? 's' : ''}` : 'Apply changes';
}

// The ranges the daemon checks (GET /api/v1/setpoints/schema), shown beside the
// fields: the damping ones are the plant's actuator limits c_min..c_max.
async function loadSetpointRanges() {
  const { json } = await request(`${API}/setpoints/schema`);
  const props = (json && json.properties) || {};
  for (const f of SP_FIELDS) {
    const p = getPath(props, f.key.replace('.', '.properties.'));
    if (!p || typeof p.minimum !== 'number' || typeof p.maximum !== 'number') continue;
    const input = $(f.id);
    input.min = String(p.minimum);
    input.max = String(p.maximum);
    const span = $('range-' + f.key.replace('.', '-'));
    const num = (v) => (Number.isInteger(v) ? fmt(v, 0) : String(v));
    if (span) setText(span, `${num(p.minimum)}..${num(p.maximum)}`);
  }
  sp.ranges = true;
}

async function loadSetpoints(note) {
  if (!sp.ranges) loadSetpointRanges().catch(() => {}); // the static hints stay
  try {
    const { json, res } = await request(`${API}/setpoints`);
    sp.current = json;
    sp.etag = res.headers.get('ETag');
    setText($('sp-etag'), sp.etag ? sp.etag.replace(/"/g, '') : '(no ETag)');
    fillForm(json);
    if (note) formStatus('sp-status', note, 'ok');
  } catch (e) {
    formStatus('sp-status', `could not load setpoints: ${e.message}`, 'bad', { label: 'retry', run: () => loadSetpoints() });
  }
}

function token() {
  return $('token').value.trim();
}

// Puts a server error next to the field its message names
// ("setpoints.load.k: must be in [0.001, 100], got 0"), or next to the token
// for 401/403; returns whether it found a place.
function placeError(e, prefix) {
  const m = new RegExp(`^${prefix}\\.([A-Za-z0-9_.]+)\\s*:`).exec(e.message);
  if (m) {
    const f = SP_FIELDS.find((x) => x.key === m[1]);
    if (f) {
      showFieldError(f.err, f.id, e.message);
      return f.id;
    }
  }
  if (e.status === 401 || e.status === 403) {
    showFieldError('err-token', 'token', e.status === 401
      ? `${e.message} (401: missing or unknown token)`
      : `${e.message} (403: this token may only read)`);
    return 'token';
  }
  return null;
}

function needToken() {
  if (token()) return false;
  showFieldError('err-token', 'token', 'enter a token to change the drive');
  $('token').focus();
  return true;
}

async function applySetpoints(ev) {
  ev.preventDefault();
  if (sp.busy) return;
  clearErrors();
  if (!sp.current || !sp.etag) {
    formStatus('sp-status', 'load the current setpoints first', 'bad', { label: 'reload', run: () => loadSetpoints() });
    return;
  }
  const changed = changedFields();
  let firstBad = null;
  const body = {};
  for (const f of changed) {
    const r = readField(f);
    if (!r.ok) {
      showFieldError(f.err, f.id, `setpoints.${f.key}: ${r.msg}`);
      firstBad ??= f.id;
    } else {
      setPath(body, f.key, r.value);
    }
  }
  if (firstBad) { $(firstBad).focus(); return; }
  if (!changed.length) { formStatus('sp-status', 'nothing changed', 'none'); return; }
  if (needToken()) return;
  sp.busy = true;
  $('sp-apply').disabled = true;
  formStatus('sp-status', 'applying…', 'none');
  try {
    const { json, res } = await request(`${API}/setpoints`, {
      method: 'PUT',
      headers: { 'Content-Type': 'application/json', 'If-Match': sp.etag, Authorization: `Bearer ${token()}` },
      body: JSON.stringify(body),
    });
    const names = changed.map((f) => f.key).join(', ');
    const etag = res.headers.get('ETag');
    const note = `applied: ${names}${etag ? ` (now ${etag.replace(/"/g, '')})` : ''}`;
    if (etag && json && typeof json === 'object' && 'damping_mode' in json) {
      // the answer is the state now in force, with its ETag
      sp.current = json;
      sp.etag = etag;
      setText($('sp-etag'), etag.replace(/"/g, ''));
      fillForm(json);
      formStatus('sp-status', note, 'ok');
    } else {
      await loadSetpoints(note);
    }
    setTimeout(pollEvents, 400);
  } catch (e) {
    const where = placeError(e, 'setpoints');
    if (e.status === 412) {
      formStatus('sp-status', `${e.message} (412: someone else changed them)`, 'bad',
        { label: 'reload current values', run: () => { clearErrors(); loadSetpoints('reloaded; your edits were replaced'); } });
    } else {
      formStatus('sp-status', where ? `not applied (${e.status || e.code})` : `not applied: ${e.message}`, 'bad');
      if (where) $(where).focus();
    }
  } finally {
    sp.busy = false;
    $('sp-apply').disabled = false;
  }
}

async function startup() {
  showFieldError('err-token', 'token', '');
  formStatus('scenario-status', '', 'none');
  if (needToken()) return;
  if (!window.confirm('Restart the drive from standstill now?')) return;
  const b = $('scenario-startup');
  b.disabled = true;
  try {
    await request(`${API}/scenario`, {
      method: 'POST',
      headers: { 'Content-Type': 'application/json', Authorization: `Bearer ${token()}` },
      body: JSON.stringify({ action: 'startup' }),
    });
    formStatus('scenario-status', 'start-up requested', 'ok');
    clearLive();
    setTimeout(pollEvents, 400); // the writer commits the event within 250 ms
  } catch (e) {
    placeError(e, 'scenario');
    formStatus('scenario-status', `refused: ${e.message}`, 'bad');
  } finally {
    b.disabled = false;
  }
}

// With protected reads a newly typed token may unlock everything: retry soon
// (debounced while typing).
let tokenTimer = 0;
function tokenChangedForReads() {
  clearTimeout(tokenTimer);
  tokenTimer = setTimeout(() => {
    if (stream.state !== 'live') { stream.attempt = 0; connect(); }
    if (!sp.current) loadSetpoints();
    pollEvents();
    if (!hist.chart) loadHistory();
  }, 800);
}

function initSetpoints() {
  const t = $('token');
  try { t.value = sessionStorage.getItem(TOKEN_KEY) || ''; } catch { /* storage disabled */ }
  t.addEventListener('input', () => {
    try {
      if (t.value) sessionStorage.setItem(TOKEN_KEY, t.value);
      else sessionStorage.removeItem(TOKEN_KEY);
    } catch { /* storage disabled */ }
    showFieldError('err-token', 'token', '');
    if (auth.readsProtected) tokenChangedForReads();
  });
  $('token-forget').addEventListener('click', () => {
    t.value = '';
    try { sessionStorage.removeItem(TOKEN_KEY); } catch { /* storage disabled */ }
    t.focus();
  });
  const form = $('sp-form');
  form.addEventListener('submit', applySetpoints);
  form.addEventListener('input', (ev) => {
    markChanged();
    const f = SP_FIELDS.find((x) => x.id === ev.target.id);
    if (f) showFieldError(f.err, f.id, '');
  });
  form.addEventListener('change', markChanged);
  $('sp-reload').addEventListener('click', () => { clearErrors(); loadSetpoints('reloaded'); });
  $('sp-revert').addEventListener('click', () => { clearErrors(); if (sp.current) fillForm(sp.current); });
  $('scenario-startup').addEventListener('click', startup);
}

// ------------------------------------------------------------------ events

const evs = { byId: new Map(), after: 0, incremental: true, busy: false };

async function pollEvents() {
  if (evs.busy) return;
  evs.busy = true;
  const status = $('events-status');
  try {
    // Events come oldest first after an id; page forward until caught up.
    for (let page = 0; page < 50; page++) {
      const url = evs.incremental ? `${API}/events?after=${evs.after}&limit=${EVENTS_PAGE}` : `${API}/events`;
      let json;
      try {
        ({ json } = await request(url));
      } catch (e) {
        if (e.status === 400 && evs.incremental) { evs.incremental = false; continue; }
        throw e;
      }
      const list = json && Array.isArray(json.events) ? json.events : [];
      for (const ev of list) {
        const id = Number(ev.id);
        if (Number.isFinite(id)) {
          evs.byId.set(id, ev);
          if (id > evs.after) evs.after = id;
        }
      }
      if (!evs.incremental || list.length < EVENTS_PAGE) break;
    }
    const ids = [...evs.byId.keys()].sort((a, b) => b - a);
    for (const id of ids.slice(EVENTS_SHOWN)) evs.byId.delete(id);
    renderEvents(ids.slice(0, EVENTS_SHOWN).map((id) => evs.byId.get(id)));
    setText(status, `updated ${new Date().toLocaleTimeString(undefined, { hour12: false })}`);
  } catch (e) {
    setText(status, e.message);
  } finally {
    evs.busy = false;
  }
}

const EVENT_LEVEL = {
  fallback: 'bad', error: 'bad', overrun: 'warn', alarm: 'bad', recovered: 'ok', startup: 'none', mode: 'none', load: 'none',
  alarm_raise: 'bad', alarm_clear: 'ok', alarm_ack: 'none', alarm_shelve: 'warn', alarm_unshelve: 'none',
};
let lastEventsKey = '';

function renderEvents(list) {
  const key = list.map((e) => e.id).join(',');
  if (key === lastEventsKey) return;
  lastEventsKey = key;
  const ol = $('events');
  if (!list.length) {
    const li = document.createElement('li');
    li.className = 'none';
    li.textContent = 'No events yet';
    ol.replaceChildren(li);
    return;
  }
  ol.replaceChildren(...list.map((e) => {
    const li = document.createElement('li');
    const time = document.createElement('time');
    const t = Number(e.t);
    if (Number.isFinite(t)) time.dateTime = new Date(t * 1000).toISOString();
    time.textContent = fmtClock(t);
    const kind = document.createElement('span');
    kind.className = 'badge kind';
    kind.textContent = String(e.kind ?? '');
    kind.dataset.level = EVENT_LEVEL[e.kind] || 'none';
    const msg = document.createElement('span');
    msg.className = 'msg';
    msg.textContent = String(e.message ?? '');
    li.append(time, kind, msg);
    return li;
  }));
}

// ---------------------------------------------------- condition monitoring

// Scientific notation for the tiny fatigue figures: 4.86 × 10⁻²⁴ (text only).
const SUP = { '-': '⁻', 0: '⁰', 1: '¹', 2: '²', 3: '³', 4: '⁴', 5: '⁵', 6: '⁶', 7: '⁷', 8: '⁸', 9: '⁹' };
function fmtSci(v, digits = 3) {
  if (typeof v !== 'number' || !Number.isFinite(v)) return '—';
  if (v === 0) return '0';
  const [m, e] = v.toExponential(digits - 1).split('e');
  const exp = Number(e);
  if (exp === 0) return m;
  return `${m} × 10${String(exp).replace(/./g, (c) => SUP[c] ?? c)}`;
}

// Two significant digits (damping ratios): 0.0118 -> 0.012
const fmtSig = (v, n = 2) => (typeof v === 'number' && Number.isFinite(v) ? String(Number(v.toPrecision(n))) : '—');

const HOURS_PER_YEAR = 8766; // 365.25 d

// A life in hours in the unit a person reads: h below two days, d below two
// years, then years (scientific beyond 10 000); ∞ when the rate is 0.
function fmtLife(lifeH, rate) {
  if (rate === 0) return '∞';
  if (typeof lifeH !== 'number' || !Number.isFinite(lifeH) || lifeH < 0) return '—';
  if (lifeH < 48) return `${fmt(lifeH, 1)} h`;
  if (lifeH < 2 * HOURS_PER_YEAR) return `${fmt(lifeH / 24, 0)} d`;
  const y = lifeH / HOURS_PER_YEAR;
  return y < 1e4 ? `${fmt(y, 0)} years` : `${fmtSci(y, 2)} years`;
}

// A 503 of the condition-monitoring routes in words: off by configuration, or
// not computed yet.
function cmUnavailable(e, what) {
  if (/condition_monitoring = false/.test(e.message)) {
    return { off: true, text: `Condition monitoring is off on this daemon (condition_monitoring = false in its configuration): no ${what}.` };
  }
  return { off: false, text: `Not available yet: ${e.message}.` };
}

function alarmThreshold(quantity) {
  const d = alarmCfg.defs.find((x) => x.quantity === quantity && x.direction === 'high' && Number.isFinite(x.threshold));
  return d ? d.threshold : null;
}

const SPEC_POLL_MS = 3000;    // the densities are recomputed once a second of frame time
const FATIGUE_POLL_MS = 5000;
const SPEC_COL = { psd: '#6cb6ff', mech: '#e3b341', elec: '#d2a8ff', track: '#56d364' };
const ELECTRICAL_SHARE = 0.5; // a mode at least this electrical is drawn as electrical

const spec = { chart: null, key: '', busy: false, seq: 0, json: null, tags: null, lastT: null, fullS: null };

// the configured window (spectrum_window_s, from an answer without `window`): the
// selector offers it as "full" and only the shorter windows below it
function setFullWindow(s) {
  if (spec.fullS === s) return;
  spec.fullS = s;
  const sel = $('spec-window');
  for (const o of sel.options) {
    if (!o.value) o.textContent = `full (${fmt(s, 0)} s)`;
    else o.hidden = o.disabled = Number(o.value) >= s;
  }
}

const psdOf = (json) => (Array.isArray(json.psd) ? json.psd.map((v) => (typeof v === 'number' && v > 0 ? v : null)) : []);
const isElectrical = (m) => typeof m.electrical === 'number' && m.electrical >= ELECTRICAL_SHARE;
const unitText = (u) => String(u || '').replace(/\^2/g, '²');

// the markers: the model's modes and the tracked ones found, with their
// labels; short ones (the frequency, the drift) on a narrow plot, where the
// table under the chart holds the rest
function specMarkers(json, short) {
  const out = [];
  for (const m of Array.isArray(json.model_modes) ? json.model_modes : []) {
    if (!Number.isFinite(m.freq_hz)) continue;
    const el = isElectrical(m);
    out.push({ kind: el ? 'elec' : 'mech', f: m.freq_hz,
      text: short ? fmt(m.freq_hz, 1) : `${fmt(m.freq_hz, 1)} Hz · ζ ${fmtSig(m.damping_ratio)}${el ? ' · el.' : ''}` });
  }
  for (const t of Array.isArray(json.tracked) ? json.tracked : []) {
    if (!t.found || !Number.isFinite(t.freq_hz)) continue;
    const d = Number.isFinite(t.drift_pct) ? ` ${t.drift_pct >= 0 ? '+' : '−'}${fmt(Math.abs(t.drift_pct), 1)} %` : '';
    out.push({ kind: 'track', f: t.freq_hz, mode: t.mode, text: short ? d.trim() : `${fmt(t.freq_hz, 2)} Hz${d}` });
  }
  return out;
}

// uPlot draw hook: a vertical line per marker (model: mechanical solid,
// electrical dashed; tracked: green, wider), and the labels placed as HTML
// over the plot in rows so that none covers another
function drawSpecMarkers(u) {
  const json = spec.json;
  if (!json) return;
  const ms = specMarkers(json, u.over.clientWidth < 560);
  const ctx = u.ctx;
  const { left, top, width, height } = u.bbox;
  const dpr = devicePixelRatio;
  ctx.save();
  for (const m of ms) {
    const x = Math.round(u.valToPos(m.f, 'x', true));
    if (x < left || x > left + width) continue;
    ctx.strokeStyle = SPEC_COL[m.kind];
    ctx.lineWidth = (m.kind === 'track' ? 2 : 1.25) * dpr;
    ctx.setLineDash(m.kind === 'elec' ? [5 * dpr, 4 * dpr] : m.kind === 'track' ? [2 * dpr, 2 * dpr] : []);
    ctx.beginPath();
    ctx.moveTo(x + 0.5, top);
    ctx.lineTo(x + 0.5, top + height);
    ctx.stroke();
  }
  ctx.restore();
  placeSpecTags(u, ms);
}

function placeSpecTags(u, ms) {
  if (!spec.tags) {
    spec.tags = document.createElement('div');
    spec.tags.className = 'spec-tags';
    u.over.append(spec.tags);
  }
  const w = u.over.clientWidth;
  const shown = ms.map((m) => ({ ...m, x: u.valToPos(m.f, 'x') })).filter((m) => m.x >= 0 && m.x <= w)
    .sort((a, b) => a.x - b.x);
  spec.tags.replaceChildren(...shown.map((m) => {
    const s = document.createElement('span');
    s.className = `spec-tag tag-${m.kind}`;
    s.dataset.kind = m.kind;
    s.dataset.freq = String(m.f);
    if (m.mode != null) s.dataset.mode = String(m.mode);
    s.textContent = m.text;
    return s;
  }));
  const rowEnd = [];
  const ROW = 17;
  [...spec.tags.children].forEach((s, i) => {
    const x = shown[i].x;
    const tw = s.offsetWidth;
    let l = x + 3;
    if (l + tw > w) l = Math.max(0, x - 3 - tw);
    let r = rowEnd.findIndex((end) => end + 6 <= l);
    if (r < 0) { r = rowEnd.length; rowEnd.push(0); }
    rowEnd[r] = l + tw;
    s.style.left = `${l}px`;
    s.style.top = `${2 + r * ROW}px`;
  });
}

// log ticks at whole decades only, every one while they are 28 px apart, else
// every second, third, ... (uPlot's default adds 2..9 between decades)
function logSplits(u, axisIdx, min, max) {
  if (!(min > 0) || !(max > min)) return [];
  const lo = Math.ceil(Math.log10(min) - 1e-9);
  const hi = Math.floor(Math.log10(max) + 1e-9);
  const fit = Math.max(2, Math.floor((u.height - 60) / 28)); // the plot's height less the x axis, CSS px
  const step = Math.max(1, Math.ceil((hi - lo + 1) / fit));
  const out = [];
  for (let e = hi; e >= lo; e -= step) out.unshift(10 ** e);
  return out;
}

// log ticks as powers of ten: 10⁻³
function logValues(u, splits) {
  return splits.map((v) => {
    if (!(v > 0)) return '';
    const e = Math.log10(v);
    return Math.abs(e - Math.round(e)) < 1e-9 ? `10${String(Math.round(e)).replace(/./g, (c) => SUP[c] ?? c)}` : '';
  });
}

function drawSpectrum(json) {
  const key = `${json.channel}|${$('spec-fmax').value}`;
  const data = [Array.isArray(json.f) ? json.f : [], psdOf(json)];
  spec.json = json;
  if (spec.chart && spec.key === key) {
    // a zoom (drag) outlives the refresh; the y axis follows the new density
    const u = spec.chart;
    const { min, max } = u.scales.x;
    const zoomed = Number.isFinite(min) && Number.isFinite(max) && (min > 0 || max < Math.min(Number($('spec-fmax').value), json.fmax_hz));
    u.setData(data);
    if (zoomed) u.setScale('x', { min, max });
    return;
  }
  if (spec.chart) spec.chart.destroy();
  spec.tags = null;
  spec.key = key;
  const box = $('chart-spectrum');
  box.replaceChildren();
  const pu = unitText(json.psd_unit);
  const fmax = Number($('spec-fmax').value);
  box.dataset.channel = String(json.channel);
  box.dataset.unit = pu;
  box.setAttribute('aria-label', `Spectrum of ${json.channel} up to ${fmax} Hz: density in ${pu} on a log scale, ` +
    'the model\'s modes and the tracked modes marked with vertical lines (listed in the table below)');
  spec.chart = makeChart(box, {
    cursor: { drag: { x: true, y: false } },
    hooks: { draw: [drawSpecMarkers] },
    scales: { x: { time: false }, y: { distr: 3, log: 10 } },
    series: [
      { label: 'f', value: (u, v) => (v == null ? '—' : `${fmt(v, 2)} Hz`) },
      { label: 'density', stroke: SPEC_COL.psd, width: 1.5, value: (u, v) => (v == null ? '—' : `${fmtSci(v, 3)} ${pu}`) },
    ],
    axes: [axis({ label: 'Hz', space: 60 }), axis({ label: pu, values: logValues, splits: logSplits, filter: (u, splits) => splits })],
  }, data);
}

function specStatus(json) {
  const segS = json.segment / 1000;
  return `${fmt(json.segments, 0)} segment${json.segments === 1 ? '' : 's'} of ${fmt(json.segment, 0)} samples (${fmt(segS, 1)} s, Hann, 50 % overlap)` +
    (spec.fullS != null && json.window_s < spec.fullS - 1e-6
      ? ` in the newest ${fmt(json.window_s, 2)} s of the ${fmt(spec.fullS, 0)} s window` : ` in the ${fmt(json.window_s, 0)} s window`) + ` · df ${fmt(json.df_hz, 3)} Hz · up to ${fmt(json.fmax_hz, 1)} Hz` +
    ` · computed ${fmtClock(json.t)} · refreshed every ${SPEC_POLL_MS / 1000} s (drag to zoom, double-click to reset)`;
}

function renderModesTable(json) {
  const tracked = Array.isArray(json.tracked) ? json.tracked : [];
  const drift = alarmThreshold('mode_drift_pct');
  const shift = alarmThreshold('mode_shift_pct');
  const learning = !!(json.baseline && json.baseline.learning);
  const rows = (Array.isArray(json.model_modes) ? json.model_modes : []).map((m, i) => {
    const tr = document.createElement('tr');
    const t = tracked.find((x) => Number.isFinite(x.model_hz) && Math.abs(x.model_hz - m.freq_hz) < 1e-3 * Math.max(1, m.freq_hz));
    const el = isElectrical(m);
    tr.dataset.kind = el ? 'elec' : 'mech';
    tr.dataset.freq = String(m.freq_hz);
    const cells = [
      [String(i + 1)],
      [`${fmt(m.freq_hz, 2)} Hz`, 'num'],
      [fmtSig(m.damping_ratio), 'num'],
      [el ? `electrical (${fmt(100 * m.electrical, 0)} %)` : `mechanical (el. ${fmt(100 * (m.electrical ?? 0), 0)} %)`],
      [`${fmt(100 * (m.housing ?? 0), 0)} %`, 'num'],
    ];
    if (t && t.found) {
      const lvl = drift != null && Math.abs(t.drift_pct) >= drift ? 'bad' : 'none';
      cells.push([`${fmt(t.freq_hz, 2)} Hz`, 'num'], [fmtSig(t.damping_ratio), 'num'],
        [`${t.drift_pct >= 0 ? '+' : '−'}${fmt(Math.abs(t.drift_pct), 1)} %`, 'num', lvl]);
      if (Number.isFinite(t.baseline_hz)) cells.push([`${fmt(t.baseline_hz, 2)} Hz`, 'num']);
      else cells.push([learning ? 'learning' : '—', 'muted']);
      if (Number.isFinite(t.shift_pct)) {
        cells.push([fmtPct(t.shift_pct, 2), 'num',
          shift != null && Math.abs(t.shift_pct) >= shift ? 'bad' : 'none']);
      } else {
        cells.push(['—', 'muted']);
      }
      tr.dataset.tracked = 'found';
    } else if (t) {
      cells.push([`not found: ${t.why || 'no peak'}`, 'why', 'none', 3],
        [Number.isFinite(t.baseline_hz) ? `${fmt(t.baseline_hz, 2)} Hz` : learning ? 'learning' : '—', Number.isFinite(t.baseline_hz) ? 'num' : 'muted'],
        ['—', 'muted']);
      tr.dataset.tracked = 'missing';
    } else {
      cells.push(['not tracked', 'muted', 'none', 5]);
    }
    const heads = ['Mode', 'Model f', 'Model ζ', 'Kind', 'Housing', 'Tracked f', 'Tracked ζ', 'Drift', 'Baseline f', 'Shift'];
    let col = 0;
    for (const [text, cls, lvl, span] of cells) {
      const td = document.createElement('td');
      td.textContent = text;
      td.dataset.label = heads[col];
      if (cls) td.className = cls;
      if (lvl) td.dataset.level = lvl;
      if (lvl === 'bad' && heads[col] === 'Shift') td.title = `at or above the mode_shift alarm's ${fmt(shift, 1)} %`;
      if (lvl === 'bad' && heads[col] === 'Drift') td.title = `at or above the mode_drift alarm's ${fmt(drift, 1)} %`;
      if (span) td.colSpan = span;
      col += span || 1;
      tr.append(td);
    }
    const sw = document.createElement('span');
    sw.className = `key key-${tr.dataset.kind}`;
    tr.firstChild.prepend(sw);
    return tr;
  });
  if (!rows.length) {
    const tr = document.createElement('tr');
    tr.className = 'none';
    tr.innerHTML = '<td colspan="10">no model modes</td>';
    rows.push(tr);
  }
  $('spec-modes-body').replaceChildren(...rows);
}

function specMessage(text) {
  const msg = $('spec-msg');
  const box = $('chart-spectrum');
  msg.hidden = !text;
  setText(msg, text || '');
  box.hidden = !!text;
  $('spec-key').hidden = !!text;
  $('spec-modes').closest('.table-wrap').hidden = !!text;
  $('spec-baseline-row').hidden = !!text;
  $('spectrum').dataset.state = text ? (spec.off ? 'off' : 'waiting') : 'drawn';
}

async function loadSpectrum(force = false) {
  if (spec.busy && !force) return;
  spec.busy = true;
  const seq = ++spec.seq;
  const channel = $('spec-channel').value;
  const fmaxHz = $('spec-fmax').value;
  const win = $('spec-window').value;
  try {
    const q = new URLSearchParams({ channel, fmax: fmaxHz });
    if (win) q.set('window', win);
    const { json } = await request(`${API}/spectrum?${q}`);
    if (seq !== spec.seq) return;
    if (!json || !Array.isArray(json.f)) throw new ApiError(0, 'bad_response', 'unexpected spectrum response');
    spec.off = false;
    if (!win && Number.isFinite(json.window_s)) setFullWindow(json.window_s);
    const box = $('chart-spectrum');
    box.dataset.window = win;
    box.dataset.segments = String(json.segments);
    box.dataset.windowS = String(json.window_s);
    if (!globalThis.uPlot) {
      specMessage(`${json.channel}: density of ${json.f.length} bins loaded, not drawn (uPlot did not load)`);
      return;
    }
    specMessage('');
    const sameKey = spec.key === `${json.channel}|${fmaxHz}`;
    if (!sameKey || json.t !== spec.lastT) {
      drawSpectrum(json);
      renderModesTable(json);
      renderBaseline(json);
      spec.lastT = json.t;
    }
    setText($('spec-status'), specStatus(json));
  } catch (e) {
    if (seq !== spec.seq) return;
    if (e.status === 503) {
      const u = cmUnavailable(e, 'spectra are computed');
      spec.off = u.off;
      specMessage(u.off ? u.text : `${u.text} Retrying every ${SPEC_POLL_MS / 1000} s.`);
      setText($('spec-status'), u.off ? '' : 'waiting for the first density');
    } else {
      setText($('spec-status'), `spectrum: ${e.message}`);
    }
  } finally {
    if (seq === spec.seq) spec.busy = false;
  }
}

function initSpectrum() {
  const reload = () => { spec.lastT = null; loadSpectrum(true); };
  $('spec-channel').addEventListener('change', reload);
  $('spec-fmax').addEventListener('change', reload);
  $('spec-window').addEventListener('change', reload);
  $('spec-relearn').addEventListener('click', relearnBaseline);
  $('token').addEventListener('input', relearnVisible);
  $('token-forget').addEventListener('click', () => setTimeout(relearnVisible, 0));
  relearnVisible();
  loadSpectrum();
  setInterval(() => { if (!document.hidden) loadSpectrum(); }, SPEC_POLL_MS);
}

// The fatigue table: one row per section; the one with the largest rate
// marked; rates at or above the fatigue_rate alarm's threshold in red.
const fat = { busy: false };

function renderFatigue(json) {
  const list = Array.isArray(json.sections) ? json.sections : [];
  const rates = list.map((s) => s.damage_rate_per_h).filter((r) => typeof r === 'number' && Number.isFinite(r));
  const top = rates.length ? Math.max(...rates) : null;
  const limit = alarmThreshold('fatigue_rate');
  const rows = list.map((s) => {
    const tr = document.createElement('tr');
    tr.dataset.section = String(s.name);
    const isTop = top != null && top > 0 && s.damage_rate_per_h === top;
    if (isTop) tr.classList.add('worst-rate');
    const rate = s.damage_rate_per_h;
    const cells = [
      ['Section', String(s.name), 'name'],
      ['Material', String(s.material ?? '—')],
      ['Damage', fmtSci(s.damage), 'num', s.damage],
      ['Rate per hour', rate == null ? 'not yet known' : fmtSci(rate), 'num', rate],
      ['Life left at this rate', fmtLife(s.life_h, rate), 'num', s.life_h],
      ['Cycles', fmt(s.cycles, Number.isInteger(s.cycles) ? 0 : 1), 'num', s.cycles],
      ['Largest amplitude', Number.isFinite(s.max_amplitude_Pa) ? `${fmt(s.max_amplitude_Pa / 1e6, 1)} MPa` : '—', 'num', s.max_amplitude_Pa],
    ];
    for (const [label, text, cls, raw] of cells) {
      const td = document.createElement('td');
      td.dataset.label = label;
      if (cls) td.className = cls;
      if (typeof raw === 'number') td.dataset.value = String(raw);
      td.textContent = text;
      tr.append(td);
    }
    const rateTd = tr.children[3];
    if (limit != null && typeof rate === 'number' && rate >= limit) {
      rateTd.dataset.level = 'bad';
      rateTd.title = `at or above the fatigue_rate alarm's ${fmtSci(limit, 1)} per hour`;
    }
    if (Number.isFinite(s.life_h)) tr.children[4].title = `${fmtSci(s.life_h, 3)} h`;
    if (isTop) {
      const b = document.createElement('span');
      b.className = 'badge';
      b.dataset.level = rateTd.dataset.level === 'bad' ? 'bad' : 'none';
      b.textContent = 'largest rate';
      tr.children[0].append(' ', b);
    }
    if (s.channel) tr.children[0].title = `counted from ${s.channel}`;
    return tr;
  });
  if (!rows.length) {
    const tr = document.createElement('tr');
    tr.className = 'none';
    tr.innerHTML = '<td colspan="7">no shaft sections</td>';
    rows.push(tr);
  }
  $('fat-rows').replaceChildren(...rows);
  setText($('fat-window'), fmt(json.rate_window_s, 0));
  renderSince(json);
  setText($('fat-status'), json.t == null ? 'not evaluated yet'
    : `evaluated ${fmtClock(json.t)} · refreshed every ${FATIGUE_POLL_MS / 1000} s` +
      (limit != null ? ` · rate alarm at ${fmtSci(limit, 1)} per hour` : ''));
}

// the header: since when the damage is counted, and why that differs from fatigue_since
function fmtDate(unix) {
  if (!Number.isFinite(unix)) return '—';
  const d = new Date(unix * 1000);
  return `${d.getFullYear()}-${pad2(d.getMonth() + 1)}-${pad2(d.getDate())} ${pad2(d.getHours())}:${pad2(d.getMinutes())}:${pad2(d.getSeconds())}`;
}

function renderSince(json) {
  const h = $('fat-since');
  const cf = json.counted_from;
  setText(h, Number.isFinite(cf) ? `consumed since ${fmtDate(cf)}` : 'consumed since —');
  h.dataset.countedFrom = Number.isFinite(cf) ? String(cf) : '';
  const note = typeof json.counted_from_note === 'string' ? json.counted_from_note : '';
  const sinceTxt = Number.isFinite(json.since) ? `fatigue_since ${fmtDate(json.since)}` : 'no fatigue_since configured';
  h.title = note || `${sinceTxt}; counted from ${Number.isFinite(cf) ? new Date(cf * 1000).toISOString() : '—'}`;
  const p = $('fat-since-note');
  p.hidden = !note;
  setText(p, note);
}

function fatigueMessage(text, off) {
  const msg = $('fat-msg');
  msg.hidden = !text;
  setText(msg, text || '');
  $('fat-body').hidden = !!text;
  if (off) setText($('fat-since'), '');
  $('fatigue').dataset.state = text ? (off ? 'off' : 'waiting') : 'shown';
}

async function loadFatigue() {
  if (fat.busy) return;
  fat.busy = true;
  try {
    const { json } = await request(`${API}/fatigue`);
    if (!json || !Array.isArray(json.sections)) throw new ApiError(0, 'bad_response', 'unexpected fatigue response');
    fatigueMessage('');
    renderFatigue(json);
  } catch (e) {
    if (e.status === 503) {
      const u = cmUnavailable(e, 'fatigue is counted');
      fatigueMessage(u.text, u.off);
      setText($('fat-status'), u.off ? '' : 'waiting');
    } else {
      setText($('fat-status'), `fatigue: ${e.message}`);
    }
  } finally {
    fat.busy = false;
  }
}

function initFatigue() {
  loadFatigue();
  setInterval(() => { if (!document.hidden) loadFatigue(); }, FATIGUE_POLL_MS);
}

// ------------------------------------------ condition monitoring: history

// The stored figures (every cm_store_s of frame time): the fatigue history
// under the fatigue table, the tracked modes' frequencies in their own card.
// Each has its own range (1 h / 24 h / 7 d) ending at the daemon's clock.
const CM_HIST_POLL_MS = 10000;
const CM_HIST_POINTS = 600;
const SECTION_COL = ['#6cb6ff', '#e3b341', '#56d364', '#d2a8ff', '#f778ba', '#ffa657'];
const MODE_COL = ['#56d364', '#f778ba', '#ffa657', '#6cb6ff'];
const fatHist = { range: 3600, chart: null, key: '', seq: 0, busy: false, from: 0, to: 0 };
const modesHist = { range: 3600, chart: null, key: '', seq: 0, busy: false, from: 0, to: 0, lines: [] };

function cmRangeName(s) {
  return s >= 604800 ? '7 d' : s >= 86400 ? '24 h' : '1 h';
}

// [from, to] of the last `range` seconds of the daemon's clock (the newest row included)
function cmRange(range) {
  const to = (latest && Number.isFinite(latest.time) ? latest.time : Date.now() / 1000) + 1;
  return { from: to - range, to };
}

const posOrNull = (v) => (typeof v === 'number' && Number.isFinite(v) && v > 0 ? v : null);
const numOrNull = (v) => (typeof v === 'number' && Number.isFinite(v) ? v : null);

// the x range shown: the asked range, from the first stored row when that is later
// (a new daemon: its rows fill the plot instead of a sliver at its right edge), a minute at least
function cmXRange(json, ts) {
  const to = json.to;
  const first = ts.length ? ts[0] : json.from;
  return { from: Math.max(json.from, Math.min(first, to - 60)), to };
}

// a signed percentage, no sign on a value that rounds to zero: −2.2 %, +0.40 %, 0.00 %
function fmtPct(v, digits) {
  const r = Number(Math.abs(v).toFixed(digits));
  return `${r === 0 ? '' : v < 0 ? '−' : '+'}${fmt(Math.abs(v), digits)} %`;
}

// one x axis for several series with their own t: the sorted union, nulls where a series has no row
function joinSeries(list) {
  const ts = [...new Set(list.flatMap((s) => s.t))].sort((a, b) => a - b);
  const idx = new Map(ts.map((t, i) => [t, i]));
  const cols = [];
  for (const s of list) {
    for (const ys of s.ys) {
      const col = new Array(ts.length).fill(null);
      s.t.forEach((t, i) => { col[idx.get(t)] = ys[i] ?? null; });
      cols.push(col);
    }
  }
  return [ts, ...cols];
}

function cmKey(box, items) {
  box.replaceChildren(...items.map(([colour, dash, text]) => {
    const s = document.createElement('span');
    s.className = 'key-item';
    const k = document.createElement('span');
    k.className = 'key key-line';
    k.style.borderTopColor = colour;
    k.style.borderTopStyle = dash;
    s.append(k, text);
    return s;
  }));
}

function cmHistMessage(prefix, text) {
  const msg = $(`${prefix}-msg`);
  msg.hidden = !text;
  setText(msg, text || '');
  $(`chart-${prefix === 'fat-hist' ? 'fatigue' : 'modes'}`).hidden = !!text;
  $(`${prefix === 'fat-hist' ? 'fat' : 'modes'}-key`).hidden = !!text;
}

// a log scale's range: the data and a third of a decade each side, so no line lies on the frame
function logPad(u, min, max) {
  if (!(min > 0) || !(max > 0)) return [1e-40, 1];
  return [min / 2.2, max * 2.2];
}

function drawFatigueHistory(json) {
  const secs = json.sections.filter((s) => Array.isArray(s.t));
  const data = joinSeries(secs.map((s) => ({ t: s.t, ys: [s.damage.map(posOrNull), s.damage_rate_per_h.map(posOrNull)] })));
  ({ from: fatHist.from, to: fatHist.to } = cmXRange(json, data[0]));
  const key = `${fatHist.range}|${secs.map((s) => s.name).join()}`;
  const box = $('chart-fatigue');
  box.dataset.sections = secs.map((s) => s.name).join(',');
  box.dataset.points = String(data[0].length);
  const n = data[0].length;
  box.dataset.last = n ? JSON.stringify({ t: data[0][n - 1], damage: data[1][n - 1] }) : '';
  box.dataset.series = secs.map((s) => `${s.name} damage|${s.name} rate /h`).join('|');
  if (fatHist.chart && fatHist.key === key) {
    fatHist.chart.setData(data);
    return;
  }
  if (fatHist.chart) fatHist.chart.destroy();
  fatHist.key = key;
  box.replaceChildren();
  const series = [{ value: (u, v) => (v == null ? '—' : fmtClock(v)) }];
  const keys = [];
  secs.forEach((s, i) => {
    const c = SECTION_COL[i % SECTION_COL.length];
    series.push({ label: `${s.name} damage`, stroke: c, width: 2, scale: 'dmg', points: { show: false }, value: (u, v) => fmtSci(v, 3) },
      { label: `${s.name} rate /h`, stroke: c, width: 1.25, dash: [5, 4], scale: 'rate', points: { show: false }, value: (u, v) => fmtSci(v, 2) });
    keys.push([c, 'solid', `${s.name}: damage`], [c, 'dashed', `${s.name}: rate per hour`]);
  });
  cmKey($('fat-key'), keys);
  fatHist.chart = makeChart(box, {
    legend: { show: false },
    cursor: { drag: { x: true, y: false } },
    scales: {
      x: { time: true, range: () => [fatHist.from, fatHist.to] },
      dmg: { distr: 3, log: 10, range: logPad },
      rate: { distr: 3, log: 10, range: logPad },
    },
    series,
    axes: [axis({ values: timeValues, space: 80 }),
      axis({ scale: 'dmg', label: 'damage', values: logValues, splits: logSplits, filter: (u, sp) => sp }),
      axis({ scale: 'rate', side: 1, label: 'rate per hour', values: logValues, splits: logSplits, filter: (u, sp) => sp, grid: { show: false } })],
  }, data);
}

async function loadFatigueHistory(force = false) {
  if (fatHist.busy && !force) return;
  fatHist.busy = true;
  const seq = ++fatHist.seq;
  const r = cmRange(fatHist.range);
  const status = $('fat-hist-status');
  try {
    const q = new URLSearchParams({ from: r.from.toFixed(3), to: r.to.toFixed(3), points: String(CM_HIST_POINTS) });
    const { json } = await request(`${API}/fatigue/history?${q}`);
    if (seq !== fatHist.seq) return;
    if (!json || !Array.isArray(json.sections)) throw new ApiError(0, 'bad_response', 'unexpected fatigue history response');
    const n = Math.max(0, ...json.sections.map((s) => (Array.isArray(s.t) ? s.t.length : 0)));
    $('fatigue').dataset.history = n ? 'drawn' : 'empty';
    if (!n) {
      cmHistMessage('fat-hist', `No stored figures yet in the last ${cmRangeName(fatHist.range)}: the daemon stores them every cm_store_s (default 10 s) of frame time.`);
      setText(status, '');
      return;
    }
    if (!globalThis.uPlot) { setText(status, `${n} stored rows per section loaded, not drawn (uPlot did not load)`); return; }
    cmHistMessage('fat-hist', '');
    drawFatigueHistory(json);
    setText(status, `last ${cmRangeName(fatHist.range)}: ${fmt(n, 0)} stored rows per section${shownFrom(fatHist, json)} · refreshed every ${CM_HIST_POLL_MS / 1000} s (drag to zoom, double-click to reset)`);
  } catch (e) {
    if (seq !== fatHist.seq) return;
    if (e.status === 503) {
      const u = cmUnavailable(e, 'fatigue history');
      $('fatigue').dataset.history = 'unavailable';
      cmHistMessage('fat-hist', u.text);
      setText(status, '');
    } else {
      setText(status, `fatigue history: ${e.message}`);
    }
  } finally {
    if (seq === fatHist.seq) fatHist.busy = false;
  }
}

// the model's frequency (dashed) and the baseline (dotted) of each mode across the plot
function drawModeLines(u) {
  const ctx = u.ctx;
  const { left, top, width, height } = u.bbox;
  const dpr = devicePixelRatio;
  ctx.save();
  for (const l of modesHist.lines) {
    if (!Number.isFinite(l.hz)) continue;
    const y = Math.round(u.valToPos(l.hz, 'y', true));
    if (y < top || y > top + height) continue;
    ctx.strokeStyle = l.colour;
    ctx.globalAlpha = l.kind === 'model' ? 0.8 : 1;
    ctx.lineWidth = 1.25 * dpr;
    ctx.setLineDash(l.kind === 'model' ? [6 * dpr, 4 * dpr] : [2 * dpr, 3 * dpr]);
    ctx.beginPath();
    ctx.moveTo(left, y + 0.5);
    ctx.lineTo(left + width, y + 0.5);
    ctx.stroke();
  }
  ctx.restore();
}

// the y range: the tracked frequencies and the lines, with a margin
function modesYRange(u, min, max) {
  const vals = [min, max, ...modesHist.lines.map((l) => l.hz)].filter(Number.isFinite);
  if (!vals.length) return [0, 1];
  const lo = Math.min(...vals);
  const hi = Math.max(...vals);
  const pad = Math.max(0.5, 0.06 * (hi - lo));
  return [lo - pad, hi + pad];
}

function drawModesHistory(json) {
  const modes = json.modes.filter((m) => Array.isArray(m.t));
  const tracked = spec.json && spec.json.channel === json.channel && Array.isArray(spec.json.tracked) ? spec.json.tracked : [];
  modesHist.lines = [];
  const keys = [];
  modes.forEach((m, i) => {
    const c = MODE_COL[i % MODE_COL.length];
    const b = tracked.find((t) => t.mode === m.mode);
    modesHist.lines.push({ kind: 'model', hz: m.model_hz, colour: c, mode: m.mode });
    keys.push([c, 'solid', `mode ${m.mode}: tracked`], [c, 'dashed', `model ${fmt(m.model_hz, 2)} Hz`]);
    if (b && Number.isFinite(b.baseline_hz)) {
      modesHist.lines.push({ kind: 'baseline', hz: b.baseline_hz, colour: c, mode: m.mode });
      keys.push([c, 'dotted', `baseline ${fmt(b.baseline_hz, 2)} Hz`]);
    } else {
      keys.push([c, 'dotted', spec.json && spec.json.baseline && spec.json.baseline.learning ? 'baseline: being learned' : 'no baseline']);
    }
  });
  cmKey($('modes-key'), keys);
  const data = joinSeries(modes.map((m) => ({ t: m.t, ys: [m.freq_hz.map(numOrNull)] })));
  ({ from: modesHist.from, to: modesHist.to } = cmXRange(json, data[0]));
  const box = $('chart-modes');
  box.dataset.channel = json.channel;
  box.dataset.modes = String(modes.length);
  box.dataset.points = String(data[0].length);
  box.dataset.lines = modesHist.lines.map((l) => `${l.kind}:${l.mode}:${l.hz}`).join(',');
  const key = `${json.channel}|${modesHist.range}|${modes.map((m) => m.mode).join()}`;
  if (modesHist.chart && modesHist.key === key) {
    modesHist.chart.setData(data);
    return;
  }
  if (modesHist.chart) modesHist.chart.destroy();
  modesHist.key = key;
  box.replaceChildren();
  modesHist.chart = makeChart(box, {
    legend: { show: false },
    cursor: { drag: { x: true, y: false } },
    hooks: { draw: [drawModeLines] },
    scales: { x: { time: true, range: () => [modesHist.from, modesHist.to] }, y: { range: modesYRange } },
    series: [{ value: (u, v) => (v == null ? '—' : fmtClock(v)) },
      ...modes.map((m, i) => ({ label: `mode ${m.mode}`, stroke: MODE_COL[i % MODE_COL.length], width: 2, spanGaps: false,
        points: { show: true, size: 4 }, value: (u, v) => (v == null ? 'not found' : `${fmt(v, 2)} Hz`) }))],
    axes: [axis({ values: timeValues, space: 80 }), axis({ label: 'Hz' })],
  }, data);
}

async function loadModesHistory(force = false) {
  if (modesHist.busy && !force) return;
  modesHist.busy = true;
  const seq = ++modesHist.seq;
  const channel = $('spec-channel').value;
  const r = cmRange(modesHist.range);
  const status = $('modes-status');
  setText($('modes-channel'), `on ${channel}`);
  try {
    const q = new URLSearchParams({ channel, from: r.from.toFixed(3), to: r.to.toFixed(3), points: String(CM_HIST_POINTS) });
    const { json } = await request(`${API}/modes/history?${q}`);
    if (seq !== modesHist.seq) return;
    if (!json || !Array.isArray(json.modes)) throw new ApiError(0, 'bad_response', 'unexpected modes history response');
    const n = Math.max(0, ...json.modes.map((m) => (Array.isArray(m.t) ? m.t.length : 0)));
    $('modes').dataset.state = n ? 'drawn' : 'empty';
    if (!n) {
      cmHistMessage('modes', `No stored figures yet in the last ${cmRangeName(modesHist.range)}: the daemon stores the tracked modes every cm_store_s (default 10 s) of frame time.`);
      setText(status, '');
      return;
    }
    if (!globalThis.uPlot) { setText(status, `${n} stored rows per mode loaded, not drawn (uPlot did not load)`); return; }
    cmHistMessage('modes', '');
    drawModesHistory(json);
    const missing = json.modes.reduce((a, m) => a + m.freq_hz.filter((v) => v == null).length, 0);
    setText(status, `last ${cmRangeName(modesHist.range)}: ${fmt(n, 0)} stored rows per mode${shownFrom(modesHist, json)}` +
      (missing ? `, ${fmt(missing, 0)} where a mode was not found (gaps)` : '') +
      ` · refreshed every ${CM_HIST_POLL_MS / 1000} s (drag to zoom, double-click to reset)`);
  } catch (e) {
    if (seq !== modesHist.seq) return;
    if (e.status === 503) {
      const u = cmUnavailable(e, 'tracked modes are stored');
      $('modes').dataset.state = u.off ? 'off' : 'waiting';
      cmHistMessage('modes', u.text);
      setText(status, '');
    } else {
      setText(status, `tracked modes: ${e.message}`);
    }
  } finally {
    if (seq === modesHist.seq) modesHist.busy = false;
  }
}

function shownFrom(st, json) {
  return st.from > json.from + 1 ? ` (the first stored ${fmtClock(st.from)}, shown from there)` : '';
}

function initRangeButtons(groupId, state, load) {
  const bs = [...document.querySelectorAll(`#${groupId} button[data-cmrange]`)];
  for (const b of bs) {
    b.addEventListener('click', () => {
      state.range = Number(b.dataset.cmrange);
      for (const o of bs) o.setAttribute('aria-pressed', String(o === b));
      load(true);
    });
  }
}

function initCmHistory() {
  initRangeButtons('fat-range', fatHist, loadFatigueHistory);
  initRangeButtons('modes-range', modesHist, loadModesHistory);
  $('spec-channel').addEventListener('change', () => loadModesHistory(true));
  loadFatigueHistory();
  loadModesHistory();
  setInterval(() => {
    if (document.hidden) return;
    loadFatigueHistory();
    loadModesHistory();
  }, CM_HIST_POLL_MS);
}

// the baseline's state under the modes table, and the relearn button (with a token only)
let lastBaselineKey = '';
function renderBaseline(json) {
  const b = json.baseline;
  // a baseline fixed or forgotten: the tracked-modes chart redraws its lines
  const bkey = `${json.channel}|${b ? `${b.learning}|${b.t}` : ''}`;
  if (bkey !== lastBaselineKey) {
    setTimeout(() => loadModesHistory(true), 0);
    // the relearning asked here is done: say so instead of "relearning"
    if (b && !b.learning && /^relearning: /.test($('spec-relearn-msg').textContent)) {
      formStatus('spec-relearn-msg', `relearned: the new baseline was fixed ${fmtClock(b.t)}`, 'ok');
    }
  }
  lastBaselineKey = bkey;
  const text = !b ? 'baseline: not reported by this daemon'
    : b.learning ? 'baseline: being learned (the shift is not evaluated meanwhile)'
      : `baseline of the tracked modes fixed ${Number.isFinite(b.t) ? fmtClock(b.t) : '—'}` +
        (alarmThreshold('mode_shift_pct') != null ? ` · mode_shift alarm at ±${fmt(alarmThreshold('mode_shift_pct'), 1)} %` : '');
  setText($('spec-baseline'), text);
}

function relearnVisible() {
  $('spec-relearn').hidden = !token();
}

async function relearnBaseline() {
  const btn = $('spec-relearn');
  if (!token()) { relearnVisible(); return; }
  btn.disabled = true;
  formStatus('spec-relearn-msg', 'asking the daemon to relearn the baseline…', 'none');
  try {
    const { json } = await request(`${API}/modes/baseline`, {
      method: 'POST', headers: { 'Content-Type': 'application/json', Authorization: `Bearer ${token()}` }, body: '{}',
    });
    const w = json && Number.isFinite(json.window_s) ? json.window_s : null;
    formStatus('spec-relearn-msg', `relearning: the baseline is learned anew once the ${w != null ? `${fmt(w, 0)} s ` : ''}window holds only data from now on; the shift is not evaluated meanwhile`, 'ok');
    spec.lastT = null;
    setTimeout(() => loadSpectrum(true), 300);
  } catch (e) {
    const why = e.status === 403 ? `${e.message} (403: this token may only read; relearning needs an rw token)`
      : e.status === 401 ? `${e.message} (401: missing or unknown token)` : e.message;
    formStatus('spec-relearn-msg', `not relearned: ${why}`, 'bad');
  } finally {
    btn.disabled = false;
  }
}

// -------------------------------------------------------------------- start

function hints() {
  for (const k of ['in', 'out']) {
    const l = LIMITS[k].pp;
    const mn = alarmCfg.Mn ? ` · M<sub>n</sub> = ${fmt(alarmCfg.Mn, 0)} N m` : '';
    const txt = !l ? 'no alarm on the p-p' : Number.isFinite(l[1])
      ? `p-p alarms: warning > ${fmt(l[0], 2)}, critical > ${fmt(l[1], 2)}` : `p-p alarm: warning > ${fmt(l[0], 2)}`;
    const h = el[`${k}-hint`];
    if (h) h.innerHTML = `${txt}${mn}`; // our own text: numbers and M_n only
  }
}

// ------------------------------------------------------------------ alarms

// The definitions: colours of the torque tiles, the bands on the torque chart.
async function loadAlarmConfig() {
  try {
    const { json } = await request(`${API}/alarms/config`);
    const defs = json && Array.isArray(json.alarms) ? json.alarms : [];
    alarmCfg.Mn = typeof json.Mn_Nm === 'number' ? json.Mn_Nm : null;
    alarmCfg.defs = defs;
    const lowest = (q, sev) => {
      const t = defs.filter((d) => d.quantity === q && d.severity === sev && d.direction === 'high')
        .map((d) => d.threshold).filter(Number.isFinite);
      return t.length ? Math.min(...t) : null;
    };
    for (const [k, shaft] of [['in', 'shaft_in'], ['out', 'shaft_out']]) {
      for (const fig of ['pp', 'rms']) {
        const w = lowest(`${shaft}_${fig}`, 'warning');
        const c = lowest(`${shaft}_${fig}`, 'critical');
        LIMITS[k][fig] = w == null && c == null ? null : [w ?? c, c ?? Infinity];
      }
      const band = LIMITS[k].pp;
      alarmCfg.ppBand[k] = band && alarmCfg.Mn ? band[0] * alarmCfg.Mn : null;
    }
  } catch (e) {
    setText($('alarms-status'), `alarm definitions: ${e.message}`);
  }
  hints();
  if (latest) renderStatus(latest);
  for (const { u } of live.charts) u.redraw();
}

const STATE_TEXT = {
  active_unacked: 'active, unacknowledged', active_acked: 'active, acknowledged',
  cleared_unacked: 'cleared, unacknowledged', shelved: 'shelved', normal: 'normal',
};
const als = { busy: false, again: false, list: [] };

function alarmValue(a) {
  const unit = a.unit === 'Mn' ? ' M<sub>n</sub>' : a.unit === 'pct' ? ' %' : a.unit === 'rad' ? ' rad' : '';
  const nm = (v) => (typeof v === 'number' && a.unit === 'Mn' ? ` (${fmt(v, 0)} N m)` : '');
  const cmp = a.direction === 'low' ? '<' : '>';
  if (a.unit === 'per_h') return `${fmtSci(a.value, 3)} per hour ${cmp} ${fmtSci(a.threshold, 3)} per hour`; // Miner damage rates: ~1e-35
  return `${fmt(a.value, 2)}${unit}${nm(a.value_Nm)} ${cmp} ${fmt(a.threshold, 2)}${unit}${nm(a.threshold_Nm)}`;
}

function renderAlarms() {
  const shown = als.list.filter((a) => a.state !== 'normal');
  const items = shown.map((a) => {
    const li = document.createElement('li');
    li.dataset.alarm = a.id;
    li.dataset.state = a.state;
    li.dataset.level = a.state === 'shelved' ? 'none'
      : a.state === 'cleared_unacked' ? 'ok' : a.severity === 'critical' ? 'bad' : 'warn';
    const head = document.createElement('div');
    head.className = 'alarm-head';
    const name = document.createElement('strong');
    name.textContent = a.id;
    const sev = document.createElement('span');
    sev.className = 'badge';
    sev.dataset.level = a.severity === 'critical' ? 'bad' : 'warn';
    sev.textContent = a.severity;
    head.append(name, sev);
    const st = document.createElement('p');
    st.className = 'alarm-state';
    const when = a.state === 'cleared_unacked' ? a.cleared_t : a.state === 'shelved' ? a.since : a.raised_t;
    st.textContent = `${STATE_TEXT[a.state] || a.state} · since ${fmtClock(when ?? a.since)}`;
    const val = document.createElement('p');
    val.className = 'alarm-value';
    if (a.state === 'shelved') val.textContent = `until ${fmtClock(a.shelved_until)} by ${a.shelved_by || '—'}`;
    else val.innerHTML = `${a.quantity}: ${alarmValue(a)}`; // numbers and our unit markup only
    li.append(head, st, val);
    if (a.acked_by && a.state === 'active_acked') {
      const by = document.createElement('p');
      by.className = 'hint';
      by.textContent = `acknowledged by ${a.acked_by} at ${fmtClock(a.acked_t)}`;
      li.append(by);
    }
    if (a.unacknowledged) {
      const b = document.createElement('button');
      b.type = 'button';
      b.className = 'ack';
      b.textContent = 'Acknowledge';
      b.setAttribute('aria-label', `Acknowledge ${a.id}`);
      b.addEventListener('click', () => ackAlarm(a.id, b));
      head.append(b);
    }
    return li;
  });
  if (!items.length) {
    const li = document.createElement('li');
    li.className = 'none';
    li.textContent = als.list.length ? 'No active alarms' : '—';
    items.push(li);
  }
  $('alarms').replaceChildren(...items);
  const active = shown.filter((a) => a.active);
  const unacked = shown.filter((a) => a.unacknowledged).length;
  setText(el['alarm-count'], shown.length ? `${active.length} active · ${unacked} to acknowledge` : '');
  setLevel(el['alarm-count'], active.some((a) => a.severity === 'critical') ? 'bad'
    : active.length ? 'warn' : unacked ? 'ok' : 'none');
}

async function refreshAlarms() {
  if (als.busy) { als.again = true; return; }
  als.busy = true;
  try {
    do {
      als.again = false;
      const { json } = await request(`${API}/alarms`);
      als.list = json && Array.isArray(json.alarms) ? json.alarms : [];
      renderAlarms();
    } while (als.again);
  } catch (e) {
    setText($('alarms-status'), `alarms: ${e.message}`);
  } finally {
    als.busy = false;
  }
}

async function ackAlarm(id, button) {
  const status = $('alarms-status');
  if (!token()) {
    setText(status, 'type a token (rw) under Setpoints › Bearer token to acknowledge');
    $('token').focus();
    return;
  }
  button.disabled = true;
  try {
    await request(`${API}/alarms/${encodeURIComponent(id)}/ack`, {
      method: 'POST', headers: { Authorization: `Bearer ${token()}` },
    });
    setText(status, `${id} acknowledged`);
  } catch (e) {
    setText(status, e.status === 401 ? `${e.message} (401: missing or unknown token)`
      : e.status === 403 ? `${e.message} (403: this token may only read)` : e.message);
    button.disabled = false;
  }
  refreshAlarms();
  pollEvents();
}

// The p-p warning threshold drawn on the torque chart: a band of that height
// centred on each trace's mean over the window (a trace that leaves its band
// on both sides within a second has a p-p above the threshold).
function drawBands(u) {
  const ctx = u.ctx;
  ctx.save();
  ctx.setLineDash([6, 4]);
  ctx.lineWidth = 1;
  ctx.font = `${Math.round(11 * devicePixelRatio)}px system-ui, sans-serif`;
  ctx.textAlign = 'left'; // uPlot leaves its axis labels' alignment set
  ctx.textBaseline = 'bottom';
  for (const k of ['in', 'out']) {
    const i = MEAN_IDX[k];
    const h = alarmCfg.ppBand[k];
    const d = u.data[i] ? u.data[i].filter((v) => v != null) : [];
    if (!h || !d.length || !u.series[i].show) continue;
    const mean = d.reduce((a, b) => a + b, 0) / d.length;
    ctx.strokeStyle = k === 'in' ? C.in : C.out;
    ctx.fillStyle = ctx.strokeStyle;
    for (const y of [mean - h / 2, mean + h / 2]) {
      const py = u.valToPos(y, 'y', true);
      if (py < u.bbox.top || py > u.bbox.top + u.bbox.height) continue;
      ctx.beginPath();
      ctx.moveTo(u.bbox.left, py);
      ctx.lineTo(u.bbox.left + u.bbox.width, py);
      ctx.stroke();
    }
    const top = u.valToPos(mean + h / 2, 'y', true);
    if (top >= u.bbox.top + 12) ctx.fillText(`${k} p-p alarm > ${fmt(h, 0)} N m`, u.bbox.left + 6, top - 4);
  }
  ctx.restore();
}

async function main() {
  if (!globalThis.uPlot) {
    const p = document.createElement('p');
    p.className = 'banner';
    p.dataset.level = 'bad';
    p.textContent = 'uPlot.iife.min.js did not load: the charts are off (build the dashboard with scripts/web.sh).';
    document.body.prepend(p);
  }
  hints();
  if (globalThis.uPlot) initLiveCharts();
  initHistory();
  initSpectrum();
  initFatigue();
  initCmHistory();
  initSetpoints();
  $('reconnect').addEventListener('click', () => { stream.attempt = 0; connect(); });
  requestAnimationFrame(frame);

  // a first picture before the stream's first event
  request(`${API}/status`).then(({ json }) => { if (!latest) onStatus(json); }).catch(() => {});
  connect();
  setInterval(watchdog, 1000);
  loadSetpoints();
  loadAlarmConfig();
  refreshAlarms();
  setInterval(() => { if (!document.hidden) refreshAlarms(); }, ALARMS_POLL_MS);
  pollEvents();
  setInterval(() => { if (!document.hidden) pollEvents(); }, EVENTS_POLL_MS);
  await loadChannels();
  if (globalThis.uPlot) {
    // history needs the daemon's clock (status.time); wait briefly for it
    const t0 = performance.now();
    while (!latest && performance.now() - t0 < 2000) await new Promise((r) => setTimeout(r, 100));
    loadHistory();
  }
}

main();
