// zeppelin_swarm live view: a Foxglove WebSocket protocol client (subprotocol foxglove.sdk.v1)
// that draws the /view/state snapshots of `zeppelin-swarm view` on canvases and calls the
// view's /all/... services. Plain JavaScript, no build step, no library (docs/view.md).
'use strict';

const COLORS = ['#1f77b4', '#d62728', '#2ca02c', '#9467bd', '#ff7f0e', '#17becf', '#8c564b', '#e377c2'];
const view = { snapshot: null, drawn: {}, frames: 0, services: {}, calls: {}, nextId: 1, ws: null };
window.zsView = view;   // read by the browser test: the drawn agents and the last snapshot

const decoder = new TextDecoder();
const encoder = new TextEncoder();

function setConn(text, ok) {
  const el = document.getElementById('conn');
  el.textContent = text;
  el.className = ok ? 'ok' : 'bad';
}

function answer(text, ok) {
  const el = document.getElementById('answer');
  el.textContent = text;
  el.className = ok ? '' : 'refused';
}

async function connect() {
  let cfg;
  try {
    cfg = await (await fetch('config.json', { cache: 'no-store' })).json();
  } catch (e) {
    setConn('view server not reachable, retrying', false);
    setTimeout(connect, 1000);
    return;
  }
  const ws = new WebSocket(`ws://${location.hostname}:${cfg.foxglove_port}`, ['foxglove.sdk.v1']);
  ws.binaryType = 'arraybuffer';
  view.ws = ws;
  view.services = {};
  ws.onopen = () => setConn('live', true);
  ws.onclose = () => {                       // the view stopped or restarted: try again
    setConn('disconnected, reconnecting', false);
    for (const id in view.calls) { view.calls[id]({ success: false, message: 'connection lost' }); }
    view.calls = {};
    setTimeout(connect, 1000);
  };
  ws.onmessage = (ev) => (typeof ev.data === 'string' ? onText(ws, JSON.parse(ev.data)) : onBinary(ev.data));
}

function onText(ws, msg) {
  if (msg.op === 'advertise') {
    const subs = msg.channels.filter((c) => c.topic === '/view/state').map((c) => ({ id: view.nextId++, channelId: c.id }));
    if (subs.length) { ws.send(JSON.stringify({ op: 'subscribe', subscriptions: subs })); }
  } else if (msg.op === 'advertiseServices') {
    for (const s of msg.services) { view.services[s.name] = s.id; }
  } else if (msg.op === 'serviceCallFailure') {
    const cb = view.calls[msg.callId];
    delete view.calls[msg.callId];
    if (cb) { cb({ success: false, message: msg.message }); }
  }
}

function onBinary(buf) {
  const dv = new DataView(buf);
  const op = dv.getUint8(0);
  if (op === 1) {                            // messageData: subscription, log time, payload
    // keep only the newest: a page that falls behind (a busy host) skips frames instead of
    // queueing them, so a service answer behind them is not delayed
    view.raw = buf;
    view.received = (view.received || 0) + 1;
    if (!view.pending) {
      view.pending = true;
      setTimeout(() => {
        view.pending = false;
        view.snapshot = JSON.parse(decoder.decode(new Uint8Array(view.raw, 13)));
        view.frames += 1;
        render(view.snapshot);
      }, 0);
    }
  } else if (op === 3) {                     // serviceCallResponse
    const callId = dv.getUint32(5, true);
    const encLen = dv.getUint32(9, true);
    const cb = view.calls[callId];
    delete view.calls[callId];
    if (cb) { cb(JSON.parse(decoder.decode(new Uint8Array(buf, 13 + encLen)))); }
  }
}

function callService(name, request) {
  return new Promise((resolve) => {
    const ws = view.ws;
    if (!ws || ws.readyState !== WebSocket.OPEN || !(name in view.services)) {
      resolve({ success: false, message: `${name}: not connected to the view` });
      return;
    }
    const callId = view.nextId++;
    view.calls[callId] = resolve;
    const enc = encoder.encode('json');
    const payload = encoder.encode(JSON.stringify(request));
    const buf = new Uint8Array(13 + enc.length + payload.length);
    const dv = new DataView(buf.buffer);
    dv.setUint8(0, 2);
    dv.setUint32(1, view.services[name], true);
    dv.setUint32(5, callId, true);
    dv.setUint32(9, enc.length, true);
    buf.set(enc, 13);
    buf.set(payload, 13 + enc.length);
    ws.send(buf);
  });
}

