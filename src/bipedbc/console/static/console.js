// The operator console's page: draws what the server simulates, sends the device's command and the controls.
// The simulation runs in the server (bipedbc.console); this page only reads a device and draws.
"use strict";

const $ = (id) => document.getElementById(id);
const PUSH_M_PER_N = 0.01;       // push arrow: 1 cm per newton on the robot
const FEEDBACK_M = 0.6;          // feedback arrow: 0.6 m at the operator's full capacity
const params = new URLSearchParams(location.search);
const token = params.get("token");
let ws = null, role = "viewer", mode = "record", device = "keyboard";
let command = { cop: 0, load: 0, tilt: 0 }, sent = "";
let dragging = false, keys = new Set(), padIndex = null, lastFrame = null;

function wsUrl() {
  const proto = location.protocol === "https:" ? "wss:" : "ws:";
  return `${proto}//${location.host}/ws` + (token ? `?token=${encodeURIComponent(token)}` : "");
}

function send(obj) {
  if (ws && ws.readyState === WebSocket.OPEN) ws.send(JSON.stringify(obj));
}

function sendCommand() {
  const text = JSON.stringify(command);
  if (text === sent || role !== "operator") return;
  sent = text;
  send({ type: "input", ...command });
}

function pts(list) { return list.map((p) => `${p[0]},${p[1]}`).join(" "); }

function setLine(el, x1, y1, x2, y2) {
  el.setAttribute("x1", x1); el.setAttribute("y1", y1); el.setAttribute("x2", x2); el.setAttribute("y2", y2);
}

function drawRobot(r, push, comX, angle) {
  if (r) {
    $("robot-trunk").setAttribute("points", pts(r.trunk));
    $("leg-left").setAttribute("points", pts(r.legs[0]));
    $("leg-right").setAttribute("points", pts(r.legs[1]));
    $("robot-com").setAttribute("cx", r.com[0]); $("robot-com").setAttribute("cy", r.com[1]);
    const feet = r.feet || [r.legs[0][r.legs[0].length - 1], r.legs[1][r.legs[1].length - 1]];
    setLine($("robot-support"), feet[0][0], 0, feet[1][0], 0);
    if (r.dcm_x !== undefined) $("robot-dcm").setAttribute("cx", r.dcm_x);
    if (r.cop_x !== undefined && r.cop_x !== null) $("robot-cop").setAttribute("cx", r.cop_x);
  } else if (comX !== undefined) {   // a recording without configurations: the trunk around its CoM
    const c = Math.cos(angle || 0), s = Math.sin(angle || 0), hx = 0.09, hz = 0.06, z0 = 0.43;
    const corner = (x, z) => [comX + c * x + s * z, z0 - s * x + c * z];
    $("robot-trunk").setAttribute("points", pts([corner(-hx, -hz), corner(hx, -hz), corner(hx, hz), corner(-hx, hz)]));
    $("robot-com").setAttribute("cx", comX); $("robot-com").setAttribute("cy", z0);
  }
  const arrow = $("push-arrow");
  const f = typeof push === "number" ? push : push.force;
  arrow.dataset.force = f.toFixed(2);
  if (Math.abs(f) > 1e-6) {
    let px = r ? r.com[0] : comX, pz = r ? r.com[1] : 0.43;
    if (r && push.point) {
      const c = Math.cos(r.angle), s = Math.sin(r.angle);
      px = r.origin[0] + c * push.point[0] + s * push.point[1];
      pz = r.origin[1] - s * push.point[0] + c * push.point[1];
    }
    setLine(arrow, px - f * PUSH_M_PER_N, pz, px, pz);
    arrow.classList.remove("hidden");
    $("push-label").textContent = `${f.toFixed(1)} N`;
  } else {
    arrow.classList.add("hidden");
    $("push-label").textContent = "";
  }
}

