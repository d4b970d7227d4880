// Road-test console (thesis Fig. 6.19): live values over server-sent events, controls over JSON POSTs.
// No build step: plain browser JavaScript plus the vendored uPlot.
"use strict";

const CORNERS = ["fl", "fr", "rl", "rr"];
const MODES = ["constant_ceq", "linear", "shunt", "skyhook", "groundhook", "open_circuit", "short_circuit"];
// damping parameter -> [label, unit, the laws that use it]
const FIELDS = {
  "damping.ceq": ["c_eq", "mA/rpm", ["constant_ceq"]],
  "damping.coefficient": ["c", "N·s/m", ["linear", "skyhook", "groundhook"]],
  "damping.shunt_resistance": ["R shunt", "Ω", ["shunt"]],
  "damping.skyhook_gain": ["c_sky", "N·s/m", ["skyhook"]],
  "damping.groundhook_gain": ["c_gnd", "N·s/m", ["groundhook"]],
};
const SIGNAL_DEFAULT = "power_W";
const STATE_CLASS = { READY: "ready", EXECUTING: "executing", FAULT: "fault", LOST: "lost", WAITING: "waiting" };

let columns = [];
let signals = {};
let historyS = 30;
let rows = [];          // strip-chart rows [t, front, rear, fl.*, fr.*, ...]
let lastSnapshot = null;
let lastMessageAt = 0;
let lastDrawAt = 0;
const cards = {};
let axleChart = null;

function fmt(v, d) {
  if (v === null || v === undefined || Number.isNaN(v)) return "–";
  return Number(v).toFixed(d);
}

function el(root, sel) { return root.querySelector(sel); }

function buildCorner(c) {
  const C = c.toUpperCase();
  const tpl = document.getElementById("corner-template").content.firstElementChild.cloneNode(true);
  tpl.dataset.corner = c;
  tpl.id = "corner-" + c;
  tpl.setAttribute("aria-label", C);
  el(tpl, ".cname").textContent = C;
  // accessible names: "<CORNER> <name>" on every readout and control
  tpl.querySelectorAll("[data-name]").forEach((n) => n.setAttribute("aria-label", C + " " + n.dataset.name));
  el(tpl, "[data-role=state]").setAttribute("aria-label", C + " state");
  el(tpl, "[data-role=state]").textContent = "WAITING";
  el(tpl, "[data-role=law]").setAttribute("aria-label", C + " active law");
  const mode = el(tpl, "[data-role=mode]");
  for (const m of MODES) mode.add(new Option(m, m));
  mode.addEventListener("change", () => { mode.dataset.dirty = "1"; shadeFields(c); });
  const fields = el(tpl, "[data-role=fields]");
  for (const [name, [label, unit]] of Object.entries(FIELDS)) {
    const id = `${c}-${name.replace(".", "-")}`;
    const row = document.createElement("div");
    row.className = "field";
    row.dataset.param = name;
    row.innerHTML =
      `<label for="${id}" class="k">${label}</label>` +
      `<input id="${id}" type="text" inputmode="decimal" autocomplete="off" spellcheck="false">` +
      `<span class="u">${unit}</span>` +
      `<span class="reason" id="${id}-reason" role="status"></span>`;
    const input = el(row, "input");
    input.setAttribute("aria-label", `${C} ${name}`);
    input.setAttribute("aria-describedby", `${id}-reason`);
    input.addEventListener("input", () => { input.dataset.dirty = "1"; });
    fields.appendChild(row);
  }
  el(tpl, "[data-role=form]").addEventListener("submit", (ev) => { ev.preventDefault(); apply(c); });
  tpl.querySelectorAll("[data-cmd]").forEach((b) => b.addEventListener("click", () => command(c, b.dataset.cmd)));
  const sel = el(tpl, "[data-role=signal]");
  sel.addEventListener("change", () => { cards[c].chart.setSeries(1, { label: signalLabel(sel.value) }); redrawCharts(); });
  document.getElementById("slot-" + c).replaceWith(tpl);
  cards[c] = { root: tpl, chart: null };
}

