/* uaibot_davinci viewer (MIT). Draws bodies whose world poses Python computed per frame.

   The page data (script#ud-data) holds, per body, a shape (a primitive's, built by the SHAPES
   registry that Python writes in below, axes or a mesh), its scale (and, for shapes such as
   the capsule, the parameters of its own geometry), colour and a pose: static (one 3x4) or moving (one 3x4 per
   frame). This file only places bodies; it never evaluates the robot's kinematics.

   With D.analysis (distances Python measured per frame) bodies of pairs closer than the near
   band (AN.nearBand, >= d_safe) turn amber, of pairs in penetration red; each family's closest
   pair is drawn (a witness segment a few pixels wide, its end points, on top of everything,
   and a label with its distance), the run's closest approach of each family is marked over
   the time slider (click: go there) and a readout shows t, the closest distance of each
   family and the task error.

   URL hash: #frame=N (0-based; negative counts from the end; "last") shows frame N paused;
   #view=front|top|side starts from that preset view.
   State for tests on <html>: data-ud-status ("ready"), data-ud-frame, data-ud-errors,
   data-ud-bodies, data-ud-meshes ("loaded/failed/total"), data-ud-resources, data-ud-red /
   data-ud-amber / data-ud-near (bodies lit in the shown frame: red, amber, amber only by the
   near band), data-ud-closest (per recorded arm: distance m, and the robot-side witness point
   in CSS px "d@x,y"), data-ud-family (per family "family:d@xa,ya,xb,yb", the segment's ends
   in CSS px), data-ud-marks (the slider's marks: family, frame, d, x px), data-ud-note (the mesh note),
   data-ud-readout (its text), data-ud-camera (eye, target), data-ud-layout (boxes, px),
   data-ud-overlays (the drawn paths and marker groups: name, kind, points, colour),
   data-ud-escapes (the escape bars under the slider: arm, index, frames f0..f1, x0..x1 px,
   success, reached, shown), data-ud-escaping (the escape running in the shown frame, or "").
   window.udViewer.project([x, y, z]) gives CSS pixel coordinates of a world point; udViewer.overlays
   is the group of the overlays (paths, markers); udViewer.meshArrays(data, url) parses a mesh
   file (text, or an ArrayBuffer) as the page does ({pos: [x, y, z, ...], idx: [a, b, c, ...]};
   OBJ, COLLADA for a .dae URL or XML text, STL for a .stl URL or STL bytes). Meshes by URL are
   fetched as bytes and read by extension (.obj, .dae, .stl), else by content. */
