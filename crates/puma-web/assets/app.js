// The operator's page: login, the state over the WebSocket, commands through the task API,
// jogging through the teleoperation stream, teaching, logs.
import { View3d, JOINTS } from './view3d.js';
import { LivePlot, PlanPlot } from './plots.js';
import { KnotEditor } from './teach.js';

// Every module of the page has been evaluated (the benchmark's breakdown of the ready time).
performance.mark('puma-modules-evaluated');

const API_VERSION = 1;
const $ = (id) => document.getElementById(id);
const DEG = 180 / Math.PI;
// Jog commands go out every 50 ms while a button is held: twice within the 100 ms dead-man.
const JOG_PERIOD_MS = 50;
// At 100 % of the slider (the loop caps the joints further at its stream speed).
const JOG_MAX = { joint_rad_s: 0.5, linear_m_s: 0.1, angular_rad_s: 0.5 };

// What the browser tests and the benchmark read.
const stats = { states: 0, latenciesMs: [], lastState: null, lastOutcome: null, events: [], viewReady: false, viewError: null, jogSent: 0, refused: [], arrivals: [], readyMs: null, handlerMs: [], frameMs: [], paints: [], paintMs: [] };
window.puma = stats;

let session = null;
let socket = null;
let clientId = null;
let view = null;
let limits = null;
const errorPlot = new LivePlot($('plot-error'), 'deg');
const torquePlot = new LivePlot($('plot-torque'), 'N m');
const planPlot = new PlanPlot($('plot-plan'));
const editor = new KnotEditor(document.querySelector('#knots tbody'), $('knots-frame'), $('knots-interpolation'));
let lastPlan = null;
// The session asked for first: its request is out while the rest of the page is set up.
start();

// ---------------------------------------------------------------- login and start
async function getJson(url, options = {}) {
  const r = await fetch(url, { credentials: 'same-origin', ...options });
  let body = null;
  try { body = await r.json(); } catch (_) { body = null; }
  return { status: r.status, body };
}

async function start() {
  const s = await getJson('/api/session');
  if (s.status === 401) {
    $('login-dialog').showModal();
    return;
  }
  if (s.status !== 200) {
    $('connection').hidden = false;
    $('connection').textContent = `the server answered ${s.status}`;
    return;
  }
  session = s.body;
  $('arm-name').textContent = session.arm;
  $('who').textContent = session.access_control ? `${session.user} (${session.role})` : 'access control off: anyone here commands';
  $('logout').hidden = !session.access_control;
  document.body.dataset.role = session.role;
  if (session.role !== 'operator') {
    document.querySelectorAll('button.command').forEach((b) => { b.title = 'observers see everything and command nothing'; });
  }
  // The socket first: states flow while the view is built.
  connect();
  await startView();
  refreshLogs();
}

$('login-form').addEventListener('submit', async (e) => {
  e.preventDefault();
  const r = await getJson('/api/login', {
    method: 'POST', headers: { 'Content-Type': 'application/json' },
    body: JSON.stringify({ user: $('login-user').value, password: $('login-password').value }),
  });
  if (r.status !== 200) {
    $('login-error').textContent = r.body && r.body.error ? r.body.error.message : `refused (${r.status})`;
    return;
  }
  $('login-dialog').close();
  start();
});

$('logout').addEventListener('click', async () => {
  await fetch('/api/logout', { method: 'POST', credentials: 'same-origin' });
  if (socket) socket.close();
  location.reload();
});