function drawOperator(op, fb) {
  if (!op) return;
  const [x, z] = op.com;
  setLine($("op-body"), op.cop, 0, x, z);
  const len = 0.6;
  setLine($("op-trunk"), x, z, x + len * Math.sin(op.angle), z + len * Math.cos(op.angle));
  $("op-com").setAttribute("cx", x); $("op-com").setAttribute("cy", z);
  $("op-cop").setAttribute("cx", op.cop);
  if (op.dcm_x !== undefined) $("op-dcm").setAttribute("cx", op.dcm_x);
  if (op.half_feet) setLine($("op-feet"), -op.half_feet, 0, op.half_feet, 0);
  const arrow = $("feedback-arrow");
  if (fb && fb.fraction > 0.005) {
    const dx = Math.sign(fb.force) * fb.fraction * FEEDBACK_M;
    setLine(arrow, x, z, x + dx, z);
    arrow.classList.remove("hidden");
    arrow.dataset.force = fb.force.toFixed(2);
    $("feedback-label").textContent = `${fb.force.toFixed(1)} N`;
  } else {
    arrow.classList.add("hidden");
    arrow.dataset.force = fb ? fb.force.toFixed(2) : "0";
    $("feedback-label").textContent = "";
  }
}

function onFrame(f) {
  lastFrame = f;
  drawRobot(f.robot, f.push);
  drawOperator(f.operator, f.feedback);
  $("state").textContent = f.state;
  $("state").dataset.state = f.state;
  const p = f.push;
  $("countdown").textContent = p.acting ? "push!" :
    (p.next_in_s !== null ? `next push ${p.next_amplitude.toFixed(1)} N in ${p.next_in_s.toFixed(1)} s` : "no push left");
  $("countdown").dataset.acting = p.acting ? "1" : "0";
  if (f.lateness_ms) showLateness(f.lateness_ms);
  $("time-scale").textContent = f.time_scale.toFixed(2);
  rumble(f.feedback);
}

function ms(v) { return v < 1 ? `${(1000 * v).toFixed(1)} \u00b5s` : `${v.toFixed(2)} ms`; }
function showLateness(l) {
  $("lateness").textContent = `median ${ms(l.median)}, p99 ${ms(l.p99)}`;
  $("lateness").dataset.medianMs = l.median; $("lateness").dataset.p99Ms = l.p99;
}

function onStatus(s) {
  $("refused").textContent = Object.values(s.refused || {}).reduce((a, b) => a + b, 0);
  if (s.lateness_ms) showLateness(s.lateness_ms);
  $("lateness").dataset.ticksLate = s.ticks_late;
  $("notice").textContent = (s.notices || []).slice(-1)[0] || "";
  $("calibration").textContent = s.calibration || "";
  const body = $("episodes").querySelector("tbody");
  body.innerHTML = "";
  for (const e of (s.episodes || []).slice().reverse()) {
    const tr = document.createElement("tr");
    tr.dataset.outcome = e.outcome;
    tr.dataset.index = e.index;
    for (const v of [e.index, e.outcome, e.pushes, e.samples, e.loss_reason || "", e.time_scale]) {
      const td = document.createElement("td"); td.textContent = v; tr.appendChild(td);
    }
    body.appendChild(tr);
  }
  if (!s.recording && $("state").dataset.state !== "idle" && lastFrame === null) $("state").textContent = "idle";
}

function connect() {
  ws = new WebSocket(wsUrl());
  ws.onmessage = (ev) => {
    const m = JSON.parse(ev.data);
    if (m.type === "hello") {
      role = m.role; mode = m.mode;
      $("role").textContent = mode === "view" ? "viewer" : (role === "operator" ? "operator" : "read-only view");
      $("mode").textContent = mode === "view" ? "episode viewer" : "recording";
      if (m.status && m.status.device) { device = m.status.device; $("device").textContent = device; }
      document.querySelectorAll("#controls button").forEach((b) => { b.disabled = role !== "operator"; });
      if (m.status) onStatus(m.status);
      setHelp();
      if (mode === "view" && recording === null) loadRecording();
      sent = ""; sendCommand();
    } else if (m.type === "frame") {
      onFrame(m);
    } else if (m.type === "status") {
      onStatus(m);
    } else if (m.type === "refused") {
      $("last-refused").textContent = `(last: ${m.reason})`;
    }
  };
  ws.onclose = () => { $("mode").textContent = "disconnected"; };
}