(function () {
  "use strict";
  var root = document.documentElement;
  function fail(msg) { if (window.udNoteError) window.udNoteError(msg); else throw new Error(msg); }
  if (typeof THREE === "undefined") { fail("three.js did not load"); return; }

  // ------------------------------------------------------------------ data
  var D = JSON.parse(document.getElementById("ud-data").textContent);
  function bytes(s) {
    var bin = atob(s), n = bin.length, u = new Uint8Array(n);
    for (var i = 0; i < n; i++) u[i] = bin.charCodeAt(i);
    return u;
  }
  function arr(s, type) {
    var u = bytes(s);
    if (type === "f4") return new Float32Array(u.buffer, 0, u.length / 4);
    if (type === "f8") return new Float64Array(u.buffer, 0, u.length / 8);
    if (type === "u4") return new Uint32Array(u.buffer, 0, u.length / 4);
    if (type === "u2") return new Uint16Array(u.buffer, 0, u.length / 2);
    throw new Error("unknown array type " + type);
  }
  var nFrames = D.nFrames, nMoving = D.nMoving, opts = D.options || {};
  var times = arr(D.t, "f8"), staticPoses = arr(D.static, "f4"), movingPoses = arr(D.moving, "f4");
  document.getElementById("ud-title").textContent = D.title || "";

  // ----------------------------------------------------------------- three
  var view = document.getElementById("ud-view");
  var renderer = new THREE.WebGLRenderer({ antialias: true, preserveDrawingBuffer: true });
  renderer.setPixelRatio(window.devicePixelRatio || 1);
  renderer.setSize(window.innerWidth, window.innerHeight);
  view.appendChild(renderer.domElement);
  var scene = new THREE.Scene();
  scene.background = new THREE.Color(0xf4f5f7);
  var camera = new THREE.PerspectiveCamera(40, window.innerWidth / Math.max(1, window.innerHeight), 0.01, 200);
  camera.up.set(0, 0, 1);  // the world is Z-up
  scene.add(camera);
  var hemi = new THREE.HemisphereLight(0xffffff, 0x606870, 0.55);
  hemi.position.set(0, 0, 1);
  scene.add(hemi);
  var headLight = new THREE.DirectionalLight(0xffffff, 0.45);
  headLight.position.set(0.3, 0.6, 1);  // follows the camera (child of it)
  camera.add(headLight);
  var sun = new THREE.DirectionalLight(0xffffff, 0.25);
  sun.position.set(2, -3, 5);
  scene.add(sun);
  var world = new THREE.Group();
  scene.add(world);

  // primitive shapes, from the Python registry (uaibot_davinci/render/shapes.py): name ->
  // {geom: function (params) -> geometry in the local frame, edges: crease angle or null}
  var SHAPES = /*@UD_SHAPES@*/;
  var shapeCache = {};      // shape name and parameters -> {mesh, edges}
  function shapeGeom(b) {
    var key = b.k + (b.d ? ":" + b.d.join(",") : "");
    if (!shapeCache[key]) {
      var sh = SHAPES[b.k];
      if (!sh) throw new Error("uaibot_davinci viewer: unknown shape " + b.k);
      var g = sh.geom(b.d || []);
      shapeCache[key] = { mesh: g, edges: sh.edges === null ? null : new THREE.EdgesGeometry(g, sh.edges) };
    }
    return shapeCache[key];
  }
  var edgeMat = new THREE.LineBasicMaterial({ color: 0x2d3440, transparent: true, opacity: 0.35 });
  // obstacles: dark, nearly opaque outlines over a translucent fill (the holes of a plate read)
  var obstEdgeMat = new THREE.LineBasicMaterial({ color: 0x1f2d38, transparent: true, opacity: 0.85 });

  // x magenta, y green, z blue: red is kept for penetration, amber for "closer than d_safe"
  var AXIS_COLORS = [0xe8459a, 0x1f9d3a, 0x2563eb];
  function makeAxes(bold, originColor) {
    var g = new THREE.Group(), colors = AXIS_COLORS, w = bold ? 0.045 : 0.025;
    var shaft = new THREE.CylinderGeometry(w, w, 1, 10).rotateX(Math.PI / 2).translate(0, 0, 0.5);
    var tip = new THREE.ConeGeometry(bold ? 0.1 : 0.06, bold ? 0.22 : 0.18, 12).rotateX(Math.PI / 2).translate(0, 0, 1.0);
    for (var i = 0; i < 3; i++) {
      var mat = new THREE.MeshPhongMaterial({ color: colors[i], emissive: colors[i], emissiveIntensity: 0.25 });
      var a = new THREE.Group();
      a.add(new THREE.Mesh(shaft, mat));
      a.add(new THREE.Mesh(tip, mat));
      if (i === 0) a.rotation.y = Math.PI / 2;       // z -> x
      if (i === 1) a.rotation.x = -Math.PI / 2;      // z -> y
      g.add(a);
    }
    g.add(new THREE.Mesh(new THREE.SphereGeometry(bold ? 0.11 : 0.05, 16, 10),
                         new THREE.MeshPhongMaterial({ color: new THREE.Color(originColor || "#3a3f47") })));
    return g;
  }

  function material(color, opacity, flat) {
    var m = new THREE.MeshPhongMaterial({ color: new THREE.Color(color), shininess: 25, flatShading: !!flat,
                                          side: flat ? THREE.DoubleSide : THREE.FrontSide });
    setOpacity(m, opacity);
    return m;
  }
  function setOpacity(m, o) {
    m.opacity = o; m.transparent = o < 1; m.depthWrite = o >= 1; m.needsUpdate = true;
  }

  // ----------------------------------------------------------------- bodies
  var bodies = [];          // {obj, b, slot (moving index or -1), scale}
  var groups = {};          // link group -> {prims: [], meshes: [], pending, failed}
  var meshGeoms = [];       // per D.meshes entry: geometry or null (or a promise for url mode)
  var tmp = new THREE.Matrix4();

  function group(name) {
    if (!groups[name]) groups[name] = { prims: [], meshes: [], pending: 0, failed: 0 };
    return groups[name];
  }
  function setPose(obj, P, o, scale) {
    obj.matrix.set(P[o], P[o + 1], P[o + 2], P[o + 3],
                   P[o + 4], P[o + 5], P[o + 6], P[o + 7],
                   P[o + 8], P[o + 9], P[o + 10], P[o + 11],
                   0, 0, 0, 1);
    obj.matrix.scale(scale);
    obj.matrixWorldNeedsUpdate = true;
  }

  D.bodies.forEach(function (b) {
    var obj;
    if (b.k === "axes") {
      obj = makeAxes(b.r === "frame", b.c);
    } else if (b.k === "mesh") {
      obj = new THREE.Mesh(new THREE.BufferGeometry(), material(b.c || "#d9dde3", b.o, true));
      obj.visible = false;   // shown once its geometry is there
    } else {
      var geom = shapeGeom(b);
      obj = new THREE.Mesh(geom.mesh, material(b.c, b.o, false));
      if (geom.edges) obj.add(new THREE.LineSegments(geom.edges, b.r === "obst" ? obstEdgeMat : edgeMat));
    }
    obj.matrixAutoUpdate = false;
    obj.userData.body = b;
    if (b.r === "rcm" || b.r === "shaft") {   // the instrument sits inside its links: drawn on top
      obj.material.depthTest = false; obj.material.transparent = true;
      obj.renderOrder = 15;
      obj.children.forEach(function (c) { c.visible = false; });   // no outline
    }
    var entry = { obj: obj, b: b, slot: b.p[0] === 1 ? b.p[1] : -1, scale: new THREE.Vector3(b.s[0], b.s[1], b.s[2]), hl: 0 };
    if (entry.slot < 0) setPose(obj, staticPoses, 12 * b.p[1], entry.scale);
    else setPose(obj, movingPoses, 12 * entry.slot, entry.scale);   // frame 0
    bodies.push(entry);
    world.add(obj);
    if (b.r === "prim" && b.g) group(b.g).prims.push(entry);
    if (b.r === "mesh" && b.g) group(b.g).meshes.push(entry);
  });
  var moving = bodies.filter(function (e) { return e.slot >= 0; });

  // ------------------------------------------------------------------ notes
  var noteBox = document.getElementById("ud-note");
  function showNote(text) {
    document.getElementById("ud-note-text").textContent = text;
    noteBox.style.display = "block";
    root.setAttribute("data-ud-note", text);
  }
  document.getElementById("ud-note-close").addEventListener("click", function () { noteBox.style.display = "none"; });

  // ------------------------------------------------------------- witnesses
  var witness = null;
  if (D.witness) {
    var seg = arr(D.witness.seg, "f4"), off = arr(D.witness.off, "u4");
    var wpos = new Float32Array(Math.max(1, D.witness.max) * 6);
    var wgeom = new THREE.BufferGeometry();
    wgeom.setAttribute("position", new THREE.BufferAttribute(wpos, 3));
    var wlines = new THREE.LineSegments(wgeom, new THREE.LineBasicMaterial({ color: 0x8a2be2, depthTest: false, transparent: true }));
    var wpts = new THREE.Points(wgeom, new THREE.PointsMaterial({ color: 0x8a2be2, size: 5, sizeAttenuation: false, depthTest: false, transparent: true }));
    wlines.renderOrder = wpts.renderOrder = 10;
    wlines.frustumCulled = wpts.frustumCulled = false;
    var wgroup = new THREE.Group();
    wgroup.add(wlines); wgroup.add(wpts);
    world.add(wgroup);
    witness = { seg: seg, off: off, pos: wpos, geom: wgeom, group: wgroup };
    document.getElementById("ud-witness-label").style.display = "";
  }

  // ------------------------------------------------ distances: highlights, closest pairs
  var C = D.colors || { amber: "#ffb000", red: "#e0101a" };
  var AMBER = new THREE.Color(C.amber), RED = new THREE.Color(C.red), CALM = new THREE.Color("#1b1f26");
  var HALO = new THREE.Color("#ffffff");   // the light rim around a witness segment
  var AN = D.analysis, nArms = 0, nFam = 0, dist = null, cl = null, clD = null, err = null, famCl = null;
  var hlOff = null, hlCode = null, nearOff = null, nearBody = null, lit = [], closestGroup = null, famParts = [], band = 0;
  var tagBox = document.getElementById("ud-tags");
  if (AN) {
    nArms = AN.arms.length; nFam = AN.families.length;
    band = AN.nearBand === undefined ? AN.dSafe : AN.nearBand;
    dist = arr(AN.dist, "f4"); cl = arr(AN.closest, "f4"); clD = arr(AN.closest_d, "f4");
    famCl = AN.famClosest ? arr(AN.famClosest, "f4") : null;
    err = arr(AN.err, "f4");
    hlOff = arr(AN.hl.off, "u4"); hlCode = arr(AN.hl.code, "u4");
    if (AN.hlNear) { nearOff = arr(AN.hlNear.off, "u4"); nearBody = arr(AN.hlNear.body, "u4"); }
    closestGroup = new THREE.Group();
    // per family: the closest pair's witness segment as a band a few pixels wide (rebuilt
    // facing the camera at every render), its two witness points, and a label with the distance
    for (var f = 0; f < (famCl ? nFam : 0); f++) {
      var qg = new THREE.BufferGeometry(), qpos = new Float32Array(12);
      qg.setAttribute("position", new THREE.BufferAttribute(qpos, 3));
      qg.setIndex([0, 1, 2, 2, 1, 3]);
      var qm = new THREE.MeshBasicMaterial({ color: CALM, depthTest: false, transparent: true, side: THREE.DoubleSide });
      var pg = new THREE.BufferGeometry(), ppos = new Float32Array(6);
      pg.setAttribute("position", new THREE.BufferAttribute(ppos, 3));
      var pm = new THREE.PointsMaterial({ color: CALM, size: 9, sizeAttenuation: false, depthTest: false, transparent: true });
      var quad = new THREE.Mesh(qg, qm), pts = new THREE.Points(pg, pm);
      // a light halo under the band and its ends, so that a short segment (a 40 mm gap seen
      // from the default camera is ~10 px) stays visible against the dark instrument
      var hg = new THREE.BufferGeometry(), hpos = new Float32Array(12);
      hg.setAttribute("position", new THREE.BufferAttribute(hpos, 3));
      hg.setIndex([0, 1, 2, 2, 1, 3]);
      var halo = new THREE.Mesh(hg, new THREE.MeshBasicMaterial({ color: HALO, depthTest: false, transparent: true, side: THREE.DoubleSide }));
      var haloPts = new THREE.Points(pg, new THREE.PointsMaterial({ color: HALO, size: 14, sizeAttenuation: false, depthTest: false, transparent: true }));
      halo.renderOrder = haloPts.renderOrder = 19;
      quad.renderOrder = pts.renderOrder = 20;
      quad.frustumCulled = pts.frustumCulled = halo.frustumCulled = haloPts.frustumCulled = false;
      closestGroup.add(halo); closestGroup.add(haloPts);
      closestGroup.add(quad); closestGroup.add(pts);
      var tag = document.createElement("span");
      tag.className = "ud-tag";
      tagBox.appendChild(tag);
      famParts.push({ qpos: qpos, qg: qg, qm: qm, ppos: ppos, pg: pg, pm: pm, quad: quad, pts: pts, tag: tag,
                     hpos: hpos, hg: hg, halo: halo, haloPts: haloPts });
    }
    world.add(closestGroup);
    document.getElementById("ud-highlight-label").style.display = "";
  }
  function showHighlight() {
    var box = document.getElementById("ud-show-highlight");
    return !!AN && (!box || box.checked);
  }
  function levelColor(d) {
    return d < 0 ? RED : (d < band ? AMBER : CALM);
  }
  function paint(e) {   // a body's colour for its current highlight level (1, 3: amber; 2: red)
    var m = e.obj.material;
    if (!m || !m.color) return;
    if (e.hl > 0 && showHighlight()) {
      m.color.copy(e.hl === 2 ? RED : AMBER);
      m.emissive && m.emissive.copy(e.hl === 2 ? RED : AMBER).multiplyScalar(e.hl === 3 ? 0.3 : 0.45);
    } else {
      m.color.set(e.b.c || "#d9dde3");
      m.emissive && m.emissive.setRGB(0, 0, 0);
    }
  }
  function applyHighlights(k) {
    var i, before = lit, regroup = {}, nRed = 0, nAmber = 0, nBand = 0;
    for (i = 0; i < lit.length; i++) lit[i].hl = 0;
    lit = [];
    if (AN) {
      for (i = hlOff[k]; i < hlOff[k + 1]; i++) {
        var e = bodies[hlCode[i] >> 2];
        e.hl = hlCode[i] & 3;
        lit.push(e);
        if (e.hl === 2) nRed++; else nAmber++;
      }
      for (i = nearOff ? nearOff[k] : 0; nearOff && i < nearOff[k + 1]; i++) {   // the near band only
        var eb = bodies[nearBody[i]];
        eb.hl = 3;
        lit.push(eb);
        nAmber++; nBand++;
      }
    }
    before.concat(lit).forEach(function (e) {
      paint(e);
      if (e.b.r === "obst") setOpacity(e.obj.material, e.hl > 0 && showHighlight() ? Math.max(e.b.o, 0.85) : e.b.o);
      if (e.b.r === "prim" && e.b.g && groups[e.b.g]) regroup[e.b.g] = true;
    });
    Object.keys(regroup).forEach(function (gname) { refreshGroup(groups[gname]); });
    var on = showHighlight();
    root.setAttribute("data-ud-red", String(on ? nRed : 0));
    root.setAttribute("data-ud-amber", String(on ? nAmber : 0));
    root.setAttribute("data-ud-near", String(on ? nBand : 0));
    legendCount("red", on ? nRed : 0);
    legendCount("amber", on ? nAmber : 0);
  }
  function legendCount(which, n) {
    var box = document.getElementById("ud-leg-" + which), text = document.getElementById("ud-leg-" + which + "-n");
    if (!box) return;
    box.style.background = n ? C[which] : "transparent";
    box.style.borderColor = n ? "rgba(0,0,0,0.25)" : "#8a8f98";
    text.textContent = n ? "(" + n + (n === 1 ? " body" : " bodies") + " now)" : "(none now)";
  }
  function fmtDist(d) {
    if (!isFinite(d)) return "&gt; " + Math.round(1000 * AN.measure) + " mm";
    return (Math.abs(d) < 0.9995 ? (1000 * d).toFixed(1) + " mm" : d.toFixed(3) + " m");
  }
  function chip(d, text) {
    var cls = d < 0 ? "ud-chip ud-red" : (d < band ? "ud-chip ud-amber" : "");
    var why = d < 0 ? " (in penetration)" : (d < AN.dSafe ? " (closer than d_safe)" : (d < band ? " (in the near band)" : ""));
    return '<span class="' + cls + '" title="' + (isFinite(d) ? d.toFixed(6) + " m" + why : "no pair within " + AN.measure + " m") +
           '">' + text + (d >= 0 && d < AN.dSafe ? " &lt; d_safe" : "") + "</span>";
  }
  var readout = document.getElementById("ud-readout");
  function showReadout(k) {
    var lines = ["<div class=row><b>t = " + times[k].toFixed(3) + " s</b> &middot; step " + (k + 1) + " / " + nFrames + "</div>"];
    if (AN) {
      var parts = [];
      for (var f = 0; f < nFam; f++) {
        var d = dist[k * nFam + f];
        parts.push(AN.labels[f] + " " + chip(d, fmtDist(d)));
      }
      lines.push("<div class=row>closest: " + parts.join(" &middot; ") + "</div>");
      var errs = [];
      for (var a = 0; a < nArms; a++) {
        var p = err[(k * nArms + a) * 2], ang = err[(k * nArms + a) * 2 + 1];
        if (isNaN(p)) continue;
        var txt = (AN.errPose[a] ? (1000 * p).toFixed(1) + " mm" : "|r| " + p.toPrecision(3)) + (isNaN(ang) ? "" : ", " + ang.toFixed(1) + "&deg;");
        errs.push((nArms > 1 ? AN.arms[a] + " " : "") + txt);
      }
      if (errs.length) lines.push("<div class=row>task error: " + errs.join(" &middot; ") + "</div>");
    }
    var escText = escapeLine(k);
    if (escText) lines.push("<div class=row>" + escText + "</div>");
    root.setAttribute("data-ud-escaping", activeEscape(k) ? String(activeEscape(k).index) : "");
    readout.innerHTML = lines.join("");
    root.setAttribute("data-ud-readout", readout.textContent);
  }
  var SEG_HALF_PX = 1.6;   // half the width of a witness segment on screen, CSS px
  var HALO_HALF_PX = 3.2;  // half the width of its light halo, CSS px
  function pxSize(p) {     // world length of one CSS pixel at world point p (3)
    var dcam = camera.position.distanceTo(p);
    return 2 * dcam * Math.tan(camera.fov * Math.PI / 360) / Math.max(1, window.innerHeight);
  }
  function facingQuad(q, g, A, B, side, halfPx) {   // the quad of half width halfPx (CSS px)
    var wa = halfPx * pxSize(A), wb = halfPx * pxSize(B);
    [[A, wa], [A, -wa], [B, wb], [B, -wb]].forEach(function (v, i) {
      q[3 * i] = v[0].x + side.x * v[1]; q[3 * i + 1] = v[0].y + side.y * v[1]; q[3 * i + 2] = v[0].z + side.z * v[1];
    });
    g.attributes.position.needsUpdate = true;
    g.computeBoundingSphere();
  }
  function placeSegment(c, A, B) {   // the band from A to B, facing the camera, and its halo
    var dir = B.clone().sub(A), mid = A.clone().add(B).multiplyScalar(0.5);
    var side = dir.clone().cross(mid.clone().sub(camera.position));
    if (side.lengthSq() < 1e-18) side.set(1, 0, 0).cross(camera.position.clone().sub(mid));
    side.normalize();
    facingQuad(c.qpos, c.qg, A, B, side, SEG_HALF_PX);
    facingQuad(c.hpos, c.hg, A, B, side, HALO_HALF_PX);
    c.ppos.set([A.x, A.y, A.z, B.x, B.y, B.z]);
    c.pg.attributes.position.needsUpdate = true;
    c.pg.computeBoundingSphere();
  }
  function showClosest(k) {
    if (!AN) return;
    var out = [], fam = [], on = showHighlight(), placed = [];
    for (var a = 0; a < nArms; a++) {    // per recorded arm (for tests and tools): distance and robot-side point
      var d = clD[k * nArms + a], o = (k * nArms + a) * 6;
      if (!isFinite(d) || isNaN(cl[o])) { out.push("none"); continue; }
      var px = project([cl[o], cl[o + 1], cl[o + 2]]);
      out.push(d.toFixed(5) + "@" + px[0].toFixed(1) + "," + px[1].toFixed(1));
    }
    for (var f = 0; f < famParts.length; f++) {
      var c = famParts[f], df = dist[k * nFam + f], of = (k * nFam + f) * 6;
      var ok = on && isFinite(df) && !isNaN(famCl[of]);
      c.quad.visible = c.pts.visible = c.halo.visible = c.haloPts.visible = ok;
      c.tag.style.display = ok ? "" : "none";
      if (!ok) { fam.push(AN.families[f] + ":none"); continue; }
      var A = new THREE.Vector3(famCl[of], famCl[of + 1], famCl[of + 2]);
      var B = new THREE.Vector3(famCl[of + 3], famCl[of + 4], famCl[of + 5]);
      placeSegment(c, A, B);
      var col = levelColor(df);
      c.qm.color.copy(col); c.pm.color.copy(col);
      var pa = project(A.toArray()), pb = project(B.toArray());
      // the label past the segment's far end (away from the arm's witness point, which it
      // must not hide), its corner nearest the segment there; moved on while it would
      // cover another label
      c.tag.innerHTML = AN.labels[f] + " " + fmtDist(df);
      c.tag.className = "ud-tag" + (df < 0 ? " ud-red" : (df < band ? " ud-amber" : ""));
      var w = c.tag.offsetWidth || 80, h = c.tag.offsetHeight || 15;
      var ux = pb[0] - pa[0], uy = pb[1] - pa[1], ul = Math.hypot(ux, uy);
      if (ul < 1) { ux = 0.7; uy = -0.7; ul = 1; }
      ux /= ul; uy /= ul;
      var ex = pb[0] + 10 * ux, ey = pb[1] + 10 * uy;
      var x = ux >= 0 ? ex : ex - w, y = uy >= 0 ? ey : ey - h;
      for (var tries = 0; tries < 8 && placed.some(function (r) {
        return x < r[2] && x + w > r[0] && y < r[3] && y + h > r[1]; }); tries++) y += (uy >= 0 ? 1 : -1) * (h + 2);
      placed.push([x, y, x + w, y + h]);
      c.tag.style.left = Math.round(x) + "px"; c.tag.style.top = Math.round(y) + "px";
      fam.push(AN.families[f] + ":" + df.toFixed(5) + "@" + [pa[0], pa[1], pb[0], pb[1]].map(function (v) { return v.toFixed(1); }).join(","));
    }
    closestGroup.visible = on;
    root.setAttribute("data-ud-closest", out.join(";"));
    root.setAttribute("data-ud-family", fam.join(";"));
  }

  // ----------------------------------------- the run's closest approach, on the slider
  var marks = [];
  function buildMarks() {
    var box = document.getElementById("ud-marks");
    if (!AN || !AN.runClosest || nFrames < 2) return;
    var best = null;
    AN.runClosest.forEach(function (r) { if (!best || r.d < best.d) best = r; });
    AN.runClosest.forEach(function (r) {
      var m = document.createElement("div"), fi = AN.families.indexOf(r.family);
      m.className = "ud-mark" + (r === best ? " best" : "");
      // dark whatever the distance: red and amber on the page mean a pair on screen now
      m.style.borderTopColor = "#1b1f26";
      m.title = "closest " + AN.labels[fi] + " of the run: " + fmtDist(r.d).replace("&gt;", ">") + " at t = " +
                times[r.frame].toFixed(2) + " s (step " + (r.frame + 1) + "); click to go there";
      m.addEventListener("click", function () { setPlaying(false); showFrame(r.frame); simTime = times[current]; });
      box.appendChild(m);
      marks.push({ el: m, r: r });
    });
  }
  function placeMarks() {   // over the slider's track, at each mark's frame
    var s = slider.getBoundingClientRect(), thumb = 8, out = [];
    function xAt(f) { return s.left + thumb + (s.width - 2 * thumb) * f / Math.max(1, nFrames - 1); }
    if (escMarks.length) {
      var esc = [], on = document.getElementById("ud-show-overlays").checked;
      escMarks.forEach(function (m) {
        var x0 = xAt(m.e.f0), x1 = Math.max(xAt(m.e.f1), x0 + 4);
        m.el.style.left = Math.round(x0) + "px"; m.el.style.width = Math.round(x1 - x0) + "px";
        m.el.style.top = Math.round(s.bottom + 1) + "px";
        m.el.style.display = on ? "" : "none";
        esc.push({ arm: m.e.arm, index: m.e.index, f0: m.e.f0, f1: m.e.f1, x0: +x0.toFixed(1), x1: +x1.toFixed(1),
                   success: m.e.success, reached: m.e.reached, shown: on });
      });
      root.setAttribute("data-ud-escapes", JSON.stringify(esc));
    }
    if (!marks.length) return;
    marks.forEach(function (m) {
      var x = xAt(m.r.frame);
      m.el.style.left = Math.round(x - 5) + "px";
      m.el.style.top = Math.round(s.top - 6) + "px";
      out.push({ family: m.r.family, frame: m.r.frame, d: m.r.d, x: +x.toFixed(1), best: m.el.className.indexOf("best") >= 0 });
    });
    root.setAttribute("data-ud-marks", JSON.stringify(out));
  }

  // ----------------------------------------------------------------- tool paths
  var pathLines = [];
  (D.paths || []).forEach(function (s, i) {
    var pts = arr(s, "f4"), color = new THREE.Color((D.arms.filter(function (a) { return a.controlled; })[i] || {}).color || "#555");
    var g = new THREE.BufferGeometry();
    g.setAttribute("position", new THREE.BufferAttribute(pts, 3));
    var all = new THREE.Line(g, new THREE.LineBasicMaterial({ color: color, transparent: true, opacity: 0.35 }));
    var done = new THREE.Line(g.clone(), new THREE.LineBasicMaterial({ color: color }));
    all.frustumCulled = done.frustumCulled = false;
    world.add(all); world.add(done);
    pathLines.push({ all: all, done: done });
  });

  // ------------------------------------- overlays: paths, markers, a run's escapes
  // D.overlays (render/overlays.py): static polylines (a tube of p.width m around a hairline;
  // an escape's planned tool-tip path among them), groups of ball markers (p.size m across)
  // and the escapes of the recorded runs (frames f0..f1), marked under the time slider
  var OV = D.overlays || null, ovGroup = new THREE.Group(), ovPaths = [], ovPoints = [];
  var escapes = OV ? OV.escapes || [] : [], escMarks = [];
  if (OV) {
    (OV.paths || []).forEach(function (p) {
      var pts = arr(p.pts, "f4"), n = pts.length / 3, col = new THREE.Color(p.color), g = new THREE.Group();
      var lg = new THREE.BufferGeometry();
      lg.setAttribute("position", new THREE.BufferAttribute(pts, 3));
      g.add(new THREE.Line(lg, new THREE.LineBasicMaterial({ color: col })));
      if (p.width > 0) {
        var curve = new THREE.CurvePath();
        for (var i = 0; i + 1 < n; i++) {
          var a = new THREE.Vector3(pts[3 * i], pts[3 * i + 1], pts[3 * i + 2]);
          var b = new THREE.Vector3(pts[3 * i + 3], pts[3 * i + 4], pts[3 * i + 5]);
          if (a.distanceToSquared(b) > 1e-14) curve.add(new THREE.LineCurve3(a, b));
        }
        if (curve.curves.length) {
          var tube = new THREE.TubeGeometry(curve, Math.min(6000, 2 * curve.curves.length), p.width / 2, 8, false);
          g.add(new THREE.Mesh(tube, new THREE.MeshBasicMaterial({ color: col })));
        }
      }
      g.children.forEach(function (c) { c.frustumCulled = false; });
      ovGroup.add(g);
      ovPaths.push({ obj: g, p: p });
    });
    (OV.points || []).forEach(function (p) {
      var pts = arr(p.pts, "f4"), n = pts.length / 3, r = p.size / 2;
      // markers are drawn on top (a port inside the patient's body, a centre inside a link)
      var mat = new THREE.MeshPhongMaterial({ color: new THREE.Color(p.color), emissive: new THREE.Color(p.color), emissiveIntensity: 0.35,
                                              depthTest: false, transparent: true });
      var im = new THREE.InstancedMesh(new THREE.SphereGeometry(1, 16, 10), mat, n), m4 = new THREE.Matrix4();
      for (var i = 0; i < n; i++) {
        m4.makeScale(r, r, r).setPosition(pts[3 * i], pts[3 * i + 1], pts[3 * i + 2]);
        im.setMatrixAt(i, m4);
      }
      im.instanceMatrix.needsUpdate = true;
      im.frustumCulled = false;
      im.renderOrder = 16;
      ovGroup.add(im);
      ovPoints.push({ obj: im, p: p });
    });
    world.add(ovGroup);
    document.getElementById("ud-overlays-label").style.display = "";
    root.setAttribute("data-ud-overlays", JSON.stringify({
      paths: ovPaths.map(function (e) { return { name: e.p.name, kind: e.p.kind, n: e.p.n, color: e.p.color, meshes: e.obj.children.length }; }),
      points: ovPoints.map(function (e) { return { name: e.p.name, kind: e.p.kind, n: e.p.n, color: e.p.color }; }) }));
  }
  document.getElementById("ud-show-overlays").addEventListener("change", function (e) {
    ovGroup.visible = e.target.checked; placeMarks(); dirty = true;
  });
  function activeEscape(k) {   // the escape (with a path) running at frame k, or null
    for (var i = 0; i < escapes.length; i++) {
      var e = escapes[i];
      if (e.success && k >= e.f0 && k <= e.f1) return e;
    }
    return null;
  }
  function escapeLine(k) {     // the readout's line about the escapes
    if (!escapes.length) return "";
    var e = activeEscape(k);
    if (e) return "<b>escaping</b>: " + e.text;
    return "escapes: " + escapes.map(function (x) {
      return x.index + (escapes.some(function (y) { return y.arm !== x.arm; }) ? " (" + x.arm + ")" : "") + " at " +
             x.t0.toFixed(2) + (x.success ? "&ndash;" + x.t1.toFixed(2) + " s, " + (x.reached ? "goal reached" : "goal not reached") : " s, no path");
    }).join(" &middot; ");
  }
  function buildEscapeMarks() {  // a bar under the slider per escape, from its start to its hand-back
    var box = document.getElementById("ud-marks");
    escapes.forEach(function (e) {
      var m = document.createElement("div");
      m.className = "ud-esc" + (e.success ? "" : " failed") + (e.reached ? " reached" : "");
      m.style.background = e.success ? OV.escapeColor : "transparent";
      m.style.borderColor = OV.escapeColor;
      m.title = e.text.replace(/&ndash;/g, "-") + "; click to go to its start";
      m.addEventListener("click", function () { setPlaying(false); showFrame(e.f0); simTime = times[current]; });
      box.appendChild(m);
      escMarks.push({ el: m, e: e });
    });
  }

  // ------------------------------------------------------------------ frames
  var current = -1;
  function showFrame(k) {
    k = Math.max(0, Math.min(nFrames - 1, k | 0));
    var stride = 12 * nMoving, base = k * stride;
    for (var i = 0; i < moving.length; i++) {
      var e = moving[i];
      setPose(e.obj, movingPoses, base + 12 * e.slot, e.scale);
    }
    if (witness) {
      var a = witness.off[k], z = witness.off[k + 1], n = z - a;
      witness.pos.set(witness.seg.subarray(6 * a, 6 * z));
      witness.geom.setDrawRange(0, 2 * n);
      witness.geom.attributes.position.needsUpdate = true;
    }
    pathLines.forEach(function (p) { p.done.geometry.setDrawRange(0, k + 1); });
    current = k;
    applyHighlights(k);
    world.updateMatrixWorld(true);
    showReadout(k);
    slider.value = String(k);
    timeLabel.textContent = times[k].toFixed(2) + " s";
    root.setAttribute("data-ud-frame", String(k));
    dirty = true;
  }

  // ------------------------------------------------------------------ meshes
  function objArrays(text) {
    // the tiny subset we need: "v x y z" and "f a b c ..." (a = i, i/t, i//n, i/t/n; negative = relative)
    var v = [], idx = [], lines = text.split("\n");
    for (var i = 0; i < lines.length; i++) {
      var line = lines[i];
      var c0 = line.charCodeAt(0), c1 = line.charCodeAt(1);
      if (c0 === 118 && (c1 === 32 || c1 === 9)) {           // "v "
        var p = line.trim().split(/\s+/);
        v.push(+p[1], +p[2], +p[3]);
      } else if (c0 === 102 && (c1 === 32 || c1 === 9)) {    // "f "
        var f = line.trim().split(/\s+/), ids = [];
        for (var j = 1; j < f.length; j++) {
          var n = parseInt(f[j], 10);
          if (isNaN(n)) continue;
          ids.push(n < 0 ? v.length / 3 + n : n - 1);
        }
        for (var t = 1; t + 1 < ids.length; t++) idx.push(ids[0], ids[t], ids[t + 1]);
      }
    }
    if (!v.length || !idx.length) throw new Error("no vertices or faces in OBJ");
    return { pos: v, idx: idx };
  }

  // COLLADA (.dae): the positions and triangle indices of every <triangles> / <polylist>
  // (polygons fanned into triangles) of each geometry the visual scene instances, with the
  // node transforms (translate, rotate, matrix, scale, in document order) applied, then the
  // asset's unit (metres) and up axis (turned to the library's z up: Y_UP by Rx(+90 deg),
  // X_UP by Ry(-90 deg)). Materials, normals and texture coordinates are not read.
  function kids(el, name) {
    var out = [];
    for (var c = el.firstElementChild; c; c = c.nextElementSibling) if (c.localName === name) out.push(c);
    return out;
  }
  function nums(el) { var t = (el && el.textContent || "").trim(); return t ? t.split(/\s+/).map(Number) : []; }
  function mul4(a, b) {           // row-major 4x4 product a b
    var o = new Array(16);
    for (var r = 0; r < 4; r++) for (var c = 0; c < 4; c++) {
      o[4 * r + c] = a[4 * r] * b[c] + a[4 * r + 1] * b[4 + c] + a[4 * r + 2] * b[8 + c] + a[4 * r + 3] * b[12 + c];
    }
    return o;
  }
  var EYE4 = [1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1];
  function nodeTransform(node, T) {
    for (var c = node.firstElementChild; c; c = c.nextElementSibling) {
      var v = nums(c), M = null;
      if (c.localName === "translate") M = [1, 0, 0, v[0], 0, 1, 0, v[1], 0, 0, 1, v[2], 0, 0, 0, 1];
      else if (c.localName === "scale") M = [v[0], 0, 0, 0, 0, v[1], 0, 0, 0, 0, v[2], 0, 0, 0, 0, 1];
      else if (c.localName === "matrix") M = v;
      else if (c.localName === "rotate") {
        var n = Math.hypot(v[0], v[1], v[2]), a = v[3] * Math.PI / 180;
        if (n > 0) {
          var x = v[0] / n, y = v[1] / n, z = v[2] / n, cs = Math.cos(a), sn = Math.sin(a), k = 1 - cs;
          M = [cs + x * x * k, x * y * k - z * sn, x * z * k + y * sn, 0,
               y * x * k + z * sn, cs + y * y * k, y * z * k - x * sn, 0,
               z * x * k - y * sn, z * y * k + x * sn, cs + z * z * k, 0, 0, 0, 0, 1];
        }
      }
      if (M) T = mul4(T, M);
    }
    return T;
  }
  function colladaArrays(text) {
    var doc = new DOMParser().parseFromString(text, "application/xml");
    if (doc.getElementsByTagName("parsererror").length) throw new Error("COLLADA is not well-formed XML");
    var byId = {};
    var all = doc.getElementsByTagName("*");
    for (var i = 0; i < all.length; i++) { var id = all[i].getAttribute("id"); if (id) byId[id] = all[i]; }
    function ref(url) { return url && url.charAt(0) === "#" ? byId[url.slice(1)] : null; }
    var asset = kids(doc.documentElement, "asset")[0];
    var unit = asset && kids(asset, "unit")[0], up = asset && kids(asset, "up_axis")[0];
    var s = unit && unit.getAttribute("meter") ? +unit.getAttribute("meter") : 1;
    var axis = up ? up.textContent.trim() : "Y_UP";
    var U = axis === "Z_UP" ? EYE4 : axis === "X_UP" ? [0, 0, -1, 0, 0, 1, 0, 0, 1, 0, 0, 0, 0, 0, 0, 1]
                                                     : [1, 0, 0, 0, 0, 0, -1, 0, 0, 1, 0, 0, 0, 0, 0, 1];
    var root = mul4(U, [s, 0, 0, 0, 0, s, 0, 0, 0, 0, s, 0, 0, 0, 0, 1]);
    var pos = [], idx = [];
    function addGeometry(geom, T) {
      var mesh = geom && kids(geom, "mesh")[0];
      if (!mesh) return;
      var verts = kids(mesh, "vertices")[0], srcEl = null;
      kids(verts, "input").forEach(function (inp) { if (inp.getAttribute("semantic") === "POSITION") srcEl = ref(inp.getAttribute("source")); });
      var acc = srcEl && srcEl.getElementsByTagName("accessor")[0];
      var stride = acc && acc.getAttribute("stride") ? +acc.getAttribute("stride") : 3;
      var raw = nums(srcEl && kids(srcEl, "float_array")[0]), base = pos.length / 3;
      for (var k = 0; k + 2 < raw.length; k += stride) {
        var x = raw[k], y = raw[k + 1], z = raw[k + 2];
        pos.push(T[0] * x + T[1] * y + T[2] * z + T[3], T[4] * x + T[5] * y + T[6] * z + T[7],
                 T[8] * x + T[9] * y + T[10] * z + T[11]);
      }
      kids(mesh, "triangles").concat(kids(mesh, "polylist")).forEach(function (prim) {
        var inputs = kids(prim, "input"), step = 0, off = 0;
        inputs.forEach(function (inp) {
          var o = +inp.getAttribute("offset");
          step = Math.max(step, o + 1);
          if (inp.getAttribute("semantic") === "VERTEX") off = o;
        });
        var p = nums(kids(prim, "p")[0]), counts = prim.localName === "polylist" ? nums(kids(prim, "vcount")[0]) : null;
        var nPoly = counts ? counts.length : p.length / (3 * step), at = 0;
        for (var f = 0; f < nPoly; f++) {
          var nv = counts ? counts[f] : 3;
          for (var t = 1; t + 1 < nv; t++) {
            idx.push(base + p[(at) * step + off], base + p[(at + t) * step + off], base + p[(at + t + 1) * step + off]);
          }
          at += nv;
        }
      });
    }
    function walk(node, T) {
      T = nodeTransform(node, T);
      kids(node, "instance_geometry").forEach(function (g) { addGeometry(ref(g.getAttribute("url")), T); });
      kids(node, "instance_node").forEach(function (n) { var m = ref(n.getAttribute("url")); if (m) walk(m, T); });
      kids(node, "node").forEach(function (n) { walk(n, T); });
    }
    var scene = kids(doc.documentElement, "scene")[0];
    var vs = scene && kids(scene, "instance_visual_scene")[0];
    var visual = (vs && ref(vs.getAttribute("url"))) || doc.getElementsByTagName("visual_scene")[0];
    if (visual) kids(visual, "node").forEach(function (n) { walk(n, root); });
    else Array.prototype.forEach.call(doc.getElementsByTagName("geometry"), function (g) { addGeometry(g, root); });
    if (!pos.length || !idx.length) throw new Error("no vertices or triangles in COLLADA");
    return { pos: pos, idx: idx };
  }
  // STL (.stl): binary when the length is exactly 84 + 50 x (the uint32 at byte 80; the
  // dVRK's binary files begin with "solid" too), else ASCII ("vertex x y z" lines of each
  // "outer loop ... endloop", a longer loop fanned). Corners with equal coordinates become one
  // vertex, numbered in order of first appearance; triangles keep the file's order and winding;
  // facet normals are not read; the numbers are metres (STL has no unit: the mesh's scale).
  // The same rules as the Python reader (render/_meshes.py read_stl).
  function isBinarySTL(buf) {
    return buf.byteLength >= 84 && 84 + 50 * new DataView(buf).getUint32(80, true) === buf.byteLength;
  }
  function stlArrays(data) {
    var pos = [], idx = [], seen = new Map();
    function corner(x, y, z) {
      var key = x + " " + y + " " + z, k = seen.get(key);
      if (k === undefined) { k = pos.length / 3; seen.set(key, k); pos.push(x, y, z); }
      idx.push(k);
    }
    if (typeof data !== "string" && isBinarySTL(data)) {
      var dv = new DataView(data), n = dv.getUint32(80, true);
      for (var t = 0; t < n; t++) {
        for (var c = 0; c < 3; c++) {
          var at = 84 + 50 * t + 12 + 12 * c;
          corner(dv.getFloat32(at, true), dv.getFloat32(at + 4, true), dv.getFloat32(at + 8, true));
        }
      }
    } else {
      var text = typeof data === "string" ? data : new TextDecoder().decode(data);
      if (!/^\s*solid/i.test(text) || /[\x00-\x08\x0e-\x1f]/.test(text)) throw new Error("STL is neither binary (84 + 50 bytes per triangle) nor ASCII ('solid')");
      var loops = text.match(/outer\s+loop[\s\S]*?endloop/g) || [];
      loops.forEach(function (loop) {
        var re = /vertex\s+(\S+)\s+(\S+)\s+(\S+)/g, m, pts = [];
        while ((m = re.exec(loop))) {
          var p = [+m[1], +m[2], +m[3]];
          if (isNaN(p[0]) || isNaN(p[1]) || isNaN(p[2])) throw new Error("ASCII STL has a vertex that is not three numbers");
          pts.push(p);
        }
        for (var k = 1; k + 1 < pts.length; k++) [pts[0], pts[k], pts[k + 1]].forEach(function (q) { corner(q[0], q[1], q[2]); });
      });
    }
    if (!idx.length) throw new Error("no triangles in STL");
    return { pos: pos, idx: idx };
  }
  // a mesh file (text or an ArrayBuffer) by its URL's extension (.dae: COLLADA, .stl: STL, .obj:
  // OBJ); a URL without one (data:) by its content (binary STL by its length, XML: COLLADA,
  // "solid ... facet": ASCII STL, else OBJ)
  function meshArrays(data, url) {
    var path = String(url || "").split(/[?#]/)[0].toLowerCase();
    var known = /\.(dae|obj|stl)$/.exec(path), kind = known && known[1];
    if (!kind && typeof data !== "string" && isBinarySTL(data)) kind = "stl";
    if (kind === "stl") return stlArrays(data);
    var text = typeof data === "string" ? data : new TextDecoder().decode(data);
    if (!kind) kind = /^\s*</.test(text) ? "dae" : /^\s*solid[\s\S]*\bfacet\b/i.test(text) ? "stl" : "obj";
    return kind === "dae" ? colladaArrays(text) : kind === "stl" ? stlArrays(text) : objArrays(text);
  }
  function parseMesh(data, url) {
    var a = meshArrays(data, url);
    return geometryFrom(new Float32Array(a.pos), a.pos.length / 3 > 65535 ? new Uint32Array(a.idx) : new Uint16Array(a.idx));
  }
  function geometryFrom(pos, index) {
    var g = new THREE.BufferGeometry();
    g.setAttribute("position", new THREE.BufferAttribute(pos, 3));
    g.setIndex(new THREE.BufferAttribute(index, 1));
    g.computeVertexNormals();
    g.computeBoundingSphere();
    return g;
  }
  function embeddedGeometry(m) {
    var pos;
    if (m.q) {
      var u = arr(m.v, "u2"); pos = new Float32Array(u.length);
      for (var i = 0; i < u.length; i++) pos[i] = m.q[i % 3] + u[i] * m.q[3 + (i % 3)];
    } else {
      pos = arr(m.v, "f4");
    }
    return geometryFrom(pos, arr(m.f, m.ft));
  }
  var meshStats = { loaded: 0, failed: 0, total: D.meshes.length };
  var missingFiles = D.meshes.filter(function (m) { return m.missing; }).length;
  function noteMeshes() {
    root.setAttribute("data-ud-meshes", meshStats.loaded + "/" + meshStats.failed + "/" + meshStats.total);
    if (meshStats.failed && meshStats.loaded + meshStats.failed === meshStats.total) {
      var how = opts.meshMode === "url"
        ? " could not be loaded from their URLs (offline, or the server refused)"
        : " were not found in the mesh folder when the page was written";
      if (missingFiles && opts.meshMode === "url") how += "";
      showNote(meshStats.failed + " of " + meshStats.total + " meshes" + how +
               "; those links are drawn as their collision primitives.");
    }
  }
  noteMeshes();
  function refreshGroup(g) {
    var ready = g.meshes.length > 0 && g.pending === 0 && g.failed === 0;
    var showPrims = document.getElementById("ud-show-prims").checked;
    var showMeshes = document.getElementById("ud-show-meshes").checked;
    g.meshes.forEach(function (e) { e.obj.visible = ready && showMeshes && !!meshGeoms[e.b.m]; });
    g.prims.forEach(function (e) {
      var overlay = ready && showMeshes, lit = e.hl > 0 && showHighlight();
      e.obj.visible = lit || (showPrims && (!overlay || !!opts.overlay));
      setOpacity(e.obj.material, lit ? (overlay ? 0.9 : Math.max(e.b.o, 0.9)) : (overlay ? Math.min(e.b.o, 0.3) : e.b.o));
    });
    dirty = true;
  }
  function refreshAll() { Object.keys(groups).forEach(function (k) { refreshGroup(groups[k]); }); }
  function meshDone(index, geom) {
    meshGeoms[index] = geom;
    if (geom) meshStats.loaded++; else meshStats.failed++;
    bodies.forEach(function (e) {
      if (e.b.r !== "mesh" || e.b.m !== index) return;
      var g = groups[e.b.g];
      g.pending--;
      if (geom) e.obj.geometry = geom; else g.failed++;
      refreshGroup(g);
    });
    noteMeshes();
  }
  if (D.meshes.length) {
    document.getElementById("ud-meshes-label").style.display = "";
    bodies.forEach(function (e) { if (e.b.r === "mesh") groups[e.b.g].pending++; });
    D.meshes.forEach(function (m, i) {
      if (m.v) {
        meshDone(i, embeddedGeometry(m));
      } else if (m.url && window.fetch) {
        fetch(m.url).then(function (r) {
          if (!r.ok) throw new Error("HTTP " + r.status);
          return r.arrayBuffer();
        }).then(function (buf) { meshDone(i, parseMesh(buf, m.url)); })
          .catch(function (err) {
            if (console.warn) console.warn("mesh " + m.url + " not loaded (" + err + "); drawing primitives");
            meshDone(i, null);
          });
      } else {
        meshDone(i, null);   // missing file or no fetch: the link keeps its primitives
      }
    });
  }

  // ----------------------------------------------------------------- scenery
  world.updateMatrixWorld(true);
  var bbox = new THREE.Box3();
  bodies.forEach(function (e) { if (e.b.k !== "mesh") bbox.expandByObject(e.obj); });
  if (bbox.isEmpty()) bbox.set(new THREE.Vector3(-0.5, -0.5, 0), new THREE.Vector3(0.5, 0.5, 1));
  var center = bbox.getCenter(new THREE.Vector3()), size = bbox.getSize(new THREE.Vector3());
  var extent = Math.max(size.x, size.y, size.z, 0.2);
  var gridSize = Math.max(2, Math.ceil(Math.max(size.x, size.y) * 1.6));
  var grid = new THREE.GridHelper(gridSize, gridSize * 10, 0x9aa1ab, 0xd3d7dc);
  grid.rotation.x = Math.PI / 2;   // three.js grids lie in XZ; ours in XY (z = 0)
  grid.position.set(Math.round(center.x), Math.round(center.y), 0);
  scene.add(grid);
  var axes = (function () {   // world axes at the origin, in the frames' colours
    var g = new THREE.BufferGeometry(), p = [], c = [];
    for (var i = 0; i < 3; i++) {
      var col = new THREE.Color(AXIS_COLORS[i]), v = [0, 0, 0];
      v[i] = 0.3;
      p.push(0, 0, 0, v[0], v[1], v[2]);
      c.push(col.r, col.g, col.b, col.r, col.g, col.b);
    }
    g.setAttribute("position", new THREE.Float32BufferAttribute(p, 3));
    g.setAttribute("color", new THREE.Float32BufferAttribute(c, 3));
    var l = new THREE.LineSegments(g, new THREE.LineBasicMaterial({ vertexColors: true, depthTest: false }));
    l.renderOrder = 5;
    return l;
  })();
  scene.add(axes);

  // ------------------------------------------------------- Z-up orbit controls
  // the work: opts.view (Python framed it on the moving arms, the frames and the near pairs)
  var work = opts.view, home = { target: center.clone(), r: 1.5 * extent + 0.2, theta: -0.9, phi: 1.05 };
  function freeBand() {   // the rows of the window the picture is framed in: below the top
    // panel (title and readout), above the control bar; [top, bottom] in CSS px
    var h = window.innerHeight, bar = document.getElementById("ud-bar"), top = document.getElementById("ud-top");
    var b = h - (bar ? bar.offsetHeight : 0), t = top && top.style.display !== "none" ? top.getBoundingClientRect().bottom : 0;
    t = Math.max(0, Math.min(t, 0.45 * h));
    return b - t > 0.3 * h ? [t, b] : [0, b];
  }
  function fitDistance(radius) {
    var band = freeBand(), frac = (band[1] - band[0]) / Math.max(1, window.innerHeight);
    var vfov = 2 * Math.atan(Math.tan(camera.fov * Math.PI / 360) * frac), aspect = Math.max(0.2, camera.aspect);
    var hfov = 2 * Math.atan(Math.tan(camera.fov * Math.PI / 360) * aspect);
    return 1.08 * radius / Math.sin(Math.min(vfov, hfov) / 2);
  }
  function presetView(name) {
    var az = work ? work.azimuth : -0.9, frame = work && name === "top" && work.top ? work.top : work;
    var v = { target: frame ? new THREE.Vector3().fromArray(frame.center) : center.clone(),
              r: frame ? fitDistance(frame.radius) : 1.5 * extent + 0.2, theta: az + 0.6, phi: 1.0, framed: true };
    if (name === "front") { v.theta = az; v.phi = 1.35; }
    else if (name === "side") { v.theta = az + Math.PI / 2; v.phi = 1.35; }
    else if (name === "top") { v.theta = az; v.phi = 0.03; }
    return v;
  }
  function startView() {
    var hv = /(?:^|[#&])view=(front|top|side)/.exec(window.location.hash || "");
    if (hv) return presetView(hv[1]);
    var c = opts.camera;
    if (c && c.eye) {
      var eye = new THREE.Vector3().fromArray(c.eye), t = new THREE.Vector3().fromArray(c.target);
      var d = eye.clone().sub(t), r = Math.max(1e-3, d.length());
      return { target: t, r: r, theta: Math.atan2(d.y, d.x), phi: Math.acos(Math.max(-1, Math.min(1, d.z / r))) };
    }
    return presetView(c && c.view);
  }
  var target = new THREE.Vector3(), spherical = { r: 1, theta: 0, phi: 1 };
  var userMoved = false;   // until the user moves the camera, a resize frames the work again
  var framedView = false;  // a view the page framed (auto, presets): centred in freeBand()
  function setView(v) {
    framedView = !!v.framed;
    target.copy(v.target);
    spherical.r = v.r; spherical.theta = v.theta; spherical.phi = Math.max(0.02, Math.min(Math.PI - 0.02, v.phi));
    placeCamera();
  }
  function placeCamera() {
    var s = Math.sin(spherical.phi);
    camera.position.set(target.x + spherical.r * s * Math.cos(spherical.theta),
                        target.y + spherical.r * s * Math.sin(spherical.theta),
                        target.z + spherical.r * Math.cos(spherical.phi));
    camera.up.set(0, 0, 1);
    if (spherical.phi < 0.05) camera.up.set(-Math.cos(spherical.theta), -Math.sin(spherical.theta), 0);
    camera.lookAt(target);
    camera.near = Math.max(0.005, spherical.r / 500); camera.far = spherical.r * 50 + 20;
    // centre the picture in the part of the window above the control bar (and, for a view
    // the page framed, below the top panel too: the readout does not cover the arms' tops)
    var w = window.innerWidth, h = window.innerHeight, bar = document.getElementById("ud-bar");
    var shift = (bar ? bar.offsetHeight : 0) / 2;
    if (framedView) { var fb = freeBand(); shift = h / 2 - (fb[0] + fb[1]) / 2; }
    camera.setViewOffset(w, h, 0, Math.max(-h / 4, Math.min(h / 4, shift)), w, h);
    camera.updateProjectionMatrix();
    camera.updateMatrixWorld(true);
    root.setAttribute("data-ud-camera", JSON.stringify({
      eye: camera.position.toArray().map(function (x) { return +x.toFixed(6); }),
      target: target.toArray().map(function (x) { return +x.toFixed(6); }) }));
    dirty = true;
  }
  function noteLayout() {   // for tests and users: is everything on screen, the bar one row?
    placeMarks();
    function rect(id) {
      var r = document.getElementById(id).getBoundingClientRect();
      return [Math.round(r.left), Math.round(r.top), Math.round(r.right), Math.round(r.bottom)];
    }
    var bar = document.getElementById("ud-bar"), kids = [];
    for (var i = 0; i < bar.children.length; i++) {
      var c = bar.children[i].getBoundingClientRect();
      kids.push([Math.round(c.left), Math.round(c.top), Math.round(c.right), Math.round(c.bottom)]);
    }
    root.setAttribute("data-ud-layout", JSON.stringify({
      window: [window.innerWidth, window.innerHeight], bar: rect("ud-bar"),
      barScroll: [bar.scrollWidth, bar.clientWidth], controls: kids, top: rect("ud-top"),
      legend: rect("ud-legend"), help: getComputedStyle(document.getElementById("ud-help")).display }));
  }
  function project(p) {   // world point (3) -> CSS pixels [x, y] of the view
    camera.updateMatrixWorld(true);
    var v = new THREE.Vector3(p[0], p[1], p[2]).project(camera);
    return [(v.x + 1) / 2 * window.innerWidth, (1 - v.y) / 2 * window.innerHeight];
  }
  var drag = null, el = renderer.domElement;
  el.addEventListener("contextmenu", function (e) { e.preventDefault(); });
  el.addEventListener("pointerdown", function (e) {
    drag = { x: e.clientX, y: e.clientY, pan: e.button === 2 || e.button === 1 || e.shiftKey };
    el.setPointerCapture && el.setPointerCapture(e.pointerId);
    menu.classList.remove("open");
  });
  el.addEventListener("pointermove", function (e) {
    if (!drag) return;
    userMoved = true;
    var dx = e.clientX - drag.x, dy = e.clientY - drag.y;
    drag.x = e.clientX; drag.y = e.clientY;
    if (drag.pan) {
      var k = 2 * spherical.r * Math.tan(camera.fov * Math.PI / 360) / Math.max(1, el.clientHeight);
      var right = new THREE.Vector3().setFromMatrixColumn(camera.matrix, 0);
      var up = new THREE.Vector3().setFromMatrixColumn(camera.matrix, 1);
      target.addScaledVector(right, -dx * k).addScaledVector(up, dy * k);
    } else {
      spherical.theta -= dx * 0.008;
      spherical.phi = Math.max(0.02, Math.min(Math.PI - 0.02, spherical.phi - dy * 0.008));
    }
    placeCamera();
  });
  function endDrag() { drag = null; }
  el.addEventListener("pointerup", endDrag);
  el.addEventListener("pointercancel", endDrag);
  el.addEventListener("wheel", function (e) {
    e.preventDefault();
    userMoved = true;
    spherical.r = Math.max(0.02, Math.min(100, spherical.r * Math.exp(0.0012 * e.deltaY)));
    placeCamera();
  }, { passive: false });
  var viewSel = document.getElementById("ud-views");
  var preset = null;      // the preset view chosen last (kept framed on a resize)
  function resetView() { viewSel.value = ""; preset = null; userMoved = false; setView(startView()); }
  el.addEventListener("dblclick", resetView);
  document.getElementById("ud-reset").addEventListener("click", resetView);
  viewSel.addEventListener("change", function () {
    if (viewSel.value) { preset = viewSel.value; userMoved = false; setView(presetView(preset)); }
    viewSel.blur();
  });

  // ---------------------------------------------------------------- playback
  var slider = document.getElementById("ud-slider"), timeLabel = document.getElementById("ud-time");
  var playBtn = document.getElementById("ud-play"), speedSel = document.getElementById("ud-speed");
  var loopBox = document.getElementById("ud-loop"), menu = document.getElementById("ud-menu");
  slider.max = String(Math.max(0, nFrames - 1));
  loopBox.checked = !!opts.loop;
  var playing = false, simTime = times[0], lastNow = null, dirty = true;
  function setPlaying(p) {
    playing = p && nFrames > 1;
    playBtn.innerHTML = playing ? "&#10073;&#10073;" : "&#9654;";
    root.setAttribute("data-ud-playing", playing ? "1" : "0");
    lastNow = null;
  }
  function frameAt(t) {   // last frame whose time is <= t
    var lo = 0, hi = nFrames - 1;
    if (t >= times[hi]) return hi;
    while (lo < hi) { var mid = (lo + hi + 1) >> 1; if (times[mid] <= t) lo = mid; else hi = mid - 1; }
    return lo;
  }
  playBtn.addEventListener("click", function () {
    if (!playing && current >= nFrames - 1) { simTime = times[0]; showFrame(0); }
    setPlaying(!playing);
  });
  function step(d) { setPlaying(false); showFrame(current + d); simTime = times[current]; }
  document.getElementById("ud-prev").addEventListener("click", function () { step(-1); });
  document.getElementById("ud-next").addEventListener("click", function () { step(1); });
  slider.addEventListener("input", function () { setPlaying(false); showFrame(+slider.value); simTime = times[current]; });
  document.getElementById("ud-more").addEventListener("click", function () { menu.classList.toggle("open"); });
  window.addEventListener("keydown", function (e) {
    var tag = e.target && e.target.tagName;
    if (tag === "SELECT" || tag === "INPUT" || tag === "BUTTON") return;
    if (e.key === " ") { e.preventDefault(); playBtn.click(); }
    else if (e.key === "ArrowLeft") step(-1);
    else if (e.key === "ArrowRight") step(1);
    else if (e.key === "r" || e.key === "R") resetView();
    else if (e.key === "Escape") menu.classList.remove("open");
  });
  ["ud-show-prims", "ud-show-meshes"].forEach(function (id) {
    document.getElementById(id).addEventListener("change", refreshAll);
  });
  document.getElementById("ud-show-highlight").addEventListener("change", function () {
    showFrame(current); refreshAll();
  });
  document.getElementById("ud-show-frames").addEventListener("change", function (e) {
    bodies.forEach(function (b) { if (b.b.k === "axes") b.obj.visible = e.target.checked; });
    dirty = true;
  });
  document.getElementById("ud-show-paths").addEventListener("change", function (e) {
    pathLines.forEach(function (p) { p.all.visible = p.done.visible = e.target.checked; });
    dirty = true;
  });
  document.getElementById("ud-show-grid").addEventListener("change", function (e) {
    grid.visible = axes.visible = e.target.checked; dirty = true;
  });
  document.getElementById("ud-show-witness").addEventListener("change", function (e) {
    if (witness) witness.group.visible = e.target.checked; dirty = true;
  });
  var legend = document.getElementById("ud-legend"), topBox = document.getElementById("ud-top");
  document.getElementById("ud-show-legend").addEventListener("change", function (e) {
    legend.style.display = e.target.checked ? "" : "none";
    readout.style.display = e.target.checked ? "" : "none";
  });
  var legendChosen = false;
  document.getElementById("ud-legend-head").addEventListener("click", function () {
    legendChosen = true;
    legend.classList.toggle("closed");
    root.setAttribute("data-ud-legend", legend.classList.contains("closed") ? "closed" : "open");
  });

  // ------------------------------------------------------------------ legend
  (function () {
    var items = [];
    function sw(color, text, bar, id) {   // bar: a thin line sample
      items.push('<div class="item"><span class="sw' + (bar ? " bar" : "") + '"' + (id ? ' id="' + id + '"' : "") +
                 ' style="background:' + color + '"></span>' + text + "</div>");
    }
    var rec = D.arms.filter(function (a) { return a.controlled; });
    rec.forEach(function (a) { sw(a.color, a.label + (rec.length === 1 ? " (recorded)" : "")); });

    var idle = D.arms.filter(function (a) { return !a.controlled; });
    if (idle.length) sw(idle[0].color, idle.length === 1 ? idle[0].label : "other arms");
    if (D.bodies.some(function (b) { return b.r === "obst"; })) sw(D.bodies.filter(function (b) { return b.r === "obst"; })[0].c, "obstacles");
    if (AN) {
      // the highlight samples are coloured only while that highlight is on screen (so that
      // red / amber on the page always mean a pair, never the legend)
      var mm = function (x) { return +(1000 * x).toFixed(1) + " mm"; };
      sw("transparent", "amber: closer than " + mm(band) + (band > AN.dSafe ? " (the near band; d_safe = " + mm(AN.dSafe) + ")" : " (d_safe)") +
         " <span id=ud-leg-amber-n></span>", false, "ud-leg-amber");
      sw("transparent", "red: in penetration (signed distance &lt; 0) <span id=ud-leg-red-n></span>", false, "ud-leg-red");
      sw("#1b1f26", "closest pair of each family (" + AN.labels.join(", ") + "): witness segment and distance", true);
      if (AN.runClosest && AN.runClosest.length && nFrames > 1) {
        var best = AN.runClosest.reduce(function (x, y) { return y.d < x.d ? y : x; });
        items.push('<div class="item">&#9660; on the slider: each family\'s closest approach (closest: ' +
                   AN.labels[AN.families.indexOf(best.family)] + " " + fmtDist(best.d) + " at " + times[best.frame].toFixed(2) + " s)</div>");
      }
    }
    if (OV) {
      var escPath = ovPaths.filter(function (e) { return e.p.kind === "escape"; });
      if (escPath.length || escapes.length)
        sw(OV.escapeColor, (escPath.length ? "planned tool-tip path of " + (escPath.length === 1 ? "the escape" : "each escape (" + escPath.length + ")") +
           ", balls: its waypoints; " : "") + "bar under the slider: while " + (escapes.length === 1 ? "the escape" : "each escape") + " ran", true);
      ovPaths.forEach(function (e) { if (e.p.kind !== "escape") sw(e.p.color, e.p.name || "path", true); });
      ovPoints.forEach(function (e) { if (e.p.kind !== "waypoints") sw(e.p.color, (e.p.name || "points") + (e.p.n > 1 ? " (" + e.p.n + ")" : "")); });
    }
    var rcmBodies = D.bodies.filter(function (b) { return b.r === "rcm"; });
    if (rcmBodies.length) {
      sw(rcmBodies[0].c, "ball: remote centre of each arm" + (rcmBodies.some(function (b) { return /nominal/.test(b.n); }) ? " (nominal: this model does not pivot about it)" : ""));
      var shaftBody = D.bodies.filter(function (b) { return b.r === "shaft"; })[0];
      if (shaftBody) sw(shaftBody.c, "instrument shaft line", true);
    }
    var axesText = '<span style="color:#e8459a">x</span> <span style="color:#1f9d3a">y</span> <span style="color:#2563eb">z</span>';
    items.push('<div class="item">' + (D.frames && D.frames.length ? "big axes: " + (D.frames.length === 1 ? D.frames[0].label : "frames (" + D.frames.length + ")") + " &middot; " : "") +
               (rec.length ? "small axes, ball, line: tool, tip, path" : "axes") + " (" + axesText + ")</div>");
    document.getElementById("ud-legend-body").innerHTML = items.join("");
    fitLegend();
  })();
  function fitLegend() {   // open on a roomy view, closed on a small one, until the user chooses
    if (legendChosen) return;
    var narrow = window.innerWidth < 760 || window.innerHeight < 520;
    legend.classList.toggle("closed", narrow);
    root.setAttribute("data-ud-legend", narrow ? "closed" : "open");
  }

  function applyHash() {
    var m = /(?:^|[#&])frame=(-?\d+|last)/.exec(window.location.hash || "");
    if (!m) return false;
    var k = m[1] === "last" ? nFrames - 1 : parseInt(m[1], 10);
    if (k < 0) k += nFrames;
    setPlaying(false);
    showFrame(k);
    simTime = times[current];
    return true;
  }
  window.addEventListener("hashchange", function () {
    applyHash();
    if (/view=/.test(window.location.hash)) resetView();
  });
  window.addEventListener("resize", function () {
    renderer.setSize(window.innerWidth, window.innerHeight);
    camera.aspect = window.innerWidth / Math.max(1, window.innerHeight);
    if (userMoved) placeCamera(); else setView(preset ? presetView(preset) : startView());
    fitLegend();
    noteLayout();
    dirty = true;
  });

  function tick(now) {
    requestAnimationFrame(tick);
    if (playing) {
      if (lastNow !== null) simTime += (now - lastNow) / 1000 * (+speedSel.value);
      lastNow = now;
      var end = times[nFrames - 1];
      if (simTime > end) {
        if (loopBox.checked) simTime = times[0] + (simTime - end) % Math.max(1e-9, end - times[0]);
        else { simTime = end; setPlaying(false); }
      }
      var k = frameAt(simTime);
      if (k !== current) showFrame(k);
    }
    if (dirty) {
      dirty = false;
      showClosest(current);
      renderer.render(scene, camera);
      root.setAttribute("data-ud-rendered", String(current));
    }
  }

  // ------------------------------------------------------------------ start
  camera.aspect = window.innerWidth / Math.max(1, window.innerHeight);
  buildMarks();
  buildEscapeMarks();
  setView(startView());
  refreshAll();
  showFrame(0);
  setView(startView());     // again, now that the readout (and so the top panel) is filled
  if (!applyHash()) setPlaying(!!opts.autoplay);
  showClosest(current);
  renderer.render(scene, camera);
  noteLayout();
  root.setAttribute("data-ud-bodies", String(bodies.length));
  root.setAttribute("data-ud-status", "ready");
  requestAnimationFrame(tick);
  window.addEventListener("load", function () {
    var res = (performance.getEntriesByType && performance.getEntriesByType("resource")) || [];
    root.setAttribute("data-ud-resources", String(res.length));
  });
  window.udViewer = { showFrame: showFrame, scene: scene, camera: camera, bodies: bodies, project: project,
                      overlays: ovGroup, meshArrays: meshArrays,
                      view: function (name) { preset = name || null; userMoved = false; setView(name ? presetView(name) : startView()); },
                      play: function () { setPlaying(true); }, pause: function () { setPlaying(false); } };
})();
