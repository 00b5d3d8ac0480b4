// The report's script (included into report.html.j2 inside <script>): the scene viewers (panels,
// flicker, slider, zoom and pan, the pixel readout, keys), the sortable tables and the batch's filters
// (failing only, file search, kept in the URL fragment). Plain text to jinja:
// no jinja expressions here; the data comes from the page's JSON (report-data).
(function () {
  "use strict";
  var DATA = JSON.parse(document.getElementById("report-data").textContent);
  var LABELS = ["POV-Ray exact", "Blender exact", "Blender approximation", "Error heatmap"];
  var NUMS = DATA.nums;  // [key, heading]: core.compare_metrics.METRICS, then the report's others

  function fmt(v) {
    if (v === null || v === undefined || (typeof v === "number" && !isFinite(v))) return "–";
    if (v === 0) return "0";
    var a = Math.abs(v);
    return (a < 1e-2 || a >= 1e4) ? v.toExponential(3) : String(Number(v.toPrecision(4)));
  }

  // pixel values: report/px/*.js scripts call PA_PX (report_pixels.py); loaded when first needed
  var PX = {}, PXWAIT = {};
  window.PA_PX = function (d) {
    var bin = atob(d.z), u8 = new Uint8Array(bin.length);
    for (var i = 0; i < bin.length; i++) u8[i] = bin.charCodeAt(i);
    new Response(new Blob([u8]).stream().pipeThrough(new DecompressionStream("deflate"))).arrayBuffer()
      .then(function (buf) {
        if (d.s) {  // by byte plane (report_pixels.shuffled): value i's byte k is at k·n + i
          var b = new Uint8Array(buf), n = b.length / d.s, o = new Uint8Array(b.length);
          for (var k = 0; k < d.s; k++) for (var j = 0; j < n; j++) o[d.s * j + k] = b[k * n + j];
          buf = o.buffer;
        }
        PX[d.key] = {w: d.w, h: d.h, c: d.c, a: new Float32Array(buf), names: d.names};
        (PXWAIT[d.key] || []).forEach(function (cb) { cb(); });
        delete PXWAIT[d.key];
      });
  };
  function loadPx(key, src, cb) {
    if (PX[key] || typeof DecompressionStream === "undefined") return;
    if (PXWAIT[key]) { PXWAIT[key].push(cb); return; }
    PXWAIT[key] = [cb];
    var el = document.createElement("script");
    el.className = "px";
    el.src = src;
    document.head.appendChild(el);
  }
  var SCENES = [], ACTIVE = null;

  function initScene(root) {
    var s = DATA.scenes[Number(root.dataset.scene)];
    var q = function (sel) { return root.querySelector(sel); };
    var boxes = root.querySelectorAll(".imgbox");
    var selected = [0, 1];
    var flickTimer = null, flickState = false;
    var view = {z: 1, cx: null, cy: null}, hover = null, drag = null, suppressClick = false;
    var frames = Array.prototype.slice.call(boxes).concat([q(".stage")]);

    function entry(method, pass) { return ((s.methods[method] || {})[pass]) || null; }
    function sources() {
      var m = q(".m-sel").value, p = q(".p-sel").value, g = q(".g-sel").value;
      var ex = entry("exact", p), ap = entry(m, p);
      var heat = ap && ap.heat ? (g === "flip" ? (ap.flip || null) : ap.heat[g]) : null;
      return [s.povray[p] || null, ex && ex.image || null, ap && ap.image || null, heat];
    }
    function update() {
      var src = sources(), m = q(".m-sel").value, p = q(".p-sel").value, ap = entry(m, p);
      boxes.forEach(function (b, i) {
        var img = b.querySelector("img"), miss = b.querySelector(".missing");
        if (src[i]) { img.src = src[i]; img.hidden = false; miss.hidden = true; }
        else {
          img.hidden = true; miss.hidden = false;
          var e = i === 1 ? entry("exact", p) : ap;
          miss.textContent = (i === 3 && q(".g-sel").value === "flip" && ap && ap.heat) ? "FLIP is computed on the beauty pass"
            : ((e && e.message) ? e.message : "not rendered");
        }
        b.classList.toggle("sel", selected.indexOf(i) >= 0);
      });
      root.querySelectorAll(".panel .cap")[2].textContent = "(" + m + ")";
      var a = src[selected[0]], bsrc = src[selected[1]];
      var base = q(".stage img.base"), top = q(".stage .top img");
      if (a) base.src = a; if (bsrc) top.src = bsrc;
      q(".la").textContent = "A: " + LABELS[selected[0]];
      q(".lb").textContent = "B: " + LABELS[selected[1]];
      slide();
      var links = root.querySelectorAll(".panel a.exr"), hrefs = exrs();
      links.forEach(function (a, i) {
        if (hrefs[i]) { a.setAttribute("href", hrefs[i]); a.hidden = false; } else { a.removeAttribute("href"); a.hidden = true; }
      });
      legend();
      applyView();
      readout();
      var tb = q(".numbers tbody");
      while (tb.firstChild) tb.removeChild(tb.firstChild);
      var head = document.createElement("tr");
      ["", "exact", m].forEach(function (t) { var th = document.createElement("th"); th.textContent = t; head.appendChild(th); });
      tb.appendChild(head);
      var ex = entry("exact", p);
      NUMS.forEach(function (kv) {
        var tr = document.createElement("tr"), td0 = document.createElement("td");
        td0.textContent = kv[1]; tr.appendChild(td0);
        [ex, ap].forEach(function (e) {
          var td = document.createElement("td");
          td.textContent = e && e.numbers ? fmt(e.numbers[kv[0]]) : "–"; tr.appendChild(td);
        });
        tb.appendChild(tr);
      });
      var basis = q(".basis");
      basis.textContent = ap && ap.predicted_basis ? "prediction from: " + ap.predicted_basis : "";
      if (ap && ap.numbers && ap.numbers.max_x !== null && ap.numbers.max_x !== undefined)
        basis.textContent += (basis.textContent ? " · " : "") + "max error at pixel (" + ap.numbers.max_x + ", " + ap.numbers.max_y + ")";
    }
    function who() { return ["povray", "exact", q(".m-sel").value]; }
    function exrs() {
      var p = q(".p-sel").value;
      return who().map(function (w) { return ((s.exr || {})[w] || {})[p] || null; });
    }
    function legend() {
      var g = q(".g-sel").value, flip = g === "flip";
      q(".legend img.bar").src = DATA.legend[flip ? "flip" : "error"];
      var ticks = root.querySelectorAll(".legend .ticks span");
      ticks.forEach(function (t, k) {
        var v = flip ? k / 4 : k / 4 / Number(g);
        t.textContent = (k === 4 && !flip ? "≥ " : "") + fmt(v) + (k === 4 ? (flip ? " FLIP" : " |error|") : "");
      });
    }
    // zoom and pan: one view (zoom z, centre cx, cy in image pixels) for every panel and the viewer
    function dims() {
      if (s.size && s.size[0] > 0 && s.size[1] > 0) return s.size;
      var imgs = root.querySelectorAll(".imgbox img, .stage img");  // not the colour bar
      for (var i = 0; i < imgs.length; i++) if (imgs[i].naturalWidth) return [imgs[i].naturalWidth, imgs[i].naturalHeight];
      return null;
    }
    function geom(f) {
      var d = dims(), s0 = f.clientWidth / d[0], sc = s0 * view.z;
      return {d: d, s0: s0, sc: sc, tx: f.clientWidth / 2 - view.cx * sc, ty: d[1] * s0 / 2 - view.cy * sc};
    }
    function applyView() {
      var d = dims();
      if (!d) return false;
      if (view.cx === null) { view.cx = d[0] / 2; view.cy = d[1] / 2; }
      var hw = d[0] / (2 * view.z), hh = d[1] / (2 * view.z);  // the frame always fills the panel
      view.cx = Math.min(Math.max(view.cx, hw), d[0] - hw);
      view.cy = Math.min(Math.max(view.cy, hh), d[1] - hh);
      frames.forEach(function (f) {
        var g = geom(f);
        f.querySelectorAll("img").forEach(function (im) {
          im.style.transform = "translate(" + g.tx + "px, " + g.ty + "px) scale(" + view.z + ")";
        });
      });
      q(".zoom").textContent = "×" + Number(view.z.toPrecision(3));
      return true;
    }
    function pixelAt(f, cx, cy) {
      if (!applyView()) return null;
      var r = f.getBoundingClientRect(), g = geom(f);
      var x = Math.floor((cx - r.left - g.tx) / g.sc), y = Math.floor((cy - r.top - g.ty) / g.sc);
      return (x >= 0 && y >= 0 && x < g.d[0] && y < g.d[1]) ? [x, y] : null;
    }
    function track(f, e) { hover = pixelAt(f, e.clientX, e.clientY); readout(); }
    function readout() {
      var cell = q(".readout .pix"), tb = q(".readout tbody");
      while (tb.rows.length > 1) tb.deleteRow(1);
      if (!hover) return;
      cell.textContent = "(" + hover[0] + ", " + hover[1] + ")";
      var p = q(".p-sel").value, w = who(), vals = [];
      w.forEach(function (name, i) {
        var src = ((s.px || {})[name] || {})[p], key = s.slug + "/" + name + "/" + p, d = PX[key], txt;
        if (!src) { txt = "no EXR"; vals.push(null); }
        else if (typeof DecompressionStream === "undefined") { txt = "needs a newer browser"; vals.push(null); }
        else if (!d) { txt = "loading…"; vals.push(null); loadPx(key, src, readout); }
        else {
          var o = (hover[1] * d.w + hover[0]) * d.c, v = [d.a[o], d.a[o + 1], d.a[o + 2]];
          vals.push(v);
          txt = v.map(fmt).join("  ");
        }
        row(LABELS[i] + (i === 2 ? " (" + name + ")" : ""), txt);
      });
      var g = q(".g-sel").value, e = "–", ready = vals.every(function (v) { return v !== null; });
      if (vals[0] && vals[2]) {
        var m = Math.max(Math.abs(vals[2][0] - vals[0][0]), Math.abs(vals[2][1] - vals[0][1]), Math.abs(vals[2][2] - vals[0][2]));
        e = "max |Δ| " + fmt(m) + (g === "flip" ? "" : "  (× " + g + " = " + fmt(m * Number(g)) + ")");
      } else if (vals.indexOf(null) >= 0 && (s.px || {}).povray) e = "loading…";
      var ap = entry(w[2], p);
      if (g === "flip" && ap && ap.flip_px) {  // the FLIP map's own value (its PNG holds it to 1/255)
        var fkey = s.slug + "/" + w[2] + "/" + p + "/flip", fd = PX[fkey];
        if (fd) e = "FLIP " + fmt(fd.a[hover[1] * fd.w + hover[0]]) + " (±1/510) · " + e;
        else { ready = false; loadPx(fkey, ap.flip_px, readout); }
      }
      row(LABELS[3], e);
      var obj = objectAt();
      if (obj === null) ready = false;
      else row("Object", obj);
      root.dataset.readout = ready ? "1" : "0";
      // which object each renderer shows there (report_pixels.IdPlanes: POV-Ray's id, Cycles' id and material)
      function objectAt() {
        if (!s.ids_px) return "no id pass";
        var key = s.slug + "/ids", d = PX[key];
        if (typeof DecompressionStream === "undefined") return "needs a newer browser";
        if (!d) { loadPx(key, s.ids_px, readout); return null; }
        var o = (hover[1] * d.w + hover[0]) * d.c, nm = d.names || {};
        function named(kind, id) {
          var n = (nm[kind] || {})[String(id)];
          return n === undefined ? kind.slice(0, -1) + " id " + id : "'" + n + "'";
        }
        function one(id, mat) {
          if (id < 0) return "no id pass";
          if (id === 0) return "background";
          return "object " + named("objects", id) + (mat > 0 ? " (material " + named("materials", mat) + ")" : "");
        }
        return "Blender: " + one(d.a[o + 1], d.a[o + 2]) + " · POV-Ray: " + one(d.a[o], 0);
      }
      function row(label, text) {
        var tr = tb.insertRow(), a = document.createElement("th"), b = document.createElement("td");
        a.className = "l"; b.className = "l"; a.textContent = label; b.textContent = text;
        tr.appendChild(a); tr.appendChild(b);
      }
    }
    frames.forEach(function (f) {
      f.addEventListener("wheel", function (e) {
        if (view.z <= 1 && e.deltaY > 0) return;  // nothing to zoom out of: the page scrolls
        e.preventDefault();
        if (!applyView()) return;
        var r = f.getBoundingClientRect(), g = geom(f), px = e.clientX - r.left, py = e.clientY - r.top;
        var ux = (px - g.tx) / g.sc, uy = (py - g.ty) / g.sc;  // the image point under the cursor stays there
        view.z = Math.min(Math.max(view.z * Math.exp(-e.deltaY * 0.002), 1), 64);
        var sc = g.s0 * view.z;
        view.cx = ux + (f.clientWidth / 2 - px) / sc;
        view.cy = uy + (g.d[1] * g.s0 / 2 - py) / sc;
        applyView();
        track(f, e);
      }, {passive: false});
      f.addEventListener("mousedown", function (e) {
        if (e.button !== 0) return;
        e.preventDefault();
        suppressClick = false;
        if (applyView()) drag = {f: f, x: e.clientX, y: e.clientY, cx: view.cx, cy: view.cy, moved: false};
      });
      f.addEventListener("mousemove", function (e) { if (!drag) track(f, e); });
    });
    window.addEventListener("mousemove", function (e) {
      if (!drag) return;
      var dx = e.clientX - drag.x, dy = e.clientY - drag.y;
      if (Math.abs(dx) + Math.abs(dy) > 3) drag.moved = true;
      if (!drag.moved) return;
      var g = geom(drag.f);
      view.cx = drag.cx - dx / g.sc;
      view.cy = drag.cy - dy / g.sc;
      applyView();
      track(drag.f, e);
    });
    window.addEventListener("mouseup", function () {
      if (drag) { suppressClick = drag.moved; drag = null; }
    });
    window.addEventListener("resize", applyView);
    root.querySelectorAll("img").forEach(function (im) { im.addEventListener("load", applyView); });
    function reset() { view.z = 1; view.cx = null; applyView(); }
    q(".zreset").addEventListener("click", reset);
    root.addEventListener("mouseenter", function () { ACTIVE = api; });
    root.addEventListener("mousedown", function () { ACTIVE = api; });
    function slide() {
      var v = Number(q(".slide").value);
      var top = q(".stage .top");
      top.style.clipPath = flickTimer ? "none" : "inset(0 0 0 " + v + "%)";
      if (flickTimer) top.style.visibility = flickState ? "visible" : "hidden";
      else top.style.visibility = "visible";
    }
    boxes.forEach(function (b) {
      b.addEventListener("click", function () {
        if (suppressClick) { suppressClick = false; return; }  // the end of a drag, not a choice
        var i = Number(b.dataset.slot);
        if (selected.indexOf(i) >= 0) return;
        selected = [selected[1], i];
        update();
      });
    });
    ["m-sel", "p-sel", "g-sel"].forEach(function (c) { q("." + c).addEventListener("change", update); });
    q(".slide").addEventListener("input", slide);
    function flick() {
      var btn = q(".flick");
      if (flickTimer) { clearInterval(flickTimer); flickTimer = null; btn.classList.remove("on"); }
      else {
        flickTimer = setInterval(function () { flickState = !flickState; slide(); }, 500);
        btn.classList.add("on");
      }
      slide();
    }
    q(".flick").addEventListener("click", flick);
    function step(d) {  // the previous / next method
      var sel = q(".m-sel"), i = Math.min(Math.max(sel.selectedIndex + d, 0), sel.options.length - 1);
      if (i !== sel.selectedIndex) { sel.selectedIndex = i; update(); }
    }
    var api = {step: step, flick: flick, reset: reset};
    update();
    return api;
  }

  function sortable(table) {
    var ths = table.querySelectorAll("thead th");
    ths.forEach(function (th, col) {
      th.addEventListener("click", function () {
        var asc = !th.classList.contains("asc");
        ths.forEach(function (t) { t.classList.remove("asc", "desc"); });
        th.classList.add(asc ? "asc" : "desc");
        var body = table.tBodies[0], rows = Array.prototype.slice.call(body.rows);
        rows.sort(function (a, b) {
          var ca = a.cells[col], cb = b.cells[col];
          var va = ca.dataset.v, vb = cb.dataset.v;
          var x, y;
          if (va !== undefined && vb !== undefined) {
            x = va === "" ? Infinity : Number(va); y = vb === "" ? Infinity : Number(vb);
          } else { x = ca.textContent.trim(); y = cb.textContent.trim(); }
          if (x < y) return asc ? -1 : 1;
          if (x > y) return asc ? 1 : -1;
          return 0;
        });
        rows.forEach(function (r) { body.appendChild(r); });
      });
    });
  }

  // each scene's viewer starts when its section comes near the screen (its images load then): a
  // batch of hundreds of files opens at once; the first scene starts with the page
  var SCENE_EL = Array.prototype.slice.call(document.querySelectorAll(".scene"));
  function startScene(r) {
    if (r.dataset.started === "1") return;
    r.dataset.started = "1";
    SCENES[Number(r.dataset.scene)] = initScene(r);
  }
  if (typeof IntersectionObserver === "undefined") SCENE_EL.forEach(startScene);
  else {
    var seen = new IntersectionObserver(function (entries) {
      entries.forEach(function (e) { if (e.isIntersecting) { seen.unobserve(e.target); startScene(e.target); } });
    }, {rootMargin: "800px 0px"});
    SCENE_EL.forEach(function (r, i) { if (i === 0) startScene(r); else seen.observe(r); });
  }
  document.addEventListener("keydown", function (e) {
    var t = e.target;
    if (e.ctrlKey || e.metaKey || e.altKey || (t && /^(INPUT|SELECT|TEXTAREA)$/.test(t.tagName))) return;
    var sc = ACTIVE || SCENES.filter(Boolean)[0];
    if (!sc) return;
    if (e.key === "ArrowRight" || e.key === "ArrowLeft") { sc.step(e.key === "ArrowRight" ? 1 : -1); e.preventDefault(); }
    else if (e.key === "f" || e.key === "F") { sc.flick(); e.preventDefault(); }
    else if (e.key === "0") sc.reset();
  });
  document.querySelectorAll("table.sortable").forEach(sortable);

  // the batch: "failing only" and the file search hide the rows and scene sections of the other
  // files; both are kept in the URL fragment (#only-failing=1&q=…), so a link opens the same view
  var STATUS = DATA.file_status || {}, FAILING = {error: true, fail: true};
  var onlyBox = document.getElementById("only-failing"), search = document.getElementById("file-search");
  function fragmentState() {
    var h = location.hash.slice(1);
    if (h.indexOf("=") < 0) return null;  // a plain anchor (#baseline): not a filter
    var p = new URLSearchParams(h);
    return {failing: p.get("only-failing") === "1", q: p.get("q") || ""};
  }
  function applyFilter(write) {
    if (!onlyBox || !search) return;
    var failing = onlyBox.checked, q = search.value.trim().toLowerCase();
    function keep(name) {
      return (!failing || FAILING[STATUS[name]] === true) && (!q || String(name).toLowerCase().indexOf(q) >= 0);
    }
    document.querySelectorAll("#baseline-table tbody tr").forEach(function (tr) { tr.hidden = !keep(tr.dataset.scene); });
    document.querySelectorAll("#all-metrics tbody tr").forEach(function (tr) { tr.hidden = !keep(tr.cells[0].textContent.trim()); });
    document.querySelectorAll(".scene").forEach(function (el) { el.hidden = !keep(DATA.scenes[Number(el.dataset.scene)].name); });
    var names = Object.keys(STATUS), shown = names.filter(keep).length;
    var out = document.getElementById("shown");
    out.textContent = (failing || q) ? "showing " + shown + " of " + names.length + " files" : "";
    out.dataset.shown = String(shown);
    if (write) {
      var p = new URLSearchParams();
      if (failing) p.set("only-failing", "1");
      if (search.value.trim()) p.set("q", search.value.trim());
      var frag = p.toString();
      history.replaceState(null, "", frag ? "#" + frag : location.pathname + location.search);
    }
  }
  function fromFragment() {
    var st = fragmentState();
    if (!st || !onlyBox) return;
    onlyBox.checked = st.failing;
    search.value = st.q;
    applyFilter(false);
  }
  if (onlyBox && search) {
    onlyBox.addEventListener("change", function () { applyFilter(true); });
    search.addEventListener("input", function () { applyFilter(true); });
    window.addEventListener("hashchange", fromFragment);
    fromFragment();
  }
  // the summary's counts: each goes to the first row of its group in the baseline table (as sorted now)
  document.querySelectorAll("#summary a.count").forEach(function (a) {
    a.addEventListener("click", function (e) {
      var sel = '#baseline-table tbody tr[data-status="' + a.dataset.group + '"]';
      var row = document.querySelector(sel + ":not([hidden])");
      if (!row && onlyBox) { onlyBox.checked = false; search.value = ""; applyFilter(true); row = document.querySelector(sel); }
      if (!row) return;
      e.preventDefault();
      row.scrollIntoView({block: "center"});
      row.classList.add("flash");
      setTimeout(function () { row.classList.remove("flash"); }, 1500);
    });
  });
  document.body.dataset.ready = "1";
  document.title = document.title + " [ready]";
})();