function setHelp() {
  const text = {
    keyboard: "hold \u2190 / \u2192 to put your weight on that foot (Shift: half), \u2193 to squat, A / D to bend the trunk; or drag on the operator",
    gamepad: "left stick: your weight; right trigger: squat; right stick: bend the trunk",
    board: "stand on the board: your weight is measured",
    file: "replaying a recorded device stream",
  }[device] || "";
  $("help").textContent = role === "operator" ? text : "another browser is the operator: this view is read-only";
}

// --- keyboard and mouse -------------------------------------------------------------------------------------
function keyCommand() {
  const half = keys.has("Shift") ? 0.5 : 1.0;
  const left = keys.has("ArrowLeft"), right = keys.has("ArrowRight");
  command.cop = (right ? half : 0) - (left ? half : 0);
  command.load = keys.has("ArrowDown") ? 1 : 0;
  command.tilt = (keys.has("d") ? 1 : 0) - (keys.has("a") ? 1 : 0);
  sendCommand();
}
const KEYS = new Set(["ArrowLeft", "ArrowRight", "ArrowDown", "Shift", "a", "d"]);
document.addEventListener("keydown", (e) => {
  if (!KEYS.has(e.key) || device === "gamepad") return;
  e.preventDefault(); keys.add(e.key); keyCommand();
});
document.addEventListener("keyup", (e) => {
  if (!KEYS.has(e.key) || device === "gamepad") return;
  keys.delete(e.key); keyCommand();
});
function dragTo(ev) {
  const svg = $("operator-view"), pt = svg.createSVGPoint();
  pt.x = ev.clientX; pt.y = ev.clientY;
  const p = pt.matrixTransform(svg.getScreenCTM().inverse());
  const half = lastFrame && lastFrame.operator ? lastFrame.operator.half_feet : 0.15;
  command.cop = Math.max(-1, Math.min(1, p.x / half));
  sendCommand();
}
$("operator-view").addEventListener("pointerdown", (e) => { dragging = true; dragTo(e); });
document.addEventListener("pointermove", (e) => { if (dragging) dragTo(e); });
document.addEventListener("pointerup", () => { dragging = false; });

// --- gamepad (the Gamepad API; rumble carries the BFI feedback where the pad has it) ---------------------------
function deadzone(v) { return Math.abs(v) < 0.08 ? 0 : Math.max(-1, Math.min(1, v)); }
function pollPad() {
  if (device === "gamepad" && navigator.getGamepads) {
    const pads = Array.from(navigator.getGamepads()).filter((p) => p);
    const pad = pads[0];
    if (pad) {
      padIndex = pad.index;
      command.cop = deadzone(pad.axes[0] || 0);
      command.tilt = deadzone(pad.axes[2] || 0);
      const trig = pad.buttons[7];
      command.load = trig ? Math.max(0, Math.min(1, typeof trig === "object" ? trig.value : trig)) : 0;
      sendCommand();
    }
  }
  requestAnimationFrame(pollPad);
}
function rumble(fb) {
  if (device !== "gamepad" || padIndex === null || !fb || !navigator.getGamepads) return;
  const pad = navigator.getGamepads()[padIndex];
  if (pad && pad.vibrationActuator && fb.fraction > 0.02) {
    pad.vibrationActuator.playEffect("dual-rumble", { duration: 40, strongMagnitude: fb.fraction,
                                                      weakMagnitude: fb.fraction });
  }
}
window.addEventListener("gamepaddisconnected", (e) => {
  if (e.gamepad.index === padIndex) { padIndex = null; send({ type: "device_lost" }); }
});

