/* The live page: a WebSocket of frames from the listener (full, then deltas), drawn as a map of
   tracks, a sortable vehicle table with MISMATCH on top, alerts, and the selected vehicle's plots.
   Read-only: the page sends nothing but the WebSocket's own close. */
"use strict";
(() => {
  const M = MAVCLASS, el = M.el;
  const meta = JSON.parse(document.getElementById("meta").textContent);
  const classes = meta.classes || [];
  const TRACK_CAP = 400;  // as the server's rings: thin the older half when full
  const state = {vehicles: new Map(), labels: [], version: 0, updated: 0, frames: 0, selected: null,
    sort: {col: "sys", dir: 1}, flagged: new Set(), view: meta.tiles ? "tiles" : "grid", badPackets: {}};
  let ws = null, drawPending = false, detailTimer = null;

  const COLUMNS = [
    {id: "sys", label: "sys", num: true, value: (s) => s.system_id},
    {id: "comp", label: "comp", num: true, value: (s) => s.component_id},
    {id: "flag", label: "flag", value: (s) => flagOf(s), cls: "flag"},
    {id: "declared", label: "declared", value: (s) => s.declared_name || s.declared || "?"},
    {id: "observed", label: "observed", value: (s) => s.label || "", text: (s) => s.label ? M.verdictText(s.label, s.confidence) : "filling"},
    {id: "seen", label: "since seen", value: (s) => s.flight_label || "", text: (s) => s.flight_label ? `${M.verdictText(s.flight_label, s.flight_confidence)} (${s.flight_windows} win)` : ""},
    {id: "trim", label: "roll trim / heading", num: true, title: "since seen: the body roll trim (a tail rotor's) +- its error, over the compass the steady flight covered",
      value: (s) => s.flight_roll_trim_deg, text: (s) => trimText(s)},
    ...classes.map((c) => ({id: `p_${c}`, label: `p ${c}`, num: true, value: (s) => (s.confidences || {})[c], text: (s) => M.num((s.confidences || {})[c])})),
    {id: "rates", label: "Hz pos/att", num: true, value: (s) => (s.rates || {}).position, text: (s) => `${M.num((s.rates || {}).position, 0)}/${M.num((s.rates || {}).attitude, 0)}`},
    {id: "fill", label: "fill", num: true, value: (s) => s.window_fill, text: (s) => `${Math.round(100 * (s.window_fill || 0))}%`},
    {id: "age", label: "age", num: true, value: (s) => s.age, text: (s) => s.age === null ? "" : `${M.num(s.age, 1)}s`},
    {id: "reason", label: "reason", value: (s) => s.reason || s.flight_reason || "", cls: "wrap"},
    {id: "text", label: "last message", value: (s, v) => lastText(v), cls: "wrap"},
  ];
  const flagOf = (s) => s.mismatch ? "MISMATCH" : (s.flight_mismatch ? "MISMATCH (seen)" : "");
  const trimText = (s) => (s.flight_roll_trim_deg === null || s.flight_roll_trim_deg === undefined) ? ""
    : `${M.num(s.flight_roll_trim_deg, 1)}\u00b1${M.num(s.flight_roll_trim_se_deg, 1)}\u00b0 / ${M.num(s.flight_heading_spread_deg, 0)}\u00b0`;
  const lastText = (v) => (v.texts && v.texts.length) ? v.texts[v.texts.length - 1][2] : "";

  function connect() {
    setConn("connecting", "");
    ws = new WebSocket(`${location.protocol === "https:" ? "wss" : "ws"}://${location.host}/ws`);
    ws.onopen = () => setConn("live", "ok");
    ws.onmessage = (e) => { try { apply(JSON.parse(e.data)); } catch (err) { console.error(err); } };
    ws.onclose = () => { setConn("disconnected: retrying", "down"); setTimeout(connect, 1000); };
  }
  function setConn(text, cls) { const c = document.getElementById("conn"); c.textContent = text; c.className = `conn ${cls}`; }

  function appendTrack(v, cols) {
    const tr = v.track, last = tr.seq.length ? tr.seq[tr.seq.length - 1] : -1;
    for (let i = 0; i < cols.seq.length; i++) {
      if (cols.seq[i] <= last) continue;  // already have it
      for (const k of Object.keys(tr)) tr[k].push(cols[k][i]);
    }
    if (tr.seq.length > TRACK_CAP) {
      const half = Math.floor(tr.seq.length / 2);
      for (const k of Object.keys(tr)) tr[k] = tr[k].filter((_, i) => i >= half || i % 2 === 0);
    }
  }

  function apply(frame) {
    if (frame.type === "full") state.vehicles.clear();
    state.labels = frame.labels || [];
    const keys = new Set(frame.keys || []);
    for (const k of [...state.vehicles.keys()]) if (!keys.has(k)) state.vehicles.delete(k);
    for (const fv of frame.vehicles || []) {
      let v = state.vehicles.get(fv.key);
      if (!v) { v = {key: fv.key, track: {seq: [], t: [], north: [], east: [], lat: [], lon: [], yaw: [], label: []}}; state.vehicles.set(fv.key, v); }
      v.status = fv.status || {};
      v.texts = fv.texts || [];
      appendTrack(v, fv.track);
    }
    state.version = frame.version; state.updated = frame.updated; state.frames += 1;
    state.badPackets = frame.bad_packets || {};
    if (!drawPending) { drawPending = true; requestAnimationFrame(draw); }
  }

  function draw() {
    drawPending = false;
    drawHeader(); drawAlerts(); drawTable(); drawMap();
    document.body.dataset.version = String(state.version);
    document.body.dataset.frames = String(state.frames);
  }

  function drawHeader() {
    const n = state.vehicles.size, flagged = [...state.vehicles.values()].filter((v) => flagOf(v.status)).length;
    const bad = Object.values(state.badPackets).reduce((a, b) => a + b, 0);
    document.getElementById("counts").textContent = `${n} vehicle(s), ${flagged} MISMATCH, bad packets ${bad}`;
    const t = state.updated ? new Date(state.updated * 1000).toLocaleTimeString() : "";
    document.getElementById("updated").textContent = t ? `updated ${t}` : "";
  }

  function drawAlerts() {
    const box = document.getElementById("alerts");
    for (const v of state.vehicles.values()) {
      const s = v.status, flag = flagOf(s);
      if (!flag || state.flagged.has(v.key)) continue;
      state.flagged.add(v.key);
      const label = s.mismatch ? M.verdictText(s.label, s.confidence) : M.verdictText(s.flight_label, s.flight_confidence);
      const a = el("div", {class: "alert", "data-key": v.key});
      a.append(el("span", {}, `${flag}: vehicle ${v.key} declares ${s.declared_name || s.declared}, flies like ${label}`));
      const x = el("button", {title: "dismiss", "aria-label": "dismiss"}, "\u00d7");
      x.onclick = (e) => { e.stopPropagation(); a.remove(); };
      a.onclick = () => select(v.key);
      a.append(x);
      box.prepend(a);
      while (box.children.length > 5) box.lastChild.remove();
      document.title = `(!) ${meta.title}`;
    }
  }

  function sortedVehicles() {
    const col = COLUMNS.find((c) => c.id === state.sort.col) || COLUMNS[0], dir = state.sort.dir;
    const key = (v) => col.value(v.status, v);
    return [...state.vehicles.values()].sort((a, b) => {
      const fa = flagOf(a.status) ? 0 : 1, fb = flagOf(b.status) ? 0 : 1;  // MISMATCH first, always
      if (fa !== fb) return fa - fb;
      let ka = key(a), kb = key(b);
      if (ka === null || ka === undefined) ka = col.num ? -Infinity : "";
      if (kb === null || kb === undefined) kb = col.num ? -Infinity : "";
      const c = col.num ? ka - kb : String(ka).localeCompare(String(kb));
      return c !== 0 ? dir * c : (a.status.system_id - b.status.system_id) || (a.status.component_id - b.status.component_id);
    });
  }

  function drawTable() {
    const table = document.getElementById("vehicles");
    if (!table.tHead.rows.length) {
      const tr = el("tr");
      for (const c of COLUMNS) {
        const th = el("th", {"data-col": c.id, class: c.num ? "num" : "", title: c.title}, c.label);
        th.onclick = () => { state.sort = {col: c.id, dir: state.sort.col === c.id ? -state.sort.dir : 1}; drawTable(); };
        tr.append(th);
      }
      table.tHead.append(tr);
    }
    for (const th of table.tHead.rows[0].cells) {
      th.classList.toggle("sorted", th.dataset.col === state.sort.col);
      th.classList.toggle("desc", th.dataset.col === state.sort.col && state.sort.dir < 0);
    }
    const body = el("tbody");
    for (const v of sortedVehicles()) {
      const s = v.status, flag = flagOf(s);
      const tr = el("tr", {"data-key": v.key, class: [flag ? "mismatch" : "", state.selected === v.key ? "selected" : ""].join(" ").trim()});
      for (const c of COLUMNS) {
        const td = el("td", {class: [c.num ? "num" : "", c.cls || ""].join(" ").trim(), "data-col": c.id});
        const text = c.text ? c.text(s, v) : c.value(s, v);
        if (c.id === "observed") td.append(M.swatch(s.label));
        if (c.id === "seen" && s.flight_label) td.append(M.swatch(s.flight_label));
        td.append(document.createTextNode(text === null || text === undefined ? "" : String(text)));
        tr.append(td);
      }
      tr.onclick = () => select(v.key);
      body.append(tr);
    }
    table.replaceChild(body, table.tBodies[0]);
  }

  function trackOf(v) {
    const tr = v.track;
    return {east: tr.east, north: tr.north, lat: tr.lat, lon: tr.lon,
      labelNames: tr.label.map((c) => (c === null ? null : state.labels[c]))};
  }

  function markers(vs, xKey, yKey, geo) {
    const pts = vs.map((v) => { const tr = v.track, i = tr.seq.length - 1; return i < 0 ? null : {v, x: tr[xKey][i], y: tr[yKey][i], yaw: tr.yaw[i]}; })
      .filter((p) => p && p.x !== null && p.y !== null);
    const hover = pts.map((p) => M.plain(`${p.v.key} declared ${p.v.status.declared_name || "?"} observed ${M.verdictText(p.v.status.label, p.v.status.confidence) || "filling"} ${flagOf(p.v.status)}`));
    const pos = geo ? {lon: pts.map((p) => p.x), lat: pts.map((p) => p.y)} : {x: pts.map((p) => p.x), y: pts.map((p) => p.y)};
    const main = Object.assign({type: geo ? "scattermap" : "scatter", mode: geo ? "markers" : "markers+text", name: "now",
      text: pts.map((p) => String(p.v.status.system_id)), textposition: "top center", hovertext: hover, hoverinfo: "text",
      customdata: pts.map((p) => p.v.key), showlegend: false,
      marker: {size: 14, color: pts.map((p) => M.colour(p.v.status.label)), line: {color: "#222", width: 1},
        symbol: geo ? "circle" : "arrow", angle: pts.map((p) => (p.yaw === null ? 0 : p.yaw * 180 / Math.PI))}}, pos);
    const flagged = pts.filter((p) => flagOf(p.v.status));
    const ring = Object.assign({type: geo ? "scattermap" : "scatter", mode: "markers", name: "MISMATCH", hoverinfo: "skip",
      marker: geo ? {size: 26, color: "rgba(198,40,40,0.35)"} : {size: 28, symbol: "circle-open", color: "#c62828", line: {width: 3}}},
    geo ? {lon: flagged.map((p) => p.x), lat: flagged.map((p) => p.y)} : {x: flagged.map((p) => p.x), y: flagged.map((p) => p.y)});
    return [ring, main];
  }

  function drawMap() {
    const vs = [...state.vehicles.values()];
    const geoVs = vs.filter((v) => v.track.lat.some((x) => x !== null));
    const note = document.getElementById("frame-note");
    if (state.view === "tiles" && meta.tiles) {
      document.getElementById("map").hidden = true; document.getElementById("tilemap").hidden = false;
      document.getElementById("scale-box").hidden = true;
      const traces = M.trackTraces(geoVs.map(trackOf), "lon", "lat", {breakBetween: true}).map((t) => ({type: "scattermap", mode: "lines",
        name: t.name, lon: t.x, lat: t.y, line: t.line, hoverinfo: "skip"}));
      const last = geoVs.length ? geoVs[0].track : null;
      const center = last ? {lat: last.lat[last.lat.length - 1], lon: last.lon[last.lon.length - 1]} : {lat: 0, lon: 0};
      Plotly.react("tilemap", [...traces, ...markers(geoVs, "lon", "lat", true)], {margin: {l: 0, r: 0, t: 0, b: 0}, uirevision: "keep",
        map: {style: {version: 8, sources: {tiles: {type: "raster", tiles: [meta.tiles], tileSize: 256}},
          layers: [{id: "tiles", type: "raster", source: "tiles"}]}, center, zoom: 15}}, {displaylogo: false, responsive: true});
      note.textContent = `${geoVs.length} of ${vs.length} vehicle(s) report a global position (the others: grid view)`;
      return;
    }
    document.getElementById("map").hidden = false; document.getElementById("tilemap").hidden = true;
    document.getElementById("scale-box").hidden = false;
    const traces = M.trackTraces(vs.map(trackOf), "east", "north", {breakBetween: true});
    const gd = document.getElementById("map");
    Plotly.react(gd, [...traces, ...markers(vs, "east", "north", false)], M.gridLayout(), {displaylogo: false, responsive: true})
      .then(() => M.drawScale(gd, document.getElementById("scale"), document.getElementById("scale-label")));
    note.textContent = geoVs.length ? "local NED metres; vehicles with a global position about the first one's origin" : "local NED metres of each vehicle";
    if (!gd.dataset.clicks) { gd.dataset.clicks = "1"; gd.on("plotly_click", (e) => { const k = e.points[0] && e.points[0].customdata; if (k) select(k); }); }
  }

  function select(key) {
    state.selected = key;
    drawTable();
    if (detailTimer) clearInterval(detailTimer);
    loadDetails();
    detailTimer = setInterval(loadDetails, 1000);
  }

  async function loadDetails() {
    const key = state.selected;
    if (!key) return;
    let doc;
    try {
      const r = await fetch(`/api/vehicle/${key}`, {cache: "no-store"});
      if (!r.ok) { document.getElementById("detail-title").textContent = `vehicle ${key}: gone`; return; }
      doc = await r.json();
    } catch (e) { return; }
    if (state.selected !== key) return;
    drawDetails(doc);
  }

  function drawDetails(doc) {
    const s = doc.status || {}, labels = doc.labels || [];
    document.getElementById("detail-title").textContent =
      `vehicle ${doc.key}: declared ${s.declared_name || s.declared || "?"}, observed ${M.verdictText(s.label, s.confidence) || "filling"}, since seen ${M.verdictText(s.flight_label, s.flight_confidence)} ${flagOf(s)}`;
    const h = doc.history, times = h.t.map((t) => new Date(t * 1000));
    const probs = Object.fromEntries(classes.map((c) => [c, h[`p_${c}`]]));
    const names = h.label.map((c) => (c === null ? null : labels[c]));
    const tl = M.timelineFigure(times, probs, names, classes, "time (latest window of each refresh)");
    Plotly.react("timeline", tl.traces, tl.layout, {displaylogo: false, responsive: true});
    const tr = doc.track, tt = tr.t.map((t) => new Date(t * 1000));
    const deg = (a) => a.map((x) => (x === null ? null : x * 180 / Math.PI));
    const motion = [
      {type: "scatter", mode: "lines", name: "ground speed (m/s)", x: tt, y: tr.speed, yaxis: "y"},
      {type: "scatter", mode: "lines", name: "height (m, -down)", x: tt, y: tr.down.map((d) => (d === null ? null : -d)), yaxis: "y"},
      {type: "scatter", mode: "lines", name: "roll (deg)", x: tt, y: deg(tr.roll), yaxis: "y2"},
      {type: "scatter", mode: "lines", name: "pitch (deg)", x: tt, y: deg(tr.pitch), yaxis: "y2"},
      {type: "scatter", mode: "lines", name: "yaw (deg)", x: tt, y: deg(tr.yaw), yaxis: "y2"}];
    Plotly.react("motion", motion, {margin: {l: 45, r: 10, t: 10, b: 40}, uirevision: "keep", grid: {rows: 2, columns: 1},
      yaxis: {domain: [0.55, 1], title: {text: "m, m/s"}}, yaxis2: {domain: [0, 0.45], title: {text: "deg"}},
      legend: {orientation: "h", y: -0.2, font: {size: 10}}}, {displaylogo: false, responsive: true});
    const list = el("ul", {class: "reasons"});
    for (const sp of (doc.spans || []).slice().reverse()) {
      const when = `${new Date(sp.wall0 * 1000).toLocaleTimeString()}\u2013${new Date(sp.wall1 * 1000).toLocaleTimeString()}`;
      list.append(el("li", {}, `${sp.label}: ${sp.reason || "(no reason given)"} \u2014 ${sp.count} window(s), ${when} (vehicle clock ${M.num(sp.t0, 1)}\u2013${M.num(sp.t1, 1)} s)`));
    }
    if (!list.children.length) list.append(el("li", {class: "muted"}, "no invalid or unfamiliar window so far"));
    document.getElementById("reasons").replaceChildren(el("h2", {}, "Windows not judged, and why"), list);
    const texts = el("ul", {class: "reasons texts"});
    for (const [t, sev, text] of (doc.texts || []).slice().reverse()) texts.append(el("li", {}, `${new Date(t * 1000).toLocaleTimeString()} [severity ${sev}] ${text}`));
    if (!texts.children.length) texts.append(el("li", {class: "muted"}, "none"));
    document.getElementById("texts").replaceChildren(el("h2", {}, "STATUSTEXT from the vehicle"), texts);
  }

  const toggle = document.getElementById("view-toggle");
  if (toggle) toggle.onclick = () => { state.view = state.view === "tiles" ? "grid" : "tiles"; toggle.textContent = state.view === "tiles" ? "show grid" : "show tiles"; drawMap(); };
  connect();
})();