async function startView() {
  try {
    const [urdf, sceneReply] = await Promise.all([
      fetch('/api/robot.urdf', { credentials: 'same-origin' }).then((r) => r.text()),
      getJson('/api/scene'),
    ]);
    const scene = sceneReply.body;
    performance.mark('puma-view-data');
    view = new View3d($('view'), urdf, scene ? scene.objects : []);
    performance.mark('puma-view-built');
    // Ready: the first frame of the view that shows a measured pose (ms since the navigation
    // began).
    view.onFirstPose = (ms) => { stats.readyMs = ms; performance.mark('puma-ready'); };
    // The newest state at once, so that the view's first frame already shows the arm.
    if (stats.lastState) view.show(stats.lastState.q_rad, stats.lastState.q_des_rad);
    limits = view.limits;
    stats.frameMs = view.frameMs;
    stats.renderer = view.rendererName;
    stats.viewReady = true;
  } catch (e) {
    stats.viewError = String(e);
    $('view').textContent = `3D view unavailable: ${e}`;
  }
  buildJointTable();
}

// ---------------------------------------------------------------- the state
function buildJointTable() {
  const body = document.querySelector('#joints tbody');
  body.textContent = '';
  JOINTS.forEach((name, i) => {
    const tr = document.createElement('tr');
    tr.innerHTML = `<td>J${i + 1}</td>` + ['q', 'qd', 'tau'].map((k) => `<td><div class="bar" id="bar-${k}-${i}"><div class="fill"></div><div class="mark"></div><span></span></div></td>`).join('');
    body.append(tr);
  });
}

function setBar(id, value, low, high, text) {
  const bar = $(id);
  if (!bar) return;
  const span = high - low;
  const at = span > 0 ? Math.min(1, Math.max(0, (value - low) / span)) : 0.5;
  const zero = span > 0 ? Math.min(1, Math.max(0, (0 - low) / span)) : 0.5;
  const fill = bar.querySelector('.fill');
  fill.style.left = `${Math.min(at, zero) * 100}%`;
  fill.style.width = `${Math.abs(at - zero) * 100}%`;
  bar.querySelector('.mark').style.left = `calc(${at * 100}% - 1px)`;
  bar.querySelector('span').textContent = text;
  bar.classList.toggle('near', at < 0.05 || at > 0.95);
  bar.title = `limits ${low.toFixed(2)} to ${high.toFixed(2)}`;
}

// States arrive at up to 50 Hz; the screen is painted once per animation frame with the newest
// one (a browser drawing in software, or a background tab, paints less often without queueing
// states behind its paints). The plots take every state and redraw at 10 Hz.
let lastPlotRedraw = 0;
let pending = null;
function onState(s) {
  const started = performance.now();
  if (stats.states === 0) performance.mark('puma-first-state');
  stats.states += 1;
  stats.lastState = s;
  const latency = Date.now() - Number(s.published_unix_ns) / 1e6;
  stats.latenciesMs.push(latency);
  if (stats.latenciesMs.length > 500) stats.latenciesMs.shift();
  stats.arrivals.push([Date.now(), latency, s.t_s]);
  if (stats.arrivals.length > 3000) stats.arrivals.shift();
  errorPlot.push(s.t_s, s.q_des_rad.map((q, i) => (q - s.q_rad[i]) * DEG));
  torquePlot.push(s.t_s, s.tau_nm);
  if (pending == null) requestAnimationFrame(paint);
  pending = s;
  // The page's own cost per state, kept for the benchmark (bench/web_page.sh).
  stats.handlerMs.push(performance.now() - started);
  if (stats.handlerMs.length > 3000) stats.handlerMs.shift();
}

