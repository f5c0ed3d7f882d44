/* UMCI operator console: the browser side of `umci console` (docs/console.md).
 *
 * One WebSocket brings the whole fleet (`fleet`) and then what changes (`status`,
 * `image`, `order`, ...); this script keeps that state, draws it, and turns the
 * operator's clicks, keys and gamepad into `command`, `sticks` and `take_control`
 * messages. Plain ES2020, no framework, no build step, nothing from the internet:
 * a ship at sea has none.
 *
 * Everything a message holds came from someone's Zenoh samples: any field may be
 * missing or null, and text is only ever put into the page as text (never HTML).
 */
"use strict";

(() => {
  // ---------------------------------------------------------------- constants

  const RECONNECT_MS = 1000;
  const AGE_TICK_MS = 250;
  const PAD_POLL_MS = 50;
  /** Sticks go at most this often while they change... */
  const STICKS_MIN_GAP_MS = 100;
  /** ...and at least this often while the deadman is held (the server paces them). */
  const STICKS_KEEPALIVE_MS = 500;
  const DEADZONE = 0.08;
  /** A press that moves less than this is a click, not a drag. */
  const CLICK_SLOP_PX = 4;
  /** A mouse rectangle smaller than this on screen is a stray click, not an ROI. */
  const ROI_MIN_PX = 3;
  const ALERTS_KEPT = 200;
  const STRIP_KEPT = 6;
  const TRACK_KEPT = 300;
  const TRACK_STEP_M = 0.05;
  const ORDERS_KEPT = 50;
  const REPLY_TIMEOUT_MS = 30000;
  const FLEET_FALLBACK_MS = 3000;
  const DEFAULT_BUDGET = 2000;
  const DEFAULT_SHIFT = 4;
  const RUNNING = new Set(["queued", "sent", "accepted"]);
  const MEDIA = new Set(["acoustic", "rf", "optical"]);
  const LEVELS = new Set(["info", "warning", "error"]);
  const NEUTRAL = Object.freeze({ x: 0, y: 0, z: 0, r: 0 });
  const SVG_NS = "http://www.w3.org/2000/svg";
  /** Keyboard teleop (only while Space, the deadman, is held): code -> [axis, sign]. */
  const KEY_AXES = {
    KeyW: ["x", 1], KeyS: ["x", -1],
    KeyA: ["y", -1], KeyD: ["y", 1],
    KeyR: ["z", 1], KeyF: ["z", -1],
    KeyQ: ["r", -1], KeyE: ["r", 1],
  };

  const TOKEN = new URLSearchParams(location.search).get("token");

  // ---------------------------------------------------------------- helpers

  const $ = (selector) => document.querySelector(selector);
  const isObj = (v) => v !== null && typeof v === "object" && !Array.isArray(v);
  const num = (v) => (typeof v === "number" && Number.isFinite(v) ? v : null);
  const clamp = (v, lo, hi) => Math.min(hi, Math.max(lo, v));
  const fixed = (v, digits) => (num(v) === null ? "—" : v.toFixed(digits));
  const yesNo = (v) => (v === true ? "yes" : v === false ? "no" : "—");
  const text = (v) => (v === null || v === undefined ? "" : String(v));

  /** A DOM node with attributes (`text`, `on<event>`, anything else as an attribute). */
  function build(node, attrs, children) {
    for (const [key, value] of Object.entries(attrs || {})) {
      if (value === null || value === undefined || value === false) continue;
      if (key === "text") node.textContent = String(value);
      else if (key.startsWith("on")) node.addEventListener(key.slice(2), value);
      else node.setAttribute(key, value === true ? "" : String(value));
    }
    for (const child of children.flat()) {
      if (child === null || child === undefined || child === false) continue;
      node.append(child instanceof Node ? child : String(child));
    }
    return node;
  }
  const el = (tag, attrs, ...kids) => build(document.createElement(tag), attrs, kids);
  const svgEl = (tag, attrs, ...kids) => build(document.createElementNS(SVG_NS, tag), attrs, kids);

  /** The server's clock now (ages are differences of server times). */
  const serverNow = () => Date.now() / 1000 - app.offset;

  /** A server time as the browser's wall clock, hh:mm:ss. */
  function clockText(t) {
    const v = num(t);
    if (v === null) return "—";
    const d = new Date((v + app.offset) * 1000);
    return [d.getHours(), d.getMinutes(), d.getSeconds()]
      .map((n) => String(n).padStart(2, "0")).join(":");
  }

  /** A figure for a compact display: integers as they are, others to 3 digits. */
  function figure(v) {
    if (Number.isInteger(v)) return String(v);
    return Math.abs(v) >= 100 ? v.toFixed(0) : String(Number(v.toPrecision(3)));
  }

  /** Only a data: image URL may become an <img> source. */
  const safeImage = (url) => (typeof url === "string" && url.startsWith("data:image/") ? url : null);

  // ---------------------------------------------------------------- state

  const app = {
    state: normalizeFleet({}),
    client: null,
    selected: null,
    offset: 0, // Date.now()/1000 - server_time
    ws: null,
    everConnected: false,
    haveFleet: false,
    pending: new Map(), // command id -> {resolve, timer}
    nextId: 1,
    requestedRoi: new Map(), // ROV -> {roi, sequence}: the last ROI this page asked for
    notice: null, // {rov, text}: the last "another console took control" notice
    gotoPreview: null, // {north, east} while the go-to panel is open
  };

  function normalizeFleet(fleet) {
    const st = isObj(fleet) ? fleet : {};
    st.swarm = typeof st.swarm === "string" ? st.swarm : "";
    st.operator = isObj(st.operator) ? st.operator : null;
    st.links = Array.isArray(st.links) ? st.links.filter(isObj) : [];
    const rovs = {};
    if (Array.isArray(st.rovs)) {
      for (const r of st.rovs) if (isObj(r) && typeof r.name === "string") rovs[r.name] = r;
    } else if (isObj(st.rovs)) {
      for (const [name, r] of Object.entries(st.rovs)) if (isObj(r)) rovs[name] = r;
    }
    for (const [name, r] of Object.entries(rovs)) normalizeRov(r, name);
    st.rovs = rovs;
    st.alerts = Array.isArray(st.alerts) ? st.alerts.filter(isObj).slice(-ALERTS_KEPT) : [];
    return st;
  }

  function normalizeRov(rov, name) {
    rov.name = name;
    rov.status = isObj(rov.status) ? rov.status : null;
    rov.image = isObj(rov.image) ? rov.image : null;
    rov.orders = (Array.isArray(rov.orders) ? rov.orders : isObj(rov.orders) ? Object.values(rov.orders) : [])
      .filter(isObj).sort(newestFirst);
    rov.track = Array.isArray(rov.track) ? rov.track : [];
    rov.strip = Array.isArray(rov.strip) ? rov.strip.filter(isObj) : [];
    rov.sticks = normalizeSticks(rov.sticks);
    return rov;
  }

  /** Sticks as {x, y, z, r, sent}, whether given flat or as {sticks, sent}. */
  function normalizeSticks(s) {
    if (!isObj(s)) return null;
    const src = isObj(s.sticks) ? { ...s.sticks, sent: s.sent ?? s.sticks.sent } : s;
    return { x: num(src.x) ?? 0, y: num(src.y) ?? 0, z: num(src.z) ?? 0, r: num(src.r) ?? 0, sent: num(src.sent) };
  }

  /** The ROV of a message, made up if the fleet did not list it (a replayed record). */
  function ensureRov(name) {
    if (typeof name !== "string" || !name) return null;
    if (!isObj(app.state.rovs[name])) app.state.rovs[name] = normalizeRov({}, name);
    return app.state.rovs[name];
  }

  const selectedRov = () => (app.selected ? app.state.rovs[app.selected] || null : null);
  const isMe = (owner) =>
    owner !== null && owner !== undefined && app.client !== null && String(owner) === String(app.client);
  const controls = (name) => !!name && isMe(app.state.rovs[name]?.owner);

  function newestFirst(a, b) {
    return (num(b.ticket) ?? -Infinity) - (num(a.ticket) ?? -Infinity);
  }
  const orderFields = (o) => (isObj(o.order) ? o.order : {});
  const orderType = (o) => text(isObj(o.order) ? o.order.type : typeof o.order === "string" ? o.order : o.type);

  // ---------------------------------------------------------------- connection

  function withToken(path) {
    return TOKEN ? `${path}?token=${encodeURIComponent(TOKEN)}` : path;
  }

  function connect() {
    const scheme = location.protocol === "https:" ? "wss:" : "ws:";
    let ws;
    if (!location.host) { // a page opened from a file: no server to reach
      setConnection(false);
      setTimeout(connect, RECONNECT_MS);
      return;
    }
    try {
      ws = new WebSocket(`${scheme}//${location.host}${withToken("/ws")}`);
    } catch (err) { // a bad URL: try again like any drop
      setConnection(false);
      setTimeout(connect, RECONNECT_MS);
      return;
    }
    app.ws = ws;
    ws.onopen = () => { app.everConnected = true; setConnection(true); };
    ws.onmessage = (event) => onMessage(event.data);
    ws.onerror = () => {}; // a close always follows, and reconnects
    ws.onclose = () => {
      if (app.ws !== ws) return;
      app.ws = null;
      app.client = null; // the server forgets this client's control with the socket
      failPending("the connection to the console server dropped");
      teleopDropped();
      setConnection(false);
      renderSelection();
      setTimeout(connect, RECONNECT_MS);
    };
  }

  function setConnection(up) {
    const box = $("#connection");
    box.textContent = up ? "connected" : "disconnected — reconnecting";
    box.className = `conn ${up ? "conn-up" : "conn-down"}`;
  }

  /** Send one message; false if the socket is not open. */
  function send(message) {
    const ws = app.ws;
    if (!ws || ws.readyState !== WebSocket.OPEN) return false;
    try {
      ws.send(JSON.stringify(message));
      return true;
    } catch (err) {
      return false;
    }
  }

  function failPending(error) {
    for (const [id, p] of app.pending) {
      clearTimeout(p.timer);
      p.resolve({ id, ok: false, error });
    }
    app.pending.clear();
  }

  /** A command to a ROV; resolves to the server's `reply` ({id, ok, reply|error}).
   * A refusal also goes to #last-error, whoever asked (a control, or a test). */
  function command(rov, name, args = {}) {
    const id = app.nextId++;
    const asked = new Promise((resolve) => {
      const timer = setTimeout(() => {
        app.pending.delete(String(id));
        resolve({ id, ok: false, error: `no reply within ${REPLY_TIMEOUT_MS / 1000} s` });
      }, REPLY_TIMEOUT_MS);
      app.pending.set(String(id), { resolve, timer });
      if (!send({ type: "command", id, rov, command: name, args })) {
        clearTimeout(timer);
        app.pending.delete(String(id));
        resolve({ id, ok: false, error: "not connected to the console server" });
      }
    });
    return asked.then((reply) => {
      if (!isObj(reply) || reply.ok !== true) noteError(errorText(reply));
      return reply;
    });
  }

  /** A fleet snapshot over HTTP, once, if the WebSocket brought none (a proxy that
   * blocks WebSockets still shows the fleet, read-only). */
  function fleetFallback() {
    if (app.haveFleet || !location.protocol.startsWith("http")) return;
    fetch(withToken("/api/fleet"))
      .then((response) => (response.ok ? response.json() : null))
      .then((fleet) => { if (fleet && !app.haveFleet) applyFleet(fleet); })
      .catch(() => {}); // the socket keeps trying; this was only a bonus
  }

  // ---------------------------------------------------------------- messages

  function onMessage(data) {
    let message;
    try {
      message = JSON.parse(data);
    } catch (err) {
      return;
    }
    if (!isObj(message) || typeof message.type !== "string") return;
    const handler = Object.prototype.hasOwnProperty.call(HANDLERS, message.type) ? HANDLERS[message.type] : null;
    if (!handler) return; // a newer server's message: not ours to fail on
    try {
      handler(message);
    } catch (err) { // a malformed message must not stop the ones after it
      console.warn("umci console: could not apply", message.type, err);
    }
  }

  const HANDLERS = {
    hello(m) {
      app.client = m.client ?? null;
      if (isObj(m.fleet)) applyFleet(m.fleet);
      else renderSelection();
    },
    fleet: (m) => applyFleet(m),
    status: onStatus,
    image: onImage,
    order: onOrder,
    alert(m) {
      if (isObj(m.alert)) addAlert(m.alert);
    },
    links(m) {
      if (!Array.isArray(m.links)) return;
      app.state.links = m.links.filter(isObj);
      renderLinks();
      renderMap();
    },
    operator(m) {
      app.state.operator_alive = m.alive === true;
      renderHeader();
    },
    control: onControl,
    reply(m) {
      const p = app.pending.get(String(m.id));
      if (!p) { // no command of ours waits: a refused sticks message, a failed velocity
        if (m.ok !== true) noteError(errorText(m));
        return;
      }
      clearTimeout(p.timer);
      app.pending.delete(String(m.id));
      p.resolve(m);
    },
    sticks(m) {
      const rov = ensureRov(m.rov);
      if (!rov || !isObj(m.sticks)) return;
      rov.sticks = normalizeSticks({ sticks: m.sticks, sent: m.sent });
      renderCard(rov);
    },
  };

  function applyFleet(fleet) {
    const st = normalizeFleet(fleet);
    if (num(st.server_time) !== null) app.offset = Date.now() / 1000 - st.server_time;
    app.state = st;
    const keep = app.selected && st.rovs[app.selected] ? app.selected : null;
    renderAll();
    if (!keep) select(Object.keys(st.rovs)[0] ?? null);
    if (!app.haveFleet || !mapView.userMoved) fitMap();
    app.haveFleet = true;
    document.body.dataset.ready = "1";
  }

  function onStatus(m) {
    const rov = ensureRov(m.rov);
    if (!rov || !isObj(m.status)) return;
    rov.status = m.status;
    rov.received = num(m.received) ?? serverNow();
    const north = num(m.status.x_m), east = num(m.status.y_m);
    if (located(m.status)) {
      const last = trackPoint(rov.track[rov.track.length - 1]);
      if (!last || Math.hypot(north - last.north, east - last.east) >= TRACK_STEP_M) {
        rov.track.push([north, east]);
        if (rov.track.length > TRACK_KEPT) rov.track.splice(0, rov.track.length - TRACK_KEPT);
      }
    }
    renderCard(rov);
    if (!mapView.userMoved && located(m.status) && !inView(north, east)) fitMap();
    else renderMap();
  }

  function onImage(m) {
    const rov = ensureRov(m.rov);
    if (!rov || !isObj(m.image)) return;
    const image = m.image, current = rov.image;
    // A prefix that arrives after a longer one (or after the whole image) of the same
    // sequence would make the picture go backwards: keep what we have.
    if (current && current.sequence === image.sequence && !image.complete &&
        (current.complete || (num(current.bytes) ?? 0) > (num(image.bytes) ?? 0))) return;
    rov.image = image;
    if (image.complete && safeImage(image.png)) {
      const last = rov.strip[rov.strip.length - 1];
      if (!last || last.sequence !== image.sequence) rov.strip.push({ sequence: image.sequence, png: image.png });
      if (rov.strip.length > STRIP_KEPT) rov.strip.splice(0, rov.strip.length - STRIP_KEPT);
    }
    if (rov.name === app.selected) renderImage();
  }

  function onOrder(m) {
    const rov = ensureRov(m.rov);
    const order = m.order;
    if (!rov || !isObj(order) || num(order.ticket) === null) return;
    const at = rov.orders.findIndex((o) => o.ticket === order.ticket);
    if (at >= 0) rov.orders[at] = order;
    else rov.orders.push(order);
    rov.orders.sort(newestFirst);
    if (rov.orders.length > ORDERS_KEPT) rov.orders.length = ORDERS_KEPT;
    // The budget is the last image_settings order's size that the ROV took (as the server counts it).
    const fields = orderFields(order);
    if (fields.type === "image_settings" && num(fields.size_bytes) > 0 &&
        (RUNNING.has(order.state) || order.state === "done")) rov.budget_bytes = fields.size_bytes;
    renderMap(); // a GoTo's target may come or go
    if (rov.name === app.selected) {
      replaceOrderRow(rov, order);
      renderImageInfo();
    }
  }

  function onControl(m) {
    const rov = ensureRov(m.rov);
    if (!rov) return;
    const hadIt = isMe(rov.owner);
    rov.owner = m.owner ?? null;
    if (hadIt && rov.owner !== null && !isMe(rov.owner)) {
      app.notice = { rov: rov.name, text: `another console took control of ${rov.name}` };
      addAlert({ t: serverNow(), rov: rov.name, event: "control_lost", level: "warning", text: app.notice.text });
    } else if (isMe(rov.owner) && app.notice && app.notice.rov === rov.name) {
      app.notice = null; // taken back
    }
    renderCard(rov);
    renderControlState();
  }

  /** Mirror the server's counters for the events it counts (a fleet message resets them). */
  const EVENT_COUNTERS = { link_lost: "link_losses", recovered: "recoveries", node_up: "restarts" };

  function addAlert(alert) {
    const alerts = app.state.alerts;
    alerts.push(alert);
    if (alerts.length > ALERTS_KEPT) alerts.splice(0, alerts.length - ALERTS_KEPT);
    const list = $("#alerts");
    list.prepend(alertItem(alert));
    while (list.children.length > ALERTS_KEPT) list.lastElementChild.remove();
    const counter = EVENT_COUNTERS[alert.event];
    const rov = typeof alert.rov === "string" ? app.state.rovs[alert.rov] : null;
    if (counter && rov) {
      rov[counter] = (num(rov[counter]) ?? 0) + 1;
      renderCard(rov);
    }
  }

  // ---------------------------------------------------------------- rendering: page

  function renderAll() {
    renderHeader();
    renderCards();
    renderAlerts();
    renderLinks();
    renderSelection();
  }

  function renderHeader() {
    const st = app.state;
    $("#swarm").textContent = st.swarm || "—";
    document.title = st.swarm ? `UMCI console — ${st.swarm}` : "UMCI console";
    // Only a fleet that says so: before any fleet we do not know.
    $("#operator-banner").hidden = st.operator_alive !== false;
  }

  function select(name) {
    if (!name || !app.state.rovs[name]) {
      app.selected = null;
      renderSelection();
      return;
    }
    const previous = app.selected;
    app.selected = name;
    if (previous !== name) {
      teleopSelectionChanged(previous);
      resetControls();
      hideGoto();
    }
    renderSelection();
  }

  /** The image and mode controls start from what the newly selected ROV does now. */
  function resetControls() {
    const rov = selectedRov();
    $("#img-budget").value = String(num(rov?.budget_bytes) ?? DEFAULT_BUDGET);
    $("#img-shift").value = String(DEFAULT_SHIFT);
    $("#img-colour").checked = rov?.image?.coded?.colour === true;
    const mode = rov?.status?.mode;
    const select = $("#mode-select");
    if ([...select.options].some((o) => o.value === mode)) select.value = mode;
    for (const id of ["#img-error", "#arm-error", "#mode-error", "#goto-error", "#orders-error"]) {
      $(id).textContent = "";
    }
  }

  function renderSelection() {
    const rov = selectedRov();
    $("#sel-name").textContent = rov ? rov.name : "none";
    $("#sel-meta").textContent = rov
      ? `address ${text(rov.address) || "—"} · ${hopsText(rov.hops)}${rov.parent ? ` via ${rov.parent}` : ""}`
      : "";
    for (const card of $("#cards").children) card.classList.toggle("selected", card.dataset.rov === app.selected);
    for (const button of document.querySelectorAll("#controls button, #img-controls button")) {
      if (button.id !== "goto-cancel") button.disabled = !rov;
    }
    renderMap();
    renderImage();
    renderOrders();
    renderControlState();
  }

  const hopsText = (hops) => (num(hops) === null ? "hops —" : `${hops} hop${hops === 1 ? "" : "s"}`);

  // ---------------------------------------------------------------- rendering: cards

  function renderCards() {
    const box = $("#cards");
    const names = Object.keys(app.state.rovs);
    box.replaceChildren(...names.map((name) => cardElement(name)));
    for (const name of names) renderCard(app.state.rovs[name]);
  }

  const cardElements = new Map();

  function cardElement(name) {
    let card = cardElements.get(name);
    if (!card) {
      card = el("div", { class: "card", "data-rov": name, onclick: () => select(name) });
      cardElements.set(name, card);
    }
    return card;
  }

  function renderCard(rov) {
    const card = cardElement(rov.name);
    if (!card.isConnected) $("#cards").append(card);
    const s = rov.status || {};
    const pair = (label, value) => [`${label} `, el("b", {}, value)];
    const line = (...pairs) => el("div", { class: "line" },
      pairs.flatMap((p, i) => (i ? [" · ", ...p] : p)));
    card.classList.toggle("selected", rov.name === app.selected);
    card.replaceChildren(
      el("div", { class: "head" },
        el("span", { class: "name" }, rov.name),
        el("span", { class: "muted" }, `addr ${text(rov.address) || "—"} · ${hopsText(rov.hops)}`),
        el("span", { class: "age age-lost" }, "never")),
      line(pair("depth", `${fixed(s.z_m, 1)} m`), pair("hdg", `${fixed(s.heading_deg, 0)}°`),
        pair("mode", text(s.mode) || "—")),
      line(pair("armed", yesNo(s.armed)), pair("ready", yesNo(s.ready)),
        pair("pos", `N ${fixed(s.x_m, 1)} E ${fixed(s.y_m, 1)}`)),
      line(pair("losses", text(num(rov.link_losses) ?? 0)), pair("recoveries", text(num(rov.recoveries) ?? 0)),
        pair("node starts", text(num(rov.restarts) ?? 0))),
      line(pair("control", ownerText(rov.owner))),
      el("div", { class: "line" }, "sticks ", el("b", { class: "sticks" }, sticksText(rov.sticks)), " ",
        el("span", { class: "sticks-age" }))
    );
    updateCardAges(card, rov);
  }

  function ownerText(owner) {
    if (isMe(owner)) return "you";
    return owner === null || owner === undefined ? "none" : "another console";
  }

  function sticksText(s) {
    if (!s) return "none";
    return ["x", "y", "z", "r"].map((k) => `${k} ${s[k].toFixed(2)}`).join(" ");
  }

  /** Seconds since the ROV's last status, or null if never heard. */
  function statusAge(rov) {
    const received = num(rov.received);
    return received === null ? null : Math.max(0, serverNow() - received);
  }

  /** The colour of an age, judged against the ROV's own poll interval and bound
   * (a ROV three hops away is normally heard every ~6 s: no fixed seconds rule). */
  function ageClass(rov, age) {
    if (age === null) return "age-lost";
    const typical = num(rov.status?.interval_typical_s);
    const bound = num(rov.status?.interval_bound_s);
    if (typical !== null && age <= 1.5 * typical) return "age-ok";
    if (bound !== null) return age <= bound ? "age-late" : "age-lost";
    return "age-late"; // heard, but no interval to judge by
  }

  function updateCardAges(card, rov) {
    const age = statusAge(rov);
    const ageBox = card.querySelector(".age");
    if (ageBox) {
      ageBox.textContent = age === null ? "never" : `${age.toFixed(1)} s`;
      ageBox.className = `age ${ageClass(rov, age)}`;
    }
    const sticksAge = card.querySelector(".sticks-age");
    const sent = num(rov.sticks?.sent);
    if (sticksAge) sticksAge.textContent = sent === null ? "" : `${Math.max(0, serverNow() - sent).toFixed(1)} s ago`;
  }

  function tickAges() {
    for (const card of $("#cards").children) {
      const rov = app.state.rovs[card.dataset.rov];
      if (rov) updateCardAges(card, rov);
    }
  }

  // ---------------------------------------------------------------- rendering: image

  function imageDims(image) {
    const coded = image?.coded;
    if (num(coded?.width) > 0 && num(coded?.height) > 0) return { w: coded.width, h: coded.height };
    const img = $("#image");
    if (img.naturalWidth > 0 && img.naturalHeight > 0) return { w: img.naturalWidth, h: img.naturalHeight };
    return null;
  }

  /** The coded ROI as a list of [x0, y0, x1, y1] (the header may hold several). */
  function roiRects(roi) {
    if (!Array.isArray(roi)) return [];
    const isRect = (r) => Array.isArray(r) && r.length === 4 && r.every((v) => num(v) !== null);
    return isRect(roi) ? [roi] : roi.filter(isRect);
  }
  const nonEmpty = (r) => !!r && r[2] > r[0] && r[3] > r[1];

  function renderImage() {
    const rov = selectedRov();
    const image = rov?.image || null;
    const img = $("#image");
    const png = safeImage(image?.png);
    img.dataset.rov = rov ? rov.name : "";
    if (png) {
      if (img.getAttribute("src") !== png) img.src = png;
      img.dataset.shown = text(image.sequence);
    } else if (!image || img.dataset.shownRov !== img.dataset.rov) {
      img.removeAttribute("src"); // nothing of this ROV to show
      img.dataset.shown = "";
    }
    // A sequence not rendered (yet) keeps the last picture, dimmed: a blank would
    // flash at every new image, and take the rectangle being drawn with it.
    img.dataset.shownRov = img.dataset.rov;
    const showing = img.hasAttribute("src");
    img.classList.toggle("empty", !showing);
    img.classList.toggle("stale", showing && !!image && img.dataset.shown !== text(image.sequence));
    $("#image-wrap").classList.toggle("has-image", showing);
    img.dataset.sequence = image ? text(image.sequence) : "";
    img.dataset.bytes = String(num(image?.bytes) ?? 0);
    img.dataset.complete = image?.complete ? "1" : "0";
    renderImageInfo();
    renderRoiBoxes();
    renderStrip(rov);
  }

  function renderImageInfo() {
    const rov = selectedRov();
    const image = rov?.image || null;
    const budget = num(rov?.budget_bytes) ?? DEFAULT_BUDGET;
    $("#image-info").textContent = image
      ? `${num(image.bytes) ?? 0} / ${budget} bytes, image #${text(image.sequence) || "?"}, ` +
        `${image.complete ? "complete" : "refining"}${safeImage(image.png) ? "" : " (no rendering)"}`
      : rov ? `no image yet (budget ${budget} bytes)` : "—";
    const coded = image?.coded;
    if (!isObj(coded)) {
      $("#image-coded").textContent = image ? "coded settings unknown" : "—";
      return;
    }
    const rects = roiRects(coded.roi).filter(nonEmpty);
    const roi = rects.length ? rects.map((r) => `[${r.join(",")}]`).join(" ") : "none";
    $("#image-coded").textContent =
      `${text(coded.width) || "?"}×${text(coded.height) || "?"}, ${coded.colour ? "colour" : "grey"}, ` +
      `roi ${roi}, roi_shift ${text(coded.roi_shift) || "0"}`;
  }

  /** Place a box over the image at an [x0, y0, x1, y1] pixel rectangle (percentages,
   * so the box follows the image's displayed size). */
  function placeBox(box, rect, dims) {
    box.hidden = !rect || !dims;
    if (box.hidden) return;
    box.style.left = `${(rect[0] / dims.w) * 100}%`;
    box.style.top = `${(rect[1] / dims.h) * 100}%`;
    box.style.width = `${((rect[2] - rect[0]) / dims.w) * 100}%`;
    box.style.height = `${((rect[3] - rect[1]) / dims.h) * 100}%`;
  }

  function renderRoiBoxes() {
    const rov = selectedRov();
    const image = rov?.image || null;
    const dims = $("#image").hasAttribute("src") ? imageDims(image) : null;
    const layer = $("#roi-layer");
    for (const extra of layer.querySelectorAll(".roi-extra")) extra.remove();
    const rects = roiRects(image?.coded?.roi).filter(nonEmpty);
    placeBox($("#roi-current"), rects[0], dims);
    for (const rect of rects.slice(1)) {
      const box = el("div", { class: "roi-box roi-extra" });
      layer.append(box);
      placeBox(box, rect, dims);
    }
    if (roiDrag) return; // the rectangle being drawn owns #roi-drag
    // The ROI asked for stays drawn until the next image shows what the ROV did with it.
    const asked = rov ? app.requestedRoi.get(rov.name) : null;
    const show = asked && nonEmpty(asked.roi) && asked.sequence === image?.sequence;
    placeBox($("#roi-drag"), show ? asked.roi : null, dims);
  }

  function renderStrip(rov) {
    const thumbs = (rov?.strip || [])
      .filter((entry) => safeImage(entry.png))
      .map((entry) => el("img", {
        src: entry.png, alt: `image ${text(entry.sequence)}`, title: `image #${text(entry.sequence)}`,
        "data-sequence": text(entry.sequence),
      }));
    $("#strip").replaceChildren(...thumbs);
  }

  // ---------------------------------------------------------------- rendering: orders

  function renderOrders() {
    const rov = selectedRov();
    $("#orders-rov").textContent = rov ? rov.name : "—";
    const rows = rov ? rov.orders.slice().sort(newestFirst).map((o) => orderRow(rov.name, o)) : [];
    $("#orders tbody").replaceChildren(...rows);
  }

  /** An `order` message replaces its ticket's row (or the table, for a new ticket). */
  function replaceOrderRow(rov, order) {
    const row = $("#orders tbody").querySelector(`tr[data-ticket="${CSS.escape(String(order.ticket))}"]`);
    if (row) row.replaceWith(orderRow(rov.name, order));
    else renderOrders();
  }

  function orderRow(rovName, order) {
    const ticket = num(order.ticket);
    const state = text(order.state);
    const cell = (value, cls) => el("td", { class: cls }, value);
    const action = el("td");
    if (RUNNING.has(state) && ticket !== null) {
      action.append(el("button", {
        class: "cancel", type: "button", title: `cancel order ${ticket}`,
        onclick: () => runCommand($("#orders-error"), rovName, "cancel", { ticket }),
      }, "cancel"));
    }
    return el("tr", { "data-ticket": text(ticket), "data-state": state },
      cell(text(ticket)), cell(orderType(order) || "?"), cell(fieldsText(order), "fields"),
      cell(state || "?", "state"), cell(text(order.reason)), cell(clockText(order.received ?? order.t)), action);
  }

  /** An order's fields, compact: `x_m=12.5 y_m=-3 heading_deg=90`. */
  function fieldsText(order) {
    return Object.entries(orderFields(order))
      .filter(([key]) => key !== "type")
      .map(([key, v]) => `${key}=${num(v) !== null ? figure(v) : typeof v === "string" ? v : JSON.stringify(v)}`)
      .join(" ");
  }

  // ---------------------------------------------------------------- rendering: alerts, links

  function alertItem(alert) {
    const level = LEVELS.has(alert.level) ? alert.level : "info";
    const attrs = { class: `level-${level}`, "data-rov": text(alert.rov), "data-event": text(alert.event), title: level };
    return el("li", attrs,
      el("span", { class: "t" }, clockText(alert.t)),
      el("span", { class: "who" }, text(alert.rov) || "fleet"),
      text(alert.text ?? alert.event));
  }

  function renderAlerts() {
    const newest = app.state.alerts.slice(-ALERTS_KEPT).reverse();
    $("#alerts").replaceChildren(...newest.map(alertItem));
  }

  /** `key: value` for every number of a map, and one level into nested maps
   * (a plugin's `refused` counts), whatever the plugin or channel reports. */
  function figures(obj) {
    if (!isObj(obj)) return "";
    const parts = [];
    for (const [key, v] of Object.entries(obj)) {
      if (num(v) !== null) parts.push(`${key}: ${figure(v)}`);
      else if (isObj(v)) {
        for (const [sub, w] of Object.entries(v)) if (num(w) !== null) parts.push(`${key}.${sub}: ${figure(w)}`);
      }
    }
    return parts.join(" · ");
  }

  function renderLinks() {
    const rows = app.state.links.map(linkRow);
    $("#links").replaceChildren(...(rows.length ? rows : [el("div", { class: "muted" }, "no links")]));
  }

  function linkRow(link) {
    const medium = text(link.medium);
    const nodes = Array.isArray(link.nodes) ? link.nodes.map(text) : [];
    const row = el("div", { class: "link-row", "data-link": text(link.name) },
      el("div", {},
        el("span", { class: "title" }, text(link.name) || "?"),
        el("span", { class: `medium ${MEDIA.has(medium) ? medium : ""}` }, medium || "?"),
        el("span", { class: "muted" }, ` master ${text(link.master) || "—"} · ${nodes.join(", ")}`)));
    for (const [node, st] of Object.entries(isObj(link.state) ? link.state : {})) {
      const state = isObj(st) ? text(st.state) || "—" : text(st) || "—";
      row.append(el("div", { class: "sub", "data-node": node }, `${node}: `, el("b", {}, state), " ", figures(st)));
    }
    // A list of directions (each with its `direction`), or a map of them by name.
    const stats = Array.isArray(link.stats) ? link.stats
      : isObj(link.stats) ? Object.entries(link.stats).map(([k, v]) => (isObj(v) ? { direction: k, ...v } : null))
        : [];
    for (const d of stats) {
      if (!isObj(d)) continue;
      const name = text(d.direction ?? d.name) || "?";
      row.append(el("div", { class: "sub stats", "data-direction": name }, el("b", {}, name), " ", figures(d)));
    }
    return row;
  }

  // ---------------------------------------------------------------- map

  const mapView = { north: 0, east: 0, scale: 4, userMoved: false, w: 600, h: 400 };
  const markers = new Map(); // ROV -> {g, title, arrow, depth}
  let layers = null;

  function initMap() {
    const svg = $("#map");
    layers = {};
    for (const name of ["grid", "tracks", "links", "targets", "operator", "markers", "overlay"]) {
      layers[name] = svgEl("g", { class: `layer-${name}` });
      svg.append(layers[name]);
    }
    initMapInteraction(svg);
    if (typeof ResizeObserver === "function") new ResizeObserver(() => renderMap()).observe(svg);
  }

  function measureMap() {
    const r = $("#map").getBoundingClientRect();
    mapView.w = r.width || 600;
    mapView.h = r.height || 400;
  }

  /** North up, east right: screen pixels of a point in metres. */
  function toScreen(north, east) {
    return {
      x: mapView.w / 2 + (east - mapView.east) * mapView.scale,
      y: mapView.h / 2 - (north - mapView.north) * mapView.scale,
    };
  }

  function toWorld(x, y) {
    return {
      north: mapView.north - (y - mapView.h / 2) / mapView.scale,
      east: mapView.east + (x - mapView.w / 2) / mapView.scale,
    };
  }

  function inView(north, east) {
    const p = toScreen(north, east);
    return p.x >= 20 && p.y >= 20 && p.x <= mapView.w - 20 && p.y <= mapView.h - 20;
  }

  function trackPoint(p) {
    if (Array.isArray(p) && num(p[0]) !== null && num(p[1]) !== null) return { north: p[0], east: p[1] };
    if (isObj(p) && num(p.north_m) !== null && num(p.east_m) !== null) return { north: p.north_m, east: p.east_m };
    return null;
  }

  /** Where to draw a ROV: its last status, else (dimmed) its scenario pose. */
  /** Whether a status says where the ROV is: a ROV whose autopilot has not reported a
   *  position yet answers 0, 0, 0, which would put it on the operator (docs/console.md). */
  function located(s) {
    if (!isObj(s) || num(s.x_m) === null || num(s.y_m) === null) return false;
    return !(s.x_m === 0 && s.y_m === 0 && num(s.z_m) === 0);
  }

  function rovPosition(rov) {
    const s = rov.status;
    if (located(s)) {
      return { north: s.x_m, east: s.y_m, down: num(s.z_m), heading: num(s.heading_deg), live: true };
    }
    const p = rov.pose;
    if (isObj(p) && num(p.north_m) !== null && num(p.east_m) !== null) {
      return { north: p.north_m, east: p.east_m, down: num(p.down_m), heading: null, live: false };
    }
    return null;
  }

  function operatorPosition() {
    const op = app.state.operator;
    return op && num(op.north_m) !== null && num(op.east_m) !== null ? { north: op.north_m, east: op.east_m } : null;
  }

  function nodePosition(name) {
    if (app.state.operator && app.state.operator.name === name) return operatorPosition();
    const rov = app.state.rovs[name];
    return rov ? rovPosition(rov) : null;
  }

  /** The target of the ROV's latest GoTo if that one still runs. */
  function runningGoto(rov) {
    const latest = rov.orders.filter((o) => orderType(o) === "goto").sort(newestFirst)[0];
    if (!latest || !RUNNING.has(latest.state)) return null;
    const f = orderFields(latest);
    return num(f.x_m) !== null && num(f.y_m) !== null ? { north: f.x_m, east: f.y_m, order: latest } : null;
  }

  function renderMap() {
    if (!layers) return;
    measureMap();
    renderGrid();
    renderTracks();
    renderLinkLines();
    renderTargets();
    renderOperator();
    renderMarkers();
  }

  /** Grid lines every 1, 2 or 5 × 10^k metres, about 80 px apart, and a scale bar. */
  function renderGrid() {
    const raw = 80 / mapView.scale;
    const p = 10 ** Math.floor(Math.log10(raw));
    const step = [1, 2, 5, 10].map((m) => m * p).find((s) => s >= raw) || 10 * p;
    const a = toWorld(0, mapView.h), b = toWorld(mapView.w, 0);
    const lines = [];
    for (let e = Math.ceil(a.east / step) * step; e <= b.east && lines.length < 200; e += step) {
      const x = toScreen(0, e).x;
      lines.push(svgEl("line", { x1: x, y1: 0, x2: x, y2: mapView.h }));
    }
    for (let n = Math.ceil(a.north / step) * step; n <= b.north && lines.length < 400; n += step) {
      const y = toScreen(n, 0).y;
      lines.push(svgEl("line", { x1: 0, y1: y, x2: mapView.w, y2: y }));
    }
    const label = step >= 1 ? `${step} m` : `${Number(step.toPrecision(1))} m`;
    const y = mapView.h - 14, px = step * mapView.scale;
    layers.grid.replaceChildren(svgEl("g", { class: "grid" }, lines));
    layers.overlay.replaceChildren(
      svgEl("g", { class: "scale" },
        svgEl("line", { x1: 12, y1: y, x2: 12 + px, y2: y }),
        svgEl("text", { x: 12, y: y - 5 }, label)),
      svgEl("g", { class: "compass" },
        svgEl("text", { x: mapView.w - 18, y: 18, "text-anchor": "middle" }, "N ↑")));
  }

  function renderTracks() {
    const lines = [];
    for (const rov of Object.values(app.state.rovs)) {
      const points = rov.track.map(trackPoint).filter(Boolean).map((p) => toScreen(p.north, p.east));
      if (points.length < 2) continue;
      lines.push(svgEl("polyline", {
        class: "track", "data-track": rov.name, // data-rov is the marker's alone
        points: points.map((p) => `${p.x.toFixed(1)},${p.y.toFixed(1)}`).join(" "),
      }));
    }
    layers.tracks.replaceChildren(...lines);
  }

  /** The link tree: each link's master to each of its other nodes, styled by medium. */
  function renderLinkLines() {
    const groups = [];
    for (const link of app.state.links) {
      const master = nodePosition(link.master);
      if (!master || !Array.isArray(link.nodes)) continue;
      const medium = MEDIA.has(link.medium) ? link.medium : "other";
      const a = toScreen(master.north, master.east);
      for (const node of link.nodes) {
        if (node === link.master) continue;
        const there = nodePosition(node);
        if (!there) continue;
        const b = toScreen(there.north, there.east);
        const ends = { x1: a.x, y1: a.y, x2: b.x, y2: b.y };
        groups.push(svgEl("g", { class: `link ${medium}`, "data-link": text(link.name) },
          svgEl("title", {}, `${text(link.name)} (${text(link.medium)}): ${text(link.master)} → ${text(node)}`),
          svgEl("line", { class: "hit", ...ends }),
          svgEl("line", { class: "seg", ...ends })));
      }
    }
    layers.links.replaceChildren(...groups);
  }

  function cross(p, cls, title, attrs = {}) {
    const s = 7;
    return svgEl("g", { class: cls, ...attrs },
      svgEl("title", {}, title),
      svgEl("line", { x1: p.x - s, y1: p.y - s, x2: p.x + s, y2: p.y + s }),
      svgEl("line", { x1: p.x - s, y1: p.y + s, x2: p.x + s, y2: p.y - s }));
  }

  function renderTargets() {
    const items = [];
    for (const rov of Object.values(app.state.rovs)) {
      const target = runningGoto(rov);
      if (!target) continue;
      const p = toScreen(target.north, target.east);
      const from = rovPosition(rov);
      const g = cross(p, "target", `go-to of ${rov.name}: N ${target.north.toFixed(2)} E ${target.east.toFixed(2)} ` +
        `(order ${text(target.order.ticket)}, ${text(target.order.state)})`,
      { "data-target": rov.name, "data-ticket": text(target.order.ticket) });
      if (from) {
        const q = toScreen(from.north, from.east);
        g.append(svgEl("line", { class: "leg", x1: q.x, y1: q.y, x2: p.x, y2: p.y }));
      }
      items.push(g);
    }
    if (app.gotoPreview) {
      const p = toScreen(app.gotoPreview.north, app.gotoPreview.east);
      items.push(cross(p, "target preview", "the go-to being prepared"));
    }
    layers.targets.replaceChildren(...items);
  }

  function renderOperator() {
    const pos = operatorPosition();
    if (!pos) {
      layers.operator.replaceChildren();
      return;
    }
    const p = toScreen(pos.north, pos.east);
    let name = text(app.state.operator.name) || "operator";
    const margin = 16;
    const x = clamp(p.x, margin, mapView.w - margin), y = clamp(p.y, margin, mapView.h - margin);
    if (x !== p.x || y !== p.y) {
      // Off the view: on its edge, with how far the operator is from the view's centre.
      const far = Math.hypot(pos.north - mapView.north, pos.east - mapView.east);
      name = `${name} ${far.toFixed(0)} m`;
    }
    const at = `translate(${x.toFixed(1)},${y.toFixed(1)})`;
    const below = y > mapView.h - 30;
    layers.operator.replaceChildren(svgEl("g", { class: "operator", transform: at },
      svgEl("title", {}, `${name} (operator) N ${pos.north.toFixed(1)} E ${pos.east.toFixed(1)}`),
      svgEl("rect", { x: -6, y: -6, width: 12, height: 12, transform: "rotate(45)" }),
      svgEl("text", { y: below ? -12 : 20, "text-anchor": "middle" }, name)));
  }

  /** Markers are kept across renders, so that a click in progress keeps its target. */
  function renderMarkers() {
    const seen = new Set();
    for (const rov of Object.values(app.state.rovs)) {
      const pos = rovPosition(rov);
      if (!pos) continue; // neither a status nor a pose: nowhere to draw it
      seen.add(rov.name);
      let marker = markers.get(rov.name);
      if (!marker) {
        marker = createMarker(rov.name);
        markers.set(rov.name, marker);
      }
      if (!marker.g.isConnected) layers.markers.append(marker.g);
      updateMarker(marker, rov, pos);
    }
    for (const [name, marker] of markers) {
      if (!seen.has(name)) {
        marker.g.remove();
        markers.delete(name);
      }
    }
  }

  function createMarker(name) {
    const g = svgEl("g", { class: "marker", "data-rov": name });
    const title = svgEl("title");
    const arrow = svgEl("path", { class: "arrow", d: "M0,-16 L4.5,-7 L-4.5,-7 Z" });
    const depth = svgEl("text", { class: "depth", y: 21, "text-anchor": "middle" });
    g.append(title,
      svgEl("circle", { class: "hit", r: 16 }), // an easy target to click
      arrow,
      svgEl("circle", { class: "body", r: 6.5 }),
      svgEl("text", { class: "name", y: -19, "text-anchor": "middle" }, name),
      depth);
    return { g, title, arrow, depth };
  }

  function updateMarker(marker, rov, pos) {
    const p = toScreen(pos.north, pos.east);
    marker.g.setAttribute("transform", `translate(${p.x.toFixed(1)},${p.y.toFixed(1)})`);
    marker.g.classList.toggle("dim", !pos.live);
    marker.g.classList.toggle("selected", rov.name === app.selected);
    // Heading 0 = north (up), clockwise: SVG's rotate() turns clockwise on screen.
    marker.arrow.style.display = pos.heading === null ? "none" : "";
    if (pos.heading !== null) marker.arrow.setAttribute("transform", `rotate(${pos.heading})`);
    marker.depth.textContent = pos.down === null ? "" : `${pos.down.toFixed(1)} m`;
    marker.title.textContent = `${rov.name}: N ${pos.north.toFixed(1)} E ${pos.east.toFixed(1)}` +
      (pos.live ? `, heading ${fixed(pos.heading, 0)}°` : " (scenario pose: no status yet)");
  }

  /** Every point worth seeing: ROVs, their tracks and targets, the operator. */
  /** What "fit" frames: the ROVs, their tracks and targets. The operator (often a ship
   *  hundreds of metres off a worksite a few metres across) only when no ROV is placed:
   *  off the view it is drawn on the map's edge, toward where it is. */
  function mapPoints() {
    const points = [];
    for (const rov of Object.values(app.state.rovs)) {
      const pos = rovPosition(rov);
      if (pos) points.push(pos);
      for (const p of rov.track) {
        const q = trackPoint(p);
        if (q) points.push(q);
      }
      const target = runningGoto(rov);
      if (target) points.push(target);
    }
    const op = operatorPosition();
    if (op && !points.length) points.push(op);
    return points;
  }

  function fitMap() {
    measureMap();
    const points = mapPoints();
    if (!points.length) {
      Object.assign(mapView, { north: 0, east: 0, scale: Math.min(mapView.w, mapView.h) / 50 });
    } else {
      const norths = points.map((p) => p.north), easts = points.map((p) => p.east);
      const [n0, n1, e0, e1] = [Math.min(...norths), Math.max(...norths), Math.min(...easts), Math.max(...easts)];
      const spanN = Math.max(n1 - n0, 10), spanE = Math.max(e1 - e0, 10); // at least 10 m across
      const room = (size) => Math.max(size - 90, 40); // margins for the labels
      mapView.scale = Math.min(room(mapView.w) / spanE, room(mapView.h) / spanN);
      mapView.north = (n0 + n1) / 2;
      mapView.east = (e0 + e1) / 2;
    }
    mapView.userMoved = false; // until the operator pans or zooms, the view follows the fleet
    renderMap();
  }

  function zoomAt(x, y, factor) {
    const before = toWorld(x, y);
    mapView.scale = clamp(mapView.scale * factor, 0.005, 5000);
    // Keep the point under the cursor where it was.
    mapView.east = before.east - (x - mapView.w / 2) / mapView.scale;
    mapView.north = before.north + (y - mapView.h / 2) / mapView.scale;
    mapView.userMoved = true;
    renderMap();
  }

  function initMapInteraction(svg) {
    let press = null;
    const local = (e) => {
      const r = svg.getBoundingClientRect();
      return { x: e.clientX - r.left, y: e.clientY - r.top };
    };
    svg.addEventListener("mousedown", (e) => {
      if (e.button !== 0) return;
      const marker = e.target instanceof Element ? e.target.closest(".marker") : null;
      press = { x: e.clientX, y: e.clientY, north: mapView.north, east: mapView.east, moved: false,
        rov: marker ? marker.dataset.rov : null };
      e.preventDefault();
    });
    window.addEventListener("mousemove", (e) => {
      if (!press) return;
      const dx = e.clientX - press.x, dy = e.clientY - press.y;
      if (!press.moved && Math.hypot(dx, dy) < CLICK_SLOP_PX) return;
      press.moved = true;
      svg.classList.add("panning");
      mapView.east = press.east - dx / mapView.scale;
      mapView.north = press.north + dy / mapView.scale;
      mapView.userMoved = true;
      renderMap();
    });
    window.addEventListener("mouseup", (e) => {
      if (!press) return;
      const p = press;
      press = null;
      svg.classList.remove("panning");
      if (p.moved || Math.hypot(e.clientX - p.x, e.clientY - p.y) >= CLICK_SLOP_PX) return;
      if (p.rov) select(p.rov);
      else if (app.selected) {
        const at = local(e);
        openGoto(toWorld(at.x, at.y));
      }
    });
    svg.addEventListener("wheel", (e) => {
      e.preventDefault();
      const at = local(e);
      const delta = e.deltaMode === 1 ? e.deltaY * 16 : e.deltaY;
      zoomAt(at.x, at.y, Math.exp(-delta * 0.0015));
    }, { passive: false });
    $("#map-fit").addEventListener("click", fitMap);
  }

  // ---------------------------------------------------------------- commands from the page

  /** A reply's error, verbatim (a string), whatever shape it came in. */
  function errorText(reply) {
    const error = reply?.error;
    return typeof error === "string" ? error : error == null ? "refused" : JSON.stringify(error);
  }

  function noteError(message) {
    const last = $("#last-error");
    last.textContent = message;
    last.title = message;
  }

  function showError(errorBox, message) {
    if (errorBox) errorBox.textContent = message;
    noteError(message);
  }

  /** A command from a control: its error, verbatim, beside that control. */
  async function runCommand(errorBox, rov, name, args) {
    if (errorBox) errorBox.textContent = "";
    if (!rov) {
      showError(errorBox, "select a ROV first");
      return null;
    }
    const reply = await command(rov, name, args);
    if (!reply || reply.ok !== true) showError(errorBox, errorText(reply));
    return reply;
  }

  let confirmAnswer = null;

  /** An in-page confirmation (a browser dialog would stop the page's timers and
   * the teleop's neutral sticks with them). */
  function askConfirm(question) {
    if (confirmAnswer) confirmAnswer(false);
    $("#confirm-text").textContent = question;
    $("#confirm").hidden = false;
    $("#confirm-no").focus(); // the safe answer is the default
    return new Promise((resolve) => { confirmAnswer = resolve; });
  }

  function closeConfirm(answer) {
    const resolve = confirmAnswer;
    confirmAnswer = null;
    $("#confirm").hidden = true;
    if (resolve) resolve(answer);
  }

  async function confirmThenRun(errorBox, name, args) {
    const rov = app.selected;
    if (!rov) {
      showError(errorBox, "select a ROV first");
      return;
    }
    if (await askConfirm(`Send ${name} to ${rov}: ${JSON.stringify(args)}?`)) {
      await runCommand(errorBox, rov, name, args);
    }
  }

  function openGoto(world) {
    const rov = selectedRov();
    if (!rov) return;
    const depth = num(rov.status?.z_m) ?? num(rov.pose?.down_m) ?? 0;
    const heading = num(rov.status?.heading_deg) ?? 0;
    $("#goto-north").value = world.north.toFixed(2);
    $("#goto-east").value = world.east.toFixed(2);
    $("#goto-depth").value = String(Math.round(depth));
    $("#goto-heading").value = String(((Math.round(heading) % 360) + 360) % 360);
    $("#goto-error").textContent = "";
    $("#goto-panel").hidden = false;
    app.gotoPreview = world;
    renderMap();
  }

  function hideGoto() {
    $("#goto-panel").hidden = true;
    if (app.gotoPreview) {
      app.gotoPreview = null;
      renderMap();
    }
  }

  async function sendGoto() {
    const read = (id) => parseFloat($(id).value);
    const [north, east, depth, heading] = ["#goto-north", "#goto-east", "#goto-depth", "#goto-heading"].map(read);
    const errorBox = $("#goto-error");
    if (![north, east, depth, heading].every(Number.isFinite)) {
      showError(errorBox, "north, east, depth and heading must be numbers");
      return;
    }
    let h = Math.round(heading);
    if (h < 0 || h > 360) h = ((h % 360) + 360) % 360;
    const args = { x_m: north, y_m: east, z_m: depth, heading_deg: h };
    const reply = await runCommand(errorBox, app.selected, "goto", args);
    if (reply?.ok === true) hideGoto();
  }

  /** The image controls' values, with `roi` as given. */
  function imageSettingsArgs(roi) {
    const rov = selectedRov();
    const budgetText = $("#img-budget").value.trim();
    const shiftText = $("#img-shift").value.trim();
    const size = budgetText === "" ? num(rov?.budget_bytes) ?? DEFAULT_BUDGET : Math.round(Number(budgetText));
    const shift = shiftText === "" ? DEFAULT_SHIFT : clamp(Math.round(Number(shiftText)), 0, 15);
    return {
      size_bytes: size,
      roi,
      shift: Number.isFinite(shift) ? shift : DEFAULT_SHIFT,
      mono: !$("#img-colour").checked,
    };
  }

  /** The ROI the page last asked for, else the one the image was coded with. */
  function currentRoi(rov) {
    const asked = rov ? app.requestedRoi.get(rov.name) : null;
    if (asked) return asked.roi.slice();
    const coded = roiRects(rov?.image?.coded?.roi).filter(nonEmpty)[0];
    return coded ? coded.map((v) => Math.round(v)) : [0, 0, 0, 0];
  }

  async function sendImageSettings(roi) {
    const rov = selectedRov();
    if (!rov) return;
    const sequence = rov.image?.sequence;
    const reply = await runCommand($("#img-error"), rov.name, "image_settings", imageSettingsArgs(roi));
    if (reply?.ok === true) {
      app.requestedRoi.set(rov.name, { roi: roi.slice(), sequence });
      const budget = imageSettingsArgs(roi).size_bytes;
      if (budget > 0) rov.budget_bytes = budget; // as the server will count it
      if (rov.name === app.selected) {
        renderRoiBoxes();
        renderImageInfo();
      }
    }
  }

  // ---------------------------------------------------------------- region of interest

  let roiDrag = null; // {a, b}: fractions of the displayed image, while the mouse is down

  function imageFraction(e) {
    const r = $("#image").getBoundingClientRect();
    return {
      fx: r.width ? clamp((e.clientX - r.left) / r.width, 0, 1) : 0,
      fy: r.height ? clamp((e.clientY - r.top) / r.height, 0, 1) : 0,
      w: r.width, h: r.height,
    };
  }

  function drawDrag() {
    const box = $("#roi-drag");
    const { a, b } = roiDrag;
    box.hidden = false;
    box.style.left = `${Math.min(a.fx, b.fx) * 100}%`;
    box.style.top = `${Math.min(a.fy, b.fy) * 100}%`;
    box.style.width = `${Math.abs(a.fx - b.fx) * 100}%`;
    box.style.height = `${Math.abs(a.fy - b.fy) * 100}%`;
  }

  /** Fractions of the image to pixels [x0, y0, x1, y1], x1 and y1 exclusive. */
  function dragToRoi(a, b, dims) {
    const span = (f0, f1, size) => {
      const lo = clamp(Math.floor(Math.min(f0, f1) * size), 0, size);
      let hi = clamp(Math.ceil(Math.max(f0, f1) * size), 0, size);
      if (hi <= lo) hi = Math.min(size, lo + 1);
      return [lo, hi];
    };
    const [x0, x1] = span(a.fx, b.fx, dims.w);
    const [y0, y1] = span(a.fy, b.fy, dims.h);
    return [x0, y0, x1, y1];
  }

  function initRoi() {
    $("#roi-layer").addEventListener("mousedown", (e) => {
      if (e.button !== 0 || !$("#image").hasAttribute("src")) return;
      e.preventDefault();
      const at = imageFraction(e);
      roiDrag = { a: at, b: at };
      drawDrag();
    });
    window.addEventListener("mousemove", (e) => {
      if (!roiDrag) return;
      roiDrag.b = imageFraction(e);
      drawDrag();
    });
    window.addEventListener("mouseup", (e) => {
      if (!roiDrag) return;
      const { a } = roiDrag;
      const b = imageFraction(e);
      roiDrag = null;
      const dims = imageDims(selectedRov()?.image);
      const small = Math.abs(a.fx - b.fx) * b.w < ROI_MIN_PX || Math.abs(a.fy - b.fy) * b.h < ROI_MIN_PX;
      renderRoiBoxes(); // back to the ROI asked for, if any
      if (small || !dims) return;
      sendImageSettings(dragToRoi(a, b, dims));
    });
  }

  // ---------------------------------------------------------------- control panel

  function renderControlState() {
    const rov = selectedRov();
    const box = $("#control-state");
    let line, cls = "";
    if (!rov) line = "no ROV selected";
    else if (isMe(rov.owner)) [line, cls] = [`you control ${rov.name}`, "mine"];
    else if (rov.owner !== null && rov.owner !== undefined) line = `another console controls ${rov.name}`;
    else line = `nobody controls ${rov.name}`;
    if (app.notice) {
      line += ` — ${app.notice.text}`;
      cls = cls || "lost";
    }
    box.textContent = line;
    box.className = cls;
  }

  function initControls() {
    document.querySelector('button[data-action="arm"]').addEventListener("click",
      () => confirmThenRun($("#arm-error"), "arm", { arm: true }));
    document.querySelector('button[data-action="disarm"]').addEventListener("click",
      () => confirmThenRun($("#arm-error"), "arm", { arm: false }));
    document.querySelector('button[data-action="mode"]').addEventListener("click",
      () => confirmThenRun($("#mode-error"), "mode", { mode: $("#mode-select").value }));
    $("#confirm-yes").addEventListener("click", () => closeConfirm(true));
    $("#confirm-no").addEventListener("click", () => closeConfirm(false));
    document.addEventListener("keydown", (e) => {
      if (e.key === "Escape" && confirmAnswer) closeConfirm(false);
    });
    $("#take-control").addEventListener("click", () => {
      if (app.selected && !send({ type: "take_control", rov: app.selected })) {
        showError(null, "not connected to the console server");
      }
    });
    $("#goto-send").addEventListener("click", sendGoto);
    $("#goto-cancel").addEventListener("click", hideGoto);
    $("#img-apply").addEventListener("click", () => sendImageSettings(currentRoi(selectedRov())));
    $("#img-clear-roi").addEventListener("click", () => sendImageSettings([0, 0, 0, 0]));
    $("#image").addEventListener("load", renderRoiBoxes); // natural size known only now
  }

  // ---------------------------------------------------------------- teleoperation

  const teleop = {
    keys: new Set(), // teleop key codes held
    space: false, // the keyboard deadman
    latched: false, // after a forced stop: the deadman counts again once released, or the page is back
    active: null, // the ROV the sticks go to while the deadman is held
    last: null, // the sticks last sent
    lastAt: -Infinity,
    shown: "",
  };

  function isEditable(target) {
    if (!(target instanceof Element)) return false;
    if (target.closest("textarea, select, [contenteditable]")) return true;
    const input = target.closest("input");
    return !!input && !["checkbox", "radio", "button", "submit", "range"].includes(input.type);
  }

  const pressed = (b) => b === true || (isObj(b) && (b.pressed === true || (num(b.value) ?? 0) > 0.5));
  const deadzone = (v) => {
    const n = num(v) ?? 0;
    return Math.abs(n) < DEADZONE ? 0 : clamp(n, -1, 1);
  };
  const tidy = (v) => (v === 0 ? 0 : Math.round(clamp(v, -1, 1) * 1000) / 1000); // no -0, 3 decimals

  function readGamepad() {
    if (typeof navigator.getGamepads !== "function") return null;
    let pads;
    try {
      pads = navigator.getGamepads();
    } catch (err) {
      return null; // a permissions policy may forbid it
    }
    for (const pad of pads || []) if (pad && pad.connected !== false) return pad;
    return null;
  }

  /** What the gamepad and keyboard say now. */
  function readSticks() {
    const s = { x: 0, y: 0, z: 0, r: 0 };
    let deadman = teleop.space;
    const pad = readGamepad();
    if (pad) {
      const axes = pad.axes || [], buttons = pad.buttons || [];
      s.x = -deadzone(axes[1]);
      s.y = deadzone(axes[0]);
      s.z = -deadzone(axes[3]); // stick up is negative; up is positive for us
      s.r = deadzone(axes[2]);
      deadman = deadman || pressed(buttons[4]) || pressed(buttons[5]);
    }
    if (teleop.space) {
      for (const code of teleop.keys) {
        const [axis, sign] = KEY_AXES[code];
        s[axis] += sign;
      }
    }
    for (const axis of Object.keys(s)) s[axis] = tidy(s[axis]);
    if (!deadman) teleop.latched = false;
    return { sticks: s, deadman: deadman && !teleop.latched };
  }

  const sameSticks = (a, b) => !!a && !!b && a.x === b.x && a.y === b.y && a.z === b.z && a.r === b.r;

  function sendSticks(rov, sticks) {
    send({ type: "sticks", rov, x: sticks.x, y: sticks.y, z: sticks.z, r: sticks.r });
    teleop.last = { ...sticks };
    teleop.lastAt = performance.now();
  }

  /** Neutral at once to the ROV being driven (stopping must never wait for a slot). */
  function stopSticks() {
    const rov = teleop.active || (controls(app.selected) ? app.selected : null);
    teleop.active = null;
    if (rov && controls(rov)) sendSticks(rov, NEUTRAL);
    teleop.last = null;
  }

  function teleopTick() {
    const { sticks, deadman } = readSticks();
    const rov = app.selected;
    const mine = controls(rov);
    const live = deadman && mine && document.visibilityState !== "hidden";
    if (live) {
      if (teleop.active && teleop.active !== rov) stopSticks();
      teleop.active = rov;
      const since = performance.now() - teleop.lastAt;
      const changed = !sameSticks(sticks, teleop.last);
      if ((changed && since >= STICKS_MIN_GAP_MS) || since >= STICKS_KEEPALIVE_MS) sendSticks(rov, sticks);
    } else if (teleop.active) {
      stopSticks(); // deadman released, or control lost
    }
    showTeleop(sticks, deadman, live, mine);
  }

  function showTeleop(sticks, deadman, live, mine) {
    const values = ["x", "y", "z", "r"].map((k) => `${k} ${sticks[k].toFixed(2)}`).join(" ");
    const who = live ? `sending to ${app.selected}` : mine ? "in control" : "not in control";
    const line = `deadman ${deadman ? "held" : "released"} · ${values} · ${who}`;
    if (line === teleop.shown) return;
    teleop.shown = line;
    const box = $("#teleop-state");
    box.textContent = line;
    box.classList.toggle("live", live);
  }

  /** Blur, hidden tab, gamepad gone: neutral now, and keys held are forgotten
   * (their keyup will never come). */
  function forceNeutral() {
    teleop.keys.clear();
    teleop.space = false;
    teleop.latched = true;
    stopSticks();
    teleopTick();
  }

  function teleopSelectionChanged(previous) {
    if (teleop.active && teleop.active === previous) stopSticks();
  }

  function teleopDropped() {
    // The server sends neutral sticks for every ROV of a client that goes away.
    teleop.active = null;
    teleop.last = null;
  }

  function initTeleop() {
    document.addEventListener("keydown", (e) => {
      if (isEditable(e.target) || e.ctrlKey || e.metaKey || e.altKey) return;
      if (e.code === "Space") {
        e.preventDefault(); // no page scroll, no button press: Space is the deadman here
        if (!e.repeat && !teleop.space) teleop.latched = false; // a fresh press
        teleop.space = true;
      } else if (KEY_AXES[e.code]) {
        teleop.keys.add(e.code);
        if (teleop.space) e.preventDefault();
      } else return;
      teleopTick();
    });
    document.addEventListener("keyup", (e) => {
      if (e.code === "Space") {
        if (!isEditable(e.target)) e.preventDefault();
        teleop.space = false;
      } else if (KEY_AXES[e.code]) teleop.keys.delete(e.code);
      else return;
      teleopTick();
    });
    const unlatch = () => { teleop.latched = false; };
    window.addEventListener("blur", forceNeutral);
    window.addEventListener("focus", unlatch);
    document.addEventListener("visibilitychange", () => {
      if (document.visibilityState === "hidden") forceNeutral();
      else unlatch();
    });
    window.addEventListener("gamepaddisconnected", forceNeutral);
    window.addEventListener("gamepadconnected", unlatch);
    setInterval(teleopTick, PAD_POLL_MS);
  }

  // ---------------------------------------------------------------- start

  window.umci = {
    command,
    get state() { return app.state; },
    get selected() { return app.selected; },
    set selected(name) { select(name); },
    get client() { return app.client; },
    select,
    map: { toScreen, toWorld, fit: fitMap, view: mapView },
  };

  function start() {
    initMap();
    initRoi();
    initControls();
    initTeleop();
    renderAll();
    setInterval(tickAges, AGE_TICK_MS);
    $("#connection").textContent = "connecting…";
    connect();
    setTimeout(fleetFallback, FLEET_FALLBACK_MS);
  }

  if (document.readyState === "loading") document.addEventListener("DOMContentLoaded", start);
  else start();
})();
