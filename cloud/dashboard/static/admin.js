// Admin: the CDM table as an editable 5x5 grid, the ID3 tree and its training examples, the
// versions of both with their diffs, and who changed what when. Nothing is validated here:
// the API validates (the dashboard's PUT runs the /v1 handler) and its error is shown as is.
"use strict";

(async () => {
  const { el, api, showError } = HRC;
  const me = await HRC.start("admin");
  const editable = me.may_edit;
  document.getElementById("read-only").hidden = editable;
  for (const id of ["cdm-save", "cdm-reset", "example-add", "examples-save"]) {
    document.getElementById(id).hidden = !editable;
  }

  // ---- CDM grid --------------------------------------------------------------------------
  let rules = null;

  function paint(input) {
    input.classList.remove("lvl-safe", "lvl-caution", "lvl-danger", "invalid");
    const v = input.value.trim();
    if (["safe", "caution", "danger"].includes(v)) input.classList.add(`lvl-${v}`);
  }

  function renderGrid(data) {
    const { contacts, states, levels } = data.vocabulary;
    document.getElementById("levels").replaceChildren(...levels.map((l) => el("option", { value: l })));
    const table = document.getElementById("cdm");
    table.replaceChildren(el("tr", {}, el("th", {}, "contact \\ state"), ...states.map((s) => el("th", {}, s))));
    for (const c of contacts) {
      const tr = el("tr", {}, el("th", {}, c));
      for (const s of states) {
        const input = el("input", { list: "levels", value: data.current.rules[c][s], "aria-label": `${c} ${s}`,
          dataset: { contact: c, state: s }, disabled: !editable, spellcheck: "false" });
        input.addEventListener("input", () => paint(input));
        paint(input);
        tr.append(el("td", {}, input));
      }
      table.append(tr);
    }
    document.getElementById("cdm-version").textContent = String(data.current.version);
  }

  function renderVersions(box, versions, describe) {
    box.replaceChildren();
    for (const v of versions) {
      const li = el("li", { dataset: { version: String(v.version) } },
        el("b", {}, `version ${v.version}`), ` · ${v.created_at.replace("T", " ").slice(0, 19)} UTC · by ${v.actor}`);
      const diff = describe(v.diff);
      if (diff) li.append(el("div", { class: "diff" }, diff));
      box.append(li);
    }
  }

  function describeRulesDiff(diff) {
    return diff.length ? diff.map((d) => `${d.contact} × ${d.state}: ${d.old} → ${d.new}`).join("; ") : "no change";
  }

  async function loadRules() {
    rules = await api("/dashboard/api/admin/rules");
    renderGrid(rules);
    renderVersions(document.getElementById("cdm-versions"), rules.versions,
      (diff) => (diff === null ? "" : describeRulesDiff(diff)));
  }

  async function saveRules() {
    const errorBox = document.getElementById("cdm-error");
    const saved = document.getElementById("cdm-saved");
    errorBox.hidden = true;
    saved.hidden = true;
    const table = {};
    for (const input of document.querySelectorAll("#cdm input")) {
      (table[input.dataset.contact] ||= {})[input.dataset.state] = input.value.trim();
    }
    try {
      const out = await api("/dashboard/api/admin/rules", { method: "PUT", body: { rules: table } });
      saved.textContent = `Saved as version ${out.version}.`;
      saved.hidden = false;
      await Promise.all([loadRules(), loadAudit()]);
    } catch (err) {
      showError(errorBox, err);
      if (Array.isArray(err.detail)) { // mark the cells the API named
        for (const d of err.detail) {
          const [, , contact, state] = d.loc || [];
          const input = document.querySelector(`#cdm input[data-contact="${CSS.escape(String(contact))}"][data-state="${CSS.escape(String(state))}"]`);
          if (input) input.classList.add("invalid");
        }
      }
    }
  }

  // ---- planner ---------------------------------------------------------------------------
  let planner = null;

  function select(options, value, label) {
    const s = el("select", { "aria-label": label, disabled: !editable });
    for (const o of options) s.append(el("option", { value: o, selected: o === value }, o));
    return s;
  }

  function exampleRow(e, index) {
    const v = planner.vocabulary;
    const remove = el("button", { type: "button", class: "secondary", hidden: !editable }, "remove");
    const tr = el("tr", { class: "example" }, el("td", {}, String(index + 1)),
      el("td", {}, select(v.production, e.features.production_action, "production action")),
      el("td", {}, select(v.communication, e.features.communication_action, "communication action")),
      el("td", {}, select(v.plans, e.decision, "plan")), el("td", {}, remove));
    remove.addEventListener("click", () => tr.remove());
    return tr;
  }

  function describeExamples(diff) {
    if (diff === null) return "";
    const f = (e) => `(${e.features.production_action}, ${e.features.communication_action}) → ${e.decision}`;
    const parts = [...diff.added.map((e) => "+ " + f(e)), ...diff.removed.map((e) => "− " + f(e))];
    return parts.length ? parts.join("; ") : "no change";
  }

  async function loadPlanner() {
    planner = await api("/dashboard/api/admin/planner");
    document.getElementById("tree-version").textContent = String(planner.current.version);
    HRCTree.draw(document.getElementById("tree"), planner.current.tree);
    const body = document.querySelector("#examples tbody");
    body.replaceChildren(...planner.current.examples.map(exampleRow));
    renderVersions(document.getElementById("tree-versions"), planner.versions, describeExamples);
  }

  async function saveExamples() {
    const errorBox = document.getElementById("examples-error");
    const saved = document.getElementById("examples-saved");
    errorBox.hidden = true;
    saved.hidden = true;
    const examples = [...document.querySelectorAll("#examples tr.example")].map((tr) => {
      const [p, c, d] = tr.querySelectorAll("select");
      return { features: { production_action: p.value, communication_action: c.value }, decision: d.value };
    });
    try {
      const out = await api("/dashboard/api/admin/planner/examples", { method: "PUT", body: { examples } });
      saved.textContent = `Retrained: version ${out.version}.`;
      saved.hidden = false;
      await Promise.all([loadPlanner(), loadAudit()]);
    } catch (err) {
      showError(errorBox, err);
    }
  }

  // ---- audit -----------------------------------------------------------------------------
  async function loadAudit() {
    const data = await api("/dashboard/api/admin/audit");
    const names = { cdm_rules: "CDM rules", planner_examples: "planner examples" };
    document.querySelector("#audit tbody").replaceChildren(...data.changes.map((c) => el("tr", {},
      el("td", {}, c.at.replace("T", " ").slice(0, 19)), el("td", {}, c.actor),
      el("td", {}, names[c.kind] || c.kind), el("td", {}, String(c.version)))));
  }

  document.getElementById("cdm-save").addEventListener("click", saveRules);
  document.getElementById("cdm-reset").addEventListener("click", () => renderGrid(rules));
  document.getElementById("examples-save").addEventListener("click", saveExamples);
  document.getElementById("example-add").addEventListener("click", () => {
    const body = document.querySelector("#examples tbody");
    const v = planner.vocabulary;
    body.append(exampleRow({ features: { production_action: v.production[0], communication_action: v.communication[0] },
      decision: v.plans[0] }, body.childElementCount));
  });
  await Promise.all([loadRules(), loadPlanner(), loadAudit()]);
  document.body.dataset.ready = "true";
})();
