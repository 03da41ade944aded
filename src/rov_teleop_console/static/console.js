// The operator console page: one WebSocket brings telemetry (JSON text messages) and
// camera frames (binary: 16-byte header, then JPEG). Every value shows its age, counted
// on here between messages, and greys out when older than its group's limit, so a page
// whose server or link froze never looks healthy. Actions are POSTs, each confirmed
// first; the page never sends motion.
'use strict';

const state = {
  groups: {},          // name -> {v, age, stale_after, received (ms, this page's clock)}
  ws: null,
  connected: false,
  lastMessage: 0,
  modes: [],
  frameBusy: false,    // a JPEG is being decoded: newer ones wait, only the newest
  framePending: null,
  frameUrl: null,
  shownTimes: [],
  track: [],
  pendingAction: null,
};
// For tests and benchmarks: when values and frames reached the DOM (ms, epoch).
window.consoleStats = { frames: [], values: [], telemetry: 0, lastFrameSeq: 0 };

const now = () => performance.timeOrigin + performance.now();
const $ = (id) => document.getElementById(id);

function ageOf(name) {
  const g = state.groups[name];
  if (!g) return Infinity;
  return g.age + (now() - g.received) / 1000;
}

function silent() {
  return now() - state.lastMessage > 2500;   // the server sends at least once a second
}

function isStale(name) {
  const g = state.groups[name];
  if (!g || !state.connected || silent()) return true;
  // Latched state (published on change) is stale only while its publisher is gone.
  if (g.stale_after === null) return g.stale;
  return ageOf(name) > g.stale_after;
}

function value(name, key) {
  const g = state.groups[name];
  return g && g.v ? g.v[key] : undefined;
}

function format(el, v) {
  if (v === undefined || v === null) return '–';
  if (el.dataset.b !== undefined) {
    const [yes, no] = el.dataset.b.split(',');
    return v ? yes : no;
  }
  if (typeof v === 'number' && el.dataset.f !== undefined) {
    return v.toFixed(Number(el.dataset.f)) + (el.dataset.u || '');
  }
  return String(v) + (el.dataset.u || '');
}

function setText(el, text) {
  if (el.textContent !== text) el.textContent = text;
}

function renderValues() {
  for (const el of document.querySelectorAll('[data-g][data-k]')) {
    setText(el, format(el, value(el.dataset.g, el.dataset.k)));
    el.classList.toggle('stale', isStale(el.dataset.g));
  }
  const depth = value('depth', 'depth');
  if (depth !== undefined) {
    window.consoleStats.values.push({ key: 'depth', value: depth, t: now() });
    if (window.consoleStats.values.length > 5000) window.consoleStats.values.shift();
  }
  renderSpecial();
}

function renderSpecial() {
  // Engaged / dead-man: the whole banner, impossible to miss.
  const banner = $('banner');
  const engaged = value('engaged', 'engaged');
  const stale = isStale('engaged');
  banner.className = stale ? 'stale' : (engaged ? 'engaged' : 'disengaged');
  setText($('engaged'), stale ? 'ENGAGED: NO DATA' : (engaged ? 'ENGAGED' : 'NOT ENGAGED'));
  $('engaged').classList.toggle('stale', stale);

  const hand = value('gesture', 'hand');
  $('no-hand').classList.toggle('hidden', hand !== false);
  $('no-face').classList.toggle('hidden', value('head', 'face') !== false);
  const handOpen = value('gesture', 'hand_open');
  setText($('hand-open'), hand === false ? 'no hand'
    : (handOpen === undefined ? '–' : handOpen === null ? 'undecided'
      : (handOpen >= 0.5 ? 'OPEN' : 'CLOSED')));
  $('hand-open').classList.toggle('stale', isStale('gesture'));
  $('prob-bar').value = value('gesture', 'probability') || 0;
  $('open-bar').value = value('gesture', 'openness') || 0;

  const armed = value('vehicle', 'armed');
  $('armed').classList.toggle('warn', armed === true);
  $('connected').classList.toggle('bad', value('vehicle', 'connected') === false);
  const fs = value('failsafes', 'active');
  setText($('failsafes'), fs && fs.length ? fs.join(', ') : 'none reported');
  $('failsafes').classList.toggle('bad', !!(fs && fs.length));
  $('failsafes').classList.toggle('stale', !state.connected);
}

