/* eer report: build each interactive figure from its JSON when it comes into view.
 * A figure is <div class="eer-plot" data-spec="ID"> and <script type="application/json" id="ID">
 * holding {data, layout, grids, block} as written by pipeline/report/interactive.py:page_spec.
 * block: base64 of the gzip of 16-bit words (little-endian), each array stored as steps
 * from its previous value (mod 2^16). Line traces: x = {d: [start, count]} unsigned index
 * steps into grids[trace.grid] (t = t0 + i dt), or {f: base64 float32 times};
 * y = {d: [start, count], s: scale, o: offset} signed steps of q, y = (q + 32766) s + o,
 * q = -32768 is NaN. A trace with `derive` is the cycle-aligned copy of trace `source`
 * (windows [lo, hi, shift]: its points with lo <= t < hi, moved to t - shift).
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
  function inflate(b64) {
    if (!b64) return Promise.resolve(null);
    var stream = new Blob([bytes(b64)]).stream().pipeThrough(new DecompressionStream("gzip"));
    return new Response(stream).arrayBuffer();
  }
  function times(enc, grid, block) {
    if (enc.f !== undefined) return new Float64Array(new Float32Array(bytes(enc.f)));
    var steps = new Uint16Array(block, enc.d[0] * 2, enc.d[1]);
    var out = new Float64Array(steps.length), i = 0;
    for (var k = 0; k < steps.length; k++) { i += steps[k]; out[k] = grid.t0 + i * grid.dt; }
    return out;
  }
  function values(enc, block) {
    var steps = new Int16Array(block, enc.d[0] * 2, enc.d[1]);
    var out = new Float64Array(steps.length), q = 0;
    for (var k = 0; k < steps.length; k++) {
      q = ((q + steps[k]) << 16) >> 16;
      out[k] = q === -32768 ? NaN : (q + 32766) * enc.s + enc.o;
    }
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
  function decode(spec, block) {
    var data = spec.data.map(function (tr) {
      if (tr.grid !== undefined) {
        tr.x = times(tr.x, spec.grids[tr.grid], block);
        tr.y = values(tr.y, block);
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
  /* after a zoom or pan in time, fit each other y axis to the data in view */
  function fitY(el, ev) {
    var keys = Object.keys(ev || {});
    if (!keys.some(function (k) { return /^xaxis\d*\.(range|autorange)/.test(k); })) return;
    var L = el._fullLayout, update = {};
    var reset = keys.some(function (k) { return /^xaxis\d*\.autorange/.test(k) && ev[k]; });
    var lo = L.xaxis.range[0], hi = L.xaxis.range[1], span = {};
    el.data.forEach(function (tr) {
      if (tr.visible === false || tr.visible === "legendonly" || !tr.x || !tr.y) return;
      var name = "yaxis" + (tr.yaxis || "y").slice(1), s = span[name] || [Infinity, -Infinity];
      for (var i = 0; i < tr.x.length; i++) {
        var v = tr.y[i];
        if (tr.x[i] >= lo && tr.x[i] <= hi && v === v) { if (v < s[0]) s[0] = v; if (v > s[1]) s[1] = v; }
      }
      span[name] = s;
    });
    Object.keys(span).forEach(function (name) {
      var ax = L[name], s = span[name];
      if (!ax || ax.fixedrange || keys.indexOf(name + ".range[0]") >= 0 || keys.indexOf(name + ".range") >= 0) return;
      if (reset) { update[name + ".autorange"] = true; return; }
      if (!(s[1] >= s[0])) return;
      var pad = (s[1] - s[0]) * 0.06 || Math.abs(s[0]) * 0.01 || 1;
      update[name + ".range"] = [s[0] - pad, s[1] + pad];
    });
    if (Object.keys(update).length) Plotly.relayout(el, update);
  }
  function build(el) {
    if (el.dataset.rendered) return Promise.resolve();
    el.dataset.rendered = "pending";
    var spec = JSON.parse(document.getElementById(el.dataset.spec).textContent);
    return inflate(spec.block).then(function (block) {
      var fig = decode(spec, block);
      return Plotly.newPlot(el, fig.data, fig.layout, CONFIG);
    }).then(function () {
      el.dataset.rendered = "yes";
      if (el.dataset.clickable) el.on("plotly_click", jump);
      if (el.dataset.fity) el.on("plotly_relayout", function (ev) { fitY(el, ev); });
    }).catch(function (err) {
      el.dataset.rendered = "failed";
      el.textContent = "This figure could not be drawn: " + err;
      console.error("eer report: " + el.id + ": " + err);
    });
  }
  /* one figure at a time, the one nearest the middle of the viewport first */
  var queue = [], busy = false;
  function distance(el) {
    var r = el.getBoundingClientRect();
    return Math.abs((r.top + r.bottom) / 2 - window.innerHeight / 2);
  }
  function next() {
    if (busy || !queue.length) return;
    queue.sort(function (a, b) { return distance(a) - distance(b); });
    busy = true;
    build(queue.shift()).then(function () { busy = false; next(); });
  }
  var plots = document.querySelectorAll("div.eer-plot");
  if ("IntersectionObserver" in window) {
    var seen = new IntersectionObserver(function (entries) {
      entries.forEach(function (e) {
        if (e.isIntersecting) { seen.unobserve(e.target); queue.push(e.target); }
      });
      next();
    }, { rootMargin: "300px 0px" });
    plots.forEach(function (el) { seen.observe(el); });
  } else {
    plots.forEach(function (el) { queue.push(el); });
    next();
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
