// hrc dashboard: what every signed-in page shares (the session, the header, the event
// stream, the server's clock, tiles). Plain JavaScript of our own, no libraries; every text
// is set with textContent, never as HTML.
"use strict";

const HRC = (() => {
  // ---- the server's clock: ages are judged on it, not on this computer's clock ----------
  let offset = 0; // server seconds minus local seconds, from the newest event
  const clock = {
    sync(serverNow) { if (typeof serverNow === "number") offset = serverNow - Date.now() / 1000; },
    now() { return Date.now() / 1000 + offset; },
  };

  // ---- small DOM helpers -----------------------------------------------------------------
  function el(tag, attrs, ...children) {
    const node = document.createElement(tag);
    for (const [k, v] of Object.entries(attrs || {})) {
      if (v === null || v === undefined || v === false) continue;
      if (k === "class") node.className = v;
      else if (k === "dataset") Object.assign(node.dataset, v);
      else node.setAttribute(k, v === true ? "" : String(v));
    }
    for (const c of children) {
      if (c === null || c === undefined) continue;
      node.append(c instanceof Node ? c : document.createTextNode(String(c)));
    }
    return node;
  }

  function seconds(iso) { return iso ? Date.parse(iso) / 1000 : null; }

  function age(t) {
    if (t === null || t === undefined) return "never";
    const s = Math.max(0, clock.now() - t);
    if (s < 10) return s.toFixed(1) + " s ago";
    if (s < 120) return Math.round(s) + " s ago";
    if (s < 7200) return Math.round(s / 60) + " min ago";
    return Math.round(s / 3600) + " h ago";
  }

  function time(iso) {
    if (!iso) return "-";
    const d = new Date(iso);
    return d.toISOString().slice(11, 23);
  }

  function pct(x) { return typeof x === "number" ? Math.round(x * 100) + " %" : "-"; }

  // ---- the API ---------------------------------------------------------------------------
  let session = null;

  class ApiError extends Error {
    constructor(status, detail) {
      super(typeof detail === "string" ? detail : JSON.stringify(detail));
      this.status = status;
      this.detail = detail;
    }
  }

  async function api(path, options = {}) {
    const headers = { Accept: "application/json" };
    if (options.body !== undefined) headers["Content-Type"] = "application/json";
    if (options.method && options.method !== "GET" && session) headers["X-CSRF-Token"] = session.csrf;
    const resp = await fetch(path, {
      method: options.method || "GET",
      headers,
      credentials: "same-origin",
      body: options.body === undefined ? undefined : JSON.stringify(options.body),
    });
    let data = null;
    try { data = await resp.json(); } catch (_) { data = null; }
    if (resp.status === 401 && !options.signIn) {
      location.href = "/dashboard/login";
      throw new ApiError(401, "not signed in");
    }
    if (!resp.ok) throw new ApiError(resp.status, data ? data.detail : resp.statusText);
    return data;
  }

  // Render the API's error as it gave it: a string, or FastAPI's list of {loc, msg, type}.
  function showError(box, err) {
    box.hidden = false;
    box.replaceChildren();
    const detail = err instanceof ApiError ? err.detail : String(err);
    box.append(el("div", { class: "status" }, `The API refused it (${err.status || "error"}):`));
    if (Array.isArray(detail)) {
      for (const d of detail) {
        box.append(el("div", { class: "detail" }, `${(d.loc || []).join(".")}: ${d.msg}`));
      }
    } else {
      box.append(el("div", { class: "detail" }, String(detail)));
    }
  }

  async function signOut() {
    try { await api("/dashboard/api/session", { method: "DELETE" }); } finally {
      location.href = "/dashboard/login";
    }
  }

  async function start(here) {
    session = await api("/dashboard/api/me");
    const bar = document.getElementById("bar");
    const nav = el("nav", {}, el("a", { href: "/dashboard/", class: here === "cells" ? "here" : null }, "Cells"));
    if (session.may_read_admin) {
      nav.append(el("a", { href: "/dashboard/admin", class: here === "admin" ? "here" : null }, "Admin"));
    }
    const out = el("button", { id: "sign-out", type: "button", class: "secondary" }, "Sign out");
    out.addEventListener("click", signOut);
    bar.replaceChildren(
      el("span", { class: "brand" }, "hrc dashboard"), nav,
      el("span", { class: "who", id: "who" }, `${session.name} (${session.role})`), out,
    );
    return session;
  }

  // ---- the event stream ------------------------------------------------------------------
  // One EventSource per page. The page is "connected" while events arrive (the server sends
  // at least one a second); otherwise every tile shows unknown, never its last colour.
  let connected = false;
  const listeners = [];

  function setConnected(value, why) {
    if (connected === value) return;
    connected = value;
    const banner = document.getElementById("connection");
    if (banner) {
      banner.hidden = value;
      banner.textContent = value ? "" : `Connection to the cloud lost (${why}); showing unknown until it is back.`;
    }
    for (const fn of listeners) fn(value);
  }

  function stream(cell, handlers) {
    let source = null;
    let last = 0;
    const open = () => {
      source = new EventSource("/dashboard/api/stream" + (cell ? "?cell=" + encodeURIComponent(cell) : ""));
      for (const name of ["snapshot", "cells", "focus", "tick"]) {
        source.addEventListener(name, (ev) => {
          const data = JSON.parse(ev.data);
          clock.sync(data.now);
          last = Date.now();
          setConnected(true);
          if (handlers[name]) handlers[name](data);
        });
      }
      source.onerror = () => {
        if (source.readyState === EventSource.CLOSED) {
          // an HTTP error (e.g. 401, 503): EventSource gives up; check why, then retry
          setConnected(false, "stream refused");
          api("/dashboard/api/me").then(() => setTimeout(open, 2000), () => {});
        } else {
          setConnected(false, "stream broken");
        }
      };
    };
    open();
    setInterval(() => { if (Date.now() - last > 3000) setConnected(false, "no event for 3 s"); }, 500);
  }

  function onConnection(fn) { listeners.push(fn); }
  function isConnected() { return connected; }

  // ---- tiles -----------------------------------------------------------------------------
  const LABELS = { safe: "SAFE", caution: "CAUTION", danger: "DANGER", stale: "STALE",
    no_data: "NO DATA", unknown: "UNKNOWN" };

  // What a tile shows: unknown while the page has no live stream; stale or no_data from the
  // instruction's reason, or when the page's copy outlived its valid_until (the robot must
  // have stopped then); else the safety level.
  function tileState(s) {
    if (!connected) return "unknown";
    const reason = s.basis && s.basis.reason;
    if (reason === "no_data") return "no_data";
    if (reason === "stale") return "stale";
    if (clock.now() > seconds(s.valid_until)) return "stale";
    return s.safety_level;
  }

  function commandText(c) {
    if (!c) return "-";
    let t = `${c.kind} · speed ${Number(c.speed_scale).toFixed(2)}`;
    if (c.target) t += ` → (${c.target.x.toFixed(2)}, ${c.target.y.toFixed(2)})`;
    return t;
  }

  const KNOWN_BASIS = new Set(["reason", "production_action", "communication_action",
    "safety_state", "contact", "contact_threshold", "threshold_raised", "cameras",
    "prediction_ids", "rules_version", "tree_version", "models", "decided_by", "separation",
    "separation_unknown"]);

  // The edge's separation verdict in one line (null: the cell's edge sends none).
  function separationText(b) {
    if (b.separation_unknown) return `separation unknown (${b.separation_unknown}) · decided by ${b.decided_by}`;
    const s = b.separation;
    if (!s) return null;
    const m = typeof s.separation_m === "number" ? `${s.separation_m.toFixed(2)} m` : "distance unknown";
    return `separation ${s.level} ${m} · decided by ${b.decided_by}`;
  }

  // Fields of newer data this page does not know yet (e.g. a latched stop, expected sources,
  // a reason for an unknown contact): shown as they come, so nothing is hidden.
  function extras(obj, known) {
    const out = [];
    for (const [k, v] of Object.entries(obj || {})) {
      if (known.has(k) || v === null || v === undefined) continue;
      if (typeof v === "object" && !Array.isArray(v) && Object.keys(v).length === 0) continue;
      if (Array.isArray(v) && v.length === 0) continue;
      out.push([k, typeof v === "object" ? JSON.stringify(v) : String(v)]);
    }
    return out;
  }

  function renderTile(s, link) {
    const state = tileState(s);
    const b = s.basis || {};
    const cams = el("div", { class: "cams" });
    for (const [cam, c] of Object.entries(b.cameras || {})) {
      cams.append(el("span", { class: c.fresh ? "fresh" : "not-fresh", title: c.fresh ? "fresh" : "not fresh" },
        `${cam}: ${c.state || "?"}`));
    }
    const perceived = s.perceived_at === null || s.perceived_at === undefined ? "no perception since start"
      : `perception ${age(s.perceived_at)}`;
    const tile = el(link ? "a" : "div", {
      class: `tile state-${state}`, href: link ? `/dashboard/cells/${encodeURIComponent(s.cell_id)}` : null,
      dataset: { cell: s.cell_id, state, seq: String(s.seq) },
    },
    el("div", { class: "head" }, el("span", { class: "cell" }, s.cell_id),
      el("span", { class: "state" }, LABELS[state] || state)),
    el("div", { class: "line command" }, commandText(s.command)),
    el("div", { class: "line" }, `plan ${s.plan || "none"} · reason ${b.reason || "?"}`),
    el("div", { class: "line age" }, perceived),
    separationText(b) ? el("div", { class: "line separation" }, separationText(b)) : null,
    cams);
    for (const [k, v] of extras(b, KNOWN_BASIS)) tile.append(el("div", { class: "line extra-field" }, `${k}: ${v}`));
    return tile;
  }

  return { clock, el, seconds, age, time, pct, api, ApiError, showError, start, stream, onConnection,
    isConnected, tileState, renderTile, commandText, extras, KNOWN_BASIS };
})();