function paint() {
  const s = pending;
  pending = null;
  if (s == null) return;
  const started = performance.now();
  // State to screen: from its publication to the paint that shows it.
  stats.paints.push(Date.now() - Number(s.published_unix_ns) / 1e6);
  if (stats.paints.length > 3000) stats.paints.shift();
  if (stats.states % 25 === 0 || stats.paints.length < 25) {
    const sorted = [...stats.paints.slice(-500)].sort((a, b) => a - b);
    $('latency').textContent = `${sorted[Math.floor(0.99 * (sorted.length - 1))].toFixed(1)} ms`;
  }
  const badge = $('state');
  badge.textContent = s.state;
  badge.dataset.state = s.state;
  $('controller').textContent = s.controller;
  $('force').hidden = !s.force_controlled;
  const banner = $('fault-banner');
  if (s.state === 'fault' || s.state === 'emergency-stop') {
    banner.hidden = false;
    banner.textContent = s.state === 'fault'
      ? `FAULT ${s.fault}: ${s.fault_detail}. The arm was stopped; reset once it is at rest.`
      : 'EMERGENCY STOP: release it, then reset.';
  } else {
    banner.hidden = true;
  }
  if (view) view.show(s.q_rad, s.q_des_rad);
  if (limits) {
    for (let i = 0; i < 6; i++) {
      const l = limits[i];
      setBar(`bar-q-${i}`, s.q_rad[i], l.lower, l.upper, (s.q_rad[i] * DEG).toFixed(1));
      setBar(`bar-qd-${i}`, s.qd_rad_s[i], -l.velocity, l.velocity, (s.qd_rad_s[i] * DEG).toFixed(1));
      setBar(`bar-tau-${i}`, s.tau_nm[i], -l.effort, l.effort, s.tau_nm[i].toFixed(1));
    }
  }
  // The plots once the view is up (or has failed): the first paints are the view's.
  const viewSettled = stats.readyMs != null || stats.viewError != null;
  if (viewSettled && started - lastPlotRedraw > 100) {
    errorPlot.redraw();
    torquePlot.redraw();
    lastPlotRedraw = started;
  }
  stats.paintMs.push(performance.now() - started);
  if (stats.paintMs.length > 3000) stats.paintMs.shift();
}

function onEvent(e) {
  stats.events.push(e);
  if (stats.events.length > 1000) stats.events.shift();
  const li = document.createElement('li');
  const t = e.t_s != null ? `${e.t_s.toFixed(3)} s ` : '';
  li.textContent = t + (e.event === 'state' ? `${e.from} -> ${e.to}${e.detail ? `: ${e.detail}` : ''}` : `${e.event} ${JSON.stringify(e)}`);
  const list = $('events');
  list.prepend(li);
  while (list.children.length > 300) list.lastChild.remove();
}

function connect() {
  const url = `${location.protocol === 'https:' ? 'wss' : 'ws'}://${location.host}/ws`;
  socket = new WebSocket(url);
  socket.addEventListener('message', (m) => {
    const msg = JSON.parse(m.data);
    if (msg.type === 'state') onState(msg.state);
    else if (msg.type === 'event') onEvent(msg.event);
    else if (msg.type === 'hello') { clientId = msg.client_id; $('connection').hidden = true; }
    else if (msg.type === 'refused') { stats.refused.push(msg.error); showOutcome({ ok: false, error: msg.error }); }
    else if (msg.type === 'missed') onEvent({ event: 'missed', events: msg.events });
  });
  socket.addEventListener('close', () => {
    clientId = null;
    stopJog();
    $('connection').hidden = false;
    $('connection').textContent = 'connection to the arm lost: reconnecting...';
    setTimeout(connect, 1000);
  });
}

