/* The label report: colour swatches, then each vehicle's track and window timeline, drawn when it
   scrolls into view (a fleet of logs stays quick to open). Data from the page itself: no network. */
"use strict";
(() => {
  const M = MAVCLASS;
  const data = JSON.parse(document.getElementById("data").textContent);
  for (const s of document.querySelectorAll(".verdict[data-verdict]")) s.style.background = M.colour(s.dataset.verdict);
  const config = {displaylogo: false, responsive: true, staticPlot: false};

  function drawVehicle(node) {
    const v = data.logs[Number(node.dataset.log)].vehicles[Number(node.dataset.vehicle)];
    if (!v || !v.timeline) return;
    const trackDiv = node.querySelector(".track-plot"), tlDiv = node.querySelector(".timeline-plot");
    if (v.track && trackDiv) {
      const tr = {east: v.track.east, north: v.track.north, labelNames: v.track.label};
      Plotly.newPlot(trackDiv, M.trackTraces([tr], "east", "north"), M.gridLayout({legend: {orientation: "h", y: -0.25}}), config);
    } else if (trackDiv) {
      trackDiv.textContent = "no flight path kept";
    }
    const cols = v.timeline.columns;
    const mid = cols.t_start.map((t, i) => (t + cols.t_end[i]) / 2);
    const probs = Object.fromEntries(data.classes.map((c) => [c, cols[`p_${c}`]]));
    const fig = M.timelineFigure(mid, probs, cols.label, data.classes,
      `vehicle clock (s), window middles${v.timeline.step > 1 ? `, every ${v.timeline.step}th window` : ""}`);
    Plotly.newPlot(tlDiv, fig.traces, fig.layout, config);
    node.dataset.drawn = "1";
  }

  const nodes = document.querySelectorAll(".vehicle");
  if ("IntersectionObserver" in window) {
    const seen = new IntersectionObserver((entries) => {
      for (const e of entries) if (e.isIntersecting) { seen.unobserve(e.target); drawVehicle(e.target); }
    }, {rootMargin: "200px"});
    nodes.forEach((n) => seen.observe(n));
  } else {
    nodes.forEach(drawVehicle);
  }
  document.body.dataset.ready = "1";
})();