// --- controls -------------------------------------------------------------------------------------------
for (const [id, action] of [["start", "start"], ["stop", "stop"], ["discard", "discard"], ["rerecord", "rerecord"],
                            ["next-push", "next_push"]]) {
  $(id).addEventListener("click", () => { send({ type: "control", action }); $(id).blur(); });
}

// --- the episode viewer ---------------------------------------------------------------------------------
let recording = null, playing = null;
async function loadRecording() {
  const r = await fetch("/api/recording" + (token ? `?token=${encodeURIComponent(token)}` : ""));
  if (!r.ok) return;
  recording = await r.json();
  $("viewer").classList.remove("hidden");
  $("controls").classList.add("hidden");
  if (!recording.frames.some((f) => f.operator)) $("operator-view").closest("section").classList.add("hidden");
  $("source").textContent = recording.source + " " + JSON.stringify(recording.info);
  $("slider").max = recording.frames.length - 1;
  drawPlots();
  showViewerFrame(0);
}
function showViewerFrame(i) {
  const f = recording.frames[i];
  drawRobot(f.robot, f.robot ? { force: f.push, point: null } : f.push, f.com_x, f.angle);
  if (f.operator) drawOperator({ ...f.operator, half_feet: 0.15 }, null);
  $("viewer-time").textContent = `${f.t.toFixed(2)} s`;
  $("state").textContent = "replay"; $("state").dataset.state = "replay";
  const cursor = $("cursor");
  if (cursor) { const x = 1000 * f.t / recording.series.t[recording.series.t.length - 1]; setLine(cursor, x, 0, x, 360); }
}
function drawPlots() {
  const svg = $("plots"), s = recording.series, names = ["push_fx", "com_x", "dcm_x", "wrench_fx"];
  const tmax = s.t[s.t.length - 1] || 1, h = 360 / names.length;
  svg.innerHTML = "";
  names.forEach((name, k) => {
    const v = s[name], lo = Math.min(...v), hi = Math.max(...v), span = (hi - lo) || 1;
    const line = document.createElementNS("http://www.w3.org/2000/svg", "polyline");
    line.setAttribute("points", v.map((y, i) => `${1000 * s.t[i] / tmax},${k * h + h - 4 - (h - 8) * (y - lo) / span}`).join(" "));
    line.setAttribute("fill", "none"); line.setAttribute("stroke", ["#d32f2f", "#212121", "#8e24aa", "#1e88e5"][k]);
    line.setAttribute("id", `plot-${name}`);
    svg.appendChild(line);
    const label = document.createElementNS("http://www.w3.org/2000/svg", "text");
    label.setAttribute("x", 4); label.setAttribute("y", k * h + 14); label.setAttribute("font-size", 12);
    label.textContent = `${name} [${lo.toFixed(3)}, ${hi.toFixed(3)}]`;
    svg.appendChild(label);
  });
  const cursor = document.createElementNS("http://www.w3.org/2000/svg", "line");
  cursor.setAttribute("id", "cursor"); cursor.setAttribute("stroke", "#999");
  svg.appendChild(cursor);
}
$("slider").addEventListener("input", () => showViewerFrame(Number($("slider").value)));
$("play").addEventListener("click", () => {
  if (playing) { clearInterval(playing); playing = null; $("play").textContent = "Play"; return; }
  $("play").textContent = "Pause";
  playing = setInterval(() => {
    const i = Number($("slider").value) + 1;
    if (i >= recording.frames.length) { clearInterval(playing); playing = null; $("play").textContent = "Play"; return; }
    $("slider").value = i; showViewerFrame(i);
  }, 1000 / 30);
});

connect();
requestAnimationFrame(pollPad);