function renderAges() {
  for (const el of document.querySelectorAll('[data-age]')) {
    const age = ageOf(el.dataset.age);
    setText(el, Number.isFinite(age) ? age.toFixed(1) + ' s' : 'never');
    el.classList.toggle('stale', isStale(el.dataset.age));
  }
  const quiet = silent();
  const ls = $('link-state');
  if (!state.connected) setText(ls, 'console disconnected');
  else if (quiet) setText(ls, 'console silent');
  else setText(ls, 'console live');
  ls.classList.toggle('bad', !state.connected || quiet);
  const frameAge = state.lastFrameStamp ? Date.now() / 1000 - state.lastFrameStamp : NaN;
  setText($('frame-age'), Number.isFinite(frameAge) ? frameAge.toFixed(2) + ' s' : '–');
  $('camera').classList.toggle('stale', !(frameAge < 1.0));
  $('no-camera').classList.toggle('hidden', frameAge < 1.0);
  const t = now();
  state.shownTimes = state.shownTimes.filter((s) => t - s < 2000);
  setText($('frame-fps'), (state.shownTimes.length / 2).toFixed(1));
  renderSpecial();
  for (const el of document.querySelectorAll('[data-g][data-k]')) {
    el.classList.toggle('stale', isStale(el.dataset.g));
  }
}

function appendLog(list, items, render) {
  const ol = $(list);
  for (const item of items) {
    const li = document.createElement('li');
    render(li, item);
    ol.appendChild(li);
  }
  while (ol.children.length > 200) ol.removeChild(ol.firstChild);
  if (items.length) ol.scrollTop = ol.scrollHeight;
}

const clock = (t) => new Date(t * 1000).toLocaleTimeString();

function onTelemetry(msg) {
  const received = now();
  for (const [name, g] of Object.entries(msg.groups)) {
    state.groups[name] = { ...g, received };
  }
  const s = msg.series || {};
  if (s.log) {
    appendLog('status-log', s.log.items, (li, e) => {
      li.className = e.severity;
      li.textContent = `${clock(e.t)} ${e.source === 'vehicle' ? '' : e.source + ': '}${e.text}`;
    });
  }
  if (s.events) {
    appendLog('events-log', s.events.items, (li, e) => {
      li.textContent = `${clock(e.t)} ${e.text}`;
    });
  }
  if (s.actions) {
    appendLog('actions-log', s.actions.items, (li, e) => {
      li.className = e.ok ? 'ok' : 'fail';
      li.textContent = `${clock(e.t)} ${e.action}: ${e.ok ? 'acknowledged' : 'REFUSED'} — ${e.message}`;
    });
  }
  if (s.track) {
    state.track.push(...s.track.items);
    if (state.track.length > 5000) state.track.splice(0, state.track.length - 5000);
  }
  window.consoleStats.telemetry += 1;
  renderValues();
  drawSim();
}

function onFrame(buffer) {
  if (state.frameBusy) { state.framePending = buffer; return; }
  showFrame(buffer);
}

function showFrame(buffer) {
  const view = new DataView(buffer);
  const seq = view.getUint32(4, true);
  const stamp = view.getFloat64(8, true);
  const url = URL.createObjectURL(new Blob([buffer.slice(16)], { type: 'image/jpeg' }));
  const img = $('camera');
  state.frameBusy = true;
  img.onload = img.onerror = () => {
    const t = now();
    if (state.frameUrl) URL.revokeObjectURL(state.frameUrl);
    state.frameUrl = url;
    state.lastFrameStamp = stamp;
    state.shownTimes.push(t);
    const stats = window.consoleStats;
    stats.lastFrameSeq = seq;
    stats.frames.push({ seq, stamp, shown: t });
    if (stats.frames.length > 5000) stats.frames.shift();
    state.frameBusy = false;
    if (state.framePending) {
      const next = state.framePending;
      state.framePending = null;
      showFrame(next);
    }
  };
  img.src = url;
}

