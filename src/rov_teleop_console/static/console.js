// SPDX-License-Identifier: Apache-2.0
// The pilot's console page: one WebSocket brings telemetry (JSON text messages) and
// camera frames (binary: 40-byte header, then JPEG; the header's magic says which camera:
// ROV2 the ROV's, the main view; RVF2 the operator's, the picture in picture). The
// instruments are drawn over the ROV camera (below: DOM text for the values, a canvas
// for the heading tape, the attitude and the camera tilt). Every value shows its age,
// counted on here between messages, and greys out when older than its group's limit, so
// a page whose server or link froze never looks healthy. Actions are POSTs, each
// confirmed first; the page never sends motion.
'use strict';

const state = {
  groups: {},          // name -> {v, age, stale_after, received (ms, this page's clock)}
  ws: null,
  connected: false,
  lastMessage: 0,
  modes: [],
  shownTimes: [],      // the operator camera's frames drawn in the last 2 s (ms)
  rov: { live: false, shownTimes: [], lastShown: 0 },
  graspEventsSeen: null,   // the grasp_event group's count when last looked at
  graspToastUntil: 0,
  track: [],
  pendingAction: null,
};
// For tests and benchmarks: when values and frames reached the DOM (ms, epoch).
window.consoleStats = { frames: [], values: [], telemetry: 0, lastFrameSeq: 0,
  rovFrames: [], rovFrameCount: 0, lastRovSeq: 0, lastRovStamp: 0 };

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
  renderHud();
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
  renderHud();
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
  state.simDirty = true;
  // The values go into the page at the next animation frame, once for however many
  // messages came since: a page that falls behind (a busy machine) writes the newest
  // values once instead of every message's in turn, and the ROV camera's frames, drawn
  // at animation frames too, do not wait behind them.
  if (!state.valuesPending) {
    state.valuesPending = true;
    requestAnimationFrame(() => { state.valuesPending = false; renderValues(); });
  }
}

// ----- the cameras: the ROV's (the main view) and the operator's (picture in picture) --
// Each JPEG is decoded off the main thread and drawn on its canvas at the next animation
// frame. One frame of a camera decodes at a time and only the newest one waits (a newer
// one replaces it); a decoded frame not drawn yet is replaced by a newer one too: the
// page never works through a backlog. WebCodecs' ImageDecoder takes the bytes as they
// are (no Blob, whose data goes through the browser process and back); where it is
// missing (a page not on a secure context, such as http://<vehicle-address>),
// createImageBitmap on a Blob. `?decoder=bitmap` takes the second way anyway.
const FRAME_HEADER = 40;
const ROV_DECODER = typeof ImageDecoder === 'function' && !/[?&]decoder=bitmap/.test(location.search)
  ? 'ImageDecoder' : 'createImageBitmap';
window.consoleStats.rovDecoder = ROV_DECODER;

async function decodeJpeg(bytes) {
  if (ROV_DECODER === 'ImageDecoder') {
    const decoder = new ImageDecoder({ data: bytes, type: 'image/jpeg' });
    try {
      return (await decoder.decode()).image;   // a VideoFrame
    } finally {
      decoder.close();
    }
  }
  return createImageBitmap(new Blob([bytes], { type: 'image/jpeg' }));
}

function cameraView(canvasId, stream, drawn, shown) {
  return { canvasId, stream, drawn, shown, decoding: false, pending: null, ready: null,
    drawRequested: false, ctx: null, errors: 0 };
}

const views = {
  ROV2: cameraView('rov-camera', 'rov', (times) => {
    const rov = state.rov;
    rov.lastShown = times.drawn;
    rov.shownTimes.push(times.drawn);
    if (!rov.live) updateVideoState();   // NO VIDEO goes at once; the fps text on a clock
  }, (times) => {
    const stats = window.consoleStats;
    stats.lastRovSeq = times.seq;
    stats.lastRovStamp = times.stamp;
    stats.rovFrameCount += 1;
    stats.rovFrames.push(times);
    if (stats.rovFrames.length > 5000) stats.rovFrames.shift();
  }),
  RVF2: cameraView('camera', 'operator', (times) => {
    state.lastFrameStamp = times.stamp;
    state.shownTimes.push(times.drawn);
  }, (times) => {
    const stats = window.consoleStats;
    stats.lastFrameSeq = times.seq;
    stats.frames.push({ seq: times.seq, stamp: times.stamp, shown: times.shown });
    if (stats.frames.length > 5000) stats.frames.shift();
  }),
};

