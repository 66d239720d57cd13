/* eer report: build each interactive figure from its JSON when it comes into view.
 * A figure is <div class="eer-plot" data-spec="ID"> and <script type="application/json" id="ID">
 * holding {data, layout, grids} as written by pipeline/report/interactive.py:page_spec.
 * Encoded arrays: x = {i: base64 uint16/uint32 indices, w: bytes} into grids[trace.meta base]
 * or {f: base64 float32}; y = {q: base64 int16, s: scale, o: offset}, q = -32768 is NaN.
 * A trace with `derive` is the cycle-aligned copy of trace `source` (windows [lo, hi, shift]).
 */
(function () {
  "use strict";
  var TEMPLATE = JSON.parse(document.getElementById("eer-plotly-template").textContent);
  var CONFIG = JSON.parse(document.getElementById("eer-plotly-config").textContent);

  function bytes(b64) {
    var bin = atob(b64), out = new Uint8Array(bin.length);
    for (var i = 0; i < bin.length; i++) out[i] = bin.charCodeAt(i);
    return out.buffer;
  }
  function times(enc, grid) {
    if (enc.f !== undefined) return new Float64Array(new Float32Array(bytes(enc.f)));
    var idx = enc.w === 4 ? new Uint32Array(bytes(enc.i)) : new Uint16Array(bytes(enc.i));
    var out = new Float64Array(idx.length);
    for (var i = 0; i < idx.length; i++) out[i] = grid.t0 + idx[i] * grid.dt;
    return out;
  }
  function values(enc) {
    var q = new Int16Array(bytes(enc.q)), out = new Float64Array(q.length);
    for (var i = 0; i < q.length; i++) out[i] = q[i] === -32768 ? NaN : (q[i] + 32766) * enc.s + enc.o;
    return out;
  }
  function aligned(src, windows) {
    var xs = [], ys = [];
    windows.forEach(function (w) {
      for (var i = 0; i < src.x.length; i++) {
        if (src.x[i] >= w[0] && src.x[i] < w[1]) { xs.push(src.x[i] - w[2]); ys.push(src.y[i]); }
      }
      xs.push(NaN); ys.push(NaN);
    });
    return { x: xs, y: ys };
  }
  function decode(spec) {
    var data = spec.data.map(function (tr) {
      if (tr.x && typeof tr.x === "object" && (tr.x.i !== undefined || tr.x.f !== undefined)) {
        tr.x = times(tr.x, spec.grids[tr.grid]);
        tr.y = values(tr.y);
      }
      return tr;
    });
    data.forEach(function (tr) {
      if (tr.derive) {
        var a = aligned(data[tr.derive.source], tr.derive.windows);
        tr.x = a.x; tr.y = a.y;
        delete tr.derive;
      }
      delete tr.grid;
    });
    spec.layout.template = TEMPLATE;
    return { data: data, layout: spec.layout };
  }
  function jump(ev) {
    var p = ev.points && ev.points[0];
    var anchor = p && p.customdata && p.customdata[1];
    if (anchor && typeof anchor === "string" && anchor.indexOf("run-") === 0) {
      var target = document.getElementById(anchor);
      if (target) { target.open = true; location.hash = anchor; }
    }
  }
  function build(el) {
    if (el.dataset.rendered) return;
    el.dataset.rendered = "pending";
    var fig = decode(JSON.parse(document.getElementById(el.dataset.spec).textContent));
    Plotly.newPlot(el, fig.data, fig.layout, CONFIG).then(function () {
      el.dataset.rendered = "yes";
      if (el.dataset.clickable) el.on("plotly_click", jump);
    });
  }
  var plots = document.querySelectorAll("div.eer-plot");
  if ("IntersectionObserver" in window) {
    var seen = new IntersectionObserver(function (entries) {
      entries.forEach(function (e) {
        if (e.isIntersecting) { seen.unobserve(e.target); build(e.target); }
      });
    }, { rootMargin: "400px 0px" });
    plots.forEach(function (el) { seen.observe(el); });
  } else {
    plots.forEach(build);
  }
  /* a link to a closed run opens it */
  function openTarget() {
    var t = location.hash && document.getElementById(location.hash.slice(1));
    if (t && t.tagName === "DETAILS") t.open = true;
  }
  window.addEventListener("hashchange", openTarget);
  openTarget();
  window.eerBuild = build;
})();
