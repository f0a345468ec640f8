// The Runs page: the catalog (/api/runs, as `logs list`), one run's indicators beside the
// paper's and its plots, a comparison of the selected runs, downloads.
"use strict";

(function () {
  const SP = window.spherepilot;
  const charts = [];
  SP.runsPage = { loaded: 0, detail: null };

  function clearCharts() { while (charts.length) charts.pop().destroy(); }

  async function refresh() {
    const rows = await SP.getJson("/api/runs");
    const table = document.getElementById("runs-table");
    table.textContent = "";
    table.appendChild(SP.el("tr", {}, ["", "id", "started", "exp", "controller", "outcome",
      "converged", "files"].map((h) => SP.el("th", { text: h }))));
    rows.forEach((r) => {
      const open = SP.el("a", { href: "#runs", text: r.id, "data-run": r.id });
      open.addEventListener("click", () => showRun(r.id));
      table.appendChild(SP.el("tr", { "data-run-row": r.id }, [
        SP.el("td", {}, [SP.el("input", { type: "checkbox", value: r.id, class: "pick" })]),
        SP.el("td", { class: "name" }, [open]), SP.el("td", { text: r.started }),
        SP.el("td", { text: r.experiment === null ? "profile" : String(r.experiment) }),
        SP.el("td", { text: r.controller || "?" }), SP.el("td", { text: r.outcome }),
        SP.el("td", { text: SP.fmt(r.converged) }),
        SP.el("td", {}, [SP.el("a", { href: `/api/runs/${r.id}/tlog`, text: "tlog" }),
          document.createTextNode(" "),
          SP.el("a", { href: `/api/runs/${r.id}/csv`, text: "csv" })])]));
    });
    SP.runsPage.loaded += 1;
    SP.runsPage.rows = rows;
  }
  SP.refreshRuns = refresh;

  // [label, path in the report, digits]; stage-2 convergence times per feature follow.
  const INDICATORS = [
    ["stage 1 t_r (s)", ["stage1", "t_r_s"], 2], ["stage 1 e_x max (m)", ["stage1", "ex_max_m"], 3],
    ["stage 1 e_x RMSE (m)", ["stage1", "ex_rmse_m"], 3],
    ["stage 1 e_phi max (rad)", ["stage1", "ephi_max_rad"], 4],
    ["stage 1 e_phi RMSE (rad)", ["stage1", "ephi_rmse_rad"], 4],
    ["stage 2 e_x max (m)", ["stage2", "ex_max_m"], 3],
    ["stage 2 e_x RMSE (m)", ["stage2", "ex_rmse_m"], 4],
    ["stage 2 e_phi max (rad)", ["stage2", "ephi_max_rad"], 4],
    ["stage 2 e_phi RMSE (rad)", ["stage2", "ephi_rmse_rad"], 4],
    ["tau max (N m)", ["tau_max_nm"], 2], ["tau TV (N m/s)", ["tau_tv_nm_per_s"], 1],
  ];
  const dig = (doc, path) => path.reduce((o, k) => (o && k in o ? o[k] : undefined), doc);

  function indicatorTable(report, paper) {
    const table = document.getElementById("indicator-table");
    table.textContent = "";
    table.appendChild(SP.el("tr", {}, ["indicator", "this run", "paper"].map(
      (h) => SP.el("th", { text: h }))));
    const rows = INDICATORS.slice();
    const feats = Object.keys((report.stage2 || {}).t_r_s || {});
    feats.forEach((f) => rows.splice(5 + feats.indexOf(f), 0,
      [`stage 2 t_r ${f} (s)`, ["stage2", "t_r_s", f], 2]));
    rows.push(["converged", ["converged"], 0]);
    rows.forEach(([label, path, d]) => table.appendChild(SP.el("tr", {}, [
      SP.el("td", { class: "name", text: label }),
      SP.el("td", { class: "ours", text: SP.fmt(dig(report, path), d) }),
      SP.el("td", { text: paper ? SP.fmt(dig(paper, path), d) : "-" })])));
    if (report.segments) {
      report.segments.forEach((s, i) => table.appendChild(SP.el("tr", {}, [
        SP.el("td", { class: "name", text: `segment ${i + 1}` }),
        SP.el("td", { text: JSON.stringify(s).slice(0, 120) }), SP.el("td", { text: "-" })])));
    }
  }

  async function showRun(id) {
    const detail = document.getElementById("run-detail");
    detail.hidden = false;
    document.getElementById("run-title").textContent = `run ${id}`;
    document.getElementById("run-links").innerHTML =
      `<a href="/api/runs/${id}/tlog">download tlog</a> · <a href="/api/runs/${id}/csv">` +
      `download CSV</a> · <a href="/api/runs/${id}">JSON</a>`;
    const { report, paper } = await SP.getJson(`/api/runs/${id}/report`);
    indicatorTable(report, paper);
    clearCharts();
    try {
      const tr = await SP.getJson(`/api/runs/${id}/trace`);
      const marks = () => tr.features_m;
      const w = 900;
      charts.push(SP.chart(document.getElementById("run-chart-x"), "position from the start",
        "x (m)", [{ label: "x", stroke: "#1565c0" },
          { label: "x_ref", stroke: "#c62828", dash: [6, 4] }], marks, w));
      charts[0].setData([tr.t_s, tr.x_m, tr.x_ref_m]);
      charts.push(SP.chart(document.getElementById("run-chart-phi"), "pendulum", "phi (rad)",
        [{ label: "phi", stroke: "#2e7d32" },
          { label: "phi_ref", stroke: "#c62828", dash: [6, 4] }], null, w));
      charts[1].setData([tr.t_s, tr.phi_rad, tr.phi_ref_rad]);
      charts.push(SP.chart(document.getElementById("run-chart-v"), "speed", "vx (m/s)",
        [{ label: "vx", stroke: "#1565c0" }], null, w));
      charts[2].setData([tr.t_s, tr.v_m_s]);
      charts.push(SP.chart(document.getElementById("run-chart-tau"), "torque", "tau (N m)",
        [{ label: "tau", stroke: "#6d4c41" }], null, w));
      charts[3].setData([tr.t_s, tr.tau_nm]);
    } catch (e) {
      document.getElementById("run-links").append(` (no trace: ${e.message})`);
    }
    SP.runsPage.detail = { id: id, report: report, paper: paper };
  }
  SP.showRun = showRun;

  let compareChart = null;
  async function compareSelected() {
    const ids = [...document.querySelectorAll("input.pick:checked")].map((c) => c.value);
    if (!ids.length) return;
    const q = ids.map((i) => "run=" + encodeURIComponent(i)).join("&");
    const doc = await SP.getJson("/api/compare?" + q);
    document.getElementById("compare-detail").hidden = false;
    document.getElementById("compare-table").textContent = doc.table;
    const traces = await Promise.all(ids.map((i) => SP.getJson(`/api/runs/${i}/trace`)
      .catch(() => null)));
    const ok = traces.filter((t) => t);
    if (compareChart) compareChart.destroy();
    compareChart = null;
    if (!ok.length) return;
    // uPlot shares one x array: resample every run's e_x onto the first run's times.
    const t = ok[0].t_s;
    const at = (tr, ts) => ts.map((x) => {
      let i = tr.t_s.findIndex((v) => v >= x);
      if (i < 0) return null;
      return tr.x_ref_m[i] - tr.x_m[i];
    });
    const palette = ["#1565c0", "#c62828", "#2e7d32", "#6d4c41", "#8e24aa", "#ef6c00"];
    compareChart = SP.chart(document.getElementById("compare-chart"), "e_x = x_ref - x",
      "e_x (m)", ok.map((tr, k) => ({ label: `${tr.run_id} ${tr.controller}`,
        stroke: palette[k % palette.length] })), null, 900);
    compareChart.setData([t].concat(ok.map((tr) => at(tr, t))));
    SP.runsPage.compared = ids;
  }

  document.getElementById("btn-refresh").addEventListener("click", refresh);
  document.getElementById("btn-compare").addEventListener("click", compareSelected);
  document.addEventListener("sp-page", (e) => { if (e.detail === "runs") refresh(); });
  document.addEventListener("sp-run-finished", refresh);
})();