function onFrame(buffer) {
  const view = views[String.fromCharCode(...new Uint8Array(buffer, 0, 4))];
  if (!view || buffer.byteLength <= FRAME_HEADER) return;
  const header = new DataView(buffer);
  // The times the benchmark splits the path at (ms; stamp, arrived, queued, sent in s).
  const times = { seq: header.getUint32(4, true), stamp: header.getFloat64(8, true),
    arrived: header.getFloat64(16, true), queued: header.getFloat64(24, true),
    sent: header.getFloat64(32, true), received: now() };
  const frame = { bytes: new Uint8Array(buffer, FRAME_HEADER), times };
  if (view.decoding) { view.pending = frame; return; }
  decodeFrame(view, frame);
}

async function decodeFrame(view, frame) {
  view.decoding = true;
  let image = null;
  try {
    image = await decodeJpeg(frame.bytes);
    frame.times.decoded = now();
  } catch (err) {
    view.errors += 1;
    acknowledge(view.stream, frame.times.seq);   // not drawable: the next one may come
  }
  view.decoding = false;
  if (image) {
    if (view.ready) view.ready.image.close();
    view.ready = { image, times: frame.times };
    if (!view.drawRequested) {
      view.drawRequested = true;
      requestAnimationFrame(() => drawFrame(view));
    }
  }
  if (view.pending) {
    const next = view.pending;
    view.pending = null;
    decodeFrame(view, next);
  }
}

