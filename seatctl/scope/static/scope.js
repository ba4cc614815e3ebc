// seatctl scope page: strip charts and figures from the scope server's frames.
// The page only listens: the WebSocket is receive-only, every request is a GET.
"use strict";

const WINDOW_S = 10.0;
const CH = ["acc_seat", "acc_base", "rel_disp", "i_cmd", "i_meas"];
const token = new URLSearchParams(location.search).get("token");
const q = token ? "?token=" + encodeURIComponent(token) : "";

const buf = { t: [] };
CH.forEach((c) => (buf[c] = []));
let header = {};
let paused = false;
let dirty = false;
const stats = {
  mode: null, framesReceived: 0, framesDrawn: 0, samples: 0, lastT: null,
  firstSampleMs: null, openedMs: performance.now(), lagS: null, maxLagS: 0, trips: [],
};
window.scopeStats = stats;

function width() { return Math.max(400, window.innerWidth - 420); }

function makeChart(title, series, yLabel) {
  const opts = {
    title, width: width(), height: 170,
    scales: { x: { time: false } },
    axes: [{ label: "t [s]" }, { label: yLabel }],
    series: [{ label: "t" }, ...series],
    cursor: { drag: { x: true, y: false } },
  };
  const data = [[], ...series.map(() => [])];
  const el = document.createElement("div");
  document.getElementById("charts").appendChild(el);
  return new uPlot(opts, data, el);
}

const charts = {
  acc: makeChart("acceleration", [
    { label: "seat [m/s²]", stroke: "#c33" }, { label: "base [m/s²]", stroke: "#36c" },
  ], "m/s²"),
  rd: makeChart("relative displacement (end stops dashed)", [
    { label: "rel_disp [m]", stroke: "#393" },
    { label: "+stop", stroke: "#999", dash: [5, 5] }, { label: "−stop", stroke: "#999", dash: [5, 5] },
  ], "m"),
  cur: makeChart("current (0–2 A band dashed)", [
    { label: "i_cmd [A]", stroke: "#c60" }, { label: "i_meas [A]", stroke: "#639" },
    { label: "0 A", stroke: "#999", dash: [5, 5] }, { label: "I_max", stroke: "#999", dash: [5, 5] },
  ], "A"),
};
window.scopeCharts = charts;

const spectrum = new uPlot({
  width: 350, height: 170, scales: { x: { time: false, distr: 3 }, y: { distr: 3 } },
  axes: [{ label: "f [Hz]" }, { label: "|T|" }],
  series: [{ label: "f" }, { label: "live", stroke: "#c33" },
    { label: "passive model", stroke: "#555", dash: [4, 3] }],
}, [[], [], []], document.getElementById("spectrum"));
window.scopeSpectrum = spectrum;

const hist = new uPlot({
  width: 350, height: 150, scales: { x: { time: false, distr: 3 }, y: { distr: 3 } },
  axes: [{ label: "s" }, { label: "ticks" }],
  series: [{ label: "s" }, { label: "wake-up", stroke: "#36c" }, { label: "compute", stroke: "#c60" }],
}, [[], [], []], document.getElementById("hist"));

function trim() {
  const t = buf.t;
  if (!t.length) return;
  const from = t[t.length - 1] - WINDOW_S;
  let k = 0;
  while (k < t.length && t[k] < from) k++;
  if (k) for (const key in buf) buf[key].splice(0, k);
}

function append(chart, replace) {
  if (!chart || !chart.t) return;
  if (replace) for (const key in buf) buf[key].length = 0;
  for (let i = 0; i < chart.t.length; i++) {
    buf.t.push(chart.t[i]);
    CH.forEach((c) => buf[c].push(chart[c][i]));
  }
  if (chart.t.length) {
    stats.samples += chart.t.length;
    stats.lastT = chart.t[chart.t.length - 1];
    if (stats.firstSampleMs === null) stats.firstSampleMs = performance.now();
  }
  trim();
  dirty = true;
}

function fmt(v) {
  if (v === null || v === undefined) return "–";
  return Math.abs(v) >= 1000 ? v.toFixed(0) : Number(v.toPrecision(4)).toString();
}

function showFigures(frame) {
  if (frame.metrics) {
    document.querySelectorAll("[data-metric]").forEach((el) => {
      const key = el.getAttribute("data-metric");
      if (key in frame.metrics) el.textContent = fmt(frame.metrics[key]);
    });
  }
  if (frame.watchdog) {
    const el = document.getElementById("watchdog");
    el.textContent = frame.watchdog;
    el.className = frame.watchdog.startsWith("latched") ? "latched" : "armed";
  }
  if (frame.trips) {
    stats.trips = frame.trips;
    document.getElementById("trip-count").textContent = frame.trip_count;
    const list = document.getElementById("trips");
    if (list.children.length !== frame.trips.length) {
      list.innerHTML = "";
      frame.trips.forEach(([t, reason]) => {
        const li = document.createElement("li");
        li.textContent = `t = ${t.toFixed(3)} s: ${reason}`;
        li.setAttribute("data-trip", reason);
        list.appendChild(li);
      });
    }
  }
  if (frame.health) {
    const h = frame.health;
    const p99 = h.wake_p99_s === null ? "–" : (h.wake_p99_s * 1e6).toFixed(0) + " µs";
    document.getElementById("health").textContent =
      `ticks ${h.ticks}, wake-up p99 ${p99}, overruns ${h.overruns}, stalls ${h.stalls}, missed slots ` +
      `${h.missed_slots}, stale ticks ${h.stale_ticks}, rows lost ${h.lost_rows ?? 0}, ` +
      `frames dropped ${h.frames_dropped ?? 0}` +
      (h.link && Object.keys(h.link).length
        ? "; link: " + Object.entries(h.link).map(([k, v]) => `${k} ${v}`).join(", ") : "");
    const centers = h.edges_s.slice(1).map((e, i) => Math.sqrt(Math.max(e, 1e-7) * Math.max(h.edges_s[i], 1e-7)));
    hist.setData([centers, h.wake.map((n) => n || null), h.compute.map((n) => n || null)]);
  }
  if (frame.spectrum) {
    const s = frame.spectrum;
    spectrum.setData([s.f_hz, s.mag, s.passive ?? s.f_hz.map(() => null)]);
  }
}

