// The Fly page: commands and runs as POSTs; every answer (COMMAND_ACK and text) is listed.
"use strict";

(function () {
  const SP = window.spherepilot;
  const answers = document.getElementById("answers");
  SP.answers = [];

  function show(answer) {
    SP.answers.push(answer);
    const li = SP.el("li", { class: answer.ok ? "ok" : "bad", text: SP.answerLine(answer) });
    answers.insertBefore(li, answers.firstChild);
  }

  async function act(name, body, button) {
    if (button) button.disabled = true;
    try {
      show(await SP.post("/api/" + name, body));
    } catch (e) {
      show({ command: name, ok: false, text: String(e) });
    } finally {
      if (button) button.disabled = false;
    }
  }
  SP.act = act;

  const force = () => document.getElementById("force").checked;
  const on = (id, fn) => document.getElementById(id).addEventListener("click", fn);
  on("btn-arm", (e) => act("arm", { force: force() }, e.target));
  on("btn-disarm", (e) => act("disarm", { force: force() }, e.target));
  on("btn-mode", (e) => act("mode", { mode: document.getElementById("mode-select").value },
    e.target));
  on("btn-speed", (e) => act("speed", {
    speed_m_s: document.getElementById("speed-input").value }, e.target));
  on("btn-stop", (e) => act("stop", {}, e.target));
  on("stop-top", (e) => act("stop", {}, e.target));
  on("btn-run", (e) => act("run", {
    experiment: Number(document.getElementById("exp-select").value),
    controller: document.getElementById("ctl-select").value || null }, e.target));
  on("btn-profile", (e) => act("run", {
    profile_toml: document.getElementById("profile-text").value,
    controller: document.getElementById("ctl-select").value || null }, e.target));

  SP.onMeta((meta) => {
    const modes = document.getElementById("mode-select");
    meta.modes.forEach((m) => modes.appendChild(SP.el("option", { value: m, text: m })));
    modes.value = "GUIDED";
    const exps = document.getElementById("exp-select");
    Object.entries(meta.experiments).forEach(([n, x]) => exps.appendChild(SP.el("option", {
      value: n, text: `experiment ${n}: ${x.speed_m_s} m/s for ${x.duration_s} s` })));
    const ctls = document.getElementById("ctl-select");
    ctls.appendChild(SP.el("option", { value: "", text: "vehicle's controller" }));
    meta.controllers.forEach((c) => ctls.appendChild(SP.el("option", { value: c, text: c })));
  });

  let lastRun = "";
  document.addEventListener("sp-status", (e) => {
    const run = e.detail.run || { state: "idle" };
    let text = run.state;
    if (run.state === "running") text = `running ${run.what}`;
    if (run.state === "finished") {
      text = `${run.what}: ${run.outcome}` + (run.run_id ? ` (run ${run.run_id})` : "") +
        (run.error ? ` - ${run.error}` : "");
    }
    document.getElementById("run-state").textContent = text;
    if (text !== lastRun && run.state === "finished") {
      show({ command: "run", ok: run.outcome === "complete", text: text });
      document.dispatchEvent(new CustomEvent("sp-run-finished", { detail: run }));
    }
    lastRun = text;
  });
})();
