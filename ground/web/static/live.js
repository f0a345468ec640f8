// The Live page: the status and the plots, fed by the server-sent event stream /api/live.
"use strict";

(function () {
  const SP = window.spherepilot;
  const WINDOW_S = 30;
  const cols = { t: [], x: [], xr: [], v: [], vr: [], phi: [], phir: [], tau: [] };
  const live = (SP.live = { updates: 0, samples: 0, rateHz: 0, features: {}, baseX: 0 });
  let wasArmed = null;
  let lastX = 0;

  const marks = () => Object.fromEntries(
    Object.entries(live.features).map(([k, d]) => [k, live.baseX + d]));
  const charts = {
    x: SP.chart(document.getElementById("chart-x"), "position", "x (m)",
      [{ label: "x", stroke: "#1565c0" }, { label: "x_ref", stroke: "#c62828", dash: [6, 4] }],
      marks),
    v: SP.chart(document.getElementById("chart-v"), "speed", "m/s",
      [{ label: "vx", stroke: "#1565c0" }, { label: "setpoint", stroke: "#c62828", dash: [6, 4] }]),
    phi: SP.chart(document.getElementById("chart-phi"), "pendulum", "phi (rad)",
      [{ label: "phi", stroke: "#2e7d32" }, { label: "phi_ref", stroke: "#c62828", dash: [6, 4] }]),
    tau: SP.chart(document.getElementById("chart-tau"), "torque", "tau (N m)",
      [{ label: "tau", stroke: "#6d4c41" }]),
  };

  function append(batch) {
    const n = batch.t_s.length;
    for (let i = 0; i < n; i++) {
      const t = batch.t_s[i];
      if (cols.t.length && t < cols.t[cols.t.length - 1]) {  // the vehicle restarted
        Object.values(cols).forEach((c) => (c.length = 0));
      }
      cols.t.push(t); cols.x.push(batch.x_m[i]); cols.xr.push(batch.x_ref_m[i]);
      cols.v.push(batch.v_m_s[i]); cols.vr.push(batch.v_ref_m_s[i]);
      cols.phi.push(batch.phi_rad[i]); cols.phir.push(batch.phi_ref_rad[i]);
      cols.tau.push(batch.tau_nm[i]);
    }
    if (n) lastX = batch.x_m[n - 1] || lastX;
    const tEnd = cols.t[cols.t.length - 1];
    let cut = 0;
    while (cut < cols.t.length && cols.t[cut] < tEnd - WINDOW_S) cut++;
    if (cut) Object.values(cols).forEach((c) => c.splice(0, cut));
    live.samples += n;
  }

  function redraw() {
    charts.x.setData([cols.t, cols.x, cols.xr]);
    charts.v.setData([cols.t, cols.v, cols.vr]);
    charts.phi.setData([cols.t, cols.phi, cols.phir]);
    charts.tau.setData([cols.t, cols.tau]);
    live.updates += 1;
  }

  const rateWindow = [];
  setInterval(() => {
    const now = performance.now();
    rateWindow.push([now, live.updates]);
    while (rateWindow.length && rateWindow[0][0] < now - 3000) rateWindow.shift();
    const [t0, u0] = rateWindow[0];
    live.rateHz = now > t0 ? ((live.updates - u0) * 1000) / (now - t0) : 0;
    document.getElementById("live-rate").textContent = live.rateHz.toFixed(1);
    document.getElementById("live-count").textContent = live.samples;
  }, 500);

  function pill(id, text, cls) {
    const e = document.getElementById(id);
    e.textContent = text;
    e.className = "pill " + (cls || "");
  }

  function row(table, name, value) {
    table.appendChild(SP.el("tr", {}, [SP.el("td", { text: name }), SP.el("td", { text: value })]));
  }

  function showStatus(snap) {
    const link = snap.link, st = snap.status;
    pill("link-state", "link: " + link.state + (link.signing ? " (signed)" : ""),
      link.state === "connected" ? "ok" : link.state === "lost" ? "bad" : "warn");
    SP.status = st;
    SP.run = snap.run;
    document.dispatchEvent(new CustomEvent("sp-status", { detail: snap }));
    const table = document.getElementById("state-table");
    table.textContent = "";
    row(table, "link", `${link.state} on ${link.master}` + (link.error ? ` (${link.error})` : ""));
    row(table, "signing", link.signing ? "signing our messages" : "off");
    if (!st) return;
    if (wasArmed === false && st.armed) live.baseX = lastX;
    wasArmed = st.armed;
    pill("armed-state", st.armed ? "ARMED" : "disarmed", st.armed ? "bad" : "ok");
    pill("mode-state", "mode " + st.mode);
    const v = st.vehicle, b = st.battery || {}, p = st.position || {}, a = st.pendulum || {};
    row(table, "vehicle", `sysid ${v.sysid} ${v.type} / ${v.autopilot}` +
      (v.signed ? " (vehicle signs)" : ""));
    row(table, "mode", `${st.mode} (${st.custom_mode}) ${st.armed ? "ARMED" : "disarmed"}`);
    row(table, "system", String(st.system_status));
    row(table, "heartbeat age", SP.fmt(st.heartbeat_age_s, 1) + " s");
    row(table, "x", SP.fmt(p.x_m, 2) + " m, vx " + SP.fmt(p.vx_m_s, 2) + " m/s");
    row(table, "phi", SP.fmt(a.phi_deg, 1) + " deg");
    row(table, "battery", SP.fmt(b.voltage_v, 2) + " V");
    row(table, "load", SP.fmt(st.load_pct, 1) + " %");
    const sensors = document.getElementById("sensor-table");
    sensors.textContent = "";
    sensors.appendChild(SP.el("tr", {}, ["sensor", "enabled", "healthy"].map(
      (h) => SP.el("th", { text: h }))));
    (st.sensors || []).forEach((s) => sensors.appendChild(SP.el("tr", {}, [
      SP.el("td", { class: "name", text: s.name }), SP.el("td", { text: s.enabled ? "yes" : "no" }),
      SP.el("td", { text: s.healthy ? "yes" : "NO" })])));
    const texts = document.getElementById("texts");
    texts.textContent = "";
    (st.statustexts || []).slice().reverse().forEach((t) =>
      texts.appendChild(SP.el("li", { text: `${t.severity} ${t.text}` })));
  }

  SP.getJson("/api/meta").then((meta) => {
    live.features = meta.features_m || {};
    SP.meta = meta;
    document.dispatchEvent(new CustomEvent("sp-meta", { detail: meta }));
  });

  const source = new EventSource("/api/live");
  source.addEventListener("samples", (e) => { append(JSON.parse(e.data)); redraw(); });
  source.addEventListener("status", (e) => showStatus(JSON.parse(e.data)));
  source.onerror = () => pill("link-state", "page: reconnecting", "warn");
  SP.showPage();
})();
