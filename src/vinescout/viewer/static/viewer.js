/* vinescout viewer: draws one run (a mission or a flown episode) from the data block
 * the page carries. Positions are already map coordinates ([y, x] metres in CRS.Simple,
 * or [lat, lon]); times are seconds. window.vinescoutViewer exposes the map, its layers
 * and the replay state, for scripting and for the browser tests. */
(function () {
  "use strict";
  var t0 = performance.now();
  var D = JSON.parse(document.getElementById("vs-data").textContent);
  var byId = function (id) { return document.getElementById(id); };

  function el(tag, attrs, text) {
    var e = document.createElement(tag);
    if (attrs) { Object.keys(attrs).forEach(function (k) { e.setAttribute(k, attrs[k]); }); }
    if (text !== undefined && text !== null) { e.textContent = String(text); }
    return e;
  }
  // Leaflet inserts a string tooltip, popup or icon as HTML, and the text comes from the
  // folder's files (species, event details, end reasons): hand it a node holding text
  function textEl(text) { return el("span", null, text); }
  function fmt(v, d) { return (v === null || v === undefined) ? "-" : Number(v).toFixed(d); }

  // --- the map: no base layer (offline); metres in CRS.Simple or ordinary lat/lon ----------
  var map = L.map("map", {
    crs: D.geo ? L.CRS.EPSG3857 : L.CRS.Simple,
    minZoom: D.geo ? 1 : -6, maxZoom: D.geo ? 26 : 10, zoomSnap: 0.25, zoomDelta: 0.5,
    attributionControl: false, preferCanvas: true
  });
  map.fitBounds(D.bounds, { padding: [12, 12] });
  // panes, bottom to top: the canvas of the many things (overlayPane), the moving drones
  // (their own canvas, so a replay frame redraws only them; clicks pass through), the
  // hotspots (SVG elements, to click) and the tractor's stop numbers (click-through)
  map.createPane("dronesPane").style.zIndex = 450;
  map.createPane("hotspotsPane").style.zIndex = 620;
  map.createPane("stopsPane").style.zIndex = 630;
  var canvas = L.canvas({ padding: 0.3 });
  var droneCanvas = L.canvas({ pane: "dronesPane", padding: 0.3 });
  var svg = L.svg({ padding: 0.3 });
  var hotspotSvg = L.svg({ pane: "hotspotsPane", padding: 0.3 });
  L.control.scale({ metric: true, imperial: false }).addTo(map);

  var drones = D.drones;
  function droneColor(drone) {
    var i = Math.max(0, drones.indexOf(drone));
    return "hsl(" + ((215 + i * 137.508) % 360).toFixed(1) + ",72%," + (i % 2 ? "38%" : "46%") + ")";
  }
  var sorties = D.sorties;
  var endTime = 0;
  sorties.forEach(function (s) { endTime = Math.max(endTime, s.start + s.duration); });

  var layers = {};
  var details = byId("details-body");
  function showDetails(nodes) {
    details.textContent = "";
    nodes.forEach(function (n) { details.appendChild(n); });
    byId("details").scrollIntoView({ block: "start" });  // the panel scrolls: bring the selection into view
  }

  // --- field and rows; barrels ---------------------------------------------------------------
  var field = L.layerGroup();
  D.field.boundary.forEach(function (rings) {
    L.polygon(rings, { renderer: canvas, color: "#6b5b3e", weight: 1.5, fillColor: "#e9e2cf", fillOpacity: 0.6,
      interactive: false }).addTo(field);
  });
  D.field.rows.forEach(function (r) {
    L.polyline(r, { renderer: canvas, color: "#3f7f2a", weight: 3, opacity: 0.75, interactive: false }).addTo(field);
  });
  D.field.posts.forEach(function (p) {
    L.circleMarker(p, { renderer: canvas, radius: 1.2, stroke: false, fillColor: "#5a4a2f", fillOpacity: 0.8,
      interactive: false }).addTo(field);
  });
  layers["Field and rows"] = field;

  var barrels = L.layerGroup();
  D.field.barrels.forEach(function (b) {
    L.circle([b[0], b[1]], { renderer: canvas, radius: b[2], color: "#333", weight: 1, fillColor: "#7a7a7a",
      fillOpacity: 0.9 }).bindTooltip(textEl("barrel, r " + b[2].toFixed(2) + " m")).addTo(barrels);
  });
  layers["Barrels"] = barrels;

  // --- paths: planned (dashed) and flown (solid), colour per drone ------------------------------
  var planned = L.layerGroup(), flown = L.layerGroup();
  var flownLines = [];
  sorties.forEach(function (s, i) {
    var c = droneColor(s.drone);
    if (s.planned.length > 1) {
      L.polyline(s.planned, { renderer: canvas, color: c, weight: 1.2, opacity: 0.7, dashArray: "4 4",
        interactive: false }).addTo(planned);
    }
    var pts = new Array(s.t.length);
    for (var k = 0; k < s.t.length; k++) { pts[k] = [s.lat[k], s.lng[k]]; }
    var line = L.polyline(pts, { renderer: canvas, color: c, weight: 2, opacity: 0.9 });
    line.bindTooltip(textEl("drone " + s.drone + ", area " + s.area + " sortie " + s.sortie + " (" + s.end + ")"),
      { sticky: true });
    line.on("click", function () { selectDrone(s.drone); });
    line.addTo(flown);
    flownLines[i] = line;
  });
  layers["Planned paths"] = planned;
  layers["Flown paths"] = flown;

  // --- events: replans and no-plans; collisions, stuck and the like -----------------------------
  var kinds = D.events.kinds;
  var replans = L.layerGroup(), faults = L.layerGroup();
  var styles = {
    replan: { radius: 2.5, color: "#7b2cbf", fillColor: "#c77dff" },
    no_plan: { radius: 3, color: "#555", fillColor: "#bbb" },
    collision: { radius: 7, color: "#000", fillColor: "#e5383b" },
    stuck: { radius: 6, color: "#000", fillColor: "#ffb703" },
    give_up: { radius: 6, color: "#000", fillColor: "#fb8500" },
    geofence: { radius: 6, color: "#000", fillColor: "#219ebc" }
  };
  D.events.rows.forEach(function (e) {
    var s = sorties[e[0]], kind = kinds[e[1]], st = styles[kind];
    var m = L.circleMarker([e[3], e[4]], { renderer: canvas, radius: st.radius, color: st.color, weight: 1,
      fillColor: st.fillColor, fillOpacity: 0.9 });
    var text = kind.replace("_", " ") + " at t " + fmt(e[2], 1) + " s (drone " + s.drone + ", area " + s.area +
      " sortie " + s.sortie + ")" + (e[5] ? ": " + e[5] : "");
    m.bindPopup(textEl(text));
    m.on("click", function () {
      selectDrone(s.drone);
      setTime(s.start + e[2]);
      showDetails([el("p", null, text)]);
    });
    m.addTo(kind === "replan" || kind === "no_plan" ? replans : faults);
  });
  layers["Replans"] = replans;
  layers["Collisions and stops"] = faults;

  // --- hotspots (SVG, so each is an element to click) ---------------------------------------------
  var hsTrue = L.layerGroup(), hsFound = L.layerGroup(), hsFalse = L.layerGroup(), lookalikes = L.layerGroup();
  var detsByHotspot = {};
  D.detections.forEach(function (d, i) {
    if (d.hotspot !== null && d.hotspot !== undefined) {
      (detsByHotspot[d.hotspot] = detsByHotspot[d.hotspot] || []).push(i);
    }
  });
  function detectionCard(i) {
    var d = D.detections[i], s = sorties[d.s];
    var box = el("div", { "class": "det", "data-frame": d.frame });
    var thumb = D.thumbnails[d.frame];
    if (thumb) {
      box.appendChild(el("img", { src: "data:image/jpeg;base64," + thumb, alt: "frame " + d.frame }));
    } else {
      box.appendChild(el("p", { "class": "hint" }, "no thumbnail kept for frame " + d.frame));
    }
    box.appendChild(el("div", { "class": "cap" }, d.label.replace(/_/g, " ") + " " + d.score.toFixed(2) +
      " · drone " + s.drone + " · camera " + d.camera + " · t " + d.t.toFixed(1) + " s" +
      (d.box ? " · box " + d.box.map(function (v) { return Math.round(v); }).join(",") : "")));
    return box;
  }
  function hotspotDetails(title, lines, ids) {
    var nodes = [el("h3", null, title)];
    lines.forEach(function (l) { nodes.push(el("p", null, l)); });
    var n = 0;
    ids.forEach(function (id) {
      (detsByHotspot[id] || []).forEach(function (i) { nodes.push(detectionCard(i)); n++; });
    });
    if (!n) { nodes.push(el("p", { "class": "hint" }, "no detections")); }
    showDetails(nodes);
  }
  D.hotspots.forEach(function (h) {
    var m;
    if (h.kind === "found" || h.kind === "false") {
      m = L.circleMarker(h.ll, { renderer: hotspotSvg, pane: "hotspotsPane", radius: 8, weight: 2, color: "#000",
        fillColor: h.kind === "found" ? "#f77f00" : "#6c757d", fillOpacity: 0.95,
        className: "vs-hotspot vs-hotspot-" + h.kind });
      var title = "reported hotspot " + h.id + (h.kind === "found" ? " (found: a true one within reach)" :
        " (false: no true hotspot near)");
      m.bindTooltip(textEl("hotspot " + h.id + ": " + h.detections + " detection(s)"));
      m.on("click", function () {
        hotspotDetails(title, [h.detections + " detection(s), best score " + fmt(h.score, 2) + ", area " + h.area,
          "x " + h.x.toFixed(2) + " m, y " + h.y.toFixed(2) + " m"], [h.id]);
      });
      m.addTo(h.kind === "found" ? hsFound : hsFalse);
    } else if (h.kind === "true") {
      m = L.circleMarker(h.ll, { renderer: hotspotSvg, pane: "hotspotsPane", radius: 12, weight: 3,
        color: h.found ? "#2a9d8f" : "#d00000",
        fill: false, dashArray: h.found ? null : "3 3",  // a ring: the reported hotspot inside stays clickable
        className: "vs-hotspot vs-hotspot-true" + (h.found ? " vs-true-found" : " vs-true-missed") });
      m.bindTooltip(textEl("infested plant " + h.plant + (h.found ? " (found)" : " (missed)")));
      m.on("click", function () {
        hotspotDetails("infested plant " + h.plant + (h.found ? ": found" : ": missed"),
          [h.beetles + " Popillia beetles, area " + h.area,
            h.reported.length ? "reported hotspot(s) near: " + h.reported.join(", ") : "no reported hotspot near"],
          h.reported);
      });
      m.addTo(hsTrue);
    } else {
      m = L.circleMarker(h.ll, { renderer: hotspotSvg, pane: "hotspotsPane", radius: 5, weight: 1, color: "#6a4c00",
        fillColor: "#ffd60a",
        fillOpacity: 0.9, className: "vs-hotspot vs-lookalike" });
      m.bindTooltip(textEl("look-alike plant " + h.plant + ": " + String(h.species).replace(/_/g, " ")));
      m.on("click", function () {
        showDetails([el("h3", null, "look-alike plant " + h.plant),
          el("p", null, h.beetles + " " + String(h.species).replace(/_/g, " ") + " (not a pest the tractor treats)")]);
      });
      m.addTo(lookalikes);
    }
  });
  var dets = L.layerGroup();
  D.detections.forEach(function (d, i) {
    if (!d.ll) { return; }
    var pest = d.label === "popillia_japonica";
    L.circleMarker(d.ll, { renderer: canvas, radius: 3, weight: 1, color: pest ? "#9d0208" : "#6a4c00",
      fillColor: pest ? "#f48c06" : "#ffd60a", fillOpacity: 1 })
      .on("click", function () { showDetails([el("h3", null, "detection in frame " + d.frame), detectionCard(i)]); })
      .addTo(dets);
  });
  if (D.kind === "mission") {
    layers["Hotspots: true"] = hsTrue;
    layers["Hotspots: found"] = hsFound;
    layers["Hotspots: false"] = hsFalse;
    layers["Look-alike plants"] = lookalikes;
    layers["Detections"] = dets;
  }

  // --- tractor route: the line, numbered stops, arrows along it, the entrance ---------------------
  var tractor = L.layerGroup();
  D.tractor.routes.forEach(function (r) {
    L.polyline(r.ll, { renderer: svg, color: "#1d3557", weight: 4, opacity: 0.8, className: "vs-tractor" })
      .bindTooltip(textEl("tractor " + r.tractor + ": " + fmt(r.length_m, 0) + " m, " + fmt(r.time_h, 2) + " h, " +
        r.stops + " stops"), { sticky: true }).addTo(tractor);
  });
  D.tractor.stops.forEach(function (s) {
    L.marker(s.ll, { icon: L.divIcon({ className: "vs-stop", html: textEl(s.order), iconSize: [18, 18],
      iconAnchor: [-3, 21] }),  // up and right of the hotspot it treats, which stays clickable
      pane: "stopsPane", interactive: false, keyboard: false }).addTo(tractor);
  });
  if (D.tractor.entrance) {
    L.marker(D.tractor.entrance, { icon: L.divIcon({ className: "vs-entrance", html: textEl("IN"),
      iconSize: [20, 16] }), pane: "stopsPane", interactive: false, keyboard: false }).addTo(tractor);
  }
  var arrows = [];
  function placeArrows() {
    arrows.forEach(function (a) { tractor.removeLayer(a); });
    arrows = [];
    D.tractor.routes.forEach(function (r) {
      var p = r.ll.map(function (q) { return map.latLngToLayerPoint(q); });
      var len = 0, k;
      for (k = 1; k < p.length; k++) { len += p[k].distanceTo(p[k - 1]); }
      var every = Math.max(60, len / 30), next = every / 2, run = 0;
      for (k = 1; k < p.length; k++) {
        var seg = p[k].distanceTo(p[k - 1]);
        while (seg > 0 && run + seg >= next) {
          var f = (next - run) / seg;
          var at = L.point(p[k - 1].x + f * (p[k].x - p[k - 1].x), p[k - 1].y + f * (p[k].y - p[k - 1].y));
          var deg = Math.atan2(p[k].y - p[k - 1].y, p[k].x - p[k - 1].x) * 180 / Math.PI;
          var arrow = el("div", null, "\u27a4");
          arrow.style.transform = "rotate(" + deg.toFixed(0) + "deg)";
          var a = L.marker(map.layerPointToLatLng(at), { interactive: false, keyboard: false,
            icon: L.divIcon({ className: "vs-arrow", iconSize: [14, 14], html: arrow }) });
          a.addTo(tractor);
          arrows.push(a);
          next += every;
        }
        run += seg;
      }
    });
  }
  if (D.tractor.routes.length) {
    placeArrows();
    map.on("zoomend", placeArrows);
    layers["Tractor route"] = tractor;
  }

  // --- replay: drone positions at the slider's time, the selected drone's local map ---------------
  var droneLayer = L.layerGroup();
  var markers = {};
  var firstSortie = {};
  sorties.forEach(function (s, i) { if (!(s.drone in firstSortie)) { firstSortie[s.drone] = i; } });
  drones.forEach(function (d) {
    var s = sorties[firstSortie[d]];
    var m = L.circleMarker([s.lat[0], s.lng[0]], { renderer: droneCanvas, pane: "dronesPane", interactive: false,
      radius: 5, weight: 1.5, color: "#000",
      fillColor: droneColor(d), fillOpacity: 1 });
    m.addTo(droneLayer);
    markers[d] = m;
  });
  var footprint = L.polygon([[0, 0], [0, 0], [0, 0]], { renderer: droneCanvas, pane: "dronesPane", color: "#000",
    weight: 1.5,
    fillColor: "#fff", fillOpacity: 0.15, dashArray: "3 2", interactive: false });
  droneLayer.addLayer(footprint);
  layers["Drones (replay)"] = droneLayer;

  function bisect(a, x) {  // last index with a[i] <= x, -1 if none
    var lo = 0, hi = a.length - 1;
    if (!a.length || x < a[0]) { return -1; }
    while (lo < hi) {
      var mid = (lo + hi + 1) >> 1;
      if (a[mid] <= x) { lo = mid; } else { hi = mid - 1; }
    }
    return lo;
  }
  function sortieAt(drone, t) {  // the drone's sortie flying at t, else the last one begun, else its first
    var best = -1;
    for (var i = 0; i < sorties.length; i++) {
      var s = sorties[i];
      if (s.drone !== drone) { continue; }
      if (s.start <= t) { best = i; }
    }
    if (best < 0) { best = firstSortie[drone]; }
    var s2 = sorties[best], local = t - s2.start;
    return { i: best, local: local, flying: local >= 0 && local <= s2.duration };
  }
  function positionAt(s, local) {
    var k = bisect(s.t, local);
    if (k < 0) { return [s.lat[0], s.lng[0]]; }
    if (k >= s.t.length - 1) { return [s.lat[s.t.length - 1], s.lng[s.t.length - 1]]; }
    var f = (local - s.t[k]) / ((s.t[k + 1] - s.t[k]) || 1);
    return [s.lat[k] + f * (s.lat[k + 1] - s.lat[k]), s.lng[k] + f * (s.lng[k + 1] - s.lng[k])];
  }

  var state = { t: 0, drawnT: -1, drone: drones[0], mapIndex: -1, sortie: -1 };
  var slider = byId("time"), timeLabel = byId("time-label");
  slider.max = String(Math.max(endTime, 0.1));
  var droneSelect = byId("drone");
  drones.forEach(function (d) {
    var n = sorties.filter(function (s) { return s.drone === d; }).length;
    droneSelect.appendChild(el("option", { value: String(d) }, "drone " + d + " (" + n + " sortie" +
      (n === 1 ? "" : "s") + ")"));
  });

  var lmCanvas = byId("localmap"), lmCtx = lmCanvas.getContext("2d"), lmCaption = byId("localmap-caption");
  var N = D.mapCells, scale = lmCanvas.width / N;
  var rgb = D.classColors.map(function (h) {
    return [parseInt(h.slice(1, 3), 16), parseInt(h.slice(3, 5), 16), parseInt(h.slice(5, 7), 16)];
  });
  var decoded = {};
  function mapImage(key, b64) {  // forward up, left on the left: screen (col, row) = (N-1-row, N-1-col)
    if (decoded[key]) { return decoded[key]; }
    var bin = atob(b64), img = lmCtx.createImageData(N, N), px = img.data;
    for (var row = 0; row < N; row++) {
      for (var col = 0; col < N; col++) {
        var c = rgb[bin.charCodeAt(row * N + col)] || [0, 0, 0];
        var o = 4 * ((N - 1 - col) * N + (N - 1 - row));
        px[o] = c[0]; px[o + 1] = c[1]; px[o + 2] = c[2]; px[o + 3] = 255;
      }
    }
    var off = document.createElement("canvas");
    off.width = N; off.height = N;
    off.getContext("2d").putImageData(img, 0, 0);
    decoded[key] = off;
    return off;
  }
  function drawLocalMap(si, local) {
    var s = sorties[si];
    lmCtx.fillStyle = "#eee";
    lmCtx.fillRect(0, 0, lmCanvas.width, lmCanvas.height);
    if (!s.maps.length) {
      state.mapIndex = -1;
      lmCaption.textContent = D.kind === "mission" ? "no replan in this sortie: no local map kept" :
        "episode.json keeps no local maps";
      if (map.hasLayer(droneLayer)) { footprint.setLatLngs([[0, 0], [0, 0], [0, 0]]); }
      return;
    }
    var times = s.maps.map(function (m) { return m.t; });
    var k = bisect(times, local);
    if (k < 0) { k = 0; } else if (k < times.length - 1 && times[k + 1] - local < local - times[k]) { k++; }
    var m = s.maps[k];
    state.mapIndex = k;
    lmCtx.imageSmoothingEnabled = false;
    lmCtx.drawImage(mapImage(si + ":" + k, m.c), 0, 0, lmCanvas.width, lmCanvas.height);
    if (m.r.length > 1) {  // the route flown from this map, in its cells (row left, col forward)
      lmCtx.strokeStyle = "#000"; lmCtx.lineWidth = 2; lmCtx.beginPath();
      m.r.forEach(function (p, j) {
        var x = (N - p[0]) * scale, y = (N - p[1]) * scale;
        if (j) { lmCtx.lineTo(x, y); } else { lmCtx.moveTo(x, y); }
      });
      lmCtx.stroke();
    }
    lmCtx.fillStyle = "#fff"; lmCtx.strokeStyle = "#000"; lmCtx.lineWidth = 1.5;
    lmCtx.beginPath(); lmCtx.arc(N / 2 * scale, (N - 0.5) * scale, 4, 0, 2 * Math.PI); lmCtx.fill(); lmCtx.stroke();
    lmCaption.textContent = "drone " + s.drone + ", area " + s.area + " sortie " + s.sortie + ": replan " + (k + 1) +
      " of " + s.maps.length + " at t " + m.t.toFixed(1) + " s (forward is up; 4 x 4 m)";
    footprint.setLatLngs(m.fp);
  }

  function update() {
    var t = state.t;
    state.drawnT = t;
    timeLabel.textContent = "t " + t.toFixed(1) + " of " + endTime.toFixed(1) + " s";
    drones.forEach(function (d) {
      var at = sortieAt(d, t), s = sorties[at.i];
      var m = markers[d];
      m.setLatLng(positionAt(s, at.local));
      var sel = d === state.drone;
      m.setStyle({ fillOpacity: at.flying ? 1 : 0.35, radius: sel ? 8 : 5, weight: sel ? 3 : 1.5 });
    });
    var cur = sortieAt(state.drone, t);
    state.sortie = cur.i;
    var s = sorties[cur.i];
    byId("drone-state").textContent = cur.flying ? "flying area " + s.area + " (sortie " + s.sortie + ")" :
      (cur.local < 0 ? "waiting" : "landed (" + s.end + ")");
    drawLocalMap(cur.i, Math.max(0, Math.min(cur.local, s.duration)));
    if (highlighted !== state.drone) {  // restyle the paths only when the selection changes
      highlighted = state.drone;
      flownLines.forEach(function (line, i) {
        line.setStyle({ weight: sorties[i].drone === highlighted ? 3.5 : 2 });
      });
    }
  }
  var highlighted = null;
  var pending = false;
  function schedule() {
    if (pending) { return; }
    pending = true;
    requestAnimationFrame(function () { pending = false; update(); });
  }
  function setTime(t) {
    state.t = Math.max(0, Math.min(endTime, Number(t) || 0));
    slider.value = String(state.t);
    schedule();
  }
  function selectDrone(d) {
    state.drone = d;
    droneSelect.value = String(d);
    schedule();
  }
  slider.addEventListener("input", function () { state.t = Number(slider.value); schedule(); });
  droneSelect.addEventListener("change", function () { selectDrone(Number(droneSelect.value)); });

  var playing = null, playBtn = byId("play");
  playBtn.addEventListener("click", function () {
    if (playing) { cancelAnimationFrame(playing); playing = null; playBtn.textContent = "\u25b6"; return; }
    if (state.t >= endTime) { setTime(0); }
    var last = performance.now();
    playBtn.textContent = "\u275a\u275a";
    function step(now) {
      var speed = Number(byId("speed").value) || 10;
      setTime(state.t + (now - last) / 1000 * speed);
      last = now;
      if (state.t >= endTime) { playing = null; playBtn.textContent = "\u25b6"; return; }
      playing = requestAnimationFrame(step);
    }
    playing = requestAnimationFrame(step);
  });

  // --- layer switcher, panel ---------------------------------------------------------------------
  Object.keys(layers).forEach(function (name) {
    if (name !== "Detections") { layers[name].addTo(map); }
  });
  var control = L.control.layers(null, layers, { collapsed: false, position: "topright" }).addTo(map);
  byId("layers").appendChild(control.getContainer());  // in the panel, off the field

  byId("title").textContent = D.title;
  byId("subtitle").textContent = (D.kind === "mission" ? "mission" : "flown episode") + " · " + D.folder +
    (D.geo ? " · WGS84" : " · local metres");
  var table = byId("report-table");
  D.report.forEach(function (r) {
    var tr = el("tr");
    tr.appendChild(el("td", null, r[0]));
    tr.appendChild(el("td", null, r[1]));
    table.appendChild(tr);
  });
  D.warnings.forEach(function (w) { byId("warnings").appendChild(el("li", null, "warning: " + w)); });
  D.notes.forEach(function (n) { byId("notes-list").appendChild(el("li", null, n)); });
  var legend = byId("localmap-legend");
  D.classLabels.forEach(function (label, i) {
    var li = el("li"), sw = el("span");
    sw.style.background = D.classColors[i];
    li.appendChild(sw);
    li.appendChild(document.createTextNode(label));
    legend.appendChild(li);
  });
  if (!sorties.some(function (s) { return s.maps.length; })) {  // a flown episode keeps none
    lmCanvas.style.display = "none";
    legend.style.display = "none";
  }
  droneSelect.value = String(state.drone);
  update();

  window.vinescoutViewer = {
    data: D, map: map, layers: layers, state: state, setTime: setTime, selectDrone: selectDrone,
    endTime: endTime,
    dronePositions: function () {
      var out = {};
      drones.forEach(function (d) { var p = markers[d].getLatLng(); out[d] = [p.lat, p.lng]; });
      return out;
    },
    readyMs: performance.now() - t0,  // building the map from the data block
    readyAt: performance.now()  // since navigation started
  };
  document.body.setAttribute("data-ready", "1");
})();
