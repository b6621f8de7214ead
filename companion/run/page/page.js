"use strict";
// The operator's page: polls api/state (relative: it works behind a proxy at a sub-path)
// and draws it with SVG. No library, nothing fetched but the state.
(function () {
  const POLL_MS = 250;
  const STALE_MS = 3000; // no new document for this long: the page says so
  const SVG = "http://www.w3.org/2000/svg";
  const last = location.pathname.split("/").pop();
  // at ".../selos" (no trailing slash) a relative "api/state" would leave the sub-path
  const base = last === "" || last.endsWith(".html") ? "" : last + "/";
  let lastSeq = -1;
  let lastNew = 0;

  const $ = (id) => document.getElementById(id);
  const fmt = (v, digits, sign) => {
    if (v === null || v === undefined || !isFinite(v)) return "–";
    const s = Number(v).toFixed(digits);
    return sign && v >= 0 ? "+" + s : s;
  };
  const deg = (rad) => (rad === null || rad === undefined ? null : ((rad * 180) / Math.PI + 360) % 360);
  const fmtDeg = (rad) => { const d = deg(rad); return d === null ? "–" : d.toFixed(0).padStart(3, "0") + "°"; };
  function fmtDuration(s) {
    if (s === null || s === undefined || !isFinite(s)) return "–";
    s = Math.max(0, Math.round(s));
    if (s < 60) return s + " s";
    if (s < 3600) return Math.floor(s / 60) + " min " + String(s % 60).padStart(2, "0") + " s";
    return Math.floor(s / 3600) + " h " + String(Math.floor((s % 3600) / 60)).padStart(2, "0") + " min";
  }
  function el(tag, attrs, parent, text) {
    const e = document.createElementNS(SVG, tag);
    for (const k in attrs) e.setAttribute(k, attrs[k]);
    if (text !== undefined) e.textContent = text;
    if (parent) parent.appendChild(e);
    return e;
  }
  function niceStep(span, count) {
    const raw = span / Math.max(1, count);
    const p = Math.pow(10, Math.floor(Math.log10(raw)));
    const m = raw / p;
    return (m < 1.5 ? 1 : m < 3.5 ? 2 : m < 7.5 ? 5 : 10) * p;
  }

  // --- plan view -----------------------------------------------------------------------
  function drawPlan(s) {
    const svg = $("plan");
    svg.replaceChildren();
    const W = 760, H = 560, L = 62, R = 14, T = 14, B = 46;
    const pts = [];
    const wps = s.mission ? s.mission.waypoints : [];
    const route = s.mission ? s.mission.route : [];
    const track = s.track || [];
    wps.forEach((p) => pts.push(p));
    route.forEach((p) => pts.push(p));
    track.forEach((p) => pts.push([p[1], p[2]]));
    if (s.vehicle && s.vehicle.north_m !== null) pts.push([s.vehicle.north_m, s.vehicle.east_m]);
    if (!pts.length) {
      el("text", { x: W / 2, y: H / 2, "text-anchor": "middle", class: "label" }, svg,
        "waiting for the mission and the vehicle's position");
      return 0;
    }
    let n0 = Infinity, n1 = -Infinity, e0 = Infinity, e1 = -Infinity;
    for (const [n, e] of pts) { n0 = Math.min(n0, n); n1 = Math.max(n1, n); e0 = Math.min(e0, e); e1 = Math.max(e1, e); }
    const pad = Math.max(2, 0.08 * Math.max(n1 - n0, e1 - e0));
    n0 -= pad; n1 += pad; e0 -= pad; e1 += pad;
    const scale = Math.min((W - L - R) / (e1 - e0), (H - T - B) / (n1 - n0)); // px per m, both axes
    const cx = (L + W - R) / 2, cy = (T + H - B) / 2, ce = (e0 + e1) / 2, cn = (n0 + n1) / 2;
    const X = (e) => cx + (e - ce) * scale;
    const Y = (n) => cy - (n - cn) * scale;
    const eMin = ce - (cx - L) / scale, eMax = ce + (W - R - cx) / scale;
    const nMin = cn - (H - B - cy) / scale, nMax = cn + (cy - T) / scale;
    const step = niceStep(Math.max(eMax - eMin, nMax - nMin), 8);
    const grid = el("g", { class: "grid" }, svg);
    const axis = el("g", { class: "axis" }, svg);
    for (let e = Math.ceil(eMin / step) * step; e <= eMax; e += step) {
      el("line", { x1: X(e), x2: X(e), y1: T, y2: H - B }, grid);
      el("text", { x: X(e), y: H - B + 16, "text-anchor": "middle" }, axis, +e.toFixed(6));
    }
    for (let n = Math.ceil(nMin / step) * step; n <= nMax; n += step) {
      el("line", { x1: L, x2: W - R, y1: Y(n), y2: Y(n) }, grid);
      el("text", { x: L - 6, y: Y(n) + 4, "text-anchor": "end" }, axis, +n.toFixed(6));
    }
    el("text", { x: (L + W - R) / 2, y: H - 8, "text-anchor": "middle", class: "label" }, svg, "east (m)");
    el("text", { x: 14, y: (T + H - B) / 2, "text-anchor": "middle", class: "label",
      transform: `rotate(-90 14 ${(T + H - B) / 2})` }, svg, "north (m)");
    const line = (p) => p.map(([n, e]) => `${X(e).toFixed(1)},${Y(n).toFixed(1)}`).join(" ");
    if (wps.length) el("polyline", { points: line(wps), fill: "none", stroke: "var(--mission)",
      "stroke-width": 2, "stroke-dasharray": "7 5" }, svg);
    if (route.length) el("polyline", { points: line(route), fill: "none", stroke: "var(--route)",
      "stroke-width": 2.5, opacity: 0.9 }, svg);
    if (track.length) el("polyline", { id: "track-line", points: line(track.map((p) => [p[1], p[2]])),
      fill: "none", stroke: "var(--track)", "stroke-width": 2.5, "stroke-linejoin": "round" }, svg);
    const target = s.status && s.status.waypoint ? s.status.waypoint - 1 : -1;
    wps.forEach(([n, e], i) => {
      const active = i === target && s.status.phase === "engaged";
      el("circle", { cx: X(e), cy: Y(n), r: active ? 8 : 6, fill: active ? "var(--route)" : "#0b1826",
        stroke: active ? "#fff" : "var(--mission)", "stroke-width": 2 }, svg);
      el("text", { x: X(e) + 10, y: Y(n) - 9, fill: "var(--text)", "font-size": 13, "font-weight": 600 },
        svg, "WP " + (i + 1));
    });
    const v = s.vehicle;
    if (v && v.north_m !== null) {
      const g = el("g", { transform: `translate(${X(v.east_m)},${Y(v.north_m)}) rotate(${deg(v.yaw_rad) || 0})` }, svg);
      el("path", { d: "M0,-15 L9,10 L0,5 L-9,10 Z", fill: "var(--vehicle)", stroke: "#0b1826", "stroke-width": 1.5 }, g);
    }
    drawCompass(svg, s.current, W - R - 70, T + 62);
    return track.length;
  }

  function drawCompass(svg, c, x, y) {
    const g = el("g", { transform: `translate(${x},${y})` }, svg);
    el("circle", { r: 44, fill: "#0b1826", stroke: "var(--line)", "stroke-width": 1.5, opacity: 0.92 }, g);
    el("text", { y: -31, "text-anchor": "middle", class: "label" }, g, "N");
    if (c && c.speed_m_s !== null) {
      arrow(g, c.direction_rad, 34, c.valid ? "var(--current)" : "var(--muted)");
      el("text", { y: 62, "text-anchor": "middle", fill: "var(--current)", "font-size": 13, "font-weight": 600 },
        g, `current ${fmt(c.speed_m_s, 2)} m/s`);
    }
  }
  function arrow(parent, rad, len, color) {
    const g = el("g", { transform: `rotate(${deg(rad) || 0})` }, parent);
    el("line", { x1: 0, y1: len * 0.55, x2: 0, y2: -len * 0.6, stroke: color, "stroke-width": 4, "stroke-linecap": "round" }, g);
    el("path", { d: `M0,${-len} L${len * 0.28},${-len * 0.5} L${-len * 0.28},${-len * 0.5} Z`, fill: color }, g);
  }

  // --- cross-track error over time ---------------------------------------------------------
  function drawXte(s) {
    const svg = $("xte-chart");
    svg.replaceChildren();
    const W = 760, H = 230, L = 62, R = 14, T = 12, B = 40;
    const pts = (s.track || []).filter((p) => p[3] !== null);
    el("text", { x: (L + W - R) / 2, y: H - 6, "text-anchor": "middle", class: "label" }, svg, "vehicle time (s)");
    el("text", { x: 14, y: (T + H - B) / 2, "text-anchor": "middle", class: "label",
      transform: `rotate(-90 14 ${(T + H - B) / 2})` }, svg, "cross-track error (m)");
    if (pts.length < 2) {
      el("text", { x: (L + W - R) / 2, y: (T + H - B) / 2, "text-anchor": "middle", class: "label" }, svg,
        "drawn while the mission is followed");
      return;
    }
    const t0 = pts[0][0], t1 = Math.max(pts[pts.length - 1][0], t0 + 1);
    let ymax = 0.5;
    for (const p of pts) ymax = Math.max(ymax, Math.abs(p[3]));
    const ystep = niceStep(2 * ymax, 4);
    ymax = Math.ceil(ymax / ystep) * ystep;
    const X = (t) => L + ((t - t0) / (t1 - t0)) * (W - L - R);
    const Y = (y) => T + ((ymax - y) / (2 * ymax)) * (H - T - B);
    const grid = el("g", { class: "grid" }, svg), axis = el("g", { class: "axis" }, svg);
    for (let y = -ymax; y <= ymax + 1e-9; y += ystep) {
      el("line", { x1: L, x2: W - R, y1: Y(y), y2: Y(y) }, grid);
      const label = Math.abs(y) < ystep / 2 ? "0" : fmt(y, ystep < 1 ? 1 : 0, true);
      el("text", { x: L - 6, y: Y(y) + 4, "text-anchor": "end" }, axis, label);
    }
    const tstep = niceStep(t1 - t0, 8);
    for (let t = Math.ceil(t0 / tstep) * tstep; t <= t1; t += tstep) {
      el("line", { x1: X(t), x2: X(t), y1: T, y2: H - B }, grid);
      el("text", { x: X(t), y: H - B + 16, "text-anchor": "middle" }, axis, +t.toFixed(6));
    }
    el("line", { x1: L, x2: W - R, y1: Y(0), y2: Y(0), stroke: "var(--muted)", "stroke-width": 1.5 }, svg);
    el("polyline", { points: pts.map((p) => `${X(p[0]).toFixed(1)},${Y(p[3]).toFixed(1)}`).join(" "),
      fill: "none", stroke: "var(--track)", "stroke-width": 2 }, svg);
  }

  // --- figures and tables -----------------------------------------------------------------
  function setText(id, text) { $(id).textContent = text; }
  function figures(s) {
    const st = s.status || {};
    const engaged = st.phase === "engaged";
    const phase = $("phase");
    phase.textContent = (st.phase || "–").replace("_", " ");
    phase.className = "pill phase-" + (st.phase || "none");
    setText("time", s.t_s === null || s.t_s === undefined ? "–" : fmt(s.t_s, 1) + " s");
    const ap = s.autopilot;
    setText("autopilot", ap ? `${ap.system_id} · ${ap.mode}${ap.armed ? " · armed" : ""}${ap.lost ? " · LOST" : ""}` : "not heard");
    if (st.waypoint) {
      setText("leg", `to WP ${st.waypoint} of ${st.waypoints}`);
      setText("leg-sub", s.leg === null ? "not steering" : `route leg ${s.leg}`);
    } else {
      setText("leg", "–"); setText("leg-sub", "no mission");
    }
    setText("xte", fmt(st.cross_track_m, 2, true));
    setText("dtg-leg", fmt(st.dtg_leg_m, 1));
    setText("dtg-mission", fmt(st.dtg_mission_m, 1));
    const blocked = engaged && st.dtg_leg_m !== null && st.eta_leg_s === null;
    setText("eta-leg", blocked ? "not reachable" : fmtDuration(st.eta_leg_s));
    setText("eta-mission", engaged && st.dtg_mission_m !== null && st.eta_mission_s === null
      ? "not reachable" : fmtDuration(st.eta_mission_s));
    const v = s.vehicle;
    setText("speed", v ? fmt(v.speed_m_s, 2) : "–");
    setText("heading", v ? fmtDeg(v.yaw_rad) : "–");
    const cmd = s.command;
    setText("surge-cmd", cmd ? fmt(cmd.surge_cmd_m_s, 2) : "–");
    setText("heading-cmd", cmd ? fmtDeg(cmd.heading_cmd_rad) : "–");
    setText("course-cmd", cmd ? fmtDeg(cmd.course_cmd_rad) : "–");
    setText("sideslip", cmd && cmd.sideslip_rad !== null ? fmt((cmd.sideslip_rad * 180) / Math.PI, 1) + "°" : "–");
    setText("lookahead", cmd ? fmt(cmd.lookahead_m, 2) : "–");
    setText("depth", v ? fmt(v.down_m, 2) : "–");
    const c = s.current;
    setText("current-speed", c ? fmt(c.speed_m_s, 2) : "–");
    setText("current-dir", c ? fmtDeg(c.direction_rad) : "–");
    setText("current-valid", c ? (c.valid ? "valid (" + c.source + ")" : "not yet observed") : "–");
    const a = $("current-arrow");
    a.replaceChildren();
    if (c && c.speed_m_s !== null) arrow(a, c.direction_rad, 17, c.valid ? "var(--current)" : "var(--muted)");
  }
  function rows(tbody, list) {
    tbody.replaceChildren();
    for (const cells of list) {
      const tr = document.createElement("tr");
      for (const [text, cls] of cells) {
        const td = document.createElement("td");
        td.textContent = text;
        if (cls) td.className = cls;
        tr.appendChild(td);
      }
      tbody.appendChild(tr);
    }
  }
  const show = (v) => (v === null || v === undefined ? "–" : typeof v === "number" ? String(+v.toFixed(4)) : String(v));
  function tables(s) {
    const su = s.setup;
    const list = [];
    if (su) {
      list.push([["decided", ""], [su.decided ? "yes" : "waiting for the autopilot's parameters", ""]]);
      list.push([["velocity setpoint", ""], [show(su.velocity_setpoint), ""]]);
      list.push([["crab source", ""], [show(su.crab_source), ""]]);
      list.push([["VFR_HUD airspeed", ""], [show(su.airspeed), ""]]);
      if (su.text) list.push([["why", ""], [su.text, ""]]);
      list.push([["auto keys", ""], [su.auto_keys.join(", ") || "none", ""]]);
      for (const d of su.derived) {
        list.push([[d.name, ""], [`${d.value === null ? "none derived" : show(d.value)}  (${d.key})`, ""]]);
      }
      for (const k of Object.keys(su.autopilot_params)) list.push([[k, ""], [show(su.autopilot_params[k]) + "  (read)", ""]]);
    }
    if (s.guidance) {
      const g = s.guidance;
      list.push([["steering by", ""], [`${g.law}, ${g.velocity_setpoint}, crab ${g.crab_source}, ${show(g.speed_m_s)} m/s`, ""]]);
    }
    rows($("setup").tBodies[0], list);
    rows($("params").tBodies[0], (s.parameters || []).map((p) => [[p.name, ""], [p.key, ""], [show(p.value), "num"], [p.unit.replace("^2", "²"), ""]]));
    const ol = $("events");
    ol.replaceChildren();
    for (const [t, level, text] of (s.events || []).slice().reverse()) {
      const li = document.createElement("li");
      const span = document.createElement("span");
      span.className = "t"; span.textContent = fmt(t, 1) + " s";
      li.appendChild(span); li.appendChild(document.createTextNode(text)); li.className = level;
      ol.appendChild(li);
    }
  }

  function render(s) {
    const drawn = drawPlan(s);
    drawXte(s);
    figures(s);
    tables(s);
    const d = document.body.dataset;
    d.seq = s.seq;
    d.t = s.t_s === null || s.t_s === undefined ? "" : s.t_s;
    d.sampleT = s.command ? s.command.t_s : "";
    d.trackPoints = drawn;
  }
  function linkState(text, cls) { const l = $("link"); l.textContent = text; l.className = "pill " + cls; }
  async function poll() {
    try {
      const r = await fetch(base + "api/state", { cache: "no-store" });
      if (!r.ok) throw new Error("HTTP " + r.status);
      const s = await r.json();
      if (s.seq !== lastSeq) {
        lastSeq = s.seq; lastNew = Date.now();
        render(s);
      }
      const stale = s.status && s.status.stale;
      if (Date.now() - lastNew > STALE_MS) linkState("no update", "pill-off");
      else if (stale) linkState("telemetry stale", "pill-stale");
      else linkState(s.seq ? "live" : "starting", s.seq ? "pill-live" : "pill-stale");
    } catch (err) {
      linkState("companion unreachable", "pill-off");
    }
    setTimeout(poll, POLL_MS);
  }
  poll();
})();