for (const btn of document.querySelectorAll('button[data-service]')) {
  btn.addEventListener('click', async () => {
    const name = btn.dataset.service;
    const req = name === '/all/takeoff' ? { height: parseFloat(document.getElementById('height').value) } : {};
    answer(`${name}: called…`, true);
    const r = await callService(name, req);
    answer(`${name}: ${r.success ? 'ok' : 'refused'}: ${r.message}`, r.success);
  });
}

// -- drawing -----------------------------------------------------------------------------
function bounds(s) {
  if (s.area) { return { lo: s.area[0], hi: s.area[1] }; }
  const pts = [];
  for (const o of s.obstacles) { pts.push(...o); }
  for (const a of s.agents) { if (a.p) { pts.push(a.p); pts.push(...(a.trail || [])); } }
  if (s.targets) { pts.push(...s.targets); }
  if (!pts.length) { return { lo: [-1, -1], hi: [1, 1] }; }
  const lo = [Math.min(...pts.map((p) => p[0])) - 0.5, Math.min(...pts.map((p) => p[1])) - 0.5];
  const hi = [Math.max(...pts.map((p) => p[0])) + 0.5, Math.max(...pts.map((p) => p[1])) + 0.5];
  return { lo, hi };
}

function transform(canvas, b) {
  const pad = 20;
  const k = Math.min((canvas.width - 2 * pad) / (b.hi[0] - b.lo[0]), (canvas.height - 2 * pad) / (b.hi[1] - b.lo[1]));
  return { k, x: (p) => pad + (p[0] - b.lo[0]) * k, y: (p) => canvas.height - pad - (p[1] - b.lo[1]) * k };
}

function poly(ctx, T, pts, close) {
  ctx.beginPath();
  pts.forEach((p, i) => (i ? ctx.lineTo(T.x(p), T.y(p)) : ctx.moveTo(T.x(p), T.y(p))));
  if (close) { ctx.closePath(); }
}

function circle(ctx, T, p, r) {
  ctx.beginPath();
  ctx.arc(T.x(p), T.y(p), Math.max(r * T.k, 2), 0, 2 * Math.PI);
}

