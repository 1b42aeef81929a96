// Small SVG charts of our own: a latency chart (two series over time) and a level strip.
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

  return { latency, strip, svg };
})();
