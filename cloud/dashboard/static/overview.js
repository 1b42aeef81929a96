// The cells overview: one tile per cell the viewer may see, live from the event stream.
"use strict";

(async () => {
  await HRC.start("cells");
  const cells = new Map(); // cell id -> tile summary
  const box = document.getElementById("tiles");

  function render() {
    const ids = [...cells.keys()].sort();
    document.getElementById("no-cells").hidden = ids.length > 0;
    box.replaceChildren(...ids.map((id) => HRC.renderTile(cells.get(id), true)));
  }

  function take(list, replace) {
    if (replace) cells.clear();
    for (const s of list) {
      const old = cells.get(s.cell_id);
      if (!old || s.seq >= old.seq) cells.set(s.cell_id, s);
    }
    render();
  }

  HRC.stream(null, {
    snapshot: (d) => take(d.cells, true),
    cells: (d) => take(d.cells, false),
  });
  HRC.onConnection(render);
  setInterval(render, 500); // ages, and a copy that outlived valid_until turns stale
})();
