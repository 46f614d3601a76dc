/* rtcompare compare viewer: flip GL / reference / |error| / SSIM / FLIP per technique,
 * zoom and pan shared by all techniques of an effect, pixel readout from the report's data scripts.
 * Plain JS, no network: data scripts (img/<scene>/*.js) are loaded with <script> tags, because a
 * page opened from file:// may run scripts but may not read its own <img> pixels. */
(function () {
  "use strict";
  var MODES = ["gl", "ref", "err", "ssim", "flip"];
  var MAX_SCALE = 64;
  var store = {};      // data-script path -> payload
  var waiting = {};    // data-script path -> [resolve]
  var decoded = {};    // data-script path -> Promise of {w, h, px: Uint8ClampedArray (RGBA)}
  var groups = [];
  var active = null;   // the group the pointer was last over (keys act on it; on every group before that)

  function register(path, payload) {
    store[path] = payload;
    (waiting[path] || []).forEach(function (f) { f(payload); });
    delete waiting[path];
  }

  function loadScript(root, path) {
    if (store[path]) return Promise.resolve(store[path]);
    return new Promise(function (resolve, reject) {
      var first = !waiting[path];
      (waiting[path] = waiting[path] || []).push(resolve);
      if (!first) return;
      var s = document.createElement("script");
      s.src = root + path;
      s.onerror = function () { reject(new Error("viewer data did not load: " + path)); };
      document.head.appendChild(s);
    });
  }

  function decode(root, path) {
    if (!decoded[path]) {
      decoded[path] = loadScript(root, path).then(function (d) {
        return new Promise(function (resolve, reject) {
          var im = new Image();
          im.onload = function () {
            var c = document.createElement("canvas");
            c.width = im.naturalWidth; c.height = im.naturalHeight;  // ssim: three planes of height d.h
            var g = c.getContext("2d", { willReadFrequently: true });
            g.drawImage(im, 0, 0);
            resolve({ w: d.w, h: d.h, channels: d.channels, kind: d.kind, px: g.getImageData(0, 0, c.width, c.height).data });
          };
          im.onerror = function () { reject(new Error("viewer data could not be decoded: " + path)); };
          im.src = d.png;
        });
      });
    }
    return decoded[path];
  }

  /* The area's padding box in client pixels: the stage (and its zoom offset) lives inside the border. */
  function box(area) {
    // Fractional sizes (clientWidth is rounded to whole pixels, the stage is not): the border is symmetric.
    var r = area.getBoundingClientRect(), bx = area.clientLeft, by = area.clientTop;
    return { left: r.left + bx, top: r.top + by, width: r.width - 2 * bx, height: r.height - 2 * by };
  }

  function Group(el) {
    var self = this;
    this.el = el;
    this.root = el.getAttribute("data-root") || "";
    this.w = +el.getAttribute("data-w");
    this.h = +el.getAttribute("data-h");
    this.mode = "gl";
    this.preview = null;
    this.s = 1; this.tx = 0; this.ty = 0;   // zoom and offset, offset in fractions of the area
    this.viewers = Array.prototype.map.call(el.querySelectorAll(".viewer"), function (v) { return new Viewer(self, v); });
    this.ready = null;
    el.addEventListener("pointerenter", function () { active = self; self.load(); });
    this.apply();
    this.show();
  }
  Group.prototype.load = function () {
    var self = this;
    if (!this.ready) {
      this.ready = Promise.all(this.viewers.map(function (v) { return v.load(); })).then(function () { self.el.classList.add("data-ready"); return true; });
      this.ready.catch(function (e) { console.error(String(e)); });
    }
    return this.ready;
  };
  Group.prototype.setMode = function (m) {
    if (MODES.indexOf(m) < 0) return;
    this.mode = m; this.show();
  };
  Group.prototype.show = function () {
    var m = this.preview || this.mode;
    this.el.setAttribute("data-mode", m);
    this.viewers.forEach(function (v) { v.show(m); });
    Array.prototype.forEach.call(this.el.querySelectorAll(".vg-cbar"), function (c) { c.hidden = c.getAttribute("data-mode") !== m; });
  };
  Group.prototype.apply = function () {
    var self = this;
    this.viewers.forEach(function (v) {
      var r = box(v.area);
      v.stage.style.transform = "translate(" + (self.tx * r.width) + "px," + (self.ty * r.height) + "px) scale(" + self.s + ")";
    });
    this.el.setAttribute("data-zoom", this.s.toFixed(3));
  };
  Group.prototype.clamp = function () {
    this.s = Math.min(MAX_SCALE, Math.max(1, this.s));
    this.tx = Math.min(0, Math.max(1 - this.s, this.tx));
    this.ty = Math.min(0, Math.max(1 - this.s, this.ty));
  };
  Group.prototype.zoomAt = function (u, v, factor) {  // (u, v): the pointer in area fractions, kept fixed
    var pu = (u - this.tx) / this.s, pv = (v - this.ty) / this.s;
    this.s *= factor; this.clamp();
    this.tx = u - pu * this.s; this.ty = v - pv * this.s; this.clamp();
    this.apply();
  };
  Group.prototype.reset = function () { this.s = 1; this.tx = 0; this.ty = 0; this.apply(); };
  Group.prototype.pixel = function (u, v) {
    return [Math.floor((u - this.tx) / this.s * this.w), Math.floor((v - this.ty) / this.s * this.h)];
  };
  Group.prototype.readout = function (p) {
    var self = this;
    this.load().then(function () { self.viewers.forEach(function (v) { v.readout(p[0], p[1]); }); });
  };

  function Viewer(group, el) {
    var self = this;
    this.group = group;
    this.el = el;
    this.area = el.querySelector(".vt-area");
    this.stage = el.querySelector(".vt-stage");
    this.out = el.querySelector(".vt-readout");
    this.data = {};
    this.paths = { gl: el.getAttribute("data-gl"), ref: el.getAttribute("data-ref"), ssim: el.getAttribute("data-ssim") };
    Array.prototype.forEach.call(el.querySelectorAll("button[data-mode]"), function (b) {
      var m = b.getAttribute("data-mode");
      b.addEventListener("mouseenter", function () { if (!b.disabled) { group.preview = m; group.show(); } });
      b.addEventListener("mouseleave", function () { group.preview = null; group.show(); });
      b.addEventListener("click", function () { if (!b.disabled) { group.preview = null; group.setMode(m); } });
    });
    var drag = null;
    this.area.addEventListener("wheel", function (e) {
      e.preventDefault();
      var r = box(self.area);
      group.zoomAt((e.clientX - r.left) / r.width, (e.clientY - r.top) / r.height, Math.pow(1.0015, -e.deltaY));
      self.track(e);
    }, { passive: false });
    this.area.addEventListener("pointerdown", function (e) {
      drag = { x: e.clientX, y: e.clientY, tx: group.tx, ty: group.ty };
      self.area.setPointerCapture && self.area.setPointerCapture(e.pointerId);
      e.preventDefault();
    });
    this.area.addEventListener("pointermove", function (e) {
      if (drag) {
        var r = box(self.area);
        group.tx = drag.tx + (e.clientX - drag.x) / r.width;
        group.ty = drag.ty + (e.clientY - drag.y) / r.height;
        group.clamp(); group.apply();
      }
      self.track(e);
    });
    var end = function () { drag = null; };
    this.area.addEventListener("pointerup", end);
    this.area.addEventListener("pointercancel", end);
    this.area.addEventListener("dblclick", function () { group.reset(); });
  }
  Viewer.prototype.track = function (e) {
    var r = box(this.area);
    this.group.readout(this.group.pixel((e.clientX - r.left) / r.width, (e.clientY - r.top) / r.height));
  };
  Viewer.prototype.load = function () {
    var self = this, g = this.group;
    return Promise.all(["gl", "ref", "ssim"].map(function (k) {
      return self.paths[k] ? decode(g.root, self.paths[k]).then(function (d) { self.data[k] = d; }) : null;
    }));
  };
  Viewer.prototype.show = function (m) {
    Array.prototype.forEach.call(this.stage.querySelectorAll("img.layer"), function (im) {
      im.classList.toggle("on", im.getAttribute("data-mode") === m);
    });
    Array.prototype.forEach.call(this.el.querySelectorAll("button[data-mode]"), function (b) {
      b.classList.toggle("on", b.getAttribute("data-mode") === m);
    });
  };
  Viewer.prototype.values = function (x, y) {
    var gl = this.data.gl, ref = this.data.ref, ss = this.data.ssim;
    if (!gl || !ref || x < 0 || y < 0 || x >= gl.w || y >= gl.h) return null;
    var i = 4 * (y * gl.w + x), n = gl.channels, a = [], b = [], err = 0;
    for (var c = 0; c < n; c++) { a.push(gl.px[i + c] / 255); b.push(ref.px[i + c] / 255); err += Math.abs(gl.px[i + c] - ref.px[i + c]) / 255; }
    var out = { x: x, y: y, gl: a, ref: b, err: err / n, ssim: null, inMask: null };
    if (ss) {  // planes: high byte, low byte, mask (viewer.py: ssim_planes)
      var plane = 4 * ss.w * ss.h;
      out.ssim = (ss.px[i] * 256 + ss.px[i + plane]) / 65535 * 2 - 1; out.inMask = ss.px[i + 2 * plane] > 127;
    }
    return out;
  };
  Viewer.prototype.readout = function (x, y) {
    var v = this.values(x, y);
    if (!v) { this.out.textContent = "\u00a0"; this.out.removeAttribute("data-values"); return; }
    var f = function (xs) { return xs.map(function (t) { return t.toFixed(3); }).join(" "); };
    this.out.textContent = "(" + x + ", " + y + ") GL " + f(v.gl) + " \u00b7 ref " + f(v.ref) + " \u00b7 |err| " + v.err.toFixed(3) +
      (v.ssim === null ? "" : " \u00b7 SSIM " + v.ssim.toFixed(4) + (v.inMask ? "" : " (not scored)"));
    this.out.setAttribute("data-values", JSON.stringify(v));
  };

  document.addEventListener("keydown", function (e) {
    if (e.altKey || e.ctrlKey || e.metaKey) return;
    var t = e.target && e.target.tagName;
    if (t === "INPUT" || t === "TEXTAREA") return;
    var targets = active ? [active] : groups;
    var k = MODES[+e.key - 1];
    if (k) { targets.forEach(function (g) { if (k !== "flip" || g.el.querySelector("img.layer[data-mode=flip]")) g.setMode(k); }); e.preventDefault(); }
    else if (e.key === "0") { targets.forEach(function (g) { g.reset(); }); }
  });
  window.addEventListener("resize", function () { groups.forEach(function (g) { g.apply(); }); });

  function init() {
    groups = Array.prototype.map.call(document.querySelectorAll(".viewer-group"), function (el) { return new Group(el); });
    document.documentElement.classList.add("viewer-js");
  }

  /* For tests and --check-browser: what the page shows, measured from the DOM. */
  function viewerOf(el) {
    for (var i = 0; i < groups.length; i++) for (var j = 0; j < groups[i].viewers.length; j++) if (groups[i].viewers[j].el === el) return groups[i].viewers[j];
    return null;
  }
  window.RTC = {
    register: register,
    groups: function () { return groups; },
    /* The image pixel under a client point, from the shown layer's on-screen box. */
    pixelUnder: function (el, cx, cy) {
      var v = viewerOf(el), im = el.querySelector("img.layer.on"), r = im.getBoundingClientRect();
      return [Math.floor((cx - r.left) / r.width * v.group.w), Math.floor((cy - r.top) / r.height * v.group.h)];
    },
    shown: function (el) { var im = el.querySelector("img.layer.on"); return im ? im.getAttribute("src") : null; },
    ready: function (el) { return viewerOf(el).group.load(); },
    values: function (el, x, y) { var v = viewerOf(el); return v.group.load().then(function () { return v.values(x, y); }); }
  };
  if (document.readyState === "loading") document.addEventListener("DOMContentLoaded", init); else init();
})();
