// Small SVG charts of our own: a latency chart (two series over time), a level strip and the
// separation chart (the edge's measured distance and the protective distance over time).
"use strict";

const HRCChart = (() => {
  const NS = "http://www.w3.org/2000/svg";
  function svg(tag, attrs, text) {
    const node = document.createElementNS(NS, tag);
    for (const [k, v] of Object.entries(attrs || {})) node.setAttribute(k, String(v));
    if (text !== undefined) node.textContent = text;
    return node;
  }

  function percentile(values, q) {
    if (!values.length) return null;
    const s = [...values].sort((a, b) => a - b);
    return s[Math.min(s.length - 1, Math.round(q * (s.length - 1)))];
  }

  // series: [{name, cls, points: [[t, ms], ...]}], over [t0, t1] (epoch seconds)
  function latency(box, series, t0, t1) {
    const W = 640, H = 130, L = 44, B = 18, T = 6;
    const all = series.flatMap((s) => s.points.map((p) => p[1]));
    const top = Math.max(1, percentile(all, 0.99) || 1) * 1.15;
    const root = svg("svg", { viewBox: `0 0 ${W} ${H}`, role: "img", "aria-label": "latency chart" });
    const x = (t) => L + ((t - t0) / Math.max(1e-9, t1 - t0)) * (W - L - 4);
    const y = (ms) => T + (1 - Math.min(ms, top) / top) * (H - T - B);
    for (const f of [0, 0.5, 1]) {
      root.append(svg("line", { x1: L, x2: W - 4, y1: y(top * f), y2: y(top * f), stroke: "#e0e0e0" }));
      root.append(svg("text", { x: L - 4, y: y(top * f) + 4, "text-anchor": "end", "font-size": 10 },
        `${(top * f).toFixed(top < 10 ? 1 : 0)} ms`));
    }
    root.append(svg("text", { x: L, y: H - 4, "font-size": 10 }, new Date(t0 * 1000).toISOString().slice(11, 19)));
    root.append(svg("text", { x: W - 4, y: H - 4, "font-size": 10, "text-anchor": "end" },
      new Date(t1 * 1000).toISOString().slice(11, 19) + " UTC"));
    const colors = { receive: "#1565c0", capture: "#ef6c00" };
    for (const s of series) {
      if (!s.points.length) continue;
      const d = s.points.map((p, i) => `${i ? "L" : "M"}${x(p[0]).toFixed(1)},${y(p[1]).toFixed(1)}`).join("");
      root.append(svg("path", { d, fill: "none", stroke: colors[s.cls] || "#333", "stroke-width": 1.3,
        class: `series series-${s.cls}` }));
    }
    const legend = document.createElement("div");
    legend.className = "legend muted";
    for (const s of series) {
      const v = s.points.map((p) => p[1]);
      const span = document.createElement("span");
      span.textContent = v.length
        ? `${s.name}: p50 ${percentile(v, 0.5).toFixed(1)} ms, p99 ${percentile(v, 0.99).toFixed(1)} ms (${v.length})`
        : `${s.name}: no data`;
      span.style.color = colors[s.cls];
      legend.append(span);
    }
    box.replaceChildren(root, legend);
  }

  // segments: [{from, to, state}] over [t0, t1]; colours as the tiles
  function strip(box, segments, t0, t1) {
    const W = 640, H = 16;
    const fill = { safe: "#2e7d32", caution: "#f9a825", danger: "#c62828", stale: "#212121", no_data: "#212121" };
    const root = svg("svg", { viewBox: `0 0 ${W} ${H}`, preserveAspectRatio: "none", role: "img",
      "aria-label": "safety level over time" });
    root.append(svg("rect", { x: 0, y: 0, width: W, height: H, fill: "#eceff1" }));
    const x = (t) => Math.max(0, Math.min(W, ((t - t0) / Math.max(1e-9, t1 - t0)) * W));
    for (const s of segments) {
      const a = x(s.from), b = x(s.to);
      root.append(svg("rect", { x: a, y: 0, width: Math.max(1, b - a), height: H, fill: fill[s.state] || "#9e9e9e" }));
    }
    box.replaceChildren(root);
  }

  // points: [{t, separation, protective, level}] (metres or null: unknown) over [t0, t1];
  // separation_m a solid line with a dot per prediction in its level's colour, protective_m
  // dashed; an unknown distance breaks the line and shows as a tick on the axis.
  function separation(box, points, t0, t1) {
    const W = 640, H = 130, L = 44, B = 18, T = 6;
    const fill = { safe: "#2e7d32", caution: "#f9a825", danger: "#c62828" };
    const all = points.flatMap((p) => [p.separation, p.protective]).filter((v) => typeof v === "number");
    const top = Math.max(0.5, Math.max(...all, 0) * 1.15);
    const root = svg("svg", { viewBox: `0 0 ${W} ${H}`, role: "img", "aria-label": "separation chart" });
    const x = (t) => L + ((t - t0) / Math.max(1e-9, t1 - t0)) * (W - L - 4);
    const y = (m) => T + (1 - Math.min(m, top) / top) * (H - T - B);
    for (const f of [0, 0.5, 1]) {
      root.append(svg("line", { x1: L, x2: W - 4, y1: y(top * f), y2: y(top * f), stroke: "#e0e0e0" }));
      root.append(svg("text", { x: L - 4, y: y(top * f) + 4, "text-anchor": "end", "font-size": 10 },
        `${(top * f).toFixed(2)} m`));
    }
    root.append(svg("text", { x: L, y: H - 4, "font-size": 10 }, new Date(t0 * 1000).toISOString().slice(11, 19)));
    root.append(svg("text", { x: W - 4, y: H - 4, "font-size": 10, "text-anchor": "end" },
      new Date(t1 * 1000).toISOString().slice(11, 19) + " UTC"));
    const line = (key) => {
      let d = "", open = false;
      for (const p of points) {
        if (typeof p[key] !== "number") { open = false; continue; }
        d += `${open ? "L" : "M"}${x(p.t).toFixed(1)},${y(p[key]).toFixed(1)}`;
        open = true;
      }
      return d;
    };
    const prot = line("protective"), sep = line("separation");
    if (prot) root.append(svg("path", { d: prot, fill: "none", stroke: "#6a1b9a", "stroke-width": 1.3,
      "stroke-dasharray": "5 3", class: "series series-protective" }));
    if (sep) root.append(svg("path", { d: sep, fill: "none", stroke: "#1d2327", "stroke-width": 1.3,
      class: "series series-separation" }));
    for (const p of points) {
      const known = typeof p.separation === "number";
      root.append(svg(known ? "circle" : "rect", known
        ? { cx: x(p.t), cy: y(p.separation), r: 2.6, fill: fill[p.level] || "#9e9e9e", class: `dot level-${p.level}` }
        : { x: x(p.t) - 1, y: H - B - 6, width: 2, height: 6, fill: fill[p.level] || "#9e9e9e", class: `dot unknown level-${p.level}` }));
    }
    const legend = document.createElement("div");
    legend.className = "legend muted";
    const last = points[points.length - 1];
    const m = (v) => (typeof v === "number" ? `${v.toFixed(2)} m` : "unknown");
    const items = last
      ? [["separation_m (solid)", m(last.separation), "#1d2327"], ["protective_m (dashed)", m(last.protective), "#6a1b9a"],
        ["level", last.level, fill[last.level]], ["predictions", String(points.length), null]]
      : [["separation", "no separation in this window (an edge without the monitor)", null]];
    for (const [k, v, color] of items) {
      const span = document.createElement("span");
      span.textContent = `${k}: ${v}`;
      if (color) span.style.color = color;
      legend.append(span);
    }
    box.replaceChildren(root, legend);
  }

  return { latency, strip, separation, svg };
})();