function drawMap(s) {
  const canvas = document.getElementById('map');
  const ctx = canvas.getContext('2d');
  ctx.clearRect(0, 0, canvas.width, canvas.height);
  const b = bounds(s);
  const T = transform(canvas, b);
  ctx.strokeStyle = '#555';
  ctx.lineWidth = 1;
  ctx.strokeRect(T.x(b.lo), T.y(b.hi), (b.hi[0] - b.lo[0]) * T.k, (b.hi[1] - b.lo[1]) * T.k);
  ctx.fillStyle = '#999';
  for (const o of s.obstacles) { if (o && o.length) { poly(ctx, T, o, true); ctx.fill(); } }
  if (s.common_region) {
    ctx.fillStyle = 'rgba(140,90,204,0.10)'; ctx.strokeStyle = '#8c5acc'; ctx.lineWidth = 2;
    poly(ctx, T, s.common_region, true); ctx.fill(); ctx.stroke();
  }
  if (s.leader_path) {
    ctx.strokeStyle = '#e08019'; ctx.lineWidth = 2;
    poly(ctx, T, s.leader_path, false); ctx.stroke();
  }
  if (s.slots) {
    ctx.strokeStyle = '#3366ff'; ctx.lineWidth = 1; ctx.setLineDash([4, 3]);
    for (const p of s.slots) { circle(ctx, T, p, s.agent_radius); ctx.stroke(); }
    ctx.setLineDash([]);
  }
  if (s.targets) {
    s.targets.forEach((p, k) => {
      const done = s.reached && s.reached[k] !== null && s.reached[k] !== undefined;
      ctx.fillStyle = done ? '#1a9933' : '#b8a000';
      ctx.beginPath(); ctx.rect(T.x(p) - 5, T.y(p) - 5, 10, 10); ctx.fill();
      ctx.fillText(`T${k + 1}${done ? ' ✓' : ''}`, T.x(p) + 7, T.y(p) + 4);
    });
  }
  const drawn = {};
  s.agents.forEach((a) => {
    if (!a.p) { return; }
    const color = COLORS[(a.id - 1) % COLORS.length];
    const bad = a.lost || a.stale;
    if (a.trail && a.trail.length > 1) {
      ctx.strokeStyle = color; ctx.globalAlpha = 0.5; ctx.lineWidth = 1.5;
      poly(ctx, T, a.trail, false); ctx.stroke(); ctx.globalAlpha = 1;
    }
    ctx.fillStyle = bad ? 'rgba(220,0,0,0.55)' : color;
    circle(ctx, T, a.p, a.radius); ctx.fill();
    if (bad) { ctx.strokeStyle = '#d00'; ctx.lineWidth = 3; circle(ctx, T, a.p, a.radius + 0.04); ctx.stroke(); }
    ctx.fillStyle = '#000';
    const tag = `uav${a.id} ${a.mode || '–'}${a.formation ? ' ' + a.formation : ''}${a.lost ? ' LOST' : a.stale ? ' STALE' : ''}`;
    ctx.fillText(tag, T.x(a.p) + a.radius * T.k + 3, T.y(a.p) - a.radius * T.k);
    drawn[a.id] = { x: a.p[0], y: a.p[1], px: T.x(a.p), py: T.y(a.p), t: a.t_state, frame: view.frames };
  });
  view.drawn = drawn;
  view.transform = { lo: b.lo, hi: b.hi, k: T.k, width: canvas.width, height: canvas.height };
}

function drawPlot(id, named, limit) {
  const canvas = document.getElementById(id);
  const ctx = canvas.getContext('2d');
  ctx.clearRect(0, 0, canvas.width, canvas.height);
  const all = [];
  for (const pts of Object.values(named)) { for (const q of pts) { if (q[0] !== null && q[1] !== null) { all.push(q); } } }
  if (!all.length) { ctx.fillStyle = '#888'; ctx.fillText('no data', 10, 20); return; }
  let t0 = Math.min(...all.map((q) => q[0])), t1 = Math.max(...all.map((q) => q[0]));
  let v0 = Math.min(...all.map((q) => q[1])), v1 = Math.max(...all.map((q) => q[1]));
  if (limit !== null && limit !== undefined) { v0 = Math.min(v0, limit); v1 = Math.max(v1, limit); }
  if (t1 <= t0) { t1 = t0 + 1; }
  if (v1 <= v0) { v1 = v0 + 1e-3; }
  const L = 44, R = 6, B = 16, Tp = 6, W = canvas.width - L - R, H = canvas.height - B - Tp;
  const X = (t) => L + (t - t0) / (t1 - t0) * W, Y = (v) => Tp + H - (v - v0) / (v1 - v0) * H;
  ctx.strokeStyle = '#999'; ctx.strokeRect(L, Tp, W, H);
  ctx.fillStyle = '#333';
  ctx.fillText(v1.toPrecision(3), 2, Tp + 9); ctx.fillText(v0.toPrecision(3), 2, Tp + H);
  ctx.fillText(`${t0.toFixed(1)} s`, L, canvas.height - 3); ctx.fillText(`${t1.toFixed(1)} s`, L + W - 40, canvas.height - 3);
  if (limit !== null && limit !== undefined) {
    ctx.strokeStyle = '#c00'; ctx.setLineDash([5, 4]);
    ctx.beginPath(); ctx.moveTo(L, Y(limit)); ctx.lineTo(L + W, Y(limit)); ctx.stroke(); ctx.setLineDash([]);
  }
  Object.entries(named).forEach(([name, pts], k) => {
    ctx.strokeStyle = /^\d+$/.test(name) ? COLORS[(parseInt(name, 10) - 1) % COLORS.length] : '#222';
    ctx.lineWidth = 1.5;
    ctx.beginPath();
    let pen = false;
    for (const q of pts) {
      if (q[0] === null || q[1] === null) { pen = false; continue; }
      if (pen) { ctx.lineTo(X(q[0]), Y(q[1])); } else { ctx.moveTo(X(q[0]), Y(q[1])); pen = true; }
    }
    ctx.stroke();
    if (/^\d+$/.test(name)) { ctx.fillStyle = ctx.strokeStyle; ctx.fillText(`uav${name}`, L + W - 44 * (k + 1), Tp + 10); }
  });
}