function drawSim() {
  const canvas = $('sim-plot');
  const ctx = canvas.getContext('2d');
  const objects = value('sim_objects', 'objects') || [];
  const x = value('sim_odom', 'x');
  const y = value('sim_odom', 'y');
  const pts = state.track.concat(objects.map((o) => [o[0], o[1]]));
  if (x !== undefined) pts.push([x, y]);
  ctx.clearRect(0, 0, canvas.width, canvas.height);
  if (!pts.length) return;
  let [x0, x1, y0, y1] = [Infinity, -Infinity, Infinity, -Infinity];
  for (const [px, py] of pts) {
    x0 = Math.min(x0, px); x1 = Math.max(x1, px); y0 = Math.min(y0, py); y1 = Math.max(y1, py);
  }
  const span = Math.max(x1 - x0, y1 - y0, 2) * 1.2;
  const cx = (x0 + x1) / 2;
  const cy = (y0 + y1) / 2;
  const k = canvas.width / span;
  // ENU top-down: east right, north up.
  const sx = (px) => canvas.width / 2 + (px - cx) * k;
  const sy = (py) => canvas.height / 2 - (py - cy) * k;
  const stale = isStale('sim_odom');
  ctx.strokeStyle = stale ? '#555' : '#4af';
  ctx.beginPath();
  state.track.forEach(([px, py], i) => (i ? ctx.lineTo(sx(px), sy(py)) : ctx.moveTo(sx(px), sy(py))));
  ctx.stroke();
  // The objects carry no names on ROS (their order is the simulator's parameter), so the
  // one held is the one nearest the vehicle while the simulator says something is held.
  const held = value('sim_grasped', 'held');
  let nearest = -1;
  if (held && x !== undefined) {
    let best = Infinity;
    objects.forEach((o, i) => {
      const d = Math.hypot(o[0] - x, o[1] - y);
      if (d < best) { best = d; nearest = i; }
    });
  }
  objects.forEach((o, i) => {
    ctx.fillStyle = i === nearest ? '#fd3' : '#e74';
    ctx.fillRect(sx(o[0]) - 4, sy(o[1]) - 4, 8, 8);
  });
  if (x !== undefined) {
    const yaw = (value('sim_odom', 'yaw_deg') || 0) * Math.PI / 180;
    ctx.fillStyle = stale ? '#777' : '#fff';
    ctx.beginPath();
    ctx.moveTo(sx(x) + 10 * Math.cos(yaw), sy(y) - 10 * Math.sin(yaw));
    ctx.lineTo(sx(x) + 6 * Math.cos(yaw + 2.5), sy(y) - 6 * Math.sin(yaw + 2.5));
    ctx.lineTo(sx(x) + 6 * Math.cos(yaw - 2.5), sy(y) - 6 * Math.sin(yaw - 2.5));
    ctx.fill();
  }
  ctx.fillStyle = '#9ab';
  ctx.fillText(`${span.toFixed(1)} m across`, 6, canvas.height - 6);
}

function connect() {
  const ws = new WebSocket(`ws://${location.host}/ws`);
  ws.binaryType = 'arraybuffer';
  state.ws = ws;
  ws.onopen = () => { state.connected = true; };
  ws.onmessage = (ev) => {
    state.lastMessage = now();
    if (typeof ev.data === 'string') {
      const msg = JSON.parse(ev.data);
      if (msg.type === 'hello') setModes(msg.modes);
      else if (msg.type === 'telemetry') onTelemetry(msg);
    } else {
      onFrame(ev.data);
    }
  };
  ws.onclose = () => {
    state.connected = false;
    renderAges();
    setTimeout(connect, 1000);
  };
}

function setModes(modes) {
  const select = $('mode-select');
  if (state.modes.join() === modes.join()) return;
  state.modes = modes;
  select.innerHTML = '';
  for (const m of modes) {
    const opt = document.createElement('option');
    opt.value = m;
    opt.textContent = m.toUpperCase();
    select.appendChild(opt);
  }
}

function describe(action) {
  if (action.action === 'mode') return `Change the mode to ${action.mode.toUpperCase()}?`;
  if (action.action === 'arm') return 'ARM the vehicle? The thrusters will respond.';
  if (action.action === 'disarm') return 'DISARM the vehicle?';
  return 'Take the current head pose as neutral?';
}

function ask(action) {
  state.pendingAction = action;
  setText($('confirm-text'), describe(action));
  $('confirm').classList.remove('hidden');
}

async function confirmed() {
  const action = state.pendingAction;
  state.pendingAction = null;
  $('confirm').classList.add('hidden');
  if (!action) return;
  try {
    const response = await fetch('/api/action', {
      method: 'POST', credentials: 'same-origin',
      headers: { 'Content-Type': 'application/json' }, body: JSON.stringify(action),
    });
    const answer = await response.json();
    if (!response.ok) {
      appendLog('actions-log', [answer], (li, e) => {
        li.className = 'fail';
        li.textContent = `${clock(Date.now() / 1000)} ${action.action}: refused by the console — ${e.message}`;
      });
    }
  } catch (err) {
    appendLog('actions-log', [err], (li, e) => {
      li.className = 'fail';
      li.textContent = `${action.action}: ${e}`;
    });
  }
}

function init() {
  for (const button of document.querySelectorAll('button[data-action]')) {
    button.addEventListener('click', () => {
      const action = { action: button.dataset.action };
      if (action.action === 'mode') action.mode = $('mode-select').value;
      ask(action);
    });
  }
  $('confirm-yes').addEventListener('click', confirmed);
  $('confirm-no').addEventListener('click', () => {
    state.pendingAction = null;
    $('confirm').classList.add('hidden');
  });
  setInterval(renderAges, 250);
  connect();
}

document.addEventListener('DOMContentLoaded', init);
