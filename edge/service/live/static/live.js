// hrc edge live view: polls /live/api/state about twice a second and shows, per camera, the
// newest frame with its skeleton, the person crop, Algorithm 1's picks and the labels; per
// robot tau_ext of the last seconds and the contact decisions; over a calibrated frame the
// separation monitor: the robot's capsules and the closest pair, in the verdict's colour. Plain JavaScript of our own,
// no libraries; text is set with textContent, never as HTML. Pictures are fetched only when
// the state names a new one. A camera or robot that stopped, or a lost edge, is shown stale
// or unknown, never as current.
"use strict";

(() => {
  const PERIOD_MS = 500;
  const NS = "http://www.w3.org/2000/svg";
  const CONTACT_COLOURS = {
    no_contact: "#90a4ae", intentional_link5: "#1565c0", intentional_link6: "#42a5f5",
    incidental_link5: "#c62828", incidental_link6: "#ef5350",
  };
  const LEVEL_COLOURS = { safe: "#2e7d32", caution: "#f9a825", danger: "#c62828" };
  const JOINT_COLOURS = ["#1565c0", "#2e7d32", "#ef6c00", "#6a1b9a", "#00838f", "#ad1457", "#4e342e"];

  function el(tag, attrs, ...children) {
    const node = document.createElement(tag);
    for (const [k, v] of Object.entries(attrs || {})) {
      if (v === null || v === undefined || v === false) continue;
      if (k === "class") node.className = v;
      else node.setAttribute(k, v === true ? "" : String(v));
    }
    for (const c of children) {
      if (c === null || c === undefined) continue;
      node.append(c instanceof Node ? c : document.createTextNode(String(c)));
    }
    return node;
  }

  function svg(tag, attrs, text) {
    const node = document.createElementNS(NS, tag);
    for (const [k, v] of Object.entries(attrs || {})) node.setAttribute(k, String(v));
    if (text !== undefined) node.textContent = text;
    return node;
  }

  const pct = (x) => (typeof x === "number" ? Math.round(x * 100) + " %" : "-");
  const ago = (s) => (typeof s === "number" ? (s < 10 ? s.toFixed(1) : Math.round(s)) + " s ago" : "never");

  // An <img> shows the picture the state names; a failed load is retried at the next refresh.
  // What a picture shows (``about``: its frame's seq and skeletons) is kept by its URL and
  // attached when that very picture has loaded (img.currentSrc), as a newer one may have been
  // asked for meanwhile.
  function show(img, url, about) {
    img.hidden = !url;
    if (!url || img.dataset.want === url) return;
    img.dataset.want = url;
    if (!img.about) {
      img.about = new Map();
      img.onload = () => {
        img.dataset.shown = img.currentSrc;
        const shown = img.about.get(img.currentSrc);
        if (shown) { img.dataset.seq = String(shown.seq); img.liveSkeletons = shown.skeletons; }
      };
      img.onerror = () => { delete img.dataset.want; };
    }
    if (about) {
      img.about.set(new URL(url, location.href).href, about);
      while (img.about.size > 8) img.about.delete(img.about.keys().next().value);
    }
    img.src = url;
  }

  function probs(box, title, rows, chosen) {
    box.replaceChildren(el("h4", {}, title));
    if (!rows) { box.append(el("p", { class: "muted" }, "models not run at this tick (nobody in view)")); return; }
    for (const r of rows) {
      const bar = el("div", { class: "bar" }, el("span", {}));
      bar.firstChild.style.width = Math.round(r.p * 100) + "%";
      box.append(el("div", { class: "row" + (r.label === chosen ? " top" : ""), "data-label": r.label },
        el("span", {}, r.label), bar, el("span", {}, pct(r.p))));
    }
  }

  function kv(box, pairs) {
    box.replaceChildren();
    for (const [k, v] of pairs) box.append(el("dt", {}, k), el("dd", { "data-key": k }, v));
  }

  // ---- a camera -------------------------------------------------------------------------
  function cameraCard(c) {
    const card = el("section", { class: "card camera", "data-cell": c.cell, "data-camera": c.camera });
    const parts = {
      badge: el("span", { class: "badge" }), meta: el("span", { class: "muted meta" }),
      frame: el("img", { class: "frame", alt: `newest frame of ${c.camera}` }),
      overlay: svg("svg", { class: "overlay", "aria-label": "robot capsules and the closest pair" }),
      separation: el("dl", { class: "kv separation" }),
      crop: el("img", { class: "crop", alt: "person crop" }),
      strip: el("img", { class: "strip", alt: "the frames Algorithm 1 picked" }),
      safety: el("img", { class: "safety", alt: "the safety model's clip" }),
      frameCaption: el("figcaption", {}), cropCaption: el("figcaption", {}),
      action: el("div", { class: "probs action" }), state: el("div", { class: "probs safety" }),
      facts: el("dl", { class: "kv facts" }), algorithm: el("h4", {}), slots: el("div", {}),
    };
    card.append(
      el("div", { class: "head" }, el("h3", {}, `${c.cell} / ${c.camera}`), parts.badge, parts.meta),
      el("div", { class: "pictures" },
        el("figure", {}, el("div", { class: "framed" }, parts.frame, parts.overlay), parts.frameCaption),
        el("figure", {}, parts.crop, parts.cropCaption)),
      el("div", { class: "labels" }, parts.action, parts.state, parts.facts, parts.separation),
      el("div", { class: "algorithm" }, parts.algorithm, parts.strip, parts.slots,
        el("figure", {}, parts.safety,
          el("figcaption", {}, "safety model input: the newest frames, skeletons drawn, at its size"))),
    );
    card.parts = parts;
    return card;
  }

  // The history as slots, Algorithm 1's picks filled: RGB (N of N*T) and skeleton (N_s of N_s*T_s).
  function slots(box, t) {
    const W = 900, row = 14, L = 112;
    const root = svg("svg", { viewBox: `0 0 ${W} ${2 * row + 14}`, role: "img", "aria-label": "Algorithm 1 picks" });
    const lines = [["RGB", t.history, t.picked.map((p) => p.index)], ["skeleton", t.skeleton_history, t.skeleton_picked]];
    lines.forEach(([name, length, picked], k) => {
      const y = 2 + k * (row + 4), w = (W - L) / Math.max(1, length), chosen = new Set(picked);
      root.append(svg("text", { x: 0, y: y + row - 3, "font-size": 11 }, `${name} ${picked.length}/${length}`));
      for (let i = 0; i < length; i++) {
        root.append(svg("rect", { x: L + i * w, y, width: Math.max(0.5, w - (w > 3 ? 1 : 0)), height: row,
          fill: chosen.has(i) ? "#263238" : "#eceff1", class: chosen.has(i) ? "picked" : "slot" }));
      }
    });
    root.append(svg("text", { x: L, y: 2 * row + 13, "font-size": 10 }, "oldest"));
    root.append(svg("text", { x: W, y: 2 * row + 13, "font-size": 10, "text-anchor": "end" }, "newest"));
    box.replaceChildren(root);
  }

  // The robot's capsules (wide translucent strokes, round caps: a capsule's outline) and the
  // closest pair (a line from the human's point to the robot's), in the verdict's colour.
  function drawOverlay(root, f) {
    root.replaceChildren();
    const o = f && f.separation;
    if (!o) return;
    root.setAttribute("viewBox", `0 0 ${f.display[0]} ${f.display[1]}`);
    const colour = LEVEL_COLOURS[o.level] || "#9e9e9e";
    for (const c of o.capsules) {
      if (!c.a || !c.b) continue;
      root.append(svg("line", { x1: c.a[0], y1: c.a[1], x2: c.b[0], y2: c.b[1], class: "capsule",
        stroke: colour, "stroke-opacity": 0.35, "stroke-width": Math.max(2, 2 * (c.radius || 1)),
        "stroke-linecap": "round", "data-link": c.link }));
      root.append(svg("line", { x1: c.a[0], y1: c.a[1], x2: c.b[0], y2: c.b[1], class: "capsule-axis",
        stroke: colour, "stroke-width": 1 }));
    }
    const p = o.closest;
    if (p && p.human && p.robot) {
      root.append(svg("line", { x1: p.human[0], y1: p.human[1], x2: p.robot[0], y2: p.robot[1], class: "closest",
        stroke: colour, "stroke-width": 3, "stroke-dasharray": "6 3" }));
      for (const q of [p.human, p.robot]) {
        root.append(svg("circle", { cx: q[0], cy: q[1], r: 4, fill: colour, stroke: "#fff", "stroke-width": 1.5 }));
      }
    }
  }

  function separationFacts(box, g) {
    if (!g) { kv(box, [["separation", "no verdict of the guard for this cell"]]); return; }
    const m = (v) => (typeof v === "number" ? `${v.toFixed(2)} m` : "unknown");
    kv(box, [
      ["separation", `${g.level.toUpperCase()} · speed ${g.speed_scale.toFixed(2)} · ${g.reason}`],
      ["separation_m", m(g.separation_m)],
      ["protective_m", m(g.protective_m)],
      ["closest pair", g.closest ? `${g.closest.human_part} ↔ ${g.closest.robot_link}` : "-"],
      ["guard verdict", ago(g.age_s)],
    ]);
    const chip = box.querySelector('dd[data-key="separation"]');
    chip.className = `level ${g.level}`;
  }

  function updateCamera(card, c, stale_s, guard) {
    const p = card.parts, f = c.frame, t = c.tick;
    const stale = !f || f.age_s > stale_s;
    card.classList.toggle("stale", stale);
    p.badge.className = "badge" + (stale ? " stale" : "");
    p.badge.textContent = !f ? "NO FRAME" : stale ? `STALE: no frame for ${ago(f.age_s)}` : "LIVE";
    if (f) {
      p.meta.textContent = `frame #${f.seq}, ${ago(f.age_s)}, ${f.size[0]}x${f.size[1]} ${f.encoding}, ` +
        `${f.bodies} ${f.bodies === 1 ? "body" : "bodies"}${f.calibrated ? ", calibrated" : ""}`;
      p.frameCaption.textContent = `newest frame, ${f.skeletons.length} skeleton(s) drawn by the edge`;
      show(p.frame, f.image, { seq: f.seq, skeletons: f.skeletons });
    }
    drawOverlay(p.overlay, f);
    separationFacts(p.separation, guard);
    if (!t) {
      p.algorithm.textContent = "no tick yet";
      probs(p.action, "Action (P1 fusion network)", null);
      probs(p.state, "Safety state (P2 3D-CNN)", null);
      return;
    }
    const N = t.picked.length, Ns = t.skeleton_picked.length;
    p.algorithm.textContent = `Algorithm 1 at tick ${t.tick} (${ago(t.age_s)}): ${N} of ${t.history} RGB frames ` +
      `(crops below, oldest first), ${Ns} of ${t.skeleton_history} skeleton frames`;
    p.cropCaption.textContent = t.bodies.length ? `person crop of ${t.bodies[0]} (fusion input), tick ${t.tick}` : "";
    for (const kind of ["crop", "strip", "safety"]) show(p[kind], t.images[kind]);
    slots(p.slots, t);
    probs(p.action, "Action (P1 fusion network)", t.action_probs, t.action && t.action.label);
    const state = t.safety ? t.safety.label : null;
    probs(p.state, "Safety state (P2 3D-CNN)", t.safety_probs, state);
    p.state.firstChild.append(" ", el("span", { class: `chip ${state || "none"}` }, state || "none"));
    const pos = t.operator_position;
    kv(p.facts, [
      ["action", t.action ? `${t.action.label} ${pct(t.action.confidence)}` : "none (no operator seen)"],
      ["safety", t.safety ? `${t.safety.label} ${pct(t.safety.confidence)}` : "none"],
      ["contact", t.contact ? `${t.contact.label} ${pct(t.contact.confidence)}` : "no fresh telemetry"],
      ["P2 eq. (1)", t.contact_threshold === null ? "no telemetry" : t.contact_threshold ? "fired" : "quiet"],
      ["operator at", pos ? pos.map((v) => v.toFixed(2)).join(", ") + " m" : "unknown (no calibration)"],
      ["bodies", t.bodies.length ? t.bodies.join(", ") + " (slot 0 first)" : "none"],
      ["prediction", t.prediction_id],
    ]);
  }

  // ---- a robot --------------------------------------------------------------------------
  function robotCard(r) {
    const card = el("section", { class: "card robot", "data-cell": r.cell, "data-robot": r.robot });
    const parts = {
      badge: el("span", { class: "badge" }), meta: el("span", { class: "muted meta" }),
      joints: el("div", { class: "joints" }), decisions: el("div", { class: "decisions" }),
      latest: el("div", { class: "probs contact" }),
    };
    const legend = el("div", { class: "legend" });
    for (const [label, colour] of Object.entries(CONTACT_COLOURS)) {
      const swatch = el("span", { class: "swatch" });
      swatch.style.background = colour;
      legend.append(el("span", {}, swatch, label));
    }
    legend.append(el("span", {}, "▲ eq. (1) fired"));
    card.append(
      el("div", { class: "head" }, el("h3", {}, `${r.cell} / ${r.robot}`), parts.badge, parts.meta),
      el("h4", {}, "tau_ext per joint (Nm), envelope per bucket; dashed: P2 eq. (1) ±ε"), parts.joints,
      el("h4", {}, "Contact decisions (1D-CNN over the last window)"), parts.decisions, legend, parts.latest,
    );
    card.parts = parts;
    return card;
  }

  function joints(box, series, thresholds, seconds) {
    const W = 900, row = 34, L = 74, n = series.min.length;
    const root = svg("svg", { viewBox: `0 0 ${W} ${n * row + 14}`, role: "img", "aria-label": "tau_ext per joint" });
    const x = (t) => L + (1 + t / seconds) * (W - L - 4);
    for (let j = 0; j < n; j++) {
      const top = j * row + 2, h = row - 6, lo = series.min[j], hi = series.max[j], eps = thresholds[j];
      const peak = Math.max(eps * 1.3, ...hi.map(Math.abs), ...lo.map(Math.abs));
      const y = (v) => top + h / 2 - (v / peak) * (h / 2);
      root.append(svg("text", { x: 0, y: top + h / 2 + 4, "font-size": 11 }, `J${j + 1} ε ${eps}`));
      root.append(svg("line", { x1: L, x2: W - 4, y1: y(0), y2: y(0), stroke: "#e0e0e0" }));
      for (const v of [eps, -eps]) {
        root.append(svg("line", { x1: L, x2: W - 4, y1: y(v), y2: y(v), stroke: "#c62828",
          "stroke-dasharray": "4 3", "stroke-width": 0.8 }));
      }
      if (!series.t.length) continue;
      const upper = series.t.map((t, i) => `${x(t).toFixed(1)},${y(hi[i]).toFixed(1)}`);
      const lower = series.t.map((t, i) => `${x(t).toFixed(1)},${y(lo[i]).toFixed(1)}`).reverse();
      root.append(svg("polygon", { points: upper.concat(lower).join(" "), fill: JOINT_COLOURS[j],
        stroke: JOINT_COLOURS[j], "stroke-width": 1, class: `joint joint-${j + 1}` }));
    }
    root.append(svg("text", { x: L, y: n * row + 12, "font-size": 10 }, `-${seconds} s`));
    root.append(svg("text", { x: W - 4, y: n * row + 12, "font-size": 10, "text-anchor": "end" }, "newest sample"));
    box.replaceChildren(root);
  }

  function decisions(box, list, seconds) {
    const W = 900, L = 74, H = 30;
    const root = svg("svg", { viewBox: `0 0 ${W} ${H}`, role: "img", "aria-label": "contact decisions" });
    root.append(svg("rect", { x: L, y: 10, width: W - L - 4, height: 16, fill: "#eceff1" }));
    const x = (age) => W - 4 - (age / seconds) * (W - L - 4);
    const w = Math.max(2, (W - L) / Math.max(1, list.length));
    for (const d of list) {
      root.append(svg("rect", { x: x(d.age_s) - w, y: 10, width: w, height: 16, class: "decision",
        fill: d.label ? CONTACT_COLOURS[d.label] || "#9e9e9e" : "#212121" }));
      if (d.threshold) root.append(svg("text", { x: x(d.age_s) - w / 2, y: 9, "font-size": 9,
        "text-anchor": "middle", fill: "#c62828", class: "fired" }, "▲"));
    }
    root.append(svg("text", { x: 0, y: 22, "font-size": 11 }, `${list.length} runs`));
    box.replaceChildren(root);
  }

  function updateRobot(card, r, stale_s, seconds) {
    const p = card.parts, d = r.latest;
    const stale = !d || d.age_s > stale_s;
    card.classList.toggle("stale", stale);
    p.badge.className = "badge" + (stale ? " stale" : "");
    p.badge.textContent = !d ? "NO DECISION" : stale ? `STALE: no telemetry for ${ago(d.age_s)}` : "LIVE";
    p.meta.textContent = !d ? `${r.tau_ext.samples} samples` :
      `latest: ${d.label || "no model result"} ${pct(d.confidence)}, eq. (1) ${d.threshold ? "fired" : "quiet"}, ` +
      `${ago(d.age_s)}; ${r.tau_ext.samples} samples shown`;
    joints(p.joints, r.tau_ext, r.thresholds, seconds);
    decisions(p.decisions, r.decisions, seconds);
    probs(p.latest, "Latest contact decision", d ? d.probs : null, d ? d.label : null);
  }

  // ---- the loop -------------------------------------------------------------------------
  const cards = new Map();

  function place(container, key, make, data) {
    let card = cards.get(key);
    if (!card) { card = make(data); cards.set(key, card); container.append(card); }
    return card;
  }

  function render(state) {
    document.getElementById("edge").textContent = `edge ${state.edge}`;
    const seen = new Set();
    const guard = new Map((state.guard || []).map((g) => [g.cell, g]));
    for (const c of state.cameras) {
      const key = `camera|${c.cell}|${c.camera}`;
      seen.add(key);
      updateCamera(place(document.getElementById("cameras"), key, cameraCard, c), c, state.stale_s, guard.get(c.cell));
    }
    for (const r of state.robots) {
      const key = `robot|${r.cell}|${r.robot}`;
      seen.add(key);
      updateRobot(place(document.getElementById("robots"), key, robotCard, r), r, state.stale_s, state.seconds);
    }
    for (const [key, card] of cards) if (!seen.has(key)) { card.remove(); cards.delete(key); }
    document.getElementById("empty").hidden = cards.size > 0;
  }

  function connection(ok, why) {
    const banner = document.getElementById("connection");
    banner.hidden = ok;
    banner.textContent = ok ? "" : `Connection to the edge lost (${why}); what is shown is not current.`;
    for (const card of cards.values()) {
      card.classList.toggle("unknown", !ok);
      if (!ok) { card.parts.badge.className = "badge unknown"; card.parts.badge.textContent = "UNKNOWN"; }
    }
  }

  async function refresh() {
    const abort = new AbortController();
    const timer = setTimeout(() => abort.abort(), 2000);
    let ok = false;
    try {
      const resp = await fetch("/live/api/state", { cache: "no-store", signal: abort.signal });
      if (!resp.ok) throw new Error(`HTTP ${resp.status}`);
      render(await resp.json());
      connection(true);
      document.body.dataset.ready = "true";
      ok = true;
    } catch (err) {
      connection(false, err.name === "AbortError" ? "no answer within 2 s" : String(err.message || err));
    } finally {
      clearTimeout(timer);
      setTimeout(refresh, ok ? PERIOD_MS : 2 * PERIOD_MS);
    }
  }

  refresh();
})();
