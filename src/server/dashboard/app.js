// riccati-pnt dashboard: one session's fixes, live over the service's WebSocket or from the
// fixes a report embeds. No library and no network beyond the service itself: every view is
// SVG markup written here (inline <svg> in an HTML document needs no namespace URI).
//
// Live: the session id and token come from the form or the URL fragment
// (#id=<id>&token=<token>); the token travels only in the Authorization header and the
// WebSocket subprotocol list (`bearer.<token>`), never in a URL, and is dropped from the
// address bar (kept in this tab's sessionStorage so a reload reconnects). Gaps — a `lagged`
// notice, a reconnection, fixes committed before the subscription — are filled from
// GET /v1/sessions/{id}/fixes?after=<t>, paging while `more`, de-duplicated by `t`.
'use strict';
(function () {
  const MAX_FIXES = 200000;          // held in the page (a report may hold a whole day at 1 Hz)
  const MAX_EVENTS = 200;
  const SKY_TRAIL = 240;             // fixes of satellite trails on the sky plot
  const PAGE_LIMIT = 1000;
  const SYSTEM_COLOURS = { G: '#16a34a', E: '#2563eb', C: '#dc2626', R: '#ca8a04', J: '#9333ea', I: '#0891b2', S: '#6b7280' };
  const SERIES_COLOURS = ['#2563eb', '#dc2626', '#16a34a', '#9333ea', '#ea580c', '#0891b2', '#4b5563'];
  const VERDICT_COLOURS = { unique: '#16a34a', ambiguous: '#ea580c', coplanar: '#dc2626', insufficient: '#dc2626' };

  const $ = (id) => document.getElementById(id);
  const state = {
    mode: 'live', fixes: [], config: null, id: null, token: null, ws: null, retry: 0,
    retryTimer: null, closedByUser: false, events: [], lagged: 0, missed: 0, filled: 0,
    renderQueued: false, trackFit: 'robust', backfilling: null, generation: 0,
  };

  // ------------------------------------------------------------------------------ helpers
  function esc(s) {
    return String(s).replace(/[&<>"']/g, (c) => ({ '&': '&amp;', '<': '&lt;', '>': '&gt;', '"': '&quot;', "'": '&#39;' }[c]));
  }
  const finite = (v) => typeof v === 'number' && Number.isFinite(v);
  function num(v, digits) {
    if (!finite(v)) return '–';
    const a = Math.abs(v);
    if (a !== 0 && (a >= 1e6 || a < 1e-3)) return v.toExponential(Math.max(1, Math.min(digits, 3)));
    return v.toFixed(digits);
  }
  function quantile(sorted, q) {
    if (!sorted.length) return NaN;
    const i = Math.min(sorted.length - 1, Math.max(0, Math.round((sorted.length - 1) * q)));
    return sorted[i];
  }
  function niceStep(span, count) {
    const raw = span / Math.max(1, count);
    const p = Math.pow(10, Math.floor(Math.log10(raw)));
    const m = raw / p;
    return (m < 1.5 ? 1 : m < 3.5 ? 2 : m < 7.5 ? 5 : 10) * p;
  }
  function ticks(lo, hi, count) {
    if (!(hi > lo)) return [lo];
    const step = niceStep(hi - lo, count);
    const out = [];
    for (let v = Math.ceil(lo / step) * step; v <= hi + step * 1e-9; v += step) out.push(Math.abs(v) < step * 1e-9 ? 0 : v);
    return out;
  }
  function tickLabel(v, span) {
    const a = Math.abs(v);
    if (a !== 0 && (a >= 1e5 || a < 1e-3)) return v.toExponential(1);
    const digits = Math.max(0, Math.min(6, 1 - Math.floor(Math.log10(span || 1))));
    return v.toFixed(digits);
  }
  function elapsed(s) {
    const sign = s < 0 ? '-' : '';
    s = Math.abs(s);
    const h = Math.floor(s / 3600), m = Math.floor((s % 3600) / 60), sec = s % 60;
    if (h > 0) return `${sign}${h}:${String(m).padStart(2, '0')}:${String(Math.floor(sec)).padStart(2, '0')}`;
    if (m > 0) return `${sign}${m}:${sec.toFixed(0).padStart(2, '0')}`;
    return `${sign}${sec.toFixed(sec < 10 ? 1 : 0)} s`;
  }
  // Fix times of Earth-fixed sessions are GPS seconds (since 1980-01-06, no leap seconds).
  function timeLabel(t) {
    if (state.earth && t > 3e8 && t < 5e9) {
      const d = new Date(Date.UTC(1980, 0, 6) + t * 1000);
      return d.toISOString().replace('T', ' ').replace(/\.\d+Z$/, '') + ' GPST';
    }
    return `t = ${num(t, 3)} s`;
  }
  function robustRange(values, pad) {
    const v = values.filter(finite).sort((a, b) => a - b);
    if (!v.length) return null;
    let lo = v[0], hi = v[v.length - 1];
    const qlo = quantile(v, 0.02), qhi = quantile(v, 0.98);
    let clipped = false;
    if (v.length > 20 && hi - lo > 20 * Math.max(qhi - qlo, 1e-12)) {
      const margin = (qhi - qlo) * 0.5 || Math.abs(qhi) * 0.1 || 1;
      lo = Math.max(lo, qlo - margin); hi = Math.min(hi, qhi + margin); clipped = true;
    }
    if (hi === lo) { const d = Math.abs(hi) * 0.1 || 1; lo -= d; hi += d; }
    const p = (hi - lo) * (pad === undefined ? 0.06 : pad);
    return { lo: lo - p, hi: hi + p, clipped };
  }
  // At most ~2 points per pixel column: keep each bucket's first, minimum and maximum.
  function decimate(points, columns) {
    if (points.length <= columns * 3) return points;
    const x0 = points[0][0], x1 = points[points.length - 1][0];
    const width = (x1 - x0) / columns || 1;
    const out = [];
    let bucket = null;
    for (const p of points) {
      const b = Math.floor((p[0] - x0) / width);
      if (!bucket || bucket.b !== b) {
        if (bucket) out.push(...bucket.keep());
        bucket = { b, first: p, min: p, max: p, keep() { return [...new Set([this.first, this.min, this.max])].sort((u, w) => u[0] - w[0]); } };
      } else {
        if (p[1] < bucket.min[1]) bucket.min = p;
        if (p[1] > bucket.max[1]) bucket.max = p;
      }
    }
    if (bucket) out.push(...bucket.keep());
    return out;
  }

  // WGS-84 geodetic latitude/longitude of an ECEF point and the east-north-up rotation there.
  function geodetic(p) {
    const a = 6378137, f = 1 / 298.257223563, e2 = f * (2 - f);
    const r = Math.hypot(p[0], p[1]);
    const lon = Math.atan2(p[1], p[0]);
    let lat = Math.atan2(p[2], r * (1 - e2)), h = 0;
    for (let i = 0; i < 8; i++) {
      const s = Math.sin(lat), n = a / Math.sqrt(1 - e2 * s * s);
      h = Math.abs(Math.cos(lat)) > 1e-9 ? r / Math.cos(lat) - n : Math.abs(p[2]) - n * (1 - e2);
      lat = Math.atan2(p[2], r * (1 - e2 * n / (n + h)));
    }
    return { lat, lon, h };
  }
  function enuFrame(origin) {
    const g = geodetic(origin);
    const sl = Math.sin(g.lat), cl = Math.cos(g.lat), so = Math.sin(g.lon), co = Math.cos(g.lon);
    const R = [[-so, co, 0], [-sl * co, -sl * so, cl], [cl * co, cl * so, sl]];
    return {
      origin, R,
      enu(p) {
        const d = [p[0] - origin[0], p[1] - origin[1], p[2] - origin[2]];
        return R.map((row) => row[0] * d[0] + row[1] * d[1] + row[2] * d[2]);
      },
      rotate(v) { return R.map((row) => row[0] * v[0] + row[1] * v[1] + row[2] * v[2]); },
      // The horizontal 2×2 block of R C Rᵀ.
      horizontal(C) {
        const RC = R.map((row) => [0, 1, 2].map((j) => row[0] * C[0][j] + row[1] * C[1][j] + row[2] * C[2][j]));
        const m = (i, j) => RC[i][0] * R[j][0] + RC[i][1] * R[j][1] + RC[i][2] * R[j][2];
        return [[m(0, 0), m(0, 1)], [m(1, 0), m(1, 1)]];
      },
    };
  }
  function ellipse(C2) {
    const a = C2[0][0], b = C2[0][1], d = C2[1][1];
    const tr = (a + d) / 2, det = Math.sqrt(Math.max(0, ((a - d) / 2) ** 2 + b * b));
    const l1 = Math.max(0, tr + det), l2 = Math.max(0, tr - det);
    return { major: Math.sqrt(l1), minor: Math.sqrt(l2), angle: 0.5 * Math.atan2(2 * b, a - d) };
  }

  // ------------------------------------------------------------------------------ events
  function event(text, level) {
    const stamp = new Date().toISOString().slice(11, 19);
    state.events.push({ text: `${state.mode === 'report' ? '' : stamp + ' '}${text}`, level: level || '' });
    if (state.events.length > MAX_EVENTS) state.events.shift();
    const list = $('events');
    list.innerHTML = state.events.slice().reverse().map((e) => `<li class="${e.level}">${esc(e.text)}</li>`).join('');
  }
  function setStatus(status, text) {
    document.body.dataset.status = status;
    $('status').textContent = text || status;
  }

  // ------------------------------------------------------------------------------ fixes
  function addFixes(fixes) {
    let added = 0;
    const list = state.fixes;
    for (const fix of fixes) {
      if (!fix || !finite(fix.t)) continue;
      const last = list.length ? list[list.length - 1].t : -Infinity;
      if (fix.t > last) { list.push(fix); added++; continue; }
      // Out of order (a gap being filled): binary search, skip duplicates.
      let lo = 0, hi = list.length;
      while (lo < hi) { const mid = (lo + hi) >> 1; if (list[mid].t < fix.t) lo = mid + 1; else hi = mid; }
      if (lo < list.length && list[lo].t === fix.t) continue;
      list.splice(lo, 0, fix); added++;
    }
    if (list.length > MAX_FIXES) list.splice(0, list.length - MAX_FIXES);
    if (added) scheduleRender();
    return added;
  }
  function scheduleRender() {
    if (state.renderQueued) return;
    state.renderQueued = true;
    requestAnimationFrame(() => { state.renderQueued = false; render(); });
  }

  // ------------------------------------------------------------------------------ live
  function authHeaders() { return { Authorization: 'Bearer ' + state.token }; }
  function api(path) { return `/v1/sessions/${encodeURIComponent(state.id)}${path}`; }
  async function getJson(path) {
    const response = await fetch(api(path), { headers: authHeaders(), cache: 'no-store' });
    let body = null;
    try { body = await response.json(); } catch (_) { body = null; }
    if (!response.ok) {
      const code = body && body.error ? body.error.code : response.status;
      const err = new Error(body && body.error ? body.error.message : `HTTP ${response.status}`);
      err.code = code; err.status = response.status;
      throw err;
    }
    return body;
  }
  // Fetch every held fix with t > after (paging), merged into the page.
  async function backfill(after, why) {
    const generation = state.generation;
    let cursor = after, total = 0;
    for (let page = 0; page < 10000; page++) {
      const query = cursor === null || cursor === undefined ? `?limit=${PAGE_LIMIT}` : `?after=${cursor}&limit=${PAGE_LIMIT}`;
      const body = await getJson('/fixes' + query);
      if (generation !== state.generation) return;
      if (page === 0 && cursor !== null && cursor !== undefined && finite(body.oldest_t) && body.oldest_t > cursor && body.fixes.length) {
        event(`history starts at ${timeLabel(body.oldest_t)}: fixes after ${timeLabel(cursor)} and before it are gone`, 'warn');
      }
      total += addFixes(body.fixes);
      if (!body.more || !body.fixes.length) break;
      cursor = body.fixes[body.fixes.length - 1].t;
    }
    state.filled += total;
    if (total) event(`${why}: ${total} fix${total === 1 ? '' : 'es'} fetched with GET …/fixes`);
  }
  function queueBackfill(after, why) {
    const run = () => backfill(after, why).catch((e) => event(`GET …/fixes failed: ${e.message}`, 'bad'));
    state.backfilling = (state.backfilling || Promise.resolve()).then(run);
    return state.backfilling;
  }
  function lastT() { return state.fixes.length ? state.fixes[state.fixes.length - 1].t : null; }

  async function open(id, token) {
    disconnect(true);
    state.generation++;
    Object.assign(state, { id, token, fixes: [], events: [], lagged: 0, missed: 0, filled: 0, retry: 0, closedByUser: false, config: null });
    try { sessionStorage.setItem('riccati-pnt.session', JSON.stringify({ id, token })); } catch (_) { /* private mode */ }
    history.replaceState(null, '', location.pathname + location.search + '#id=' + encodeURIComponent(id));
    $('disconnect-button').hidden = false;
    render();
    setStatus('connecting');
    try {
      const info = await getJson('');
      state.config = info.config;
      configure();
      event(`session ${id}: ${info.config.model}, ${info.config.dimension}-D, ${info.counters.epochs} epochs so far`);
    } catch (e) {
      setStatus('failed', e.status === 404 ? 'not found' : 'failed');
      event(e.status === 404 ? 'no such session, or a wrong token' : `cannot open the session: ${e.message}`, 'bad');
      return;
    }
    connect();
  }
  function connect() {
    const generation = state.generation;
    const scheme = location.protocol === 'https:' ? 'wss:' : 'ws:';
    const ws = new WebSocket(`${scheme}//${location.host}${api('/stream')}`, ['riccati-pnt.v1', 'bearer.' + state.token]);
    state.ws = ws;
    setStatus(state.retry ? 'reconnecting' : 'connecting');
    ws.onmessage = (message) => {
      if (generation !== state.generation) return;
      let m;
      try { m = JSON.parse(message.data); } catch (_) { event('a message that is not JSON', 'bad'); return; }
      switch (m.type) {
        case 'subscribed': {
          state.retry = 0;
          setStatus('live');
          event(`subscribed (session's last t: ${m.last_t === null ? 'none' : timeLabel(m.last_t)})`);
          const have = lastT();
          if (m.last_t !== null && (have === null || have < m.last_t)) queueBackfill(have, have === null ? 'history' : 'gap while disconnected');
          break;
        }
        case 'fix': addFixes([m.fix]); break;
        case 'fixes': addFixes(m.fixes); break;
        case 'lagged':
          state.lagged++; state.missed += m.missed;
          event(`lagged: ${m.missed} fixes dropped for this page; refetching after ${m.resync_from_t === null ? 'the start' : timeLabel(m.resync_from_t)}`, 'warn');
          queueBackfill(m.resync_from_t === null ? null : m.resync_from_t, 'lag filled');
          break;
        case 'error': event(`server: ${m.error.code}: ${m.error.message}`, 'bad'); break;
        default: event(`unknown message ${m.type}`, 'warn');
      }
    };
    ws.onclose = (e) => {
      if (generation !== state.generation || state.ws !== ws) return;
      state.ws = null;
      if (state.closedByUser) { setStatus('closed'); return; }
      if (e.code === 1000) { setStatus('closed', 'deleted'); event('the session was deleted', 'bad'); return; }
      const delay = Math.min(30, 2 ** Math.min(state.retry, 5));
      state.retry++;
      setStatus('reconnecting');
      event(`socket closed (${e.code}${e.reason ? ' ' + e.reason : ''}); reconnecting in ${delay} s`, 'warn');
      state.retryTimer = setTimeout(() => reconnect(generation), delay * 1000);
    };
  }
  async function reconnect(generation) {
    if (generation !== state.generation) return;
    try {
      await getJson('');
    } catch (e) {
      if (e.status === 404) { setStatus('closed', 'gone'); event('the session is gone (deleted, or the server restarted)', 'bad'); return; }
      const delay = Math.min(30, 2 ** Math.min(state.retry, 5));
      state.retry++;
      state.retryTimer = setTimeout(() => reconnect(generation), delay * 1000);
      return;
    }
    connect();
  }
  function disconnect(silent) {
    state.closedByUser = true;
    clearTimeout(state.retryTimer);
    if (state.ws) { try { state.ws.close(1000); } catch (_) { /* closing */ } state.ws = null; }
    if (!silent) { setStatus('closed'); event('closed'); $('disconnect-button').hidden = true; }
  }

  // ------------------------------------------------------------------------------ config
  function configure() {
    const c = state.config || {};
    const reference = c.output && Array.isArray(c.output.reference_position) ? c.output.reference_position : null;
    state.reference = reference;
    state.earth = c.model === 'clock_bias' && c.dimension === 3 && c.frame !== 'local';
  }

  // ------------------------------------------------------------------------------ render
  function render() {
    const fixes = state.fixes;
    const last = fixes[fixes.length - 1];
    if (last && last.geodetic) state.earth = true;
    if (last && !last.geodetic && state.config && state.config.frame !== 'ecef') state.earth = false;
    document.body.dataset.fixCount = String(fixes.length);
    $('fix-count').textContent = String(fixes.length);
    $('last-time').textContent = last ? timeLabel(last.t) : '–';
    renderLast(last);
    renderFlags(last);
    renderTrack();
    renderSky();
    renderResiduals(last);
    renderSeries();
  }

  function renderLast(fix) {
    if (!fix) {
      for (const id of ['last-position', 'last-height', 'last-sigma', 'last-enu', 'last-clock', 'last-satellites']) $(id).textContent = '–';
      return;
    }
    const g = fix.geodetic;
    if (g) {
      $('last-position').textContent = `${g.latitude_deg.toFixed(7)}° ${g.latitude_deg >= 0 ? 'N' : 'S'}, ${g.longitude_deg.toFixed(7)}° ${g.longitude_deg >= 0 ? 'E' : 'W'}`;
      $('last-height').textContent = `${g.height_m.toFixed(2)} m ellipsoidal` + (finite(g.height_msl_m) ? `, ${g.height_msl_m.toFixed(2)} m MSL` : '');
    } else {
      $('last-position').textContent = fix.position.map((v) => v.toFixed(3)).join(', ') + ' m';
      $('last-height').textContent = '–';
    }
    const s = fix.sigma || {};
    $('last-sigma').textContent = Array.isArray(s.position) ? s.position.map((v) => num(v, 3)).join(', ') + ' m' + (finite(s.clock_bias) ? `; clock ${num(s.clock_bias, 3)} m` : '') : '–';
    const e = fix.enu_error;
    $('last-enu').textContent = e ? `E ${e.east.toFixed(3)}, N ${e.north.toFixed(3)}, U ${e.up.toFixed(3)} m (horizontal ${e.horizontal.toFixed(3)} m)` : '–';
    let clock = `bias ${num(fix.clock_bias, 3)} m` + (finite(fix.clock_drift) ? `, drift ${num(fix.clock_drift, 4)} m/s` : '');
    if (fix.inter_system_biases && typeof fix.inter_system_biases === 'object') {
      for (const [k, v] of Object.entries(fix.inter_system_biases)) {
        if (v && finite(v.bias)) clock += `; ${k} ${num(v.bias, 3)}${finite(v.sigma) ? ' ± ' + num(v.sigma, 3) : ''} m`;
      }
    }
    $('last-clock').textContent = clock;
    const hasVelocity = Array.isArray(fix.velocity);
    $('last-velocity').hidden = $('last-velocity-label').hidden = !hasVelocity;
    if (hasVelocity) {
      let v = fix.velocity, names = ['x', 'y', 'z'];
      if (v.length === 3 && fix.geodetic) { v = enuFrame(fix.position).rotate(v); names = ['E', 'N', 'U']; }
      const speed = Math.hypot(...v.slice(0, Math.min(2, v.length)));
      const sv = fix.sigma && Array.isArray(fix.sigma.velocity) ? ` (1σ ${fix.sigma.velocity.map((x) => num(x, 3)).join(', ')})` : '';
      $('last-velocity').textContent = v.map((x, i) => `${names[i]} ${num(x, 3)}`).join(', ') + ` m/s; ground speed ${num(speed, 3)} m/s` + sv;
    }
    const used = (fix.satellites_used || []).length, excluded = (fix.satellites_excluded || []).length;
    $('last-satellites').textContent = `${used} used` + (excluded ? `, ${excluded} excluded (${fix.satellites_excluded.join(' ')})` : '');
  }

  function flag(text, level, title) {
    return `<span class="flag ${level || ''}"${title ? ` title="${esc(title)}"` : ''}>${esc(text)}</span>`;
  }
  function renderFlags(fix) {
    const out = [];
    if (!fix) { $('flags').innerHTML = '<span class="empty">no fix yet</span>'; return; }
    const d = fix.diagnostics || {};
    out.push(flag(`stage: ${fix.stage}`, fix.stage === 'refined' ? 'good' : '', 'which stage produced the fix'));
    if (typeof fix.quality === 'string') {
      const level = { refined: 'good', riccati: '', predicted: 'warn', not_applied: 'bad' }[fix.quality];
      out.push(flag(`quality: ${fix.quality}`, level === undefined ? 'warn' : level));
    }
    const applied = typeof fix.applied === 'boolean' ? fix.applied : d.refinement ? d.refinement.applied : undefined;
    if (applied !== undefined) out.push(flag(applied ? 'applied' : 'not applied', applied ? 'good' : 'bad', 'whether the epoch was applied'));
    const need = (fix.position || []).length + 1;
    const used = (fix.satellites_used || []).length;
    if (used < need) out.push(flag(`coasting: ${used} satellites (< ${need})`, 'bad'));
    if (d.uniqueness) {
      const u = d.uniqueness;
      out.push(flag(`uniqueness: ${u.verdict}`, u.verdict === 'unique' ? 'good' : u.verdict === 'ambiguous' ? 'warn' : 'bad', `margin ${num(u.margin, 3)} m, rank ${u.rank}${u.criteria_agree ? '' : ', criteria disagree'}`));
      if (!u.criteria_agree) out.push(flag('uniqueness criteria disagree', 'warn'));
    }
    if (d.excitation) out.push(flag(d.excitation.uniformly_observable ? 'uniformly observable' : 'not uniformly observable', d.excitation.uniformly_observable ? 'good' : 'bad', `${d.excitation.condition}, window ${d.excitation.window_s} s${d.excitation.window_complete ? '' : ' (incomplete)'}`));
    if (d.refinement) {
      const r = d.refinement;
      if (finite(r.nis) && finite(r.nis_gate)) out.push(flag(`NIS ${num(r.nis, 2)} / gate ${num(r.nis_gate, 1)}`, r.nis <= r.nis_gate ? 'good' : 'bad'));
      if (r.resets) out.push(flag(`${r.resets} reset${r.resets === 1 ? '' : 's'}`, 'warn'));
      if (r.clock_reacquisitions) out.push(flag(`${r.clock_reacquisitions} clock re-acquisition${r.clock_reacquisitions === 1 ? '' : 's'}`, 'warn'));
      if (r.exclusions) out.push(flag(`${r.exclusions} satellite-epoch${r.exclusions === 1 ? '' : 's'} excluded`, 'warn'));
    }
    if (d.dop && finite(d.dop.pdop)) out.push(flag(`PDOP ${num(d.dop.pdop, 2)}`, d.dop.pdop < 4 ? 'good' : d.dop.pdop < 8 ? 'warn' : 'bad'));
    if (finite(d.p_condition)) out.push(flag(`cond(P) ${num(d.p_condition, 1)}`, '', 'condition number of the observer\'s P'));
    if (state.lagged) out.push(flag(`lagged ${state.lagged}× (${state.missed} fixes refetched)`, 'warn'));
    if (state.mode === 'live' && state.filled) out.push(flag(`${state.filled} fixes from GET …/fixes`, ''));
    $('flags').innerHTML = out.join('');
  }

  // ------------------------------------------------------------------------------ track
  function trackPoints() {
    const fixes = state.fixes;
    if (!fixes.length) return null;
    const dim = fixes[fixes.length - 1].position.length;
    if (state.earth && dim === 3) {
      let origin = state.reference, label = 'east / north of the reference point (m)';
      if (!origin) {
        const recent = fixes.slice(-Math.min(fixes.length, 500));
        const med = (k) => quantile(recent.map((f) => f.position[k]).sort((a, b) => a - b), 0.5);
        origin = [med(0), med(1), med(2)];
        label = 'east / north of the median fix (m)';
      }
      const frame = enuFrame(origin);
      return { frame, label, points: fixes.map((f) => { const e = frame.enu(f.position); return [e[0], e[1], f]; }) };
    }
    return { frame: null, label: 'x / y, local frame (m)', points: fixes.map((f) => [f.position[0], f.position[1], f]) };
  }

  function renderTrack() {
    const box = $('track');
    const W = 560, H = 560, M = { l: 62, r: 14, t: 12, b: 40 };
    const data = trackPoints();
    $('track-frame').textContent = data ? data.label : '';
    if (!data) { box.innerHTML = '<div class="empty">no fix yet</div>'; $('track-legend').innerHTML = ''; return; }
    const pts = data.points;
    const last = pts[pts.length - 1];
    // Error circles about the reference point: CEP (50%) and R95 of the horizontal errors.
    const horizontal = state.reference ? state.fixes.map((f) => f.enu_error ? f.enu_error.horizontal : NaN).filter(finite).sort((a, b) => a - b) : [];
    const cep = horizontal.length ? quantile(horizontal, 0.5) : NaN, r95 = horizontal.length ? quantile(horizontal, 0.95) : NaN;
    // The latest fix's 1σ ellipse (horizontal block of the covariance in east/north).
    let ell = null;
    const lf = last[2];
    if (data.frame && Array.isArray(lf.covariance) && lf.covariance.length === 3) ell = ellipse(data.frame.horizontal(lf.covariance));
    else if (data.frame && lf.sigma && Array.isArray(lf.sigma.position) && lf.sigma.position.length === 3) {
      const s = lf.sigma.position;
      ell = ellipse(data.frame.horizontal([[s[0] * s[0], 0, 0], [0, s[1] * s[1], 0], [0, 0, s[2] * s[2]]]));
    } else if (lf.sigma && Array.isArray(lf.sigma.position) && lf.sigma.position.length >= 2) {
      ell = { major: lf.sigma.position[0], minor: lf.sigma.position[1], angle: 0 };
    }
    // Extent: robust (95% of fixes), all, or the last 50; always the latest fix and circles.
    let chosen = pts;
    if (state.trackFit === 'recent') chosen = pts.slice(-50);
    let radius;
    let centre = [0, 0];
    if (state.trackFit === 'robust') {
      const es = chosen.map((p) => p[0]).sort((a, b) => a - b), ns = chosen.map((p) => p[1]).sort((a, b) => a - b);
      centre = [quantile(es, 0.5), quantile(ns, 0.5)];
      const d = chosen.map((p) => Math.hypot(p[0] - centre[0], p[1] - centre[1])).sort((a, b) => a - b);
      radius = quantile(d, 0.95) * 1.25;
      radius = Math.max(radius, Math.hypot(last[0] - centre[0], last[1] - centre[1]) * 1.1);
    } else {
      // Loops, not Math.min(...xs): a day of fixes is too many arguments for a call.
      const lo = [Infinity, Infinity], hi = [-Infinity, -Infinity];
      for (const p of chosen) {
        lo[0] = Math.min(lo[0], p[0]); lo[1] = Math.min(lo[1], p[1]);
        hi[0] = Math.max(hi[0], p[0]); hi[1] = Math.max(hi[1], p[1]);
      }
      centre = [(lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2];
      radius = Math.max(hi[0] - lo[0], hi[1] - lo[1]) / 2 * 1.1;
    }
    if (state.reference && finite(r95) && state.trackFit !== 'recent') radius = Math.max(radius, Math.hypot(centre[0], centre[1]) + r95 * 1.1);
    if (ell && finite(ell.major)) radius = Math.max(radius, Math.hypot(last[0] - centre[0], last[1] - centre[1]) + Math.min(ell.major, radius * 4) * 1.1);
    if (!(radius > 0)) radius = 1;
    const side = Math.min(W - M.l - M.r, H - M.t - M.b);
    const scale = side / (2 * radius);
    const X = (e) => M.l + side / 2 + (e - centre[0]) * scale;
    const Y = (n) => M.t + side / 2 - (n - centre[1]) * scale;
    const inside = (p) => Math.abs(p[0] - centre[0]) <= radius && Math.abs(p[1] - centre[1]) <= radius;
    let out = `<svg viewBox="0 0 ${W} ${H}" role="img" aria-label="track"><defs><clipPath id="track-clip"><rect x="${M.l}" y="${M.t}" width="${side}" height="${side}"/></clipPath></defs>`;
    out += `<rect x="${M.l}" y="${M.t}" width="${side}" height="${side}" fill="#fff" stroke="#d9dce3"/>`;
    const tx = ticks(centre[0] - radius, centre[0] + radius, 6), ty = ticks(centre[1] - radius, centre[1] + radius, 6);
    for (const v of tx) out += `<line x1="${X(v)}" x2="${X(v)}" y1="${M.t}" y2="${M.t + side}" stroke="#eceef2"/><text x="${X(v)}" y="${M.t + side + 14}" text-anchor="middle">${tickLabel(v, 2 * radius)}</text>`;
    for (const v of ty) out += `<line x1="${M.l}" x2="${M.l + side}" y1="${Y(v)}" y2="${Y(v)}" stroke="#eceef2"/><text x="${M.l - 6}" y="${Y(v) + 4}" text-anchor="end">${tickLabel(v, 2 * radius)}</text>`;
    out += `<text class="label" x="${M.l + side / 2}" y="${H - 8}" text-anchor="middle">${state.earth ? 'east (m)' : 'x (m)'}</text>`;
    out += `<text class="label" transform="translate(14 ${M.t + side / 2}) rotate(-90)" text-anchor="middle">${state.earth ? 'north (m)' : 'y (m)'}</text>`;
    out += '<g clip-path="url(#track-clip)">';
    if (state.reference) {
      if (finite(r95)) out += `<circle cx="${X(0)}" cy="${Y(0)}" r="${r95 * scale}" fill="rgba(220,38,38,0.05)" stroke="#dc2626" stroke-dasharray="5 4"/>`;
      if (finite(cep)) out += `<circle cx="${X(0)}" cy="${Y(0)}" r="${cep * scale}" fill="none" stroke="#dc2626"/>`;
    }
    // The path, then the fixes coloured from old (light) to new (dark).
    const visible = decimate(pts.map((p, i) => [i, 0, p]), 4000).map((q) => q[2]);
    const path = visible.filter(inside).map((p) => `${X(p[0]).toFixed(1)},${Y(p[1]).toFixed(1)}`).join(' ');
    out += `<polyline points="${path}" fill="none" stroke="#93c5fd" stroke-width="1"/>`;
    const n = visible.length;
    visible.forEach((p, i) => {
      if (!inside(p)) return;
      const shade = Math.round(200 - 150 * (n > 1 ? i / (n - 1) : 1));
      const stage = p[2].stage === 'refined' ? '' : ' stroke="#ea580c" stroke-width="1"';
      out += `<circle cx="${X(p[0]).toFixed(1)}" cy="${Y(p[1]).toFixed(1)}" r="2.2" fill="rgb(${shade},${shade + 20 > 255 ? 255 : shade + 20},255)"${stage}/>`;
    });
    if (ell && finite(ell.major)) {
      out += `<ellipse cx="${X(last[0])}" cy="${Y(last[1])}" rx="${Math.max(0.5, ell.major * scale)}" ry="${Math.max(0.5, ell.minor * scale)}" transform="rotate(${(-ell.angle * 180 / Math.PI).toFixed(2)} ${X(last[0])} ${Y(last[1])})" fill="rgba(37,99,235,0.12)" stroke="#2563eb"/>`;
    }
    out += `<circle cx="${X(last[0])}" cy="${Y(last[1])}" r="4.5" fill="#1d4ed8" stroke="#fff" stroke-width="1.5"/>`;
    if (state.reference) out += `<path d="M${X(0) - 8},${Y(0)}h16M${X(0)},${Y(0) - 8}v16" stroke="#b91c1c" stroke-width="2"/>`;
    out += '</g>';
    const outside = pts.length - pts.filter(inside).length;
    if (outside) out += `<text x="${M.l + side - 4}" y="${M.t + 14}" text-anchor="end">${outside} fix${outside === 1 ? '' : 'es'} outside</text>`;
    out += `<text x="${M.l + 6}" y="${M.t + 14}">scale ${tickLabel(niceStep(2 * radius, 5), 2 * radius)} m / grid</text>`;
    out += '</svg>';
    box.innerHTML = out;
    const legend = [`<span><i class="dot" style="background:#1d4ed8"></i>latest fix</span>`, `<span><i style="background:#93c5fd"></i>track (${pts.length} fixes)</span>`];
    if (ell && finite(ell.major)) legend.push(`<span><i class="ring" style="border-color:#2563eb"></i>1σ ellipse ${num(ell.major, 2)} × ${num(ell.minor, 2)} m</span>`);
    if (state.reference) {
      legend.push(`<span><i style="background:#b91c1c"></i>reference point</span>`);
      if (finite(cep)) legend.push(`<span><i class="ring" style="border-color:#dc2626"></i>CEP ${num(cep, 2)} m, R95 ${num(r95, 2)} m (dashed)</span>`);
    }
    if (pts.some((p) => p[2].stage !== 'refined')) legend.push(`<span><i class="ring" style="border-color:#ea580c"></i>first-stage fix</span>`);
    $('track-legend').innerHTML = legend.join('');
  }

  // ------------------------------------------------------------------------------ sky
  function renderSky() {
    const box = $('sky');
    const fixes = state.fixes;
    const last = fixes[fixes.length - 1];
    const W = 400, R = 165, cx = W / 2, cy = W / 2;
    const has = last && (last.residuals || []).some((r) => finite(r.elevation_deg));
    if (!has) { box.innerHTML = `<div class="empty">${last ? 'no azimuth/elevation: the session is not in an Earth-fixed frame' : 'no fix yet'}</div>`; return; }
    const at = (az, el) => { const r = R * (90 - Math.max(-5, el)) / 90, a = az * Math.PI / 180; return [cx + r * Math.sin(a), cy - r * Math.cos(a)]; };
    let out = `<svg viewBox="0 0 ${W} ${W}" role="img" aria-label="sky plot">`;
    for (const el of [0, 30, 60]) out += `<circle cx="${cx}" cy="${cy}" r="${R * (90 - el) / 90}" fill="${el === 0 ? '#fff' : 'none'}" stroke="#d9dce3"/><text x="${cx + 3}" y="${cy - R * (90 - el) / 90 + 12}">${el}°</text>`;
    for (let az = 0; az < 360; az += 30) { const p = at(az, 0); out += `<line x1="${cx}" y1="${cy}" x2="${p[0]}" y2="${p[1]}" stroke="#eceef2"/>`; }
    for (const [label, az] of [['N', 0], ['E', 90], ['S', 180], ['W', 270]]) { const p = at(az, -9); out += `<text class="label" x="${p[0]}" y="${p[1] + 4}" text-anchor="middle">${label}</text>`; }
    // Trails over the last fixes.
    const trails = new Map();
    for (const f of fixes.slice(-SKY_TRAIL)) for (const r of f.residuals || []) {
      if (!finite(r.elevation_deg)) continue;
      if (!trails.has(r.id)) trails.set(r.id, []);
      trails.get(r.id).push(at(r.azimuth_deg, r.elevation_deg));
    }
    for (const [id, pts] of trails) {
      if (pts.length > 1) out += `<polyline points="${pts.map((p) => p[0].toFixed(1) + ',' + p[1].toFixed(1)).join(' ')}" fill="none" stroke="${SYSTEM_COLOURS[id[0]] || '#6b7280'}" stroke-opacity="0.35" stroke-width="2"/>`;
    }
    const excluded = new Set(last.satellites_excluded || []);
    const systems = new Set();
    for (const r of last.residuals) {
      if (!finite(r.elevation_deg)) continue;
      const p = at(r.azimuth_deg, r.elevation_deg), colour = SYSTEM_COLOURS[r.id[0]] || '#6b7280';
      systems.add(r.id[0]);
      const x = excluded.has(r.id);
      out += `<g class="sat${x ? ' excluded' : ''}" data-id="${esc(r.id)}"><circle cx="${p[0]}" cy="${p[1]}" r="11" fill="${x ? '#fff' : colour}" stroke="${x ? '#b91c1c' : '#fff'}" stroke-width="${x ? 2.5 : 1.5}"/>`;
      if (x) out += `<path d="M${p[0] - 8},${p[1] - 8}L${p[0] + 8},${p[1] + 8}M${p[0] + 8},${p[1] - 8}L${p[0] - 8},${p[1] + 8}" stroke="#b91c1c" stroke-width="2"/>`;
      out += `<text x="${p[0]}" y="${p[1] + 3.5}" text-anchor="middle" style="fill:${x ? '#b91c1c' : '#fff'};font-size:9px;font-weight:600">${esc(r.id.length > 3 ? r.id.slice(-3) : r.id)}</text></g>`;
    }
    let ly = 16;
    for (const s of [...systems].sort()) { out += `<circle cx="${W - 58}" cy="${ly - 4}" r="5" fill="${SYSTEM_COLOURS[s] || '#6b7280'}"/><text x="${W - 48}" y="${ly}">${esc({ G: 'GPS', E: 'Galileo', C: 'BeiDou', R: 'GLONASS', J: 'QZSS' }[s] || s)}</text>`; ly += 15; }
    if (excluded.size) out += `<text x="6" y="${W - 8}" style="fill:#b91c1c">✕ excluded: ${esc([...excluded].join(' '))}</text>`;
    out += '</svg>';
    box.innerHTML = out;
  }

  // ------------------------------------------------------------------------------ residuals
  function renderResiduals(fix) {
    const box = $('residuals');
    if (!fix || !(fix.residuals || []).length) { box.innerHTML = '<div class="empty">no fix yet</div>'; return; }
    const excluded = new Set(fix.satellites_excluded || []);
    const rows = fix.residuals.slice().sort((a, b) => a.id.localeCompare(b.id));
    const scale = rows.reduce((m, r) => (finite(r.residual) ? Math.max(m, Math.abs(r.residual)) : m), 1e-3);
    const sky = rows.some((r) => finite(r.elevation_deg));
    $('residual-scale').textContent = `latest fix, metres; bars to ±${num(scale, 2)} m`;
    let out = `<table id="residual-table"><thead><tr><th>sat</th>${sky ? '<th>el°</th><th>az°</th>' : ''}<th>innov.</th><th>resid.</th><th></th></tr></thead><tbody>`;
    for (const r of rows) {
      const x = excluded.has(r.id);
      const w = 50 * Math.min(1, Math.abs(r.residual) / scale);
      const left = r.residual < 0 ? 50 - w : 50;
      out += `<tr class="${x ? 'excluded' : ''}" data-id="${esc(r.id)}"><td>${esc(r.id)}</td>`;
      if (sky) out += `<td>${finite(r.elevation_deg) ? r.elevation_deg.toFixed(1) : '–'}</td><td>${finite(r.azimuth_deg) ? r.azimuth_deg.toFixed(1) : '–'}</td>`;
      out += `<td>${num(r.innovation, 3)}</td><td>${num(r.residual, 3)}</td><td class="bar"><svg viewBox="0 0 100 10" preserveAspectRatio="none" style="height:10px"><line x1="50" x2="50" y1="0" y2="10" stroke="#9ca3af"/><rect x="${left}" y="1" width="${w}" height="8" fill="${x ? '#dc2626' : r.residual < 0 ? '#ea580c' : '#2563eb'}"/></svg></td></tr>`;
    }
    out += '</tbody></table>';
    box.innerHTML = out;
  }

  // ------------------------------------------------------------------------------ series
  function series(name, colour, pick) {
    const points = [];
    const t0 = state.fixes.length ? state.fixes[0].t : 0;
    for (const f of state.fixes) { const v = pick(f); if (finite(v)) points.push([f.t - t0, v, f]); }
    return { name, colour, points };
  }
  function chart(spec) {
    const W = 620, H = 190, M = { l: 64, r: 12, t: 8, b: 26 };
    const all = spec.series.filter((s) => s.points.length);
    if (!all.length) return '';
    const fixes = state.fixes;
    const span = fixes.length > 1 ? fixes[fixes.length - 1].t - fixes[0].t : 1;
    const xLo = 0, xHi = Math.max(span, 1e-9);
    const log = !!spec.log;
    const tf = (v) => (log ? Math.log10(v) : v);
    const values = [];
    for (const s of all) for (const p of s.points) if (!log || p[1] > 0) values.push(tf(p[1]));
    const range = robustRange(values, log ? 0.04 : 0.06);
    if (!range) return '';
    const w = W - M.l - M.r, h = H - M.t - M.b;
    const X = (x) => M.l + (x - xLo) / (xHi - xLo) * w;
    const Y = (v) => M.t + h - (Math.min(range.hi, Math.max(range.lo, v)) - range.lo) / (range.hi - range.lo) * h;
    let out = `<svg viewBox="0 0 ${W} ${H}" role="img" aria-label="${esc(spec.title)}">`;
    out += `<rect x="${M.l}" y="${M.t}" width="${w}" height="${h}" fill="#fff" stroke="#d9dce3"/>`;
    // Log axes: decades, or 1-2-5 steps when the range spans less than a couple of decades.
    let yt;
    if (!log) yt = ticks(range.lo, range.hi, 5);
    else if (range.hi - range.lo >= 2) yt = ticks(Math.floor(range.lo), Math.ceil(range.hi), 5).filter((v) => Number.isInteger(Math.round(v * 1e6) / 1e6));
    else {
      yt = [];
      for (let k = Math.floor(range.lo); k <= Math.ceil(range.hi); k++) for (const m of [1, 2, 5]) yt.push(k + Math.log10(m));
    }
    const logLabel = (v) => { const x = Math.pow(10, v); return Math.abs(v - Math.round(v)) < 1e-9 ? '1e' + Math.round(v) : x.toPrecision(1).replace(/e\+?/, 'e'); };
    for (const v of yt) {
      if (v < range.lo || v > range.hi) continue;
      out += `<line x1="${M.l}" x2="${M.l + w}" y1="${Y(v)}" y2="${Y(v)}" stroke="#eceef2"/><text x="${M.l - 5}" y="${Y(v) + 4}" text-anchor="end">${log ? logLabel(v) : tickLabel(v, range.hi - range.lo)}</text>`;
    }
    for (const v of ticks(xLo, xHi, 6)) out += `<line x1="${X(v)}" x2="${X(v)}" y1="${M.t}" y2="${M.t + h}" stroke="#eceef2"/><text x="${X(v)}" y="${H - 9}" text-anchor="middle">${elapsed(v)}</text>`;
    if (spec.bands) out += spec.bands(X, M, h);
    all.forEach((s) => {
      const pts = decimate(s.points.filter((p) => !log || p[1] > 0).map((p) => [p[0], tf(p[1]), p[2]]), w);
      if (s.dots) {
        for (const p of pts) out += `<circle cx="${X(p[0]).toFixed(1)}" cy="${Y(p[1]).toFixed(1)}" r="2.4" fill="${s.dotColour ? s.dotColour(p[2]) : s.colour}"/>`;
      } else {
        out += `<polyline points="${pts.map((p) => X(p[0]).toFixed(1) + ',' + Y(p[1]).toFixed(1)).join(' ')}" fill="none" stroke="${s.colour}" stroke-width="1.5"${s.dash ? ' stroke-dasharray="4 3"' : ''}/>`;
      }
    });
    out += `<line class="cursor" x1="0" x2="0" y1="${M.t}" y2="${M.t + h}" stroke="#111827" stroke-opacity="0" />`;
    out += '</svg>';
    const lastValues = all.map((s) => `<span><i style="background:${s.colour}"></i>${esc(s.name)} ${num(s.points[s.points.length - 1][1], spec.digits || 3)}</span>`).join('');
    return `<div class="chart" data-chart="${esc(spec.id)}"><h4>${esc(spec.title)}${range.clipped ? ' <span>(outliers clipped)</span>' : ''}<span class="readout"></span></h4>${out}<div class="legend">${lastValues}</div></div>`;
  }
  function renderSeries() {
    const box = $('series');
    const fixes = state.fixes;
    if (!fixes.length) { box.innerHTML = '<div class="empty">no fix yet</div>'; $('series-axis').textContent = ''; return; }
    $('series-axis').textContent = `time since ${timeLabel(fixes[0].t)}`;
    const charts = [];
    charts.push({ id: 'clock', title: 'clock bias (m)', series: [series('bias', SERIES_COLOURS[0], (f) => f.clock_bias)] });
    charts.push({ id: 'drift', title: 'clock drift (m/s)', series: [series('drift', SERIES_COLOURS[1], (f) => f.clock_drift)] });
    const letters = new Set();
    for (const f of fixes) if (f.inter_system_biases && typeof f.inter_system_biases === 'object') for (const k of Object.keys(f.inter_system_biases)) letters.add(k);
    if (letters.size) {
      charts.push({ id: 'isb', title: 'inter-system biases (m)', series: [...letters].sort().map((k, i) => series(k, SYSTEM_COLOURS[k] || SERIES_COLOURS[i % SERIES_COLOURS.length], (f) => f.inter_system_biases && f.inter_system_biases[k] ? f.inter_system_biases[k].bias : NaN)) });
    }
    charts.push({ id: 'conditioning', title: 'P: eigenvalues and condition (log)', log: true, series: [
      series('λmax', SERIES_COLOURS[0], (f) => f.diagnostics && f.diagnostics.p_eigen_max),
      series('λmin', SERIES_COLOURS[1], (f) => f.diagnostics && f.diagnostics.p_eigen_min),
      series('cond', SERIES_COLOURS[3], (f) => f.diagnostics && f.diagnostics.p_condition),
    ] });
    const margin = series('margin', '#16a34a', (f) => f.diagnostics && f.diagnostics.uniqueness ? f.diagnostics.uniqueness.margin : NaN);
    margin.dots = true;
    margin.dotColour = (f) => VERDICT_COLOURS[f.diagnostics.uniqueness.verdict] || '#6b7280';
    charts.push({ id: 'uniqueness', title: 'uniqueness margin (m, log; dot colour = verdict)', log: true, series: [margin] });
    charts.push({ id: 'dop', title: 'dilution of precision', digits: 2, series: ['gdop', 'pdop', 'hdop', 'vdop', 'tdop'].map((k, i) => series(k.toUpperCase(), SERIES_COLOURS[i], (f) => f.diagnostics && f.diagnostics.dop ? f.diagnostics.dop[k] : NaN)) });
    charts.push({ id: 'innovation', title: 'innovation RMS (m, log)', log: true, series: [series('RMS', SERIES_COLOURS[4], (f) => f.diagnostics && f.diagnostics.innovation_rms)] });
    charts.push({ id: 'enu', title: 'error to the reference point (m)', series: [
      series('horizontal', SERIES_COLOURS[0], (f) => f.enu_error && f.enu_error.horizontal),
      series('up', SERIES_COLOURS[1], (f) => f.enu_error && f.enu_error.up),
    ] });
    if (fixes.some((f) => Array.isArray(f.velocity))) {
      const v = (k) => (f) => {
        if (!Array.isArray(f.velocity)) return NaN;
        if (f.velocity.length === 3 && f.geodetic) { const frame = enuFrame(f.position); return frame.rotate(f.velocity)[k]; }
        return f.velocity[k];
      };
      charts.push({ id: 'velocity', title: state.earth ? 'velocity east / north / up (m/s)' : 'velocity (m/s)', series: [0, 1, 2].map((k) => series(['east', 'north', 'up'][k], SERIES_COLOURS[k], v(k))) });
    }
    charts.push({ id: 'satellites', title: 'satellites used / excluded', digits: 0, series: [
      series('used', SERIES_COLOURS[2], (f) => (f.satellites_used || []).length),
      series('excluded', SERIES_COLOURS[1], (f) => (f.satellites_excluded || []).length),
    ] });
    box.innerHTML = charts.map(chart).join('');
    for (const node of box.querySelectorAll('.chart')) attachCursor(node);
  }
  function attachCursor(node) {
    const svgNode = node.querySelector('svg');
    const cursor = node.querySelector('.cursor');
    const readout = node.querySelector('.readout');
    const fixes = state.fixes;
    if (!svgNode || !fixes.length) return;
    const W = 620, M = { l: 64, r: 12 };
    const t0 = fixes[0].t, span = Math.max(fixes[fixes.length - 1].t - t0, 1e-9);
    svgNode.addEventListener('mousemove', (e) => {
      const rect = svgNode.getBoundingClientRect();
      const x = (e.clientX - rect.left) / rect.width * W;
      const t = t0 + (x - M.l) / (W - M.l - M.r) * span;
      let lo = 0, hi = fixes.length - 1;
      while (lo < hi) { const mid = (lo + hi) >> 1; if (fixes[mid].t < t) lo = mid + 1; else hi = mid; }
      if (lo > 0 && Math.abs(fixes[lo - 1].t - t) < Math.abs(fixes[lo].t - t)) lo--;
      const f = fixes[lo];
      const px = M.l + (f.t - t0) / span * (W - M.l - M.r);
      cursor.setAttribute('x1', px); cursor.setAttribute('x2', px); cursor.setAttribute('stroke-opacity', '0.4');
      readout.textContent = timeLabel(f.t);
    });
    svgNode.addEventListener('mouseleave', () => { cursor.setAttribute('stroke-opacity', '0'); readout.textContent = ''; });
  }

  // ------------------------------------------------------------------------------ start
  function fragment() {
    const out = {};
    for (const part of location.hash.replace(/^#/, '').split('&')) {
      const i = part.indexOf('=');
      if (i > 0) out[decodeURIComponent(part.slice(0, i))] = decodeURIComponent(part.slice(i + 1));
    }
    return out;
  }
  function start() {
    for (const input of document.querySelectorAll('input[name=track-fit]')) {
      input.addEventListener('change', () => { state.trackFit = input.value; renderTrack(); });
    }
    window.addEventListener('resize', scheduleRender);
    const embedded = JSON.parse($('riccati-report').textContent || 'null');
    if (embedded) {
      state.mode = 'report';
      document.body.dataset.mode = 'report';
      $('connect').hidden = true;
      $('report-title').hidden = false;
      $('report-title').textContent = embedded.title || 'report';
      $('footer-note').textContent = embedded.generator ? `Written by ${embedded.generator}.` : '';
      state.config = embedded.config || null;
      configure();
      setStatus('report');
      addFixes(embedded.fixes || []);
      event(`${(embedded.fixes || []).length} fixes from ${embedded.source || 'the run'}`);
      if (embedded.refusal) event(`stopped: ${embedded.refusal}`, 'bad');
      render();
      return;
    }
    $('connect').addEventListener('submit', (e) => {
      e.preventDefault();
      const id = $('session-id').value.trim(), token = $('session-token').value.trim();
      if (id && token) open(id, token);
    });
    $('disconnect-button').addEventListener('click', () => disconnect(false));
    let { id, token } = fragment();
    if (id && !token) {
      try { const saved = JSON.parse(sessionStorage.getItem('riccati-pnt.session') || 'null'); if (saved && saved.id === id) token = saved.token; } catch (_) { /* none */ }
    }
    render();
    if (id) $('session-id').value = id;
    if (id && token) open(id, token);
    else setStatus('idle', id ? 'token needed' : 'idle');
  }
  window.riccatiDashboard = { state, fixCount: () => state.fixes.length, lastFix: () => state.fixes[state.fixes.length - 1] || null };
  start();
})();