function signalLabel(key) {
  const s = signals[key];
  return s ? `${s.label} [${s.unit}]` : key;
}

function fillSignals() {
  for (const c of CORNERS) {
    const sel = el(cards[c].root, "[data-role=signal]");
    if (sel.options.length) continue;
    for (const [k, s] of Object.entries(signals)) sel.add(new Option(`${s.label} [${s.unit}]`, k));
    sel.value = SIGNAL_DEFAULT in signals ? SIGNAL_DEFAULT : Object.keys(signals)[0];
  }
}

function shadeFields(c) {
  const mode = el(cards[c].root, "[data-role=mode]").value;
  cards[c].root.querySelectorAll(".field").forEach((f) => {
    f.classList.toggle("unused", !FIELDS[f.dataset.param][2].includes(mode));
  });
}

// ---- charts -------------------------------------------------------------------------------
const AXIS = { stroke: "#8b98a5", grid: { stroke: "#26303a", width: 1 }, ticks: { stroke: "#26303a" }, font: "11px system-ui" };

function makeCharts() {
  const axleEl = document.getElementById("axle-chart");
  axleChart = new uPlot({
    width: axleEl.clientWidth || 600, height: 170,
    scales: { x: { time: false } },
    axes: [{ ...AXIS, label: "sim time [s]", labelSize: 14, labelFont: "11px system-ui" }, { ...AXIS, size: 50 }],
    series: [{ label: "t [s]", value: (u, v) => fmt(v, 2) },
      { label: "front [W]", stroke: "#4fc3f7", width: 1.5, value: (u, v) => fmt(v, 1) },
      { label: "rear [W]", stroke: "#ffb74d", width: 1.5, value: (u, v) => fmt(v, 1) }],
    legend: { live: false },
    cursor: { show: false },
  }, [[], [], []], axleEl);
  for (const c of CORNERS) {
    const box = el(cards[c].root, "[data-role=chart]");
    const sel = el(cards[c].root, "[data-role=signal]");
    cards[c].chart = new uPlot({
      width: box.clientWidth || 300, height: 96,
      scales: { x: { time: false } },
      axes: [{ ...AXIS, size: 24, font: "10px system-ui" }, { ...AXIS, size: 42, font: "10px system-ui" }],
      series: [{}, { label: signalLabel(sel.value), stroke: "#9ccc65", width: 1.2 }],
      legend: { show: false },
      cursor: { show: false },
    }, [[], []], box);
  }
  window.addEventListener("resize", () => {
    axleChart.setSize({ width: axleEl.clientWidth, height: 170 });
    for (const c of CORNERS) {
      const box = el(cards[c].root, "[data-role=chart]");
      cards[c].chart.setSize({ width: box.clientWidth, height: 96 });
    }
  });
}

function column(name) {
  const i = columns.indexOf(name);
  return rows.map((r) => (i >= 0 ? r[i] : null));
}

function redrawCharts() {
  if (!axleChart || !rows.length) return;
  const t = column("t");
  const tEnd = t[t.length - 1];
  const xs = { min: Math.max(0, tEnd - historyS), max: Math.max(tEnd, historyS) };
  axleChart.batch(() => {
    axleChart.setData([t, column("front.power_W"), column("rear.power_W")], false);
    axleChart.setScale("x", xs);
  });
  for (const c of CORNERS) {
    const key = el(cards[c].root, "[data-role=signal]").value;
    const ch = cards[c].chart;
    ch.batch(() => {
      ch.setData([t, column(`${c}.${key}`)], false);
      ch.setScale("x", xs);
    });
  }
}

// ---- live values -------------------------------------------------------------------------
function setText(id, text) {
  const n = document.getElementById(id);
  if (n.textContent !== text) n.textContent = text;
}

