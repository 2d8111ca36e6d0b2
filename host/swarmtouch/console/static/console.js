// SwarmTouch operator console: draws each snapshot from /ws and sends Land all / Emergency stop.
// Plain JS, SVG and canvas; nothing from the network but this server.
"use strict";
(function () {
  const SVGNS = "http://www.w3.org/2000/svg";
  const token = new URLSearchParams(location.search).get("token") || "";
  const COLOURS = ["#0969da", "#1a7f37", "#bc4c00", "#8250df", "#bf3989", "#116329", "#953800", "#0550ae"];
  const LEVEL_FILL = ["#d0d7de", "#fbca04", "#fb8500", "#cf222e"];
  const HOLD_MS = 1000;
  const CHART_S = 20;
  const state = { layout: null, ws: null, history: [], stats: { received: 0, draws: 0, latency_ms: [], replies: [], land_unix_ms: null }, cmdId: 0 };
  window.swarmtouchConsole = state;  // for tests and the bench

  const $ = (id) => document.getElementById(id);
  function el(tag, attrs, parent) {
    const e = document.createElementNS(SVGNS, tag);
    for (const k in attrs) e.setAttribute(k, attrs[k]);
    if (parent) parent.appendChild(e);
    return e;
  }
  // Only what changed is written: an unchanged attribute or text still costs the browser a
  // style and layout pass, and the page's CPU is what competes with the loop on a shared machine.
  function attr(e, k, v) { v = String(v); if (e.getAttribute(k) !== v) e.setAttribute(k, v); }
  function text(e, v) { if (e.textContent !== v) e.textContent = v; }
  function say(text, refused) {
    const m = $("message");
    m.textContent = text;
    m.className = refused ? "refused" : "";
  }

  // ------------------------------------------------------------------ views
  function viewMap(svg, axes, lo, hi) {
    const vb = svg.viewBox.baseVal, pad = 14;
    const sx = (vb.width - 2 * pad) / (hi[axes[0]] - lo[axes[0]]);
    const sy = (vb.height - 2 * pad) / (hi[axes[1]] - lo[axes[1]]);
    const s = Math.min(sx, sy);
    return {
      x: (p) => pad + (p[axes[0]] - lo[axes[0]]) * s,
      y: (p) => vb.height - pad - (p[axes[1]] - lo[axes[1]]) * s,
      s: s,
    };
  }

  function buildView(svg, axes) {
    const L = state.layout;
    svg.innerHTML = "";
    const m = viewMap(svg, axes, L.geofence_min_m, L.geofence_max_m);
    const lo = L.geofence_min_m, hi = L.geofence_max_m;
    el("rect", { x: m.x(lo), y: m.y(hi), width: m.x(hi) - m.x(lo), height: m.y(lo) - m.y(hi),
                 fill: "none", stroke: "#8c959f", "stroke-dasharray": "6 4", class: "geofence" }, svg);
    const g = { map: m, axes: axes, obstacles: el("g", {}, svg), links: el("g", {}, svg), goals: el("g", {}, svg),
                drones: el("g", {}, svg), hand: el("g", {}, svg) };
    // All the impedance links in one path: one attribute to write per snapshot instead of 20.
    g.linkPath = el("path", { stroke: "#8c959f", "stroke-width": 1.5, fill: "none", class: "links" }, g.links);
    g.goalMarks = L.drones.map((n, i) => el("circle", { r: 5, fill: "none", stroke: COLOURS[i % COLOURS.length],
                                                        "stroke-dasharray": "2 2", class: "goal" }, g.goals));
    g.droneMarks = L.drones.map((n, i) => {
      const grp = el("g", { class: "drone", "data-name": n, "data-index": i }, g.drones);
      el("circle", { r: 7, fill: COLOURS[i % COLOURS.length], stroke: "#fff", "stroke-width": 1.5 }, grp);
      const t = el("text", { x: 9, y: -8, "font-size": 11, fill: "#1b1f24" }, grp);
      t.textContent = n;
      return grp;
    });
    g.handMark = el("polygon", { points: star(9), fill: "gold", stroke: "#1b1f24", class: "hand", visibility: "hidden" }, g.hand);
    g.handArrow = el("line", { stroke: "#bc4c00", "stroke-width": 2.5, "marker-end": "", class: "hand-velocity" }, g.hand);
    g.obstacleMarks = {};
    return g;
  }

  function star(r) {
    const pts = [];
    for (let k = 0; k < 10; k++) {
      const a = Math.PI / 2 + k * Math.PI / 5, rr = k % 2 ? r * 0.45 : r;
      pts.push((rr * Math.cos(a)).toFixed(1) + "," + (-rr * Math.sin(a)).toFixed(1));
    }
    return pts.join(" ");
  }

  function drawView(g, snap) {
    const m = g.map, top = g.axes[1] === 1;  // only the top view carries the marks' data (for tests)
    const pos = snap.drones.map((d) => d.pos_m);
    snap.drones.forEach((d, i) => {
      const mark = g.droneMarks[i];
      if (d.pos_m) {
        const x = m.x(d.pos_m).toFixed(1), y = m.y(d.pos_m).toFixed(1);
        attr(mark, "transform", `translate(${x},${y})`);
        if (top) { attr(mark, "data-x", x); attr(mark, "data-y", y); attr(mark, "data-pos-m", d.pos_m.join(",")); }
        attr(mark, "visibility", "visible");
      } else {
        attr(mark, "visibility", "hidden");
        if (top) attr(mark, "data-pos-m", "");
      }
      attr(mark, "opacity", d.tracked && d.link === "up" ? 1 : 0.35);
      const goal = g.goalMarks[i];
      if (d.goal_m) {
        attr(goal, "cx", m.x(d.goal_m).toFixed(1)); attr(goal, "cy", m.y(d.goal_m).toFixed(1));
        attr(goal, "visibility", "visible");
      } else attr(goal, "visibility", "hidden");
    });
    const hand = snap.hand && snap.hand.pos_m;
    let d = "";
    for (const [a, b] of state.layout.links) {  // parent -1: the hand
      const pa = a < 0 ? hand : pos[a], pb = pos[b];
      if (pa && pb) d += `M${m.x(pa).toFixed(1)} ${m.y(pa).toFixed(1)}L${m.x(pb).toFixed(1)} ${m.y(pb).toFixed(1)}`;
    }
    attr(g.linkPath, "d", d);
    if (hand) {
      attr(g.handMark, "transform", `translate(${m.x(hand).toFixed(1)},${m.y(hand).toFixed(1)})`);
      attr(g.handMark, "visibility", "visible");
      attr(g.handMark, "opacity", snap.hand.tracked ? 1 : 0.35);
      const v = snap.hand.vel_mps;
      if (v) {
        const tip = hand.map((p, k) => p + 0.5 * v[k]);  // 0.5 s ahead
        attr(g.handArrow, "x1", m.x(hand)); attr(g.handArrow, "y1", m.y(hand));
        attr(g.handArrow, "x2", m.x(tip)); attr(g.handArrow, "y2", m.y(tip));
        attr(g.handArrow, "visibility", "visible");
      } else attr(g.handArrow, "visibility", "hidden");
    } else {
      attr(g.handMark, "visibility", "hidden");
      attr(g.handArrow, "visibility", "hidden");
    }
    for (const o of state.layout.obstacles) {
      const c = (snap.obstacles_m && snap.obstacles_m[o.body]) || o.center_m;
      if (!c) continue;
      let mark = g.obstacleMarks[o.name];
      if (!mark) {
        mark = g.obstacleMarks[o.name] = el(g.axes[1] === 1 ? "circle" : "rect",
          { fill: "#d0d7de", "fill-opacity": 0.6, stroke: "#57606a", class: "obstacle", "data-name": o.name }, g.obstacles);
      }
      const r = o.radius_m * m.s;
      if (g.axes[1] === 1) {
        attr(mark, "cx", m.x(c)); attr(mark, "cy", m.y(c)); attr(mark, "r", r);
      } else {
        const top = [c[0], c[1], o.height_m || state.layout.geofence_max_m[2]];
        attr(mark, "x", m.x(c) - r); attr(mark, "width", 2 * r);
        const floor = [0, 0, Math.max(0, state.layout.geofence_min_m[2])];
        attr(mark, "y", m.y(top)); attr(mark, "height", Math.max(0, m.y(floor) - m.y(top)));
      }
    }
  }

  // ------------------------------------------------------------------ glove
  const FINGERS = [  // right hand, palm down, seen from above: thumb .. little
    { name: "thumb", x: 36, y: 84, w: 17, h: 48, rot: -48 },
    { name: "index", x: 50, y: 20, w: 17, h: 62, rot: -6 },
    { name: "middle", x: 74, y: 10, w: 17, h: 70, rot: 0 },
    { name: "ring", x: 98, y: 18, w: 16, h: 64, rot: 6 },
    { name: "little", x: 120, y: 40, w: 14, h: 50, rot: 14 },
  ];
  let tips = null;
  function buildGlove() {
    const svg = $("glove");
    el("rect", { x: 44, y: 74, width: 94, height: 84, rx: 22, fill: "#f6f8fa", stroke: "#57606a", "stroke-width": 2 }, svg);
    tips = FINGERS.map((f, i) => {
      const cx = f.x + f.w / 2, cy = f.y + f.h;
      const g = el("g", { transform: `rotate(${f.rot} ${cx} ${cy})` }, svg);
      el("rect", { x: f.x, y: f.y, width: f.w, height: f.h + 6, rx: f.w / 2, fill: "#f6f8fa", stroke: "#57606a", "stroke-width": 2 }, g);
      return el("circle", { cx: cx, cy: f.y + f.w / 2, r: f.w / 2 - 1.5, fill: LEVEL_FILL[0], class: "fingertip",
                            "data-finger": f.name, "data-level": 0 }, g);
    });
  }
  function drawGlove(glove) {
    if (!glove) { text($("glove-link"), "no glove"); return; }
    text($("glove-link"), glove.link);
    $("glove-link").className = glove.link === "up" ? "up" : "down";
    text($("glove-pattern"), (glove.pattern || "–") + (glove.stopped ? " (stopped)" : ""));
    glove.levels.forEach((lv, i) => {
      attr(tips[i], "fill", LEVEL_FILL[lv] || LEVEL_FILL[0]);
      attr(tips[i], "data-level", lv);
    });
  }

  // ------------------------------------------------------------------ chart
  function drawChart() {
    const c = $("chart"), ctx = c.getContext("2d"), W = c.width, H = c.height, L = state.layout;
    ctx.clearRect(0, 0, W, H);
    const h = state.history;
    if (!h.length) return;
    const t1 = h[h.length - 1].t, t0 = t1 - CHART_S;
    let lo = -Math.max(40, L.contracted_below_pct * 2), hi = Math.max(40, L.extended_above_pct * 2);
    for (const p of h) if (p.stretch !== null) { lo = Math.min(lo, 20 * Math.floor(p.stretch / 20)); hi = Math.max(hi, 20 * Math.ceil(p.stretch / 20)); }
    const X = (t) => ((t - t0) / CHART_S) * (W - 30) + 28, Y = (v) => H - 8 - ((v - lo) / (hi - lo)) * (H - 16);
    ctx.font = "10px sans-serif"; ctx.fillStyle = "#57606a"; ctx.strokeStyle = "#eaeef2";
    for (const v of [lo, 0, hi]) { ctx.beginPath(); ctx.moveTo(28, Y(v)); ctx.lineTo(W, Y(v)); ctx.stroke(); ctx.fillText(String(v), 2, Y(v) + 3); }
    ctx.setLineDash([5, 4]); ctx.strokeStyle = "#8c959f";
    for (const v of [-L.contracted_below_pct, L.extended_above_pct]) { ctx.beginPath(); ctx.moveTo(28, Y(v)); ctx.lineTo(W, Y(v)); ctx.stroke(); }
    ctx.setLineDash([]);
    function line(key, colour, scale) {
      ctx.strokeStyle = colour; ctx.lineWidth = 1.8; ctx.beginPath();
      let pen = false;
      for (const p of h) {
        if (p.t < t0 || p[key] === null) { pen = false; continue; }
        const y = Y(Math.max(lo, Math.min(hi, p[key] * scale)));
        if (pen) ctx.lineTo(X(p.t), y); else ctx.moveTo(X(p.t), y);
        pen = true;
      }
      ctx.stroke();
    }
    line("stretch", "#0969da", 1);
    line("speed", "#bc4c00", 10);
    c.setAttribute("data-points", h.length);
  }

  // ------------------------------------------------------------------ per snapshot
  // A snapshot is drawn in the next animation frame, once: nothing runs between snapshots (no
  // free-running requestAnimationFrame), a burst of snapshots draws only the newest, and a hidden
  // tab draws nothing until it is shown. Each drawn snapshot costs headless Chromium ~5 ms of CPU
  // even for one changed text (bench/bench_console_page.py), on the machine the loop flies from.
  let views = null, lastChartMs = -Infinity, lastFaults = "", pending = null, frameAsked = false;
  const CHART_EVERY_MS = 200;  // the strip chart redraws at 5 Hz: a 20 s window needs no more
  function onSnapshot(snap) {
    state.stats.received += 1;
    if (snap.sent_unix_s) state.stats.latency_ms.push(Date.now() - snap.sent_unix_s * 1000);
    if (snap.type === "error") { say(snap.text, true); return; }
    if (state.outcome && !snap.outcome) { location.reload(); return; }  // a new run serves here: start afresh
    if (snap.layout) setLayout(snap.layout);
    if (snap.outcome) state.outcome = snap.outcome;
    if (!views) return;
    state.history.push({ t: snap.t_s, stretch: snap.formation ? snap.formation.stretch_pct : null, speed: snap.hand_speed_mps });
    while (state.history.length && state.history[0].t < snap.t_s - CHART_S) state.history.shift();
    pending = snap;
    askFrame();
  }
  function setLayout(layout) {
    if (state.layout) return;
    state.layout = layout;
    text($("run-name"), "— " + layout.name);
    views = [buildView($("top"), [0, 1]), buildView($("side"), [0, 2])];
  }
  function askFrame() {
    if (frameAsked || !pending || document.hidden) return;
    frameAsked = true;
    requestAnimationFrame(() => { frameAsked = false; const snap = pending; pending = null; if (snap) draw(snap); });
  }
  document.addEventListener("visibilitychange", askFrame);  // shown again: draw the newest at once
  function draw(snap) {
    state.stats.draws += 1;
    state.last = snap;
    const ph = $("phase");
    text(ph, snap.phase);
    attr(ph, "data-phase", snap.phase);
    text($("elapsed"), `run ${snap.t_s.toFixed(1)} s · ${snap.phase} ${snap.phase_s.toFixed(1)} s`);
    views.forEach((g) => drawView(g, snap));
    const body = $("drones").tBodies[0];
    snap.drones.forEach((d, i) => {
      let row = body.rows[i];
      if (!row) { row = body.insertRow(); for (let k = 0; k < 6; k++) row.insertCell(); attr(row, "data-name", state.layout.drones[i]); }
      const cells = [state.layout.drones[i], d.link, d.tracked ? "yes" : "NO",
                     d.vbat_v === null ? "–" : d.vbat_v.toFixed(2) + " V", d.link_phase,
                     d.pos_m ? d.pos_m[2].toFixed(2) + " m" : "–"];
      cells.forEach((v, k) => { text(row.cells[k], v); });
      if (!row.cells[0].style.color) row.cells[0].style.color = COLOURS[i % COLOURS.length];
      attr(row.cells[1], "class", d.link === "up" ? "up" : "down");
      attr(row.cells[2], "class", d.tracked ? "up" : "down");
    });
    drawGlove(snap.glove);
    if (snap.outcome) showOutcome(snap);
    const f = snap.formation;
    text($("formation-state"), f ? `${f.shape}/${f.trend} ${f.stretch_pct.toFixed(1)} %` : "–");
    if (snap.outcome || performance.now() - lastChartMs >= CHART_EVERY_MS) { lastChartMs = performance.now(); drawChart(); }
    const faultText = JSON.stringify(snap.faults || []);
    if (faultText !== lastFaults) {
      lastFaults = faultText;
      const faults = $("faults");
      faults.innerHTML = "";
      for (const line of snap.faults || []) { const li = document.createElement("li"); li.textContent = line; faults.appendChild(li); }
    }
  }

  // The run's last snapshot says how it ended: the page keeps that state, and says so.
  function showOutcome(snap) {
    state.outcome = snap.outcome;
    const o = $("outcome");
    o.hidden = false;
    o.textContent = `Run over at ${snap.t_s.toFixed(1)} s: ${snap.outcome.text} (exit code ${snap.outcome.exit_code})`;
    o.setAttribute("data-ended-by", snap.outcome.ended_by || "");
    o.setAttribute("data-completed", snap.outcome.completed);
    o.setAttribute("data-exit-code", snap.outcome.exit_code);
  }

  // ------------------------------------------------------------------ connection and commands
  function connect() {
    const ws = new WebSocket(`${location.protocol === "https:" ? "wss" : "ws"}://${location.host}/ws?token=${encodeURIComponent(token)}`);
    state.ws = ws;
    ws.onopen = () => { $("conn").textContent = "live"; $("conn").className = "up"; };
    ws.onclose = (ev) => {
      if (state.outcome || ev.reason === "run over") {  // the run ended: keep its last state on screen
        $("conn").textContent = "run over"; $("conn").className = "over";
        $("conn").title = "the page keeps the run's last state, and reconnects when a run serves here again";
        state.outcome = state.outcome || { text: "run over" };
        setTimeout(connect, 3000);
        return;
      }
      $("conn").textContent = "not connected (retrying)"; $("conn").className = "down";
      setTimeout(connect, 1000);
    };
    ws.onmessage = (ev) => {
      const msg = JSON.parse(ev.data);
      if (msg.type === "reply") { state.stats.replies.push(msg); say((msg.ok ? "" : "refused: ") + msg.text, !msg.ok); }
      else if (msg.type === "layout") setLayout(msg.layout);  // once per connection, before its snapshots
      else onSnapshot(msg);
    };
  }
  function send(cmd, extra) {
    if (!state.ws || state.ws.readyState !== WebSocket.OPEN) { say("not connected: use the terminal (Ctrl-C)", true); return; }
    state.ws.send(JSON.stringify(Object.assign({ cmd: cmd, token: token, id: ++state.cmdId }, extra || {})));
  }
  function land() { state.stats.land_unix_ms = Date.now(); say("Land all sent…"); send("land"); }
  function confirmEstop() {
    if (window.confirm("EMERGENCY STOP: cut every motor now? The drones fall. (Land all lands them.)")) send("estop", { guard: "confirmed" });
    else say("emergency stop cancelled");
  }

  // Emergency stop: hold for 1 s, or click and confirm.
  const estop = $("estop");
  let holdStart = 0, holdTimer = null, held = false;
  function holdProgress() {
    const f = Math.min(1, (performance.now() - holdStart) / HOLD_MS);
    estop.style.setProperty("--held", (f * 100).toFixed(0) + "%");
    if (f >= 1) { held = true; endHold(); say("Emergency stop sent (held 1 s)…"); send("estop", { guard: "held" }); }
    else holdTimer = requestAnimationFrame(holdProgress);
  }
  function endHold() {
    if (holdTimer) cancelAnimationFrame(holdTimer);
    holdTimer = null; estop.classList.remove("holding"); estop.style.removeProperty("--held");
  }
  estop.addEventListener("pointerdown", () => { held = false; holdStart = performance.now(); estop.classList.add("holding"); holdTimer = requestAnimationFrame(holdProgress); });
  estop.addEventListener("pointerup", endHold);
  estop.addEventListener("pointerleave", endHold);
  estop.addEventListener("click", () => { if (held) { held = false; return; } endHold(); confirmEstop(); });
  $("land").addEventListener("click", land);
  // The terminal's keys: one stop lands (Ctrl-C once); the emergency stop always asks.
  document.addEventListener("keydown", (ev) => {
    if (ev.repeat) return;
    if (ev.key === "l" || ev.key === "L" || (ev.ctrlKey && ev.key === "c" && !window.getSelection().toString())) land();
    else if (ev.key === "e" || ev.key === "E") confirmEstop();
  });

  buildGlove();
  connect();
})();
