/* uaibot_davinci viewer (MIT). Draws bodies whose world poses Python computed per frame.

   The page data (script#ud-data) holds, per body, a unit shape (box, cylinder along z, ball,
   axes or a mesh), its scale, colour and a pose: static (one 3x4) or moving (one 3x4 per
   frame). This file only places bodies; it never evaluates the robot's kinematics.

   URL hash: #frame=N (0-based; negative counts from the end; "last") shows frame N paused.
   State for tests on <html>: data-ud-status ("ready"), data-ud-frame, data-ud-errors,
   data-ud-bodies, data-ud-meshes ("loaded/failed/total"), data-ud-resources. */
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

  // unit shapes: cube of side 1, cylinder radius 1 length 1 along z, ball radius 1
  var unitGeom = {
    box: new THREE.BoxGeometry(1, 1, 1),
    cylinder: new THREE.CylinderGeometry(1, 1, 1, 32, 1).rotateX(Math.PI / 2),
    ball: new THREE.SphereGeometry(1, 24, 16)
  };
  var edgeGeom = {
    box: new THREE.EdgesGeometry(unitGeom.box),
    cylinder: new THREE.EdgesGeometry(unitGeom.cylinder, 30),
    ball: null
  };
  var edgeMat = new THREE.LineBasicMaterial({ color: 0x2d3440, transparent: true, opacity: 0.35 });

  function makeAxes() {
    var g = new THREE.Group(), colors = [0xd62728, 0x2ca02c, 0x1f77b4];
    var shaft = new THREE.CylinderGeometry(0.025, 0.025, 1, 10).rotateX(Math.PI / 2).translate(0, 0, 0.5);
    var tip = new THREE.ConeGeometry(0.06, 0.18, 12).rotateX(Math.PI / 2).translate(0, 0, 1.0);
    for (var i = 0; i < 3; i++) {
      var mat = new THREE.MeshPhongMaterial({ color: colors[i] });
      var a = new THREE.Group();
      a.add(new THREE.Mesh(shaft, mat));
      a.add(new THREE.Mesh(tip, mat));
      if (i === 0) a.rotation.y = Math.PI / 2;       // z -> x
      if (i === 1) a.rotation.x = -Math.PI / 2;      // z -> y
      g.add(a);
    }
    g.add(new THREE.Mesh(new THREE.SphereGeometry(0.05, 12, 8), new THREE.MeshPhongMaterial({ color: 0x444444 })));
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
      obj = makeAxes();
    } else if (b.k === "mesh") {
      obj = new THREE.Mesh(new THREE.BufferGeometry(), material(b.c || "#d9dde3", b.o, true));
      obj.visible = false;   // shown once its geometry is there
    } else {
      obj = new THREE.Mesh(unitGeom[b.k], material(b.c, b.o, false));
      if (edgeGeom[b.k]) obj.add(new THREE.LineSegments(edgeGeom[b.k], edgeMat));
    }
    obj.matrixAutoUpdate = false;
    obj.userData.body = b;
    var entry = { obj: obj, b: b, slot: b.p[0] === 1 ? b.p[1] : -1, scale: new THREE.Vector3(b.s[0], b.s[1], b.s[2]) };
    if (entry.slot < 0) setPose(obj, staticPoses, 12 * b.p[1], entry.scale);
    else setPose(obj, movingPoses, 12 * entry.slot, entry.scale);   // frame 0
    bodies.push(entry);
    world.add(obj);
    if (b.r === "prim" && b.g) group(b.g).prims.push(entry);
    if (b.r === "mesh" && b.g) group(b.g).meshes.push(entry);
  });
  var moving = bodies.filter(function (e) { return e.slot >= 0; });

  // ------------------------------------------------------------- witnesses
  var witness = null;
  if (D.witness) {
    var seg = arr(D.witness.seg, "f4"), off = arr(D.witness.off, "u4");
    var wpos = new Float32Array(Math.max(1, D.witness.max) * 6);
    var wgeom = new THREE.BufferGeometry();
    wgeom.setAttribute("position", new THREE.BufferAttribute(wpos, 3));
    var wlines = new THREE.LineSegments(wgeom, new THREE.LineBasicMaterial({ color: 0xe6007e, depthTest: false, transparent: true }));
    var wpts = new THREE.Points(wgeom, new THREE.PointsMaterial({ color: 0xe6007e, size: 5, sizeAttenuation: false, depthTest: false, transparent: true }));
    wlines.renderOrder = wpts.renderOrder = 10;
    wlines.frustumCulled = wpts.frustumCulled = false;
    var wgroup = new THREE.Group();
    wgroup.add(wlines); wgroup.add(wpts);
    world.add(wgroup);
    witness = { seg: seg, off: off, pos: wpos, geom: wgeom, group: wgroup };
    document.getElementById("ud-witness-label").style.display = "";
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
    current = k;
    slider.value = String(k);
    timeLabel.textContent = "t = " + times[k].toFixed(3) + " s   step " + (k + 1) + " / " + nFrames;
    root.setAttribute("data-ud-frame", String(k));
    dirty = true;
  }

  // ------------------------------------------------------------------ meshes
  function parseOBJ(text) {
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
    return geometryFrom(new Float32Array(v), v.length / 3 > 65535 ? new Uint32Array(idx) : new Uint16Array(idx));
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
  function noteMeshes() {
    root.setAttribute("data-ud-meshes", meshStats.loaded + "/" + meshStats.failed + "/" + meshStats.total);
  }
  noteMeshes();
  function refreshGroup(g) {
    var ready = g.meshes.length > 0 && g.pending === 0 && g.failed === 0;
    var showPrims = document.getElementById("ud-show-prims").checked;
    var showMeshes = document.getElementById("ud-show-meshes").checked;
    g.meshes.forEach(function (e) { e.obj.visible = ready && showMeshes && !!meshGeoms[e.b.m]; });
    g.prims.forEach(function (e) {
      var overlay = ready && showMeshes;
      e.obj.visible = showPrims && (!overlay || !!opts.overlay);
      setOpacity(e.obj.material, overlay ? Math.min(e.b.o, 0.3) : e.b.o);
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
          return r.text();
        }).then(function (text) { meshDone(i, parseOBJ(text)); })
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
  var axes = new THREE.AxesHelper(0.3);
  axes.material.depthTest = false; axes.renderOrder = 5;
  scene.add(axes);

  // ------------------------------------------------------- Z-up orbit controls
  var target = center.clone(), spherical = { r: 1.5 * extent + 0.2, theta: -0.9, phi: 1.05 };
  if (opts.camera) {
    var eye = new THREE.Vector3().fromArray(opts.camera[0]);
    target = new THREE.Vector3().fromArray(opts.camera[1]);
    var d = eye.clone().sub(target);
    spherical.r = Math.max(1e-3, d.length());
    spherical.theta = Math.atan2(d.y, d.x);
    spherical.phi = Math.acos(Math.max(-1, Math.min(1, d.z / spherical.r)));
  }
  function placeCamera() {
    var s = Math.sin(spherical.phi);
    camera.position.set(target.x + spherical.r * s * Math.cos(spherical.theta),
                        target.y + spherical.r * s * Math.sin(spherical.theta),
                        target.z + spherical.r * Math.cos(spherical.phi));
    camera.lookAt(target);
    camera.near = Math.max(0.005, spherical.r / 500); camera.far = spherical.r * 50 + 20;
    // centre the picture in the part of the window above the control bar
    var w = window.innerWidth, h = window.innerHeight, bar = document.getElementById("ud-bar");
    camera.setViewOffset(w, h, 0, Math.min(h / 4, (bar ? bar.offsetHeight : 0) / 2), w, h);
    camera.updateProjectionMatrix();
    dirty = true;
  }
  var drag = null, el = renderer.domElement;
  el.addEventListener("contextmenu", function (e) { e.preventDefault(); });
  el.addEventListener("pointerdown", function (e) {
    drag = { x: e.clientX, y: e.clientY, pan: e.button === 2 || e.button === 1 || e.shiftKey };
    el.setPointerCapture && el.setPointerCapture(e.pointerId);
  });
  el.addEventListener("pointermove", function (e) {
    if (!drag) return;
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
    spherical.r = Math.max(0.02, Math.min(100, spherical.r * Math.exp(0.0012 * e.deltaY)));
    placeCamera();
  }, { passive: false });
  el.addEventListener("dblclick", function () {
    target.copy(center); spherical.r = 1.5 * extent + 0.2; placeCamera();
  });

  // ---------------------------------------------------------------- playback
  var slider = document.getElementById("ud-slider"), timeLabel = document.getElementById("ud-time");
  var playBtn = document.getElementById("ud-play"), speedSel = document.getElementById("ud-speed");
  var loopBox = document.getElementById("ud-loop");
  slider.max = String(Math.max(0, nFrames - 1));
  loopBox.checked = !!opts.loop;
  var playing = false, simTime = times[0], lastNow = null, dirty = true;
  function setPlaying(p) {
    playing = p && nFrames > 1;
    playBtn.innerHTML = playing ? "&#10073;&#10073;" : "&#9654;";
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
  window.addEventListener("keydown", function (e) {
    var tag = e.target && e.target.tagName;
    if (tag === "SELECT" || tag === "INPUT" || tag === "BUTTON") return;
    if (e.key === " ") { e.preventDefault(); playBtn.click(); }
    else if (e.key === "ArrowLeft") step(-1);
    else if (e.key === "ArrowRight") step(1);
  });
  ["ud-show-prims", "ud-show-meshes"].forEach(function (id) {
    document.getElementById(id).addEventListener("change", refreshAll);
  });
  document.getElementById("ud-show-frames").addEventListener("change", function (e) {
    bodies.forEach(function (b) { if (b.b.k === "axes") b.obj.visible = e.target.checked; });
    dirty = true;
  });
  document.getElementById("ud-show-grid").addEventListener("change", function (e) {
    grid.visible = axes.visible = e.target.checked; dirty = true;
  });
  document.getElementById("ud-show-witness").addEventListener("change", function (e) {
    if (witness) witness.group.visible = e.target.checked; dirty = true;
  });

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
  window.addEventListener("hashchange", applyHash);
  window.addEventListener("resize", function () {
    renderer.setSize(window.innerWidth, window.innerHeight);
    camera.aspect = window.innerWidth / Math.max(1, window.innerHeight);
    placeCamera();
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
      renderer.render(scene, camera);
      root.setAttribute("data-ud-rendered", String(current));
    }
  }

  // ------------------------------------------------------------------ start
  placeCamera();
  refreshAll();
  showFrame(0);
  if (!applyHash()) setPlaying(!!opts.autoplay);
  renderer.render(scene, camera);
  root.setAttribute("data-ud-bodies", String(bodies.length));
  root.setAttribute("data-ud-status", "ready");
  requestAnimationFrame(tick);
  window.addEventListener("load", function () {
    var res = (performance.getEntriesByType && performance.getEntriesByType("resource")) || [];
    root.setAttribute("data-ud-resources", String(res.length));
  });
  window.udViewer = { showFrame: showFrame, scene: scene, camera: camera, bodies: bodies,
                      play: function () { setPlaying(true); }, pause: function () { setPlaying(false); } };
})();