function showCorner(c, s) {
  const root = cards[c].root;
  const st = el(root, "[data-role=state]");
  if (st.textContent !== s.status) st.textContent = s.status;
  st.className = "state " + (STATE_CLASS[s.status] || "waiting");
  root.classList.toggle("is-lost", s.status === "LOST");
  root.classList.toggle("is-fault", s.status === "FAULT");
  el(root, "[data-role=law]").textContent = s.mode || "";
  root.querySelectorAll("[data-v]").forEach((o) => {
    const txt = fmt(s.values[o.dataset.v], Number(o.dataset.d));
    if (o.textContent !== txt) o.textContent = txt;
  });
  const faults = el(root, "[data-role=faults]");
  const ftxt = s.faults.length ? s.faults.join(", ") : "none";
  if (faults.textContent !== ftxt) faults.textContent = ftxt;
  faults.classList.toggle("active", s.faults.length > 0);
  // the corner's parameters go into fields the user is not editing
  const mode = el(root, "[data-role=mode]");
  if (s.params["damping.mode"] && !mode.dataset.dirty && document.activeElement !== mode) {
    if (mode.value !== s.params["damping.mode"]) { mode.value = s.params["damping.mode"]; shadeFields(c); }
  }
  for (const name of Object.keys(FIELDS)) {
    const input = document.getElementById(`${c}-${name.replace(".", "-")}`);
    const v = s.params[name];
    if (v !== undefined && !input.dataset.dirty && document.activeElement !== input) {
      const txt = String(v);
      if (input.value !== txt) input.value = txt;
    }
    const why = s.reasons[name] || "";
    const reason = document.getElementById(`${c}-${name.replace(".", "-")}-reason`);
    if (reason.textContent !== why) reason.textContent = why;
    input.classList.toggle("rejected", Boolean(why));
  }
  const pm = el(root, "[data-role=param-msg]");
  if (pm.textContent !== s.param_message) pm.textContent = s.param_message;
  const cm = el(root, "[data-role=cmd-msg]");
  if (cm.textContent !== s.command_message) cm.textContent = s.command_message;
  cm.classList.toggle("bad", s.command_ok === false);
}

function showFaults(list) {
  const body = document.getElementById("fault-rows");
  const key = list.length ? list[list.length - 1].seq : 0;
  if (body.dataset.seq === String(key)) return;
  body.dataset.seq = String(key);
  body.replaceChildren(...list.slice().reverse().map((f) => {
    const tr = document.createElement("tr");
    tr.className = f.active ? "raised" : "cleared";
    for (const txt of [fmt(f.t, 3), f.corner, f.code, f.active ? "RAISED" : "cleared",
      fmt(f.value, 2), fmt(f.threshold, 2), f.message]) {
      const td = document.createElement("td");
      td.textContent = txt;
      tr.appendChild(td);
    }
    return tr;
  }));
  setText("fault-count", `${list.length} entr${list.length === 1 ? "y" : "ies"}`);
}

function showSnapshot(s) {
  lastSnapshot = s;
  setText("sim-time", fmt(s.sim_time, 2));
  setText("rtf", fmt(s.vehicle.real_time_factor, 2));
  setText("speed", fmt(s.vehicle.speed_kmh, 1));
  setText("distance", fmt(s.vehicle.distance_m, 0));
  for (const a of ["front", "rear"]) {
    const x = s.axles[a] || {};
    setText(`${a}-power`, fmt(x.power_W, 1));
    setText(`${a}-energy`, fmt(x.energy_J, 1));
    setText(`${a}-lr`, `${fmt(x.power_left_W, 1)} / ${fmt(x.power_right_W, 1)}`);
    setText(`${a}-pd`, fmt(x.power_damper_W, 1));
    setText(`${a}-eta`, x.eta_g === null || x.eta_g === undefined ? "–" : fmt(100 * x.eta_g, 1));
    setText(`${a}-load`, x.dissipative_load ? "dissipative load" : x.power_W === undefined ? "–" : "battery");
  }
  setText("soc", fmt(s.battery.soc_pct, 2));
  setText("batt-v", fmt(s.battery.voltage_V, 2));
  setText("batt-i", fmt(s.battery.current_A, 2));
  setText("batt-status", s.battery.status || "–");
  for (const c of CORNERS) showCorner(c, s.corners[c]);
  showFaults(s.faults);
  if (s.sample) {
    if (rows.length && s.sample[0] < rows[rows.length - 1][0]) rows = [];
    rows.push(s.sample);
    while (rows.length && s.sample[0] - rows[0][0] > historyS) rows.shift();
  }
}

