/* forcetune report: interactive charts (zoom, pan, cursor readout, series toggles, dB).
 *
 * Reads every <script type="application/json" data-chart> block of the page (written by
 * forcetune/report/interactive.py, whose docstring gives the layout) and draws it with
 * uPlot in the <div class="live"> of its <figure>.  The static SVG next to it stays for
 * print and is shown again if a chart cannot be drawn.
 *
 * Time histories arrive at full resolution (packed: see forcetune/report/encode.py) and
 * are drawn through a min/max envelope of the visible window, one bin per pixel column,
 * re-cut on every zoom: once the window holds fewer than two samples per pixel the
 * samples themselves are drawn.  The readout shows the sample nearest the cursor, from
 * the full-resolution data, never an envelope point.
 *
 * window.forcetune: {ready, readyMs, errors, charts: {key: chart state}, ticks: the axis
 * label formats} for tests.
 */
(function () {
  "use strict";
  var root = document.documentElement;
  root.classList.add("js");
  var api = { ready: false, readyMs: null, errors: [], charts: {} };
  window.forcetune = api;

  var PANEL_PX = 170;   // height of a panel of relative height 1
  var Y_AXIS_PX = 76;   // fixed y-axis width, so stacked panels share their x pixels
  var FONT = "11px system-ui, -apple-system, 'Segoe UI', 'DejaVu Sans', sans-serif";

  // -- numbers -------------------------------------------------------------------------
  function fmt(v, digits) {
    if (v === null || v === undefined || !isFinite(v)) return "–";
    return String(Number(v.toPrecision(digits || 6)));
  }
  function timeDigits(fs) { return Math.max(3, Math.ceil(Math.log10(fs)) + 1); }
  function toDb(a) {
    var out = new Array(a.length);
    for (var i = 0; i < a.length; i++) {
      var v = a[i];
      out[i] = v !== null && v > 0 ? 20 * Math.log10(v) : null;
    }
    return out;
  }
  function rgba(hex, alpha) {
    var h = hex.replace("#", "");
    var n = parseInt(h, 16);
    return "rgba(" + ((n >> 16) & 255) + "," + ((n >> 8) & 255) + "," + (n & 255) + "," + alpha + ")";
  }
  function nearest(xs, v) {  // index of the value of increasing xs nearest v
    var lo = 0, hi = xs.length - 1;
    while (hi - lo > 1) {
      var mid = (lo + hi) >> 1;
      if (xs[mid] < v) lo = mid; else hi = mid;
    }
    return Math.abs(xs[hi] - v) < Math.abs(xs[lo] - v) ? hi : lo;
  }

  // -- packed signals (forcetune/report/encode.py) ------------------------------------
  function inflate(b64) {
    var bin = atob(b64);
    var bytes = new Uint8Array(bin.length);
    for (var i = 0; i < bin.length; i++) bytes[i] = bin.charCodeAt(i);
    var stream = new Blob([bytes]).stream().pipeThrough(new DecompressionStream("deflate"));
    return new Response(stream).arrayBuffer().then(function (buf) { return new Uint8Array(buf); });
  }
  function unpack(p) {
    return inflate(p.data).then(function (raw) {
      var n = p.n, out = new Float64Array(n), b0 = 0, b1 = n, b2 = 2 * n, b3 = 3 * n;
      var acc = 0, acc2 = 0;
      for (var i = 0; i < n; i++) {
        var z = (raw[b0 + i] | (raw[b1 + i] << 8) | (raw[b2 + i] << 16) | (raw[b3 + i] << 24)) >>> 0;
        var d = (z >>> 1) ^ -(z & 1);
        if (p.order === 2) { acc2 += d; acc += acc2; } else { acc += d; }
        out[i] = p.lo + p.step * acc;
      }
      p.nan.forEach(function (r) { for (var j = r[0]; j < r[0] + r[1]; j++) out[j] = NaN; });
      return out;
    });
  }

  // -- time windows --------------------------------------------------------------------
  function sampleRange(st, min, max) {
    var x = st.spec.x, n = x.n;
    var i0 = Math.max(0, Math.floor((min - x.t0) * x.fs + 1e-6));
    var i1 = Math.min(n - 1, Math.ceil((max - x.t0) * x.fs - 1e-6));
    if (i1 <= i0) { i1 = Math.min(n - 1, i0 + 1); i0 = Math.max(0, i1 - 1); }
    return [i0, i1];
  }
  // uPlot data of a time panel over samples i0..i1: the samples, or a min/max envelope.
  function windowData(st, panel, i0, i1, px) {
    var x = st.spec.x, count = i1 - i0 + 1, ys = panel.ys, out;
    var bins = Math.max(1, Math.round(px));
    if (count <= 2 * bins) {
      var t = new Float64Array(count);
      for (var k = 0; k < count; k++) t[k] = x.t0 + (i0 + k) / x.fs;
      out = [t];
      ys.forEach(function (y) {
        var v = new Array(count);
        for (var k = 0; k < count; k++) { var s = y.y[i0 + k]; v[k] = isNaN(s) ? null : s; }
        out.push(v);
      });
      panel.envelope = 1;
      return out;
    }
    var size = Math.ceil(count / bins), nb = Math.ceil(count / size);
    var tt = new Float64Array(2 * nb);
    for (var b = 0; b < nb; b++) {
      var a = i0 + b * size, e = Math.min(a + size, i1 + 1) - 1;
      tt[2 * b] = x.t0 + a / x.fs;
      tt[2 * b + 1] = x.t0 + e / x.fs;
    }
    out = [tt];
    ys.forEach(function (y) {
      var v = new Array(2 * nb), arr = y.y;
      for (var b = 0; b < nb; b++) {
        var a = i0 + b * size, e = Math.min(a + size, i1 + 1);
        var lo = Infinity, hi = -Infinity, ilo = -1, ihi = -1;
        for (var i = a; i < e; i++) {
          var s = arr[i];
          if (s < lo) { lo = s; ilo = i; }
          if (s > hi) { hi = s; ihi = i; }
        }
        if (ilo < 0) { v[2 * b] = null; v[2 * b + 1] = null; }
        else if (ilo <= ihi) { v[2 * b] = lo; v[2 * b + 1] = hi; }
        else { v[2 * b] = hi; v[2 * b + 1] = lo; }
      }
      out.push(v);
    });
    panel.envelope = size;
    return out;
  }

  // -- drawing helpers -----------------------------------------------------------------
  // y ranges: 5 % padding, and a span even for constant data (uPlot's tick search would
  // not end on an empty range).
  function linRange(u, min, max) {
    if (min === null || max === null || !isFinite(min) || !isFinite(max)) return [0, 1];
    if (max - min <= 1e-12 * Math.max(Math.abs(min), Math.abs(max))) {
      var d = Math.abs(min) * 0.01 || 1;
      return [min - d, max + d];
    }
    var pad = 0.05 * (max - min);
    return [min - pad, max + pad];
  }
  function logRange(u, min, max) {
    if (!(min > 0) || !(max > 0)) return [1e-3, 1];
    if (max <= min * (1 + 1e-9)) return [min / 10, max * 10];
    return uPlot.rangeLog(min, max, 10, true);
  }
  function fullX(st) {
    var x = st.spec.x;
    if (x.kind === "time") return [x.t0, x.t0 + (x.n - 1) / x.fs];
    return [st.x[0], st.x[st.x.length - 1]];
  }
  function drawBackground(st, panel) {
    return function (u) {
      var ctx = u.ctx, bb = u.bbox, db = st.db && panel.spec.magnitude;
      ctx.save();
      ctx.beginPath();
      ctx.rect(bb.left, bb.top, bb.width, bb.height);
      ctx.clip();
      function xpos(v, dflt) { return v === null ? dflt : u.valToPos(v, "x", true); }
      function ypos(v, dflt) {
        if (v === null) return dflt;
        if (db) { if (!(v > 0)) return dflt; v = 20 * Math.log10(v); }
        return u.valToPos(v, "y", true);
      }
      ctx.fillStyle = "rgba(0,0,0,0.07)";
      st.spec.spans.forEach(function (s) {
        var a = u.valToPos(s[0], "x", true), b = u.valToPos(s[1], "x", true);
        ctx.fillRect(a, bb.top, b - a, bb.height);
      });
      panel.spec.regions.forEach(function (r) {
        var a = xpos(r.x0, bb.left), b = xpos(r.x1, bb.left + bb.width);
        var top = ypos(r.y1, bb.top), bot = ypos(r.y0, bb.top + bb.height);
        ctx.fillStyle = rgba(r.colour, 0.15);
        ctx.fillRect(a, top, b - a, bot - top);
      });
      ctx.restore();
    };
  }
  function drawMarks(st) {
    return function (u) {
      if (!st.spec.marks.length) return;
      var ctx = u.ctx, bb = u.bbox;
      ctx.save();
      ctx.strokeStyle = "rgba(214,39,40,0.75)";
      ctx.lineWidth = Math.max(1, devicePixelRatio);
      st.spec.marks.forEach(function (t) {
        var x = Math.round(u.valToPos(t, "x", true)) + 0.5;
        if (x < bb.left || x > bb.left + bb.width) return;
        ctx.beginPath(); ctx.moveTo(x, bb.top); ctx.lineTo(x, bb.top + bb.height); ctx.stroke();
      });
      ctx.restore();
    };
  }
  // A linear axis labels each tick with its value, with the decimals its spacing needs
  // (uPlot's own format keeps three: coherence ticks 0.9998, 0.9999 all read "1"; no
  // offset notation either).
  function tickDecimals(incr) {
    if (!(incr > 0) || !isFinite(incr)) return 0;
    for (var d = 0; d < 16; d++) {
      var m = incr * Math.pow(10, d);
      if (Math.abs(m - Math.round(m)) < 1e-6 * Math.max(1, m)) return d;
    }
    return 16;
  }
  function linTicks(u, splits, axisIdx, space, incr) {
    var d = tickDecimals(incr);
    return splits.map(function (v) {
      if (v === null || v === undefined || !isFinite(v)) return "";
      return (Math.abs(v) < incr * 1e-6 ? 0 : v).toFixed(d);
    });
  }
  function logTicks(u, splits) {
    return splits.map(function (v) {
      var m = v / Math.pow(10, Math.floor(Math.log10(v) + 1e-9));
      return Math.abs(m - 1) < 1e-6 || Math.abs(m - 2) < 1e-6 || Math.abs(m - 5) < 1e-6 ? fmt(v, 3) : "";
    });
  }

  api.ticks = { linear: linTicks, log: logTicks };  // for tests

  // -- readout -------------------------------------------------------------------------
  function readout(st, panel) {
    return function (u) {
      var el = panel.readout, left = u.cursor.left;
      if (left === undefined || left === null || left < 0) { el.textContent = panel.hint; el.removeAttribute("data-x"); return; }
      var xv = u.posToVal(left, "x"), x = st.spec.x, parts = [], vals = {}, db = st.db && panel.spec.magnitude;
      var unit = panel.spec.unit, yunit = db ? (unit ? "dB re 1 " + unit : "dB") : unit;
      if (x.kind === "time") {
        var k = Math.round((xv - x.t0) * x.fs);
        k = Math.max(0, Math.min(x.n - 1, k));
        var t = x.t0 + k / x.fs;
        el.dataset.x = String(t);
        el.dataset.index = String(k);
        parts.push("t = " + t.toFixed(timeDigits(x.fs)) + " s");
        panel.ys.forEach(function (y) {
          if (st.hidden[y.line.label]) return;
          var v = y.y[k];
          vals[y.line.label] = isNaN(v) ? null : v;
          parts.push(y.line.label + " " + fmt(v) + (yunit ? " " + yunit : ""));
        });
        if (x.per_point > 1) parts.push("(carried: min/max of every " + x.per_point + " samples)");
        if (panel.envelope > 1)
          parts.push("(drawn: min/max of " + panel.envelope + (x.per_point > 1 ? " carried points" : " samples") + " per pixel)");
      } else {
        var i = nearest(st.x, xv);
        el.dataset.x = String(st.x[i]);
        el.dataset.index = String(i);
        parts.push(x.label + " = " + fmt(st.x[i], 5) + (x.unit ? " " + x.unit : ""));
        panel.ys.forEach(function (y) {
          if (st.hidden[y.line.label]) return;
          var j = i, arr = y.y;
          if (arr[j] === null) {  // nearest point of this line
            var best = -1;
            for (var d = 1; d < arr.length && best < 0; d++) {
              if (j - d >= 0 && arr[j - d] !== null) best = j - d;
              else if (j + d < arr.length && arr[j + d] !== null) best = j + d;
            }
            if (best < 0) return;
            j = best;
          }
          var v = arr[j];
          if (db) v = v > 0 ? 20 * Math.log10(v) : null;
          vals[y.line.label] = v;
          parts.push(y.line.label + " " + fmt(v) + (yunit ? " " + yunit : "") +
                     (j !== i ? " (at " + fmt(st.x[j], 5) + " " + x.unit + ")" : ""));
        });
      }
      el.dataset.values = JSON.stringify(vals);
      el.textContent = parts.join("  ·  ");
    };
  }

  // -- one panel -----------------------------------------------------------------------
  function panelData(st, panel) {
    if (st.spec.x.kind === "time") {
      var r = panel.range || [0, st.spec.x.n - 1];
      return windowData(st, panel, r[0], r[1], api.width - Y_AXIS_PX);
    }
    var db = st.db && panel.spec.magnitude, out = [st.x];
    panel.ys.forEach(function (y) {
      out.push(db ? toDb(y.y) : y.y);
      if (y.lower) { out.push(db ? toDb(y.lower) : y.lower); out.push(db ? toDb(y.upper) : y.upper); }
    });
    return out;
  }

  function makePanel(st, pi) {
    var panel = st.panels[pi], spec = panel.spec, time = st.spec.x.kind === "time";
    var db = st.db && spec.magnitude, last = pi === st.panels.length - 1;
    var series = [{}], bands = [];
    panel.ys.forEach(function (y) {
      var ln = y.line, s = {
        label: ln.label, stroke: ln.colour, width: ln.width, spanGaps: !time,
        show: !st.hidden[ln.label], points: { show: false },
      };
      if (ln.style === "dashed") s.dash = [6, 4];
      if (ln.style === "points") { s.paths = function () { return null; }; s.points = { show: true, size: 5, fill: ln.colour, stroke: ln.colour, width: 0 }; }
      if (ln.style === "linepoints") s.points = { show: true, size: 4, fill: ln.colour, stroke: ln.colour, width: 0 };
      y.index = series.length;
      series.push(s);
      if (y.lower) {
        var lo = series.length;
        series.push({ label: ln.label + " (lower)", stroke: "transparent", width: 0, spanGaps: true, show: s.show, points: { show: false } });
        series.push({ label: ln.label + " (upper)", stroke: "transparent", width: 0, spanGaps: true, show: s.show, points: { show: false } });
        y.bandIdx = [lo, lo + 1];
        bands.push({ series: [lo + 1, lo], fill: rgba(ln.colour, 0.2) });
      }
    });
    // x spans the data exactly (uPlot would round a log axis out to whole decades).
    var exact = function (u, min, max) { return [min, max]; };
    var xScale = !time && st.spec.x.log ? { time: false, distr: 3, log: 10, range: exact } : { time: false, range: exact };
    var yScale = spec.log && !db ? { distr: 3, log: 10, range: logRange } : { range: linRange };
    var opts = {
      width: api.width,
      height: Math.round(PANEL_PX * spec.height),
      series: series,
      bands: bands,
      legend: { show: false },
      scales: { x: xScale, y: yScale },
      axes: [
        { label: last ? st.spec.x.label + (st.spec.x.unit ? " (" + st.spec.x.unit + ")" : "") : null, labelSize: last ? 18 : 0,
          size: last ? 34 : 26, font: FONT, labelFont: FONT, values: !time && st.spec.x.log ? logTicks : linTicks,
          filter: !time && st.spec.x.log ? function (u, splits) { return splits; } : undefined,
          grid: { stroke: "rgba(0,0,0,0.08)" } },
        { label: db ? spec.axis_db : spec.axis, labelSize: 18, size: Y_AXIS_PX - 18, font: FONT, labelFont: FONT, space: 24,
          // a log axis labels 1, 2 and 5 of each decade with their value (uPlot's own
          // format rounds small ones to "0")
          values: spec.log && !db ? logTicks : linTicks,
          filter: spec.log && !db ? function (u, splits) { return splits; } : undefined,
          grid: { stroke: "rgba(0,0,0,0.08)" } },
      ],
      cursor: {
        sync: { key: st.spec.key },
        drag: time ? { x: true, y: false, setScale: true } : { x: true, y: true, uni: 24, setScale: true },
        points: { show: false },
        bind: { dblclick: function () { return function () { reset(st); return null; }; } },
      },
      hooks: {
        drawClear: [drawBackground(st, panel)],
        draw: [drawMarks(st)],
        setCursor: [readout(st, panel)],
        setScale: [function (u, key) { if (key === "x") onScale(st, panel, u); }],
      },
    };
    if (panel.uplot) panel.uplot.destroy();
    panel.plot.textContent = "";
    panel.uplot = null;
    var data = panelData(st, panel);
    panel.uplot = new uPlot(opts, data, panel.plot);
    bindGestures(st, panel);
    return panel.uplot;
  }

  // -- zoom, pan, sync ------------------------------------------------------------------
  function onScale(st, panel, u) {
    if (st.building) return;
    var min = u.scales.x.min, max = u.scales.x.max;
    if (min === null || max === null) return;
    if (st.spec.x.kind === "time") {
      var r = sampleRange(st, min, max);
      if (!panel.range || r[0] !== panel.range[0] || r[1] !== panel.range[1]) {
        panel.range = r;
        Promise.resolve().then(function () { u.setData(panelData(st, panel), true); });
      }
    }
    if (st.syncing) return;
    st.syncing = true;
    st.panels.forEach(function (p) {
      if (p === panel || !p.uplot) return;
      var s = p.uplot.scales.x;
      if (Math.abs(s.min - min) > 1e-12 * Math.abs(max - min) || Math.abs(s.max - max) > 1e-12 * Math.abs(max - min))
        p.uplot.setScale("x", { min: min, max: max });
    });
    st.syncing = false;
  }
  // Show x from min to max, kept inside the data (a pan past an end stops there).
  function setX(st, min, max) {
    var f = fullX(st), log = st.spec.x.kind !== "time" && st.spec.x.log;
    var tr = log ? Math.log10 : function (v) { return v; };
    var inv = log ? function (v) { return Math.pow(10, v); } : tr;
    var a = tr(min), b = tr(max), lo = tr(f[0]), hi = tr(f[1]), span = b - a;
    if (span >= hi - lo) { a = lo; b = hi; }
    else if (a < lo) { a = lo; b = lo + span; }
    else if (b > hi) { b = hi; a = hi - span; }
    st.panels[0].uplot.setScale("x", { min: inv(a), max: inv(b) });
  }
  function reset(st) {
    st.panels.forEach(function (p) {
      if (st.spec.x.kind === "time") {
        p.range = [0, st.spec.x.n - 1];
        p.uplot.setData(panelData(st, p), true);
      } else {
        p.uplot.setData(p.uplot.data, true);
      }
    });
  }
  function bindGestures(st, panel) {
    var log = st.spec.x.kind !== "time" && st.spec.x.log;
    function tr(v) { return log ? Math.log10(v) : v; }
    function inv(v) { return log ? Math.pow(10, v) : v; }
    var u = panel.uplot;
    u.over.addEventListener("wheel", function (e) {
      if (!(e.ctrlKey || e.metaKey)) return;
      e.preventDefault();
      var s = u.scales.x, a = tr(s.min), b = tr(s.max);
      var at = tr(u.posToVal(e.offsetX, "x")), k = e.deltaY < 0 ? 0.8 : 1.25;
      setX(st, inv(at - (at - a) * k), inv(at + (b - at) * k));
    }, { passive: false });
    if (panel.panBound) return;  // the container outlives a redrawn panel (dB switch)
    panel.panBound = true;
    // Shift+drag pans: caught on the way down, before uPlot's own drag-to-zoom sees it.
    panel.plot.addEventListener("mousedown", function (e) {
      var over = panel.uplot.over;
      if (!e.shiftKey || e.button !== 0 || !over.contains(e.target)) return;
      e.stopPropagation();
      e.preventDefault();
      var s = panel.uplot.scales.x, x0 = e.clientX, a = tr(s.min), b = tr(s.max), w = over.clientWidth;
      function move(ev) {
        var d = (ev.clientX - x0) * (b - a) / w;
        setX(st, inv(a - d), inv(b - d));
      }
      function up() { window.removeEventListener("mousemove", move); window.removeEventListener("mouseup", up); }
      window.addEventListener("mousemove", move);
      window.addEventListener("mouseup", up);
    }, true);
  }

  // -- one chart -----------------------------------------------------------------------
  function controls(st) {
    var bar = document.createElement("div");
    bar.className = "chart-bar";
    var legend = document.createElement("div");
    legend.className = "chart-legend";
    var seen = {};
    st.spec.panels.forEach(function (p) {
      p.lines.forEach(function (ln) {
        if (seen[ln.label]) return;
        seen[ln.label] = true;
        var lab = document.createElement("label");
        var box = document.createElement("input");
        box.type = "checkbox";
        box.checked = true;
        box.dataset.series = ln.label;
        box.addEventListener("change", function () { toggle(st, ln.label, box.checked); });
        var sw = document.createElement("span");
        sw.className = "swatch " + ln.style;
        sw.style.backgroundColor = ln.colour;
        lab.appendChild(box); lab.appendChild(sw); lab.appendChild(document.createTextNode(ln.label));
        legend.appendChild(lab);
      });
    });
    bar.appendChild(legend);
    var tools = document.createElement("div");
    tools.className = "chart-tools";
    if (st.spec.panels.some(function (p) { return p.magnitude; })) {
      var dbb = document.createElement("button");
      dbb.type = "button";
      dbb.dataset.action = "db";
      dbb.textContent = "magnitude: dB";
      dbb.title = "switch magnitudes between dB and linear";
      dbb.addEventListener("click", function () { setDb(st, !st.db); dbb.textContent = "magnitude: " + (st.db ? "dB" : "linear"); });
      tools.appendChild(dbb);
    }
    var rb = document.createElement("button");
    rb.type = "button";
    rb.dataset.action = "reset";
    rb.textContent = "reset zoom";
    rb.addEventListener("click", function () { reset(st); });
    tools.appendChild(rb);
    var hint = document.createElement("span");
    hint.className = "chart-hint";
    hint.textContent = "drag: zoom · Shift+drag: pan · Ctrl+wheel: zoom · double-click: reset";
    tools.appendChild(hint);
    bar.appendChild(tools);
    return bar;
  }
  function toggle(st, label, show) {
    st.hidden[label] = !show;
    st.panels.forEach(function (p) {
      p.ys.forEach(function (y) {
        if (y.line.label !== label) return;
        p.uplot.setSeries(y.index, { show: show });
        if (y.bandIdx) { p.uplot.setSeries(y.bandIdx[0], { show: show }); p.uplot.setSeries(y.bandIdx[1], { show: show }); }
      });
    });
  }
  function setDb(st, db) {
    var s = st.panels[0].uplot.scales.x, min = s.min, max = s.max;
    st.db = db;
    st.building = true;
    st.panels.forEach(function (p, i) { if (p.spec.magnitude) makePanel(st, i); });
    st.building = false;
    st.panels.forEach(function (p) { if (p.spec.magnitude) p.uplot.setScale("x", { min: min, max: max }); });
  }

  function build(figure, spec) {
    var live = figure.querySelector(".live");
    var st = { spec: spec, figure: figure, db: true, hidden: {}, panels: [], building: true, syncing: false };
    var jobs = [], byLabel = {}, differences = [];
    if (spec.x.kind !== "time") st.x = spec.x.values;
    spec.panels.forEach(function (p) {
      var panel = { spec: p, ys: [] };
      p.lines.forEach(function (ln) {
        var y = { line: ln, y: ln.y, lower: ln.lower, upper: ln.upper };
        byLabel[ln.label] = y;
        if (ln.y && ln.y.difference) differences.push(y);
        else if (spec.x.kind === "time") jobs.push(unpack(ln.y).then(function (a) { y.y = a; }));
        panel.ys.push(y);
      });
      st.panels.push(panel);
    });
    return Promise.all(jobs).then(function () {
      differences.forEach(function (y) {  // a line carried as the difference of two others
        var a = byLabel[y.line.y.difference[0]].y, b = byLabel[y.line.y.difference[1]].y;
        var d = new Float64Array(a.length);
        for (var i = 0; i < a.length; i++) d[i] = a[i] - b[i];
        y.y = d;
      });
      live.appendChild(controls(st));
      st.panels.forEach(function (panel) {
        var box = document.createElement("div");
        box.className = "panel";
        panel.plot = document.createElement("div");
        panel.plot.className = "plot";
        panel.readout = document.createElement("div");
        panel.readout.className = "readout";
        panel.hint = panel === st.panels[0] ? "move the cursor over the plot to read values" : "";
        panel.readout.textContent = panel.hint;
        box.appendChild(panel.plot);
        box.appendChild(panel.readout);
        live.appendChild(box);
      });
      figure.classList.add("live-ready");
      st.panels.forEach(function (panel, i) { makePanel(st, i); });
      st.building = false;
      api.charts[spec.key] = st;
    });
  }

  // Width of the plots, CSS px: every figure spans the text column, so it is read once
  // (before any chart is drawn: reading it between insertions would lay out the page
  // again for every panel).
  function measureWidth() {
    var f = document.querySelector("figure.chart");
    return Math.max(320, Math.floor(f ? f.clientWidth : 900));
  }
  function resizeAll() {
    var w = measureWidth();
    if (Math.abs(w - api.width) < 2) return;
    api.width = w;
    Object.keys(api.charts).forEach(function (k) {
      var st = api.charts[k];
      st.panels.forEach(function (p) {
        p.uplot.setSize({ width: w, height: p.uplot.height });
        if (st.spec.x.kind === "time") p.uplot.setData(panelData(st, p), false);
      });
    });
  }

  function main() {
    api.width = measureWidth();
    var blocks = document.querySelectorAll('script[type="application/json"][data-chart]');
    var jobs = [];
    Array.prototype.forEach.call(blocks, function (b) {
      var figure = b.closest("figure");
      var job;
      try {
        job = build(figure, JSON.parse(b.textContent));
      } catch (e) {
        job = Promise.reject(e);
      }
      jobs.push(job.catch(function (e) {
        figure.classList.add("live-failed");
        api.errors.push(b.dataset.chart + ": " + (e && e.message ? e.message : String(e)));
        console.error("forcetune chart " + b.dataset.chart + " not drawn:", e);
      }));
    });
    Promise.all(jobs).then(function () {
      api.ready = true;
      api.readyMs = performance.now();
      root.classList.add("charts-ready");
    });
    var pending = null;
    window.addEventListener("resize", function () {
      clearTimeout(pending);
      pending = setTimeout(resizeAll, 150);
    });
    // Print the collapsed sections open (browsers without ::details-content in print CSS).
    window.addEventListener("beforeprint", function () {
      Array.prototype.forEach.call(document.querySelectorAll("details"), function (d) { d.open = true; });
    });
  }

  if (document.readyState === "loading") document.addEventListener("DOMContentLoaded", main);
  else main();
})();