function setStatus(text) { document.getElementById("status").textContent = text; }

function draw() {
  if (dirty && !paused) {
    const t = buf.t;
    const lim = header.rel_disp_limit_m ?? 0.075;
    const imax = header.i_max_a ?? 2.0;
    charts.acc.setData([t, buf.acc_seat, buf.acc_base]);
    charts.rd.setData([t, buf.rel_disp, t.map(() => lim), t.map(() => -lim)]);
    charts.cur.setData([t, buf.i_cmd, buf.i_meas, t.map(() => 0), t.map(() => imax)]);
    stats.framesDrawn++;
    dirty = false;
  }
  requestAnimationFrame(draw);
}

function onFrame(frame) {
  stats.framesReceived++;
  if (frame.header) header = frame.header;
  if (frame.status) {
    const live = frame.status === "running";
    const waiting = live || frame.status.includes("waiting") || frame.status.startsWith("recording")
      ? "" : " — waiting for the daemon";
    setStatus(live ? "live: " + (header.controller ?? "") : frame.status + waiting);
  }
  if (frame.type === "reset") { for (const key in buf) buf[key].length = 0; stats.trips = []; }
  if (frame.sent_unix_s) {
    stats.lagS = Date.now() / 1000 - frame.sent_unix_s;
    stats.maxLagS = Math.max(stats.maxLagS, stats.lagS);
  }
  append(frame.chart, frame.type === "replace");
  showFigures(frame);
}

function connectLive() {
  const proto = location.protocol === "https:" ? "wss:" : "ws:";
  const ws = new WebSocket(`${proto}//${location.host}/ws${q}`);
  ws.onmessage = (ev) => onFrame(JSON.parse(ev.data));
  ws.onclose = () => { setStatus("scope server gone — reconnecting"); setTimeout(connectLive, 1000); };
}

async function loadRecording(info) {
  const row = document.getElementById("slider-row");
  row.hidden = false;
  const slider = document.getElementById("slider");
  slider.max = info.duration_s;
  slider.value = info.duration_s;
  let pending = null;
  async function show() {
    const t = Number(slider.value);
    document.getElementById("slider-t").textContent = t.toFixed(2);
    const sep = q ? "&" : "?";
    const res = await fetch(`api/frame${q}${sep}t=${t}`);
    onFrame(await res.json());
  }
  slider.addEventListener("input", () => { clearTimeout(pending); pending = setTimeout(show, 50); });
  await show();
}

function visibleRows() {
  const u = charts.acc;
  const lo = u.scales.x.min, hi = u.scales.x.max;
  const rows = [];
  for (let i = 0; i < buf.t.length; i++) {
    if (buf.t[i] >= lo && buf.t[i] <= hi) rows.push(["t", ...CH].map((k) => buf[k][i]));
  }
  return rows;
}

function download(name, href) {
  const a = document.createElement("a");
  a.href = href; a.download = name; document.body.appendChild(a); a.click(); a.remove();
}

document.getElementById("pause").addEventListener("click", (ev) => {
  paused = !paused;
  ev.target.textContent = paused ? "resume" : "pause";
  dirty = true;
});
document.getElementById("csv").addEventListener("click", () => {
  const lines = [["t", ...CH].join(","), ...visibleRows().map((r) => r.join(","))];
  download("scope.csv", URL.createObjectURL(new Blob([lines.join("\n") + "\n"], { type: "text/csv" })));
});
document.getElementById("png").addEventListener("click", () => {
  const canvases = Object.values(charts).map((c) => c.ctx.canvas);
  const out = document.createElement("canvas");
  out.width = Math.max(...canvases.map((c) => c.width));
  out.height = canvases.reduce((s, c) => s + c.height, 0);
  const ctx = out.getContext("2d");
  ctx.fillStyle = "#fff"; ctx.fillRect(0, 0, out.width, out.height);
  let y = 0;
  canvases.forEach((c) => { ctx.drawImage(c, 0, y); y += c.height; });
  download("scope.png", out.toDataURL("image/png"));
});

(async () => {
  const info = await (await fetch(`api/info${q}`)).json();
  stats.mode = info.mode;
  header = info.header || {};
  requestAnimationFrame(draw);
  if (info.mode === "recording") await loadRecording(info);
  else { setStatus(info.status === "running" ? "live" : "no daemon running yet — waiting for one"); connectLive(); }
})();