// ---- controls ----------------------------------------------------------------------------
async function post(path, body) {
  try {
    const r = await fetch(path, { method: "POST", headers: { "Content-Type": "application/json" }, body: JSON.stringify(body) });
    return await r.json();
  } catch (e) {
    return { ok: false, message: `dashboard not reachable: ${e}` };
  }
}

async function apply(c) {
  const root = cards[c].root;
  const values = { "damping.mode": el(root, "[data-role=mode]").value };
  for (const name of Object.keys(FIELDS)) {
    const v = document.getElementById(`${c}-${name.replace(".", "-")}`).value.trim();
    if (v !== "") values[name] = v;
  }
  const btn = el(root, ".apply");
  btn.disabled = true;
  el(root, "[data-role=param-msg]").textContent = "sending…";
  const r = await post("/api/param", { corner: c, values });
  btn.disabled = false;
  // clean fields: they show the corner's values again (the old ones where a value was rejected)
  delete el(root, "[data-role=mode]").dataset.dirty;
  root.querySelectorAll(".field input").forEach((i) => { delete i.dataset.dirty; });
  if (r.params && lastSnapshot) {
    const s = lastSnapshot.corners[c];
    s.params = r.params; s.reasons = r.reasons || {}; s.param_message = r.message;
    root.querySelectorAll(".field input").forEach((i) => i.blur());
    showCorner(c, s);
  } else {
    el(root, "[data-role=param-msg]").textContent = r.message;
  }
}

async function command(c, name) {
  const root = cards[c].root;
  const msg = el(root, "[data-role=cmd-msg]");
  msg.textContent = `${name}: sending…`;
  const r = await post("/api/command", { corner: c, command: name });
  msg.textContent = r.message;
  msg.classList.toggle("bad", !r.ok);
}

// ---- connection --------------------------------------------------------------------------
function connect() {
  const link = document.getElementById("link");
  const es = new EventSource("/events");
  es.onopen = () => { link.textContent = "live"; link.className = "link live"; };
  es.onerror = () => { link.textContent = "reconnecting"; link.className = "link down"; };
  es.onmessage = (ev) => {
    const m = JSON.parse(ev.data);
    lastMessageAt = performance.now();
    if (m.type === "history") {
      columns = m.columns; signals = m.signals; historyS = m.history_s; rows = m.rows;
      fillSignals();
      if (!axleChart) makeCharts();
    } else if (m.type === "snapshot") {
      showSnapshot(m);
      // strip charts at ~4 Hz: smooth enough for 30 s windows, light on a machine that also runs the car
      const now = performance.now();
      if (now - lastDrawAt > 240) { lastDrawAt = now; requestAnimationFrame(redrawCharts); }
    }
  };
  setInterval(() => {
    if (lastMessageAt && performance.now() - lastMessageAt > 2000 && link.textContent === "live") {
      link.textContent = "no data"; link.className = "link down";
    } else if (performance.now() - lastMessageAt < 2000 && link.textContent === "no data") {
      link.textContent = "live"; link.className = "link live";
    }
  }, 500);
}

CORNERS.forEach(buildCorner);
CORNERS.forEach(shadeFields);
connect();