function drawTable(s) {
  const body = document.querySelector('#agents tbody');
  body.innerHTML = '';
  for (const a of s.agents) {
    const tr = document.createElement('tr');
    if (a.lost) { tr.className = 'lost'; } else if (a.stale) { tr.className = 'stale'; }
    const ops = a.ops ? `${a.ops.state}${a.ops.message ? ' (' + a.ops.message + ')' : ''}` : '–';
    const pos = a.p ? a.p.map((v) => v.toFixed(2)).join(', ') : '–';
    const st = a.lost ? 'LOST' : a.stale ? 'STALE' : 'ok';
    for (const v of [`uav${a.id}`, ops, a.mode || '–', a.formation || '–', a.cycle ?? '–', pos, st]) {
      const td = document.createElement('td'); td.textContent = v; tr.appendChild(td);
    }
    body.appendChild(tr);
  }
  for (const i of s.missing || []) {
    const tr = document.createElement('tr'); tr.className = 'lost';
    for (const v of [`uav${i}`, '–', '–', '–', '–', '–', 'not heard']) { const td = document.createElement('td'); td.textContent = v; tr.appendChild(td); }
    body.appendChild(tr);
  }
}

// -- plots: the history of the last full snapshot plus the newest points of the others --------
function appendPoints(old, pts, span) {
  const last = old.length ? old[old.length - 1][0] : null;
  for (const q of pts) { if (q[0] === null || last === null || q[0] > last) { old.push(q); } }
  const newest = old.length ? old[old.length - 1][0] : null;
  while (newest !== null && old.length && old[0][0] !== null && old[0][0] < newest - span) { old.shift(); }
  return old;
}

function mergePlots(s) {
  if (s.plots_full || !view.plots || view.flights !== s.flights) {
    view.flights = s.flights;
    view.plots = s.plots;                    // whole (a new page or a new flight: the first full one)
    return view.plots;
  }
  const P = view.plots, tail = s.plots, span = s.history_s;
  for (const key of ['ref_error', 'cycle_ms']) {
    for (const [id, pts] of Object.entries(tail[key])) { P[key][id] = appendPoints(P[key][id] || [], pts, span); }
  }
  for (const key of ['separation', 'clearance']) { P[key] = appendPoints(P[key], tail[key], span); }
  P.separation_limit = tail.separation_limit;
  P.cycle_limit_ms = tail.cycle_limit_ms;
  return P;
}

function render(s) {
  document.getElementById('clock').textContent = s.t === null ? 'no data yet'
    : `t = ${s.t.toFixed(1)} s${s.epoch === null ? ' (no mission start heard)' : ''}`;
  const reached = (s.reached || []).filter((x) => x !== null).length;
  const nT = s.targets ? s.targets.length : 0;
  document.getElementById('flight').textContent =
    `targets ${reached}/${nT}${s.paused ? ' · PAUSED' : ''}${s.lost.length ? ' · lost: ' + s.lost.map((i) => 'uav' + i).join(', ') : ''}`;
  drawMap(s);
  drawTable(s);
  const p = mergePlots(s);
  drawPlot('p_err', p.ref_error, null);
  drawPlot('p_sep', { min: p.separation }, p.separation_limit);
  drawPlot('p_clr', { min: p.clearance }, 0);
  drawPlot('p_cyc', p.cycle_ms, p.cycle_limit_ms);
}

connect();
