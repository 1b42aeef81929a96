// One cell: per camera its state, action and confidences with their age; contact and P2's
// eq. (1) detector; the instruction timeline of the last minutes with the predictions each
// rests on; the edge's separation monitor (the verdict the decision used, and separation_m
// and protective_m over time); prediction -> instruction latency; the edges that feed the cell.
"use strict";

(async () => {
  const { el, api, age, time, pct, seconds } = HRC;
  await HRC.start("cells");
  const cell = decodeURIComponent(location.pathname.split("/").pop());
  document.title = `hrc dashboard · ${cell}`;
  const MINUTES = 5;
  document.getElementById("minutes").textContent = String(MINUTES);
  document.getElementById("separation-minutes").textContent = String(MINUTES);

  let summary = null;
  const rows = new Map(); // seq -> {instruction, trigger, latency_ms}
  const preds = new Map(); // prediction id -> prediction (+ received_at, applied)
  let serverEdges = [];
  let dropped = 0;
  let truncated = false;

  function merge(data) {
    for (const r of data.rows || []) rows.set(r.instruction.seq, r);
    for (const [id, p] of Object.entries(data.predictions || {})) preds.set(id, p);
    const cutoff = HRC.clock.now() - MINUTES * 60;
    for (const [seq, r] of rows) if (seconds(r.instruction.issued_at) < cutoff) rows.delete(seq);
    if (preds.size > 5000) { // keep what the remaining rows name
      const named = new Set();
      for (const r of rows.values()) for (const id of idsOf(r.instruction)) named.add(id);
      for (const id of [...preds.keys()]) if (!named.has(id)) preds.delete(id);
    }
  }

  function idsOf(inst) {
    const ids = new Set(inst.basis.prediction_ids || []);
    for (const c of Object.values(inst.basis.cameras || {})) if (c.prediction_id) ids.add(c.prediction_id);
    return ids;
  }

  function sorted() { return [...rows.values()].sort((a, b) => a.instruction.seq - b.instruction.seq); }

  function stateOf(inst) {
    const r = inst.basis.reason;
    return r === "stale" || r === "no_data" ? r : inst.safety_level;
  }

  // ---- sections ------------------------------------------------------------------------
  const KNOWN_PRED = new Set(["id", "cell_id", "camera_id", "edge_id", "captured_at", "action", "safety",
    "contact", "operator_position", "contact_threshold", "received_at", "applied", "models", "separation"]);

  function estimate(e) { return e ? `${e.label} ${pct(e.confidence)}` : "-"; }

  // Provenance (issue 10): null/absent is an edge that named no models, never "none".
  function modelsText(p) {
    if (!("id" in p)) return "";
    if (p.models === null || p.models === undefined) return "models: unknown (the edge named none)";
    return p.models.length ? "models: " + p.models.map((m) => `${m.name} ${m.version} ${m.sha256}`).join(", ")
      : "models: none (rules only)";
  }

  function renderCameras(latest) {
    const body = document.querySelector("#cameras tbody");
    body.replaceChildren();
    if (!latest) return;
    for (const [cam, c] of Object.entries(latest.instruction.basis.cameras || {})) {
      const p = preds.get(c.prediction_id) || {};
      const more = [...HRC.extras(p, KNOWN_PRED).map(([k, v]) => `${k}: ${v}`), modelsText(p)]
        .filter((t) => t).join("; ");
      body.append(el("tr", { dataset: { camera: cam } },
        el("td", {}, cam),
        el("td", { class: "camera-state" }, p.safety ? estimate(p.safety) : (c.state || "-")),
        el("td", {}, c.fresh ? "yes" : "no (not used)"),
        el("td", { class: "camera-action" }, estimate(p.action)),
        el("td", {}, p.edge_id || "-"),
        el("td", {}, p.received_at ? age(seconds(p.received_at)) : "-"),
        el("td", {}, time(p.captured_at), more ? el("div", { class: "extra" }, more) : null)));
    }
  }

  function renderContact(latest) {
    const box = document.getElementById("contact");
    box.replaceChildren();
    if (!latest) return;
    const b = latest.instruction.basis;
    const withContact = [...idsOf(latest.instruction)].map((id) => preds.get(id))
      .filter((p) => p && ("contact" in p)).sort((a, b2) => seconds(b2.received_at) - seconds(a.received_at))[0];
    const eq1 = b.contact_threshold === true ? "fired (|tau_ext| > epsilon on some joint)"
      : b.contact_threshold === false ? "quiet" : "no telemetry (unknown)";
    const items = [
      ["contact type", b.contact || "unknown"],
      ["classifier", withContact && withContact.contact ? estimate(withContact.contact) : "-"],
      ["P2 eq. (1) detector", eq1],
      ["level raised by eq. (1)", b.threshold_raised ? "yes: at least caution" : "no"],
      ["fused safety state", b.safety_state || "-"],
      ["level", latest.instruction.safety_level],
    ];
    const model = withContact && withContact.contact && (withContact.models || []).find((m) => m.name === "contact");
    if (model) items.push(["contact model", `${model.version} ${model.sha256}`]);
    if (withContact) {
      for (const [k, v] of HRC.extras(withContact, KNOWN_PRED)) if (k.startsWith("contact")) items.push([k, v]);
    }
    for (const [k, v] of items) box.append(el("dt", {}, k), el("dd", { dataset: { key: k } }, v));
  }

  const metres = (v) => (typeof v === "number" ? `${v.toFixed(2)} m` : "unknown");

  function renderSeparation(latest) {
    const box = document.getElementById("separation");
    box.replaceChildren();
    if (!latest) return;
    const b = latest.instruction.basis;
    const s = b.separation;
    const by = { cdm: "the CDM table", separation: "the separation monitor", both: "both alike" };
    const items = [["decided by", b.decided_by ? by[b.decided_by] || b.decided_by
      : "the CDM alone (this cell's edge sends no separation)"]];
    if (b.separation_unknown) {
      items.push(["separation", `unknown (${b.separation_unknown}): at least caution, hold`]);
    }
    if (s) {
      items.push(["level", s.level], ["speed scale", s.speed_scale.toFixed(2)],
        ["separation_m", metres(s.separation_m)], ["protective_m", metres(s.protective_m)],
        ["closest pair", s.closest ? `${s.closest.human_part} ↔ ${s.closest.robot_link}` : "-"],
        ["reason", s.reason], ["from", `${s.camera_id}@${s.edge_id}`]);
    }
    for (const [k, v] of items) box.append(el("dt", {}, k), el("dd", { dataset: { key: k } }, v));
  }

  // Every prediction of the window with a separation (the cell's recent predictions the page
  // holds), by receive time (the server's clock, as the rest of the page); an instruction
  // whose prediction is not loaded gives its basis' copy at its issue time.
  function separationPoints(list) {
    const byId = new Map();
    for (const p of preds.values()) {
      if (p.separation && p.applied !== false) byId.set(p.id, { t: seconds(p.received_at), s: p.separation });
    }
    for (const r of list) {
      const s = r.instruction.basis.separation;
      if (s && !byId.has(s.prediction_id)) byId.set(s.prediction_id, { t: seconds(r.instruction.issued_at), s });
    }
    const cutoff = HRC.clock.now() - MINUTES * 60;
    return [...byId.values()].filter((p) => p.t >= cutoff).sort((a, b) => a.t - b.t)
      .map((p) => ({ t: p.t, separation: p.s.separation_m, protective: p.s.protective_m, level: p.s.level }));
  }

  function renderSeparationChart(list) {
    const points = separationPoints(list);
    const now = HRC.clock.now();
    const t0 = Math.max(now - MINUTES * 60, (points.length ? points[0].t : now) - 5);
    HRCChart.separation(document.getElementById("separation-chart"), points, t0, now);
  }

  function renderLatency(list) {
    const receive = [], capture = [];
    let previous = null;
    for (const r of list) {
      if (r.trigger && r.trigger !== previous && r.latency_ms) {
        const t = seconds(r.instruction.issued_at);
        receive.push([t, r.latency_ms.receive]);
        capture.push([t, r.latency_ms.capture]);
      }
      previous = r.trigger;
    }
    const now = HRC.clock.now();
    // from the first point (at most the window back): a young page still shows a readable chart
    const t0 = Math.max(now - MINUTES * 60, (receive.length ? receive[0][0] : now) - 5);
    HRCChart.latency(document.getElementById("latency"), [
      { name: "received → instruction (cloud)", cls: "receive", points: receive },
      { name: "captured → instruction (edge clock)", cls: "capture", points: capture },
    ], t0, now);
  }

  function segmentsOf(list) {
    const segs = [];
    for (const r of list) {
      const i = r.instruction;
      const key = [stateOf(i), i.command.kind, i.plan, i.basis.reason].join("|");
      const last = segs[segs.length - 1];
      if (last && last.key === key) last.rows.push(r);
      else segs.push({ key, state: stateOf(i), rows: [r], from: seconds(i.issued_at) });
    }
    for (let k = 0; k < segs.length; k++) segs[k].to = k + 1 < segs.length ? segs[k + 1].from : HRC.clock.now();
    return segs;
  }

  function predChip(id) {
    const p = preds.get(id);
    if (!p) return el("span", { class: "pred" }, `${id.slice(0, 8)}… (not loaded)`);
    const parts = [`${p.camera_id}@${p.edge_id}`];
    if (p.safety) parts.push(estimate(p.safety));
    if (p.action) parts.push(estimate(p.action));
    if (p.contact) parts.push(estimate(p.contact));
    if (p.contact_threshold !== null && p.contact_threshold !== undefined) parts.push(`eq.(1) ${p.contact_threshold}`);
    if (p.separation) parts.push(`separation ${p.separation.level} ${metres(p.separation.separation_m)}`);
    if (!p.applied) parts.push("late: not applied");
    return el("span", { class: "pred", title: `${p.id} captured ${p.captured_at}` }, parts.join(" · "));
  }

  function segmentBody(seg) {
    const table = el("table", { class: "grid" }, el("tr", {}, el("th", {}, "seq"), el("th", {}, "issued"),
      el("th", {}, "state"), el("th", {}, "contact"), el("th", {}, "rests on")));
    const shown = seg.rows.slice(-20).reverse();
    for (const r of shown) {
      const i = r.instruction;
      const on = el("td", {});
      for (const id of i.basis.prediction_ids || []) on.append(predChip(id));
      table.append(el("tr", {}, el("td", {}, String(i.seq)), el("td", {}, time(i.issued_at)),
        el("td", {}, i.basis.safety_state || "-"), el("td", {}, i.basis.contact || "-"), on));
    }
    if (seg.rows.length > shown.length) {
      table.append(el("tr", {}, el("td", { colspan: 5, class: "muted" },
        `… and ${seg.rows.length - shown.length} older instructions of this segment`)));
    }
    return table;
  }

  const open = new Set(); // segments the user opened (by first seq) stay open
  function renderTimeline(list) {
    const segs = segmentsOf(list);
    const now = HRC.clock.now();
    HRCChart.strip(document.getElementById("strip"), segs, now - MINUTES * 60, now);
    const box = document.getElementById("timeline");
    box.replaceChildren();
    for (const seg of segs.slice(-100).reverse()) {
      const first = seg.rows[0].instruction;
      const id = String(first.seq);
      const details = el("details", { class: `segment state-${seg.state}`, dataset: { seq: id, state: seg.state } });
      details.open = open.has(id);
      details.append(el("summary", {},
        `${time(first.issued_at)} – ${seg.to >= now - 0.001 ? "now" : time(new Date(seg.to * 1000).toISOString())}  `,
        el("b", {}, seg.state.toUpperCase()),
        `  ${first.command.kind} · plan ${first.plan || "none"} · reason ${first.basis.reason}`,
        `  (${seg.rows.length} instruction${seg.rows.length > 1 ? "s" : ""})`));
      if (details.open) details.append(segmentBody(seg));
      details.addEventListener("toggle", () => {
        if (details.open) { open.add(id); if (details.childElementCount < 2) details.append(segmentBody(seg)); }
        else open.delete(id);
      });
      box.append(details);
    }
    const notes = [];
    if (truncated) notes.push("older instructions of the window are left out (limit reached)");
    if (dropped) notes.push(`${dropped} live instructions were skipped (this page fell behind)`);
    document.getElementById("timeline-note").textContent = notes.join("; ");
  }

  const KNOWN_EDGE = new Set(["edge_id", "cameras", "predictions", "last_received_at", "capture_to_receive_ms"]);
  function renderEdges() {
    const edges = new Map();
    for (const e of serverEdges) edges.set(e.edge_id, { ...e });
    for (const p of preds.values()) {
      const e = edges.get(p.edge_id) || { edge_id: p.edge_id, cameras: [] };
      if (!e.cameras.includes(p.camera_id)) e.cameras = [...e.cameras, p.camera_id].sort();
      if (!e.last_received_at || seconds(p.received_at) > seconds(e.last_received_at)) {
        e.last_received_at = p.received_at;
        e.capture_to_receive_ms = (seconds(p.received_at) - seconds(p.captured_at)) * 1000;
      }
      edges.set(p.edge_id, e);
    }
    const body = document.querySelector("#edges tbody");
    body.replaceChildren();
    for (const e of [...edges.values()].sort((a, b) => (a.edge_id < b.edge_id ? -1 : 1))) {
      const more = HRC.extras(e, KNOWN_EDGE).map(([k, v]) => `${k}: ${v}`).join("; ");
      body.append(el("tr", { dataset: { edge: e.edge_id } }, el("td", {}, e.edge_id), el("td", {}, e.cameras.join(", ")),
        el("td", {}, age(seconds(e.last_received_at))),
        el("td", {}, typeof e.capture_to_receive_ms === "number" ? `${e.capture_to_receive_ms.toFixed(1)} ms` : "-"),
        el("td", { class: "extra" }, more || "-")));
    }
  }

  let pending = false;
  function render() {
    pending = false;
    const slot = document.getElementById("tile-slot");
    if (summary) slot.replaceChildren(HRC.renderTile(summary, false));
    const list = sorted();
    const latest = list[list.length - 1];
    renderCameras(latest);
    renderContact(latest);
    renderSeparation(latest);
    renderSeparationChart(list);
    renderLatency(list);
    renderTimeline(list);
    renderEdges();
  }
  function schedule() { if (!pending) { pending = true; setTimeout(render, 150); } }

  const detail = await api(`/dashboard/api/cells/${encodeURIComponent(cell)}`);
  HRC.clock.sync(detail.now);
  summary = detail.summary;
  serverEdges = detail.edges;
  merge(detail.current);
  const history = await api(`/dashboard/api/cells/${encodeURIComponent(cell)}/timeline?minutes=${MINUTES}`);
  truncated = history.truncated;
  merge(history);
  render();

  const take = (list) => { const s = list.find((c) => c.cell_id === cell); if (s) summary = s; schedule(); };
  HRC.stream(cell, {
    snapshot: (d) => take(d.cells),
    cells: (d) => take(d.cells),
    focus: (d) => { merge(d); dropped += d.dropped || 0; schedule(); },
  });
  HRC.onConnection(schedule);
  setInterval(schedule, 1000);
})();