function drawFrame(view) {
  view.drawRequested = false;
  const { image, times } = view.ready;
  view.ready = null;
  const canvas = $(view.canvasId);
  const w = image.displayWidth || image.width;
  const h = image.displayHeight || image.height;
  if (canvas.width !== w || canvas.height !== h) { canvas.width = w; canvas.height = h; }
  if (!view.ctx) view.ctx = canvas.getContext('2d', { alpha: false });
  view.ctx.drawImage(image, 0, 0);
  image.close();
  times.drawn = now();
  acknowledge(view.stream, times.seq);
  view.drawn(times);
  // Shown: the next animation frame, by when the frame it was drawn in has been painted.
  requestAnimationFrame(() => {
    times.shown = now();
    view.shown(times);
  });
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

// ----- the HUD over the ROV camera -------------------------------------------------
const GRASP_TEXT = { grasp: 'GRASPED', slip: 'SLIPPED', release: 'RELEASED',
  closed_empty: 'CLOSED EMPTY', closed: 'JAWS CLOSED' };

function heading() {
  const h = value('odom', 'heading_deg');
  if (typeof h === 'number') return { deg: h, group: 'odom' };
  const yaw = value('imu', 'yaw_deg');   // ENU yaw: 0 east, counter-clockwise
  if (typeof yaw === 'number') return { deg: ((90 - yaw) % 360 + 360) % 360, group: 'imu' };
  return null;
}

function updateVideoState() {
  const t = now();
  const rov = state.rov;
  rov.shownTimes = rov.shownTimes.filter((s) => t - s < 2000);
  const since = rov.lastShown ? (t - rov.lastShown) / 1000 : Infinity;
  const live = since < 1.0 && state.connected;
  rov.live = live;
  $('no-video').classList.toggle('hidden', live);
  $('rov-camera').classList.toggle('stale', !live);
  setText($('no-video-age'), Number.isFinite(since)
    ? `last frame ${since.toFixed(1)} s ago` : 'no frame received');
  const cam = state.groups.rov_camera;
  const size = cam && cam.v && cam.v.width ? `${cam.v.width}x${cam.v.height} ` : '';
  const age = cam && cam.v && typeof cam.v.frame_age === 'number'
    ? ` · ${(cam.v.frame_age * 1000).toFixed(0)} ms` : '';
  setText($('hud-video'), live ? `${size}${(rov.shownTimes.length / 2).toFixed(0)} fps${age}`
    : (Number.isFinite(since) ? `none for ${since.toFixed(1)} s` : 'none'));
  $('hud-video').classList.toggle('bad', !live);
}

function renderHud() {
  const armed = value('vehicle', 'armed');
  $('hud-armed').classList.toggle('armed', armed === true);
  $('hud-armed').classList.toggle('disarmed', armed === false);
  const fs = value('failsafes', 'active');
  setText($('hud-failsafes'), fs && fs.length ? `FAILSAFE: ${fs.join(', ')}` : 'no failsafe');
  $('hud-failsafes').classList.toggle('bad', !!(fs && fs.length));
  $('hud-connected').classList.toggle('bad', value('vehicle', 'connected') === false);
  const hb = value('link', 'heartbeat_age');
  $('hud-heartbeat').classList.toggle('bad', typeof hb === 'number' && hb > 2.0);
  const h = heading();
  setText($('hud-heading'), h ? `${Math.round(h.deg) % 360}°` : '–');
  $('hud-heading').classList.toggle('stale', !h || isStale(h.group));
  // The gripper: the jaw (measured by a sensor, or estimated from the servo output) and
  // what the servo is told; held is what grasp_feedback inferred, never a force.
  const jaw = value('grasp', 'jaw_opening');
  const source = value('grasp', 'jaw_source');
  const graspStale = isStale('grasp');
  setText($('hud-jaw'), typeof jaw === 'number'
    ? `${(jaw * 100).toFixed(0)} % open${source === 'estimated' ? ' (est.)' : ''}` : '–');
  $('hud-jaw').classList.toggle('stale', graspStale);
  $('hud-jaw-fill').style.width = typeof jaw === 'number' ? `${Math.max(0, Math.min(1, jaw)) * 100}%` : '0';
  const servo = value('joints', 'gripper');
  setText($('hud-gripper'), typeof servo !== 'number' ? '–'
    : servo < -0.02 ? `closing ${(-servo).toFixed(2)}` : servo > 0.02 ? `opening ${servo.toFixed(2)}`
      : 'stopped');
  $('hud-gripper').classList.toggle('stale', isStale('joints'));
  const held = value('grasp', 'held');
  setText($('hud-held'), held === undefined ? 'grasp: –' : held === null ? 'closed (not measured)'
    : held ? 'HELD' : 'empty');
  $('hud-held').classList.toggle('held', held === true && !graspStale);
  $('hud-held').classList.toggle('stale', graspStale);
  // A grasp event: a toast for 2.5 s (the same moment the operator's gamepad rumbles).
  const ev = state.groups.grasp_event;
  if (ev) {
    if (state.graspEventsSeen !== null && ev.n !== state.graspEventsSeen && ev.age < 3) {
      const toast = $('hud-grasp-event');
      toast.className = ev.v.kind;
      setText(toast, GRASP_TEXT[ev.v.kind] || ev.v.kind.toUpperCase());
      toast.title = ev.v.text;
      state.graspToastUntil = now() + 2500;
    }
    state.graspEventsSeen = ev.n;
  } else if (state.graspEventsSeen === null && state.connected && window.consoleStats.telemetry) {
    state.graspEventsSeen = 0;   // no event yet: the first one to come is new
  }
  $('hud-grasp-event').classList.toggle('hidden', now() > state.graspToastUntil);
  updateVideoState();
  state.hudDirty = true;
}

// The canvases are redrawn on a clock, not with every telemetry message (25 a second):
// a full-view canvas repainted in software costs the page's main thread the time the
// video frames, the text and a WebDriver need. 10 Hz for the instruments, 4 Hz the map.
let canvasTicks = 0;
function drawCanvases() {
  canvasTicks += 1;
  if (state.hudDirty) { state.hudDirty = false; drawHud(); }
  if (state.simDirty && canvasTicks % 3 === 0) { state.simDirty = false; drawSim(); }
}

let hudKey = '';

function drawHud() {
  const canvas = $('hud-canvas');
  const dpr = window.devicePixelRatio || 1;
  const w = canvas.clientWidth;
  const hgt = canvas.clientHeight;
  // Redraw only when something drawn changed: a full-view canvas repainted for nothing
  // costs the browser (software compositing) time the video frames need.
  const h = heading();
  const tenth = (v) => (typeof v === 'number' ? v.toFixed(1) : String(v));
  const key = [w, hgt, dpr, h && h.deg.toFixed(1), h && isStale(h.group),
    tenth(value('imu', 'roll_deg')), tenth(value('imu', 'pitch_deg')), isStale('imu'),
    tenth(value('joints', 'camera_tilt_deg')), tenth(value('cmd_tilt', 'tilt_deg')),
    isStale('joints')].map(String).join('|');
  if (key === hudKey) return;
  hudKey = key;
  if (canvas.width !== Math.round(w * dpr) || canvas.height !== Math.round(hgt * dpr)) {
    canvas.width = Math.round(w * dpr);
    canvas.height = Math.round(hgt * dpr);
  }
  const ctx = canvas.getContext('2d');
  ctx.setTransform(dpr, 0, 0, dpr, 0, 0);
  ctx.clearRect(0, 0, w, hgt);
  const scale = Math.max(0.8, Math.min(1.6, w / 1000));
  ctx.lineCap = 'round';
  drawHeadingTape(ctx, w, scale);
  drawAttitude(ctx, w, hgt, scale);
  drawTilt(ctx, w, hgt, scale);
}

function stroke(ctx, draw, colour, width) {
  // White lines with a dark outline stay readable over bright and dark water.
  ctx.strokeStyle = 'rgba(0, 0, 0, 0.7)';
  ctx.lineWidth = width + 2.5;
  ctx.beginPath(); draw(); ctx.stroke();
  ctx.strokeStyle = colour;
  ctx.lineWidth = width;
  ctx.beginPath(); draw(); ctx.stroke();
}

function drawHeadingTape(ctx, w, scale) {
  const h = heading();
  const stale = !h || isStale(h.group);
  const colour = stale ? '#888' : '#f4f8fa';
  const width = Math.min(w * 0.46, 720);
  const x0 = (w - width) / 2;
  const top = 10;
  const span = 90;                        // degrees across the tape
  const k = width / span;
  ctx.fillStyle = 'rgba(8, 16, 24, 0.55)';
  ctx.fillRect(x0, top, width, 52);
  if (!h) return;
  const names = { 0: 'N', 45: 'NE', 90: 'E', 135: 'SE', 180: 'S', 225: 'SW', 270: 'W', 315: 'NW' };
  ctx.font = `${Math.round(Math.min(14, 12 * scale))}px monospace`;
  ctx.textAlign = 'center';
  const first = Math.ceil((h.deg - span / 2) / 5) * 5;
  for (let d = first; d <= h.deg + span / 2; d += 5) {
    const x = x0 + width / 2 + (d - h.deg) * k;
    const norm = ((d % 360) + 360) % 360;
    const major = norm % 15 === 0;
    stroke(ctx, () => { ctx.moveTo(x, top + 2); ctx.lineTo(x, top + (major ? 15 : 8)); },
      colour, major ? 2 : 1.2);
    if (major) {
      ctx.fillStyle = names[norm] ? '#7fe0ff' : colour;
      ctx.fillText(names[norm] || String(norm), x, top + 30);
    }
  }
  // The lubber line: where the vehicle points.
  const cx = x0 + width / 2;
  ctx.fillStyle = '#ffd24d';
  ctx.beginPath();
  ctx.moveTo(cx, top + 38); ctx.lineTo(cx - 7, top + 50); ctx.lineTo(cx + 7, top + 50); ctx.fill();
}

function drawAttitude(ctx, w, hgt, scale) {
  const roll = value('imu', 'roll_deg');
  const pitch = value('imu', 'pitch_deg');
  const stale = isStale('imu') || typeof roll !== 'number';
  const colour = stale ? '#888' : '#f4f8fa';
  const cx = w / 2;
  const cy = hgt / 2;
  const pxPerDeg = hgt / 90;              // +-45 degrees of pitch in view
  const r = (roll || 0) * Math.PI / 180;
  ctx.save();
  ctx.translate(cx, cy);
  ctx.rotate(-r);
  ctx.translate(0, (pitch || 0) * pxPerDeg);
  // The horizon, broken in the middle, and the pitch ladder every 10 degrees.
  const half = Math.min(w * 0.22, 340);
  stroke(ctx, () => {
    ctx.moveTo(-half, 0); ctx.lineTo(-half * 0.25, 0);
    ctx.moveTo(half * 0.25, 0); ctx.lineTo(half, 0);
  }, stale ? '#888' : '#7fe0ff', 2.5);
  ctx.font = `${Math.round(11 * scale)}px monospace`;
  ctx.fillStyle = colour;
  for (let d = -20; d <= 20; d += 10) {
    if (d === 0) continue;
    const y = -d * pxPerDeg;
    const len = half * 0.35;
    stroke(ctx, () => {
      ctx.setLineDash(d < 0 ? [6, 5] : []);
      ctx.moveTo(-len, y); ctx.lineTo(-len * 0.4, y);
      ctx.moveTo(len * 0.4, y); ctx.lineTo(len, y);
    }, colour, 1.3);
    ctx.setLineDash([]);
    ctx.textAlign = 'right';
    ctx.fillText(String(d), -len - 4, y + 4);
    ctx.textAlign = 'left';
    ctx.fillText(String(d), len + 4, y + 4);
  }
  ctx.restore();
  // The vehicle's own symbol (fixed) and the roll scale below it (a bank indicator:
  // the pointer hangs where the vehicle's bottom points).
  stroke(ctx, () => {
    ctx.moveTo(cx - 60 * scale, cy); ctx.lineTo(cx - 18 * scale, cy); ctx.lineTo(cx - 9 * scale, cy + 9 * scale);
    ctx.moveTo(cx + 60 * scale, cy); ctx.lineTo(cx + 18 * scale, cy); ctx.lineTo(cx + 9 * scale, cy + 9 * scale);
    ctx.moveTo(cx - 2, cy); ctx.lineTo(cx + 2, cy);
  }, '#ffd24d', 3);
  const rr = Math.min(hgt * 0.31, 260);
  for (const d of [-45, -30, -20, -10, 0, 10, 20, 30, 45]) {
    const a = (d + 90) * Math.PI / 180;
    const l = d % 30 === 0 || Math.abs(d) === 45 ? 12 : 7;
    stroke(ctx, () => {
      ctx.moveTo(cx + rr * Math.cos(a), cy + rr * Math.sin(a));
      ctx.lineTo(cx + (rr - l) * Math.cos(a), cy + (rr - l) * Math.sin(a));
    }, colour, 1.5);
  }
  if (!stale) {
    const a = ((roll || 0) + 90) * Math.PI / 180;
    ctx.fillStyle = '#ffd24d';
    ctx.beginPath();
    const tx = cx + (rr - 14) * Math.cos(a);
    const ty = cy + (rr - 14) * Math.sin(a);
    ctx.moveTo(tx, ty);
    ctx.lineTo(tx + 7 * Math.cos(a + 2.6), ty + 7 * Math.sin(a + 2.6));
    ctx.lineTo(tx + 7 * Math.cos(a - 2.6), ty + 7 * Math.sin(a - 2.6));
    ctx.fill();
  }
}

function drawTilt(ctx, w, hgt, scale) {
  // Camera tilt on a +-45 degree scale at the right edge: the pointer is where the
  // camera looks, the hollow mark where it was asked to look.
  const tilt = value('joints', 'camera_tilt_deg');
  const asked = value('cmd_tilt', 'tilt_deg');
  const x = w - 8;
  const y0 = hgt * 0.3;
  const y1 = hgt * 0.7;
  const ym = (y0 + y1) / 2;
  const k = (y1 - y0) / 90;
  const colour = isStale('joints') ? '#888' : '#f4f8fa';
  stroke(ctx, () => {
    ctx.moveTo(x, y0); ctx.lineTo(x, y1);
    for (const d of [-45, -30, -15, 0, 15, 30, 45]) {
      ctx.moveTo(x, ym - d * k); ctx.lineTo(x - (d === 0 ? 10 : 6), ym - d * k);
    }
  }, colour, 1.5);
  if (typeof asked === 'number') {
    stroke(ctx, () => { ctx.rect(x - 22, ym - asked * k - 4, 10, 8); }, '#7fe0ff', 1.5);
  }
  if (typeof tilt === 'number') {
    ctx.fillStyle = isStale('joints') ? '#888' : '#ffd24d';
    const y = ym - Math.max(-50, Math.min(50, tilt)) * k;
    ctx.beginPath();
    ctx.moveTo(x - 11, y); ctx.lineTo(x - 22, y - 6); ctx.lineTo(x - 22, y + 6); ctx.fill();
  }
}

// Tell the server which frame of a stream this page has drawn: it sends the next ones
// only while few are on their way, so a busy page gets fewer frames, never older ones.
function acknowledge(stream, seq) {
  const ws = state.ws;
  if (ws && ws.readyState === WebSocket.OPEN) ws.send(JSON.stringify({ ack: stream, seq }));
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
  setInterval(drawCanvases, 100);
  window.addEventListener('resize', drawHud);
  connect();
}

document.addEventListener('DOMContentLoaded', init);
