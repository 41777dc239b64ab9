/* Shared by the live page and the report: verdict colours, safe DOM building, plot figures.
   Every text a vehicle or a log can influence goes into the page as textContent, never as HTML. */
"use strict";
const MAVCLASS = (() => {
  const COLOURS = {"quadcopter": "#1f77b4", "fixed-wing": "#ff7f0e", "helicopter": "#2ca02c",
    "rotorcraft": "#17becf", "vtol": "#8c564b", "ambiguous": "#b0b0b0", "invalid": "#6d6d6d",
    "unfamiliar": "#9467bd"};
  const colour = (label) => COLOURS[label] || "#cfcfcf";
  /* an element with attributes and text; children appended as given */
  function el(tag, attrs, text) {
    const node = document.createElement(tag);
    for (const [k, v] of Object.entries(attrs || {})) {
      if (v === undefined || v === null || v === false) continue;
      if (k === "class") node.className = v; else node.setAttribute(k, v);
    }
    if (text !== undefined && text !== null) node.textContent = String(text);
    return node;
  }
  /* text for plotly labels, which read a few HTML tags: angle brackets and ampersands replaced */
  const plain = (s) => String(s === null || s === undefined ? "" : s).replace(/[<>&"]/g, (c) => ({"<": "\u2039", ">": "\u203a", "&": "+", "\"": "'"})[c]);
  const num = (v, d = 2) => (v === null || v === undefined || !isFinite(v)) ? "" : Number(v).toFixed(d);
  const verdictText = (label, conf) => label ? (conf === null || conf === undefined ? label : `${label} ${num(conf)}`) : "";
  function swatch(label) { const s = el("span", {class: "verdict", title: label || ""}); s.style.background = colour(label); return s; }

  /* track traces: one line trace per verdict (segments split by nulls), as plotly wants them */
  function trackTraces(tracks, xKey, yKey, opts) {
    const byLabel = new Map();
    for (const tr of tracks) {
      const xs = tr[xKey], ys = tr[yKey], labs = tr.labelNames;
      let prev = null;
      for (let i = 0; i < xs.length; i++) {
        if (xs[i] === null || ys[i] === null) { prev = null; continue; }
        const lab = labs[i] || "filling";
        if (!byLabel.has(lab)) byLabel.set(lab, {x: [], y: []});
        const seg = byLabel.get(lab);
        if (prev !== lab) {
          if (seg.x.length) { seg.x.push(null); seg.y.push(null); }
          if (prev !== null && i > 0 && xs[i - 1] !== null) { seg.x.push(xs[i - 1]); seg.y.push(ys[i - 1]); }
        }
        seg.x.push(xs[i]); seg.y.push(ys[i]);
        prev = lab;
      }
      if (opts && opts.breakBetween) for (const seg of byLabel.values()) { seg.x.push(null); seg.y.push(null); }
    }
    return [...byLabel.entries()].map(([lab, seg]) => Object.assign({
      type: "scatter", mode: "lines", name: lab, x: seg.x, y: seg.y, hoverinfo: "skip",
      line: {color: colour(lab), width: 2}, legendgroup: lab}, (opts && opts.extra) || {}));
  }

  function gridLayout(extra) {
    return Object.assign({
      margin: {l: 60, r: 10, t: 10, b: 45}, uirevision: "keep", showlegend: true,
      legend: {orientation: "h", y: -0.18, font: {size: 11}},
      xaxis: {title: {text: "east (m)"}, ticksuffix: " m", scaleanchor: "y", scaleratio: 1, zeroline: false},
      yaxis: {title: {text: "north (m)"}, ticksuffix: " m", zeroline: false},
      plot_bgcolor: "#fbfbfb"}, extra || {});
  }

  /* a scale bar under a grid plot: a round length of about 120 px */
  function drawScale(gd, bar, label) {
    try {
      const ax = gd._fullLayout.xaxis;
      const metresPerPx = Math.abs(ax.range[1] - ax.range[0]) / ax._length;
      if (!isFinite(metresPerPx) || metresPerPx <= 0) return;
      const target = 120 * metresPerPx, p = Math.pow(10, Math.floor(Math.log10(target)));
      const len = [1, 2, 5, 10].map((m) => m * p).filter((v) => v <= target).pop() || p;
      bar.style.width = `${Math.round(len / metresPerPx)}px`;
      label.textContent = len >= 1000 ? `${len / 1000} km` : `${len} m`;
    } catch (e) { /* the plot is not laid out yet */ }
  }

  /* class probabilities over time with the verdict as a strip of squares on top */
  function timelineFigure(times, probs, labels, classes, xTitle, extra) {
    const traces = classes.map((c) => ({type: "scatter", mode: "lines", name: `p ${c}`, x: times, y: probs[c],
      line: {color: colour(c), width: 1.6}, connectgaps: false}));
    const byLabel = new Map();
    labels.forEach((lab, i) => { const k = lab || "filling"; if (!byLabel.has(k)) byLabel.set(k, []); byLabel.get(k).push(i); });
    for (const [lab, idx] of byLabel) {
      traces.push({type: "scatter", mode: "markers", name: lab, x: idx.map((i) => times[i]), y: idx.map(() => 1.1),
        marker: {symbol: "square", size: 9, color: colour(lab)}, hovertemplate: `${plain(lab)}<extra></extra>`});
    }
    const layout = Object.assign({margin: {l: 45, r: 10, t: 10, b: 40}, uirevision: "keep",
      yaxis: {range: [-0.03, 1.18], title: {text: "probability"}, tickvals: [0, 0.5, 0.9, 1]},
      xaxis: {title: {text: xTitle}}, legend: {orientation: "h", y: -0.25, font: {size: 10}}}, extra || {});
    return {traces, layout};
  }
  return {colour, el, plain, num, verdictText, swatch, trackTraces, gridLayout, drawScale, timelineFigure};
})();
