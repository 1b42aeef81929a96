// The ID3 tree of /v1/planner/tree drawn as an SVG graph: split nodes ask an attribute (and
// name their default, the majority plan for unseen values), edges carry the values, leaves
// are plans.
"use strict";

const HRCTree = (() => {
  const COL = 170, ROW = 90, PAD = 16;

  function layout(node, depth, next, out) {
    const item = { node, depth, children: [] };
    if (node.branches) {
      for (const [value, child] of Object.entries(node.branches)) {
        const c = layout(child, depth + 1, next, out);
        item.children.push({ value, item: c });
      }
      const xs = item.children.map((c) => c.item.x);
      item.x = (Math.min(...xs) + Math.max(...xs)) / 2;
    } else {
      item.x = next.leaf++;
    }
    out.push(item);
    return item;
  }

  function draw(box, tree) {
    const S = HRCChart.svg;
    const items = [];
    const next = { leaf: 0 };
    const root = layout(tree, 0, next, items);
    const depth = Math.max(...items.map((i) => i.depth));
    const W = Math.max(1, next.leaf) * COL + PAD * 2, H = (depth + 1) * ROW + PAD;
    const px = (i) => PAD + i.x * COL + COL / 2, py = (i) => PAD + i.depth * ROW + 18;
    const svg = S("svg", { viewBox: `0 0 ${W} ${H}`, width: W, height: H, role: "img",
      "aria-label": "ID3 decision tree" });
    for (const i of items) {
      for (const c of i.children) {
        const x1 = px(i), y1 = py(i) + 18, x2 = px(c.item), y2 = py(c.item) - 18;
        svg.append(S("path", { class: "edge", d: `M${x1},${y1} C${x1},${(y1 + y2) / 2} ${x2},${(y1 + y2) / 2} ${x2},${y2}` }));
        // near the child, where neighbouring labels are a column apart
        svg.append(S("text", { class: "edge-label", x: x1 + (x2 - x1) * 0.8, y: y1 + (y2 - y1) * 0.7,
          "text-anchor": "middle" }, c.value));
      }
    }
    for (const i of items) {
      const leaf = !i.node.branches;
      const g = S("g", { class: leaf ? "leaf" : "node", "data-kind": leaf ? "leaf" : "split" });
      const w = leaf ? 70 : 140;
      g.append(S("rect", { x: px(i) - w / 2, y: py(i) - 18, width: w, height: 36, rx: leaf ? 18 : 4 }));
      if (leaf) {
        g.append(S("text", { x: px(i), y: py(i) + 4, "text-anchor": "middle", "font-weight": 700 }, i.node.decision));
      } else {
        g.append(S("text", { x: px(i), y: py(i) - 3, "text-anchor": "middle", "font-weight": 700 }, i.node.attribute));
        g.append(S("text", { x: px(i), y: py(i) + 12, "text-anchor": "middle" }, `default ${i.node.default}`));
      }
      svg.append(g);
    }
    box.replaceChildren(svg);
    return root;
  }

  return { draw };
})();