// ---------------------------------------------------------------- tasks
function showOutcome(o, name) {
  stats.lastOutcome = o;
  const box = $('outcome');
  box.dataset.ok = String(o.ok);
  const lines = [];
  lines.push(`${o.task || name || 'request'}${o.task_id != null ? ` #${o.task_id}` : ''}: ${o.ok ? 'done' : 'FAILED'}${o.final_state ? ` (arm ${o.final_state})` : ''}`);
  if (o.error) lines.push(`${o.error.code}${o.error.field ? ` (${o.error.field})` : ''}: ${o.error.message}`);
  const e = o.evaluation;
  if (e) {
    lines.push(`evaluation: ${e.success ? 'success' : `not a success${e.reason ? `: ${e.reason}` : ''}`}, ${e.duration_s.toFixed(2)} s, controller ${e.controller}`);
    lines.push(`  max tracking error (deg): ${e.max_error_rad.map((v) => (v * DEG).toFixed(3)).join(' ')}`);
    lines.push(`  final position error: ${(e.final_position_error_m * 1000).toFixed(2)} mm, orientation ${(e.final_orientation_error_rad * DEG).toFixed(3)} deg`);
    lines.push(`  peak torque (N m): ${e.peak_torque_nm.map((v) => v.toFixed(1)).join(' ')}; energy ${e.energy_j.toFixed(1)} J`);
  }
  if (o.plan) lines.push(`plan: ${o.plan.duration_s.toFixed(2)} s, ${o.plan.knots.length} knots, configurations ${o.plan.knots.map((k) => k.config).join(' ')}`);
  const raw = JSON.stringify(o, null, 1);
  box.textContent = lines.join('\n');
  const details = document.createElement('details');
  details.innerHTML = '<summary>reply</summary>';
  details.append(document.createTextNode(raw.length > 20000 ? `${raw.slice(0, 20000)}...` : raw));
  box.append(details);
}

async function task(name, body = {}) {
  $('outcome').dataset.ok = 'pending';
  $('outcome').textContent = `${name}: running...`;
  const query = clientId ? `?client=${encodeURIComponent(clientId)}` : '';
  const r = await getJson(`/api/task/${name}${query}`, {
    method: 'POST', headers: { 'Content-Type': 'application/json' },
    body: JSON.stringify({ version: API_VERSION, ...body }),
  });
  const o = r.body || { ok: false, error: { code: 'link', message: `the server answered ${r.status}` } };
  showOutcome(o, name);
  return o;
}
window.pumaTask = task;

$('calibrate').onclick = () => task('calibrate');
$('home').onclick = () => task('home', { pose: $('home-pose').value });
$('hold').onclick = () => task('hold');
$('reset').onclick = () => task('reset');
$('stop').onclick = () => task('stop');

const jointInputs = JOINTS.map((_, i) => {
  const label = document.createElement('label');
  label.textContent = `J${i + 1} `;
  const input = document.createElement('input');
  input.type = 'number'; input.step = '1'; input.value = '0'; input.id = `move-q${i + 1}`;
  label.append(input);
  $('move-joints-inputs').append(label);
  return input;
});
$('move-joints-here').onclick = () => {
  if (stats.lastState) stats.lastState.q_rad.forEach((q, i) => { jointInputs[i].value = (q * DEG).toFixed(2); });
};
$('move-joints').onclick = () => task('move', {
  joint_rad: jointInputs.map((i) => Number(i.value) / DEG),
  speed_fraction: Number($('move-speed').value),
});
$('move-pose').onclick = () => task('move', {
  position_m: ['pose-x', 'pose-y', 'pose-z'].map((id) => Number($(id).value)),
  oat_deg: ['pose-o', 'pose-a', 'pose-t'].map((id) => Number($(id).value)),
  frame: $('pose-frame').value,
  speed_fraction: Number($('move-speed').value),
});

// The controller task's gains: PD's per joint (six numbers), computed torque's one each.
const GAINS = {
  pd: [['kp_nm_per_rad', 'kp (N m/rad)', 6], ['kd_nm_s_per_rad', 'kd (N m s/rad)', 6]],
  'pd-gravity': [['kp_nm_per_rad', 'kp (N m/rad)', 6], ['kd_nm_s_per_rad', 'kd (N m s/rad)', 6]],
  ct: [['a1_per_s2', 'a1 (1/s^2)', 1], ['a2_per_s', 'a2 (1/s)', 1]],
  'ct-full': [['a1_per_s2', 'a1 (1/s^2)', 1], ['a2_per_s', 'a2 (1/s)', 1]],
};
function showGains() {
  const span = $('gains');
  span.textContent = '';
  for (const [key, label, count] of GAINS[$('controller-name').value] || []) {
    const l = document.createElement('label');
    l.textContent = `${label} `;
    const input = document.createElement('input');
    input.type = 'text'; input.placeholder = count === 1 ? 'default, or a number' : 'default, or 6 numbers';
    input.dataset.key = key; input.dataset.count = String(count); input.size = count === 1 ? 8 : 18;
    input.id = `gain-${key}`;
    l.append(input);
    span.append(l);
  }
}
$('controller-name').onchange = showGains;
showGains();
$('controller-switch').onclick = () => {
  const body = { name: $('controller-name').value };
  for (const input of $('gains').querySelectorAll('input')) {
    const text = input.value.trim();
    if (!text) continue;
    const numbers = text.split(/[\s,]+/).map(Number);
    // One number where the task takes one; the task checks the count and the ranges.
    body[input.dataset.key] = input.dataset.count === '1' && numbers.length === 1 ? numbers[0] : numbers;
  }
  return task('controller', body);
};

// ---------------------------------------------------------------- jog
let jogTimer = null;
let jogCommand = null;
let jogButton = null;
function jogSpeed() { return Number($('jog-speed').value) / 100; }
$('jog-speed').oninput = () => { $('jog-speed-text').textContent = `${$('jog-speed').value} %`; };

function sendJog() {
  if (!jogCommand || !socket || socket.readyState !== WebSocket.OPEN) return;
  socket.send(JSON.stringify({ type: 'jog', ...jogCommand() }));
  stats.jogSent += 1;
}
function startJog(button, command) {
  stopJog();
  jogButton = button;
  jogCommand = command;
  button.classList.add('held');
  $('jog-status').textContent = 'streaming';
  sendJog();
  jogTimer = setInterval(sendJog, JOG_PERIOD_MS);
}
function stopJog() {
  if (jogTimer) clearInterval(jogTimer);
  jogTimer = null;
  jogCommand = null;
  if (jogButton) jogButton.classList.remove('held');
  jogButton = null;
  $('jog-status').textContent = 'idle (the arm holds after the dead-man)';
}
function jogButtonFor(label, command) {
  const b = document.createElement('button');
  b.textContent = label;
  b.className = 'jog command';
  b.addEventListener('pointerdown', (e) => { e.preventDefault(); b.setPointerCapture(e.pointerId); startJog(b, command); });
  for (const end of ['pointerup', 'pointercancel', 'lostpointercapture']) b.addEventListener(end, stopJog);
  return b;
}
window.addEventListener('blur', stopJog);
document.addEventListener('visibilitychange', () => { if (document.hidden) stopJog(); });

JOINTS.forEach((_, i) => {
  const axis = document.createElement('div');
  axis.className = 'axis';
  axis.textContent = `J${i + 1}`;
  const cell = document.createElement('div');
  cell.append(axis);
  for (const sign of [-1, 1]) {
    cell.append(jogButtonFor(sign < 0 ? '−' : '+', () => {
      const v = [0, 0, 0, 0, 0, 0];
      v[i] = sign * JOG_MAX.joint_rad_s * jogSpeed();
      return { joint_rad_s: v };
    }));
    cell.lastChild.id = `jog-j${i + 1}${sign < 0 ? 'minus' : 'plus'}`;
  }
  $('jog-joints').append(cell);
});
['x', 'y', 'z', 'rx', 'ry', 'rz'].forEach((name, i) => {
  const axis = document.createElement('div');
  axis.className = 'axis';
  axis.textContent = name;
  const cell = document.createElement('div');
  cell.append(axis);
  for (const sign of [-1, 1]) {
    cell.append(jogButtonFor(sign < 0 ? '−' : '+', () => {
      const v = [0, 0, 0, 0, 0, 0];
      v[i] = sign * (i < 3 ? JOG_MAX.linear_m_s : JOG_MAX.angular_rad_s) * jogSpeed();
      return { twist: v };
    }));
    cell.lastChild.id = `jog-${name}${sign < 0 ? 'minus' : 'plus'}`;
  }
  $('jog-cartesian').append(cell);
});

// ---------------------------------------------------------------- teach
$('knot-add-cartesian').onclick = () => editor.add('cartesian');
$('knot-add-joint').onclick = () => editor.add('joint');
$('knots-file').addEventListener('change', async (e) => {
  const file = e.target.files[0];
  if (!file) return;
  const r = await getJson('/api/knots/from-toml', { method: 'POST', body: await file.text() });
  if (r.status === 200) {
    editor.setFile(r.body.knots);
    $('plan-result').textContent = `${file.name}: ${r.body.knots.knots.length} knots`;
  } else {
    showOutcome(r.body, 'load');
    $('plan-result').textContent = `${file.name}: ${r.body.error.message}`;
  }
});
$('knots-save').onclick = async () => {
  const r = await fetch('/api/knots/to-toml', { method: 'POST', credentials: 'same-origin', body: JSON.stringify(editor.file()) });
  if (!r.ok) { showOutcome(await r.json(), 'save'); return; }
  const blob = new Blob([await r.text()], { type: 'application/toml' });
  const a = document.createElement('a');
  a.href = URL.createObjectURL(blob);
  a.download = 'knots.toml';
  a.click();
};
$('plan').onclick = async () => {
  editor.highlight(-1);
  $('follow').disabled = true;
  const o = await task('plan', { knots: editor.file() });
  if (o.ok && o.plan) {
    lastPlan = o.plan;
    $('follow').disabled = false;
    $('plan-result').textContent = `valid: ${o.plan.duration_s.toFixed(2)} s; peak velocity fraction ${o.plan.margins.velocity_fraction.map((v) => v.toFixed(2)).join(' ')}`;
    if (o.preview) planPlot.show(o.preview);
  } else {
    lastPlan = null;
    const message = o.error ? o.error.message : 'refused';
    $('plan-result').textContent = message;
    const knot = /knot (\d+)/.exec(message);
    if (knot) editor.highlight(Number(knot[1]));
  }
};
$('follow').onclick = () => lastPlan && task('follow', { path: lastPlan.path });

// ---------------------------------------------------------------- logs
async function refreshLogs() {
  const body = document.querySelector('#logs tbody');
  if (!session || !session.logs) {
    body.innerHTML = '<tr><td colspan="8">this server has no log directory (puma serve --log-dir DIR)</td></tr>';
    return;
  }
  const r = await getJson('/api/logs');
  body.textContent = '';
  for (const run of (r.body && r.body.runs) || []) {
    const tr = document.createElement('tr');
    const i = run.info;
    const max = (a) => Math.max(...a);
    tr.innerHTML = `<td>${run.file}</td><td class="num">${(run.bytes / 1024).toFixed(0)} kB</td>`
      + `<td class="num">${i ? i.duration_s.toFixed(1) : '-'}</td><td class="num">${i ? i.records : '-'}</td>`
      + `<td class="num">${i ? i.missing_ticks : '-'}</td><td class="num">${i ? (max(i.max_error_rad) * DEG).toFixed(3) : '-'}</td>`
      + `<td class="num">${i ? max(i.peak_torque_nm).toFixed(1) : (run.error || '-')}</td>`
      + `<td><a href="/api/logs/${run.file}">${run.file.endsWith('.csv') ? 'CSV' : 'MCAP'}</a>${run.file.endsWith('.mcap') ? ` <a href="/api/logs/${run.file}?format=csv">CSV</a>` : ''}</td>`;
    body.append(tr);
  }
}
$('logs-refresh').onclick = refreshLogs;

// ---------------------------------------------------------------- tabs
document.querySelectorAll('.tabs button').forEach((b) => {
  b.addEventListener('click', () => {
    document.querySelectorAll('.tabs button').forEach((x) => x.classList.toggle('active', x === b));
    document.querySelectorAll('.tab').forEach((t) => { t.hidden = t.id !== `tab-${b.dataset.tab}`; });
    if (b.dataset.tab === 'logs') refreshLogs();
  });
});
