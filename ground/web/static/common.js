// Shared by the pages: JSON fetches, CSRF-protected POSTs, tabs, uPlot charts.
"use strict";

const SP = (window.spherepilot = window.spherepilot || {});
SP.csrf = document.querySelector('meta[name="csrf-token"]').content;

// The vehicle's meta (/api/meta, fetched by live.js) for fn, now if it came already: a script
// that loads after the answer (a slow page load) would otherwise miss the "sp-meta" event.
SP.onMeta = function (fn) {
  if (SP.meta) fn(SP.meta);
  else document.addEventListener("sp-meta", (e) => fn(e.detail), { once: true });
};

SP.getJson = async function (url) {
  const r = await fetch(url, { credentials: "same-origin" });
  const doc = await r.json();
  if (!r.ok) throw new Error(doc.error || r.statusText);
  return doc;
};

SP.post = async function (url, body) {
  const r = await fetch(url, {
    method: "POST", credentials: "same-origin",
    headers: { "Content-Type": "application/json", "X-CSRF-Token": SP.csrf },
    body: JSON.stringify(body || {}),
  });
  const text = await r.text();
  try { return JSON.parse(text); } catch (e) { return { ok: false, text: text.trim() }; }
};

SP.fmt = function (v, digits) {
  if (v === null || v === undefined) return "-";
  if (typeof v === "number") return v.toFixed(digits === undefined ? 3 : digits);
  return String(v);
};

SP.el = function (tag, attrs, children) {
  const e = document.createElement(tag);
  Object.entries(attrs || {}).forEach(([k, v]) => {
    if (k === "text") e.textContent = v; else e.setAttribute(k, v);
  });
  (children || []).forEach((c) => e.appendChild(c));
  return e;
};

// Tabs: #live, #fly, #runs.
SP.showPage = function () {
  const name = (location.hash || "#live").slice(1);
  document.querySelectorAll(".page").forEach((p) =>
    p.classList.toggle("active", p.id === "page-" + name));
  document.querySelectorAll("nav a").forEach((a) =>
    a.classList.toggle("active", a.dataset.page === name));
  document.dispatchEvent(new CustomEvent("sp-page", { detail: name }));
};
window.addEventListener("hashchange", SP.showPage);

// A uPlot plugin: horizontal lines with labels at y = base + value (the course features on
// the position axis); `marks()` returns {label: y}.
SP.markPlugin = function (marks) {
  return {
    hooks: {
      draw: [(u) => {
        const ctx = u.ctx;
        const [ymin, ymax] = [u.scales.y.min, u.scales.y.max];
        ctx.save();
        ctx.strokeStyle = "#8e24aa"; ctx.fillStyle = "#8e24aa";
        ctx.setLineDash([4, 4]); ctx.lineWidth = 1;
        ctx.font = "12px sans-serif";
        Object.entries(marks()).forEach(([label, y]) => {
          if (y < ymin || y > ymax) return;
          const py = u.valToPos(y, "y", true);
          ctx.beginPath();
          ctx.moveTo(u.bbox.left, py); ctx.lineTo(u.bbox.left + u.bbox.width, py);
          ctx.stroke();
          ctx.fillText(label, u.bbox.left + 4, py - 3);
        });
        ctx.restore();
      }],
    },
  };
};

// One chart: x axis time (s), series [{label, stroke, dash}], y label, optional marks.
SP.chart = function (el, title, yLabel, series, marks, width) {
  const opts = {
    title: title, width: width || Math.max(600, el.clientWidth || 800), height: 180,
    scales: { x: { time: false } },
    axes: [{ label: "t (s)" }, { label: yLabel }],
    series: [{ label: "t (s)" }].concat(series.map((s) => ({
      label: s.label, stroke: s.stroke, dash: s.dash, width: 1.5, spanGaps: true,
    }))),
    plugins: marks ? [SP.markPlugin(marks)] : [],
  };
  const empty = [[]].concat(series.map(() => []));
  return new uPlot(opts, empty, el);
};

SP.answerLine = function (a) {
  const acks = (a.acks || []).map((k) => `${k.command} ${k.result}`).join(", ");
  return `${a.command || "?"}: ${a.ok ? "ok" : "refused"}` +
    (acks ? ` [COMMAND_ACK ${acks}]` : "") + (a.text ? ` - ${a.text}` : "");
};
