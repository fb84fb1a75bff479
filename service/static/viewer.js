// The web viewer: drives the /v1 API of the server that serves this page, nothing else.
// Frames: GET /v1/scenes/{scene}/frame.png with the sidebar's options, at most one request in flight
// (a change while one renders marks the frame stale; the newest options go out when it returns).
// Uploads: POST /v1/scenes (multipart) from the file input or a file dropped on the upload box.
"use strict";

const REFLECTION_MODES = ["none", "sky", "probes", "parallax"];
// Server-Timing lists queue and the render phases in order (each followed by its parts, `phase.part`),
// then these two, which span them.
const TIMING_ENVELOPE = ["worker", "total"];
const FACE_NAMES = ["px", "nx", "py", "ny", "pz", "nz"];
const DEFAULT_FPS = 24;
const FIRST_SCENE = "reflections_showcase"; // shown when the link names no scene and the server has it
const ELAPSED_INTERVAL_MS = 100;
const STATS_MIN_INTERVAL_MS = 1500;
const API_KEY_STORAGE = "probe-viewer-api-key";

// Sidebar controls ↔ request options; `fallback` is the value a missing URL parameter takes.
const OPTIONS = {
  camera: { fallback: "", allowed: null },
  reflections: { fallback: "parallax", allowed: REFLECTION_MODES },
  lighting: { fallback: "lights", allowed: ["lights", "lights+probes"] },
  bounces: { fallback: "1", allowed: ["1", "2", "3", "4"] },
  probe_size: { fallback: "", allowed: /^\d{1,4}$/ },
  strategy: { fallback: "auto", allowed: ["auto", "gs", "instanced", "multipass"] },
  tonemap: { fallback: "aces", allowed: ["aces", "reinhard", "none"] },
  exposure: { fallback: "0", allowed: /^-?\d+(\.\d+)?$/ },
  debug: { fallback: "", allowed: ["boxes", "weights", "coverage"] },
};
const CONTROL_IDS = { camera: "camera", reflections: "reflections", lighting: "lighting", bounces: "bounces",
  probe_size: "probe-size", strategy: "strategy", tonemap: "tonemap", exposure: "exposure", debug: "debug" };

// What an HTTP status means to someone looking at the page.
const STATUS_WORDS = {
  0: "the server did not answer",
  400: "the server refused an option",
  401: "this server needs an API key (enter it under Connection)",
  404: "not found",
  413: "too large for this server",
  422: "the scene cannot be read",
  429: "the server is busy (its queue is full)",
  500: "the server failed",
  503: "no render worker is ready",
  504: "the render took longer than the server's deadline",
  507: "the server has no room to store the bake",
};

const $ = (id) => document.getElementById(id);

const state = {
  scene: "",
  time: null,
  width: 640,
  height: 360,
  options: Object.fromEntries(Object.entries(OPTIONS).map(([name, spec]) => [name, spec.fallback])),
};
let sceneInfo = null; // GET /v1/scenes/{scene} of the scene shown

// ---- the API ---------------------------------------------------------------------------------------

class ApiError extends Error {
  constructor(status, code, detail, problems = [], retryAfter = null) {
    super(detail);
    this.status = status;
    this.code = code;
    this.detail = detail;
    this.problems = problems;
    this.retryAfter = retryAfter;
  }
}

function apiKey() {
  return sessionStorage.getItem(API_KEY_STORAGE) || "";
}

async function api(path, init = {}) {
  const headers = new Headers(init.headers || {});
  if (apiKey()) headers.set("Authorization", `Bearer ${apiKey()}`);
  let response;
  try {
    response = await fetch(path, { ...init, headers });
  } catch (error) {
    throw new ApiError(0, "network", `${path} could not be reached (${error.message})`);
  }
  if (!response.ok) throw await errorFromResponse(response);
  return response;
}

async function errorFromResponse(response) {
  const retryAfter = response.headers.get("Retry-After");
  let body = null;
  try {
    body = await response.json();
  } catch (ignored) {
    // not the API's JSON error (a proxy's page, say): fall back to the status line
  }
  if (body && typeof body.error === "string") {
    return new ApiError(response.status, body.error, String(body.detail ?? ""), body.problems || [], retryAfter);
  }
  const statusLine = `HTTP ${response.status} ${response.statusText}`.trim();
  return new ApiError(response.status, `http_${response.status}`, statusLine, [], retryAfter);
}

async function apiJson(path, init) {
  return (await api(path, init)).json();
}

// ---- messages --------------------------------------------------------------------------------------

function showError(box, context, error) {
  const words = STATUS_WORDS[error.status] || (error.status >= 500 ? STATUS_WORDS[500] : "the request failed");
  box.replaceChildren();
  const title = document.createElement("p");
  title.className = "error-title";
  title.textContent = `${context}: ${words}.`;
  const detail = document.createElement("p");
  detail.className = "error-detail";
  detail.textContent = error.detail || error.message || String(error);
  box.append(title, detail);
  for (const problem of error.problems || []) {
    const item = document.createElement("p");
    item.className = "error-problem";
    item.textContent = problem;
    box.append(item);
  }
  const code = document.createElement("p");
  code.className = "error-code";
  const retry = error.retryAfter ? ` · retry after ${error.retryAfter} s` : "";
  code.textContent = error.status ? `HTTP ${error.status} · ${error.code}${retry}` : error.code || "";
  box.append(code);
  box.hidden = false;
}

function clearError(box) {
  box.hidden = true;
  box.replaceChildren();
}

function describeFailure(error) {
  return error instanceof ApiError ? error : new ApiError(null, "viewer", String(error.message || error));
}

// ---- URL ⇄ state -----------------------------------------------------------------------------------

function accepts(name, value) {
  const { fallback, allowed } = OPTIONS[name];
  if (value === fallback || allowed === null) return true;
  return Array.isArray(allowed) ? allowed.includes(value) : allowed.test(value);
}

function readUrl() {
  const params = new URLSearchParams(location.search);
  state.scene = params.get("scene") || "";
  const time = Number(params.get("time"));
  state.time = params.has("time") && Number.isFinite(time) ? time : null;
  const width = parseInt(params.get("width"), 10);
  const height = parseInt(params.get("height"), 10);
  if (width > 0 && height > 0) [state.width, state.height] = [width, height];
  for (const name of Object.keys(OPTIONS)) {
    const value = params.get(name);
    if (value !== null && accepts(name, value)) state.options[name] = value;
  }
}

function writeUrl() {
  const params = new URLSearchParams({ scene: state.scene });
  if (state.time !== null && sceneInfo && state.time !== timeRange()[0]) params.set("time", String(state.time));
  params.set("width", String(state.width));
  params.set("height", String(state.height));
  for (const [name, spec] of Object.entries(OPTIONS)) {
    if (state.options[name] !== spec.fallback) params.set(name, state.options[name]);
  }
  history.replaceState(null, "", `?${params}`);
}

// ---- controls --------------------------------------------------------------------------------------

function syncControls() {
  $("scene").value = state.scene;
  const sizeSelect = $("size");
  const sizeValue = `${state.width}x${state.height}`;
  if (![...sizeSelect.options].some((option) => option.value === sizeValue)) {
    sizeSelect.append(new Option(`${state.width} × ${state.height} (from the link)`, sizeValue));
  }
  sizeSelect.value = sizeValue;
  for (const [name, id] of Object.entries(CONTROL_IDS)) $(id).value = state.options[name];
  $("api-key").value = apiKey();
}

function setOption(name, value) {
  if (state.options[name] === value) return;
  state.options[name] = value;
  $(CONTROL_IDS[name]).value = value;
  optionsChanged();
}

function optionsChanged() {
  writeUrl();
  requestFrame();
}

function bindControls() {
  $("controls").addEventListener("submit", (event) => event.preventDefault());
  $("scene").addEventListener("change", (event) => loadScene(event.target.value)); // the time stays if in range
  $("size").addEventListener("change", (event) => {
    [state.width, state.height] = event.target.value.split("x").map(Number);
    optionsChanged();
  });
  for (const [name, id] of Object.entries(CONTROL_IDS)) {
    $(id).addEventListener("change", (event) => {
      if (accepts(name, event.target.value)) {
        state.options[name] = event.target.value;
        optionsChanged();
      }
    });
  }
  $("time").addEventListener("input", (event) => {
    pause();
    setTime(Number(event.target.value));
    requestFrame();
  });
  $("play").addEventListener("click", () => (playback.playing ? pause() : play()));
  $("api-key").addEventListener("change", (event) => {
    sessionStorage.setItem(API_KEY_STORAGE, event.target.value.trim());
    start();
  });
  document.addEventListener("keydown", onShortcut);
}

function isTextEntry(element) {
  if (element.isContentEditable || element.tagName === "TEXTAREA") return true;
  return element.tagName === "INPUT" && !["range", "checkbox", "radio", "button"].includes(element.type);
}

// The original study's keys: L lights, M lights + probes, R the next reflection mode; Space plays.
function onShortcut(event) {
  if (event.ctrlKey || event.metaKey || event.altKey || isTextEntry(event.target)) return;
  const key = event.key.toLowerCase();
  if (key === "l") setOption("lighting", "lights");
  else if (key === "m") setOption("lighting", "lights+probes");
  else if (key === "r") {
    const next = (REFLECTION_MODES.indexOf(state.options.reflections) + 1) % REFLECTION_MODES.length;
    setOption("reflections", REFLECTION_MODES[next]);
  } else if (key === " " && !["BUTTON", "SELECT", "SUMMARY", "A"].includes(event.target.tagName)) {
    if (playback.playing) pause();
    else play();
  } else return;
  event.preventDefault();
}

// ---- scenes ----------------------------------------------------------------------------------------

async function loadSceneList() {
  const list = await apiJson("/v1/scenes");
  const select = $("scene");
  select.replaceChildren();
  for (const entry of list.scenes) {
    const name = entry.name ? `${entry.name} (${entry.id})` : entry.id;
    select.append(new Option(entry.error ? `${name} (cannot be opened)` : name, entry.id));
  }
  return list.scenes.map((entry) => entry.id);
}

function timeRange() {
  const range = sceneInfo && sceneInfo.time_range;
  return Array.isArray(range) && range.length === 2 ? range : [0, 0];
}

function sceneFps() {
  return sceneInfo && sceneInfo.fps > 0 ? sceneInfo.fps : DEFAULT_FPS;
}

async function loadScene(sceneId) {
  pause();
  state.scene = sceneId;
  sceneInfo = null;
  if (![...$("scene").options].some((option) => option.value === sceneId)) {
    $("scene").append(new Option(sceneId, sceneId));
  }
  $("scene").value = sceneId;
  writeUrl();
  showPlaceholder(`Loading ${sceneId}…`);
  resetProbePanel();
  let info;
  try {
    info = await apiJson(`/v1/scenes/${encodeURIComponent(sceneId)}`);
  } catch (error) {
    if (state.scene !== sceneId) return;
    showError($("frame-error"), `Scene “${sceneId}”`, describeFailure(error));
    showPlaceholder(`No frame: scene “${sceneId}” could not be loaded.`);
    setFrameControlsEnabled(false);
    return;
  }
  if (state.scene !== sceneId) return;
  clearError($("frame-error"));
  sceneInfo = info;
  setFrameControlsEnabled(true);
  showSceneFacts(info);
  setupTimeSlider();
  setupCameras(info.cameras || []);
  setupProbes(info.probes || []);
  writeUrl();
  requestFrame();
}

function setFrameControlsEnabled(enabled) {
  for (const element of $("controls").elements) {
    if (!["scene", "api-key", "upload"].includes(element.id) && element.tagName !== "FIELDSET") element.disabled = !enabled;
  }
  $("probe-panel").classList.toggle("disabled", !enabled);
}

function showSceneFacts(info) {
  const [start, end] = timeRange();
  const probes = info.probes || [];
  const automatic = probes.filter((probe) => probe.automatic).length;
  setFacts($("scene-facts"), [
    ["time codes", start === end ? `${start}` : `${start} – ${end}`],
    ["frame rate", `${sceneFps()} fps`],
    ["up axis", info.up_axis || "?"],
    ["triangles", info.triangles != null ? info.triangles.toLocaleString("en") : "?"],
    ["probes", `${probes.length}${automatic ? ` (${automatic} automatic)` : ""}`],
    ["reflective", `${(info.reflective || []).length}`],
  ]);
}

function setFacts(list, entries) {
  list.replaceChildren();
  for (const [name, value] of entries) {
    const term = document.createElement("dt");
    term.textContent = name;
    const description = document.createElement("dd");
    description.textContent = value;
    list.append(term, description);
  }
}

function setupTimeSlider() {
  const [start, end] = timeRange();
  const slider = $("time");
  slider.min = String(start);
  slider.max = String(end);
  if (state.time === null || state.time < start || state.time > end) state.time = start;
  slider.value = String(state.time);
  const still = end <= start;
  slider.disabled = still;
  $("play").disabled = still;
  updateTimeReadout();
}

function setTime(time) {
  state.time = time;
  $("time").value = String(time);
  updateTimeReadout();
  writeUrl();
}

function updateTimeReadout() {
  const [, end] = timeRange();
  $("time-readout").textContent = `t = ${state.time} / ${end}`;
}

function setupCameras(cameras) {
  const select = $("camera");
  select.replaceChildren(new Option("First camera", ""));
  for (const path of cameras) select.append(new Option(path, path));
  if (!cameras.includes(state.options.camera)) state.options.camera = "";
  select.value = state.options.camera;
}

// ---- playback --------------------------------------------------------------------------------------

// Time follows the wall clock at the scene's frame rate: t = t₀ + ⌊elapsed_s · fps⌋, wrapping at the
// end. Frames the renderer cannot keep up with are skipped, not queued.
const playback = { playing: false, startedAt: 0, startTime: 0, handle: 0 };

function play() {
  const [start, end] = timeRange();
  if (!sceneInfo || end <= start) return;
  playback.playing = true;
  playback.startedAt = performance.now();
  playback.startTime = state.time >= end ? start : state.time;
  $("play").textContent = "Pause";
  $("play").setAttribute("aria-pressed", "true");
  playback.handle = requestAnimationFrame(advance);
}

function pause() {
  if (!playback.playing) return;
  playback.playing = false;
  cancelAnimationFrame(playback.handle);
  $("play").textContent = "Play";
  $("play").setAttribute("aria-pressed", "false");
}

function advance(now) {
  if (!playback.playing) return;
  const [start, end] = timeRange();
  const frameCount = Math.floor(end - start) + 1;
  const elapsedFrames = Math.floor(((now - playback.startedAt) / 1000) * sceneFps());
  const time = start + ((playback.startTime - start + elapsedFrames) % frameCount);
  if (time !== state.time) {
    setTime(time);
    requestFrame();
  }
  playback.handle = requestAnimationFrame(advance);
}

// ---- frames ----------------------------------------------------------------------------------------

// `lastMs`: the round trip of the last frame shown, against which a frame in flight counts its time.
const frames = { inFlight: false, stale: false, url: null, lastMs: null, ticker: 0 };

function frameQuery() {
  const query = new URLSearchParams({ time: String(state.time), width: String(state.width),
    height: String(state.height) });
  for (const [name, value] of Object.entries(state.options)) {
    if (value !== "") query.set(name, value);
  }
  return query.toString();
}

function requestFrame() {
  frames.stale = true;
  pumpFrames();
}

async function pumpFrames() {
  if (frames.inFlight || !frames.stale || !sceneInfo) return;
  frames.stale = false;
  frames.inFlight = true;
  const figure = $("frame-figure");
  figure.dataset.state = "loading";
  const sceneId = state.scene;
  const query = frameQuery();
  const started = performance.now();
  showElapsed(started);
  frames.ticker = setInterval(() => showElapsed(started), ELAPSED_INTERVAL_MS);
  let failed = false;
  try {
    const response = await api(`/v1/scenes/${encodeURIComponent(sceneId)}/frame.png?${query}`);
    const blob = await response.blob();
    if (sceneId === state.scene) {
      await showFrame(blob, sceneId, query);
      frames.lastMs = performance.now() - started;
      showFrameTiming(response.headers.get("Server-Timing"), frames.lastMs);
      clearError($("frame-error"));
      refreshStats();
    }
  } catch (error) {
    failed = true;
    if (sceneId === state.scene) {
      showError($("frame-error"), "Frame", describeFailure(error));
      if ($("frame").hidden) showPlaceholder("No frame: the render failed (see the message above).");
    }
  } finally {
    clearInterval(frames.ticker);
    $("frame-elapsed").hidden = true;
    frames.inFlight = false;
    if (frames.stale && sceneInfo) pumpFrames();
    else figure.dataset.state = failed ? "error" : "ready";
  }
}

// Shows `blob` in `image` once it has decoded (until then the image keeps what it showed) and
// revokes the object URL it replaces; returns the new object URL.
async function showBlob(image, blob, previousUrl) {
  const url = URL.createObjectURL(blob);
  image.src = url;
  await image.decode();
  if (previousUrl) URL.revokeObjectURL(previousUrl);
  return url;
}

// `Rendering… 1.2 s (last frame 340 ms)` while a frame is in flight.
function showElapsed(started) {
  const elapsed = $("frame-elapsed");
  const last = frames.lastMs === null ? "first frame" : `last frame ${formatMs(frames.lastMs)} ms`;
  elapsed.textContent = `Rendering… ${((performance.now() - started) / 1000).toFixed(1)} s (${last})`;
  elapsed.hidden = false;
}

async function showFrame(blob, sceneId, query) {
  const image = $("frame");
  frames.url = await showBlob(image, blob, frames.url);
  const shown = new URLSearchParams(query);
  image.dataset.query = query;
  image.alt = `Frame of ${sceneId} at time ${shown.get("time")}, ${shown.get("reflections")} reflections`;
  image.hidden = false;
  $("frame-placeholder").hidden = true;
  document.documentElement.style.setProperty("--frame-aspect", `${image.naturalWidth} / ${image.naturalHeight}`);
  showCaption(sceneId, shown);
}

function showPlaceholder(text) {
  const image = $("frame");
  image.hidden = true;
  image.removeAttribute("src");
  delete image.dataset.query;
  if (frames.url) URL.revokeObjectURL(frames.url);
  frames.url = null;
  $("frame-placeholder").textContent = text;
  $("frame-placeholder").hidden = false;
  $("frame-caption").textContent = "";
  $("debug-note").hidden = true;
}

// The caption and the debug note describe the frame shown (its request's query), not the controls.
function showCaption(sceneId, shown) {
  const parts = [sceneId, `t = ${shown.get("time")}`, `${shown.get("width")} × ${shown.get("height")}`,
    `reflections ${shown.get("reflections")}`, `lighting ${shown.get("lighting")}`, `bounces ${shown.get("bounces")}`,
    `probes ${shown.get("probe_size") || "scene size"}`, `strategy ${shown.get("strategy")}`];
  if (shown.get("debug")) parts.push(`debug ${shown.get("debug")}`);
  $("frame-caption").textContent = parts.join(" · ");
  const note = debugNote(shown.get("debug"), (sceneInfo && sceneInfo.probes) || []);
  $("debug-note").textContent = note;
  $("debug-note").hidden = !note;
}

// Why a debug view draws nothing on this scene, or "" when it has something to draw.
function debugNote(view, probes) {
  if (!view) return "";
  if (probes.length === 0) return `Nothing to draw: this scene has no probes, so the ${view} view shows only the sky's share.`;
  if (view === "boxes" && !probes.some((probe) => probe.box_min)) {
    return "Nothing to draw: this scene's probes are all automatic (or unbounded), and such probes have no " +
      "proxy or influence box.";
  }
  return "";
}

// ---- timing ----------------------------------------------------------------------------------------

// `queue;dur=0.4, load;dur=2.1, capture;dur=5.0;desc="gs", …, worker;dur=14, total;dur=15`
function parseServerTiming(header) {
  const entries = {};
  for (const part of (header || "").split(",")) {
    const [name, ...fields] = part.trim().split(";");
    if (!name) continue;
    const entry = { dur: null, desc: "" };
    for (const field of fields) {
      const [key, raw = ""] = field.trim().split("=");
      if (key === "dur") entry.dur = Number(raw);
      if (key === "desc") entry.desc = raw.replace(/^"|"$/g, "");
    }
    entries[name] = entry;
  }
  return entries;
}

function formatMs(value) {
  return value == null || !Number.isFinite(value) ? "–" : value < 10 ? value.toFixed(2) : value.toFixed(1);
}

// The bar spans the server's total; each render phase takes dur / total of it, `other` the rest
// (hand-over to the worker, scheduling). A phase's parts (`capture.shadow_maps`, …, listed after it)
// divide its segment by dur / the phase's dur and follow it in the legend.
function showFrameTiming(header, roundTripMs) {
  const timing = parseServerTiming(header);
  const total = timing.total && timing.total.dur > 0 ? timing.total.dur : null;
  const bar = $("timing-bar");
  const legend = $("timing-legend");
  bar.replaceChildren();
  legend.replaceChildren();
  if (total === null) {
    $("timing-summary").textContent = "The server sent no Server-Timing header for this frame.";
    bar.setAttribute("aria-label", "no timing");
    return;
  }
  const named = Object.keys(timing).filter((name) => !TIMING_ENVELOPE.includes(name) && timing[name].dur !== null);
  const phases = named.filter((name) => !name.includes("."))
    .map((name) => ({ name, dur: timing[name].dur, desc: timing[name].desc,
                      parts: named.filter((part) => part.startsWith(`${name}.`)).map((part) => ({ name: part, dur: timing[part].dur })) }));
  const accounted = phases.reduce((sum, phase) => sum + phase.dur, 0);
  phases.push({ name: "other", dur: Math.max(0, total - accounted), desc: "", parts: [] });
  for (const phase of phases) {
    const label = `${phase.name}${phase.desc ? ` (${phase.desc})` : ""}`;
    const segment = document.createElement("span");
    segment.className = `segment phase-${phase.name}`;
    segment.style.width = `${(100 * phase.dur) / total}%`;
    segment.title = `${label}: ${formatMs(phase.dur)} ms`;
    phase.parts.forEach((part, index) => {
      const piece = document.createElement("span");
      piece.className = `part part-${index % 4}`;
      piece.style.width = phase.dur > 0 ? `${(100 * part.dur) / phase.dur}%` : "0%";
      piece.title = `${part.name}: ${formatMs(part.dur)} ms`;
      segment.append(piece);
    });
    bar.append(segment);
    const item = document.createElement("li");
    item.className = `phase-${phase.name}`;
    item.dataset.phase = phase.name;
    item.textContent = `${label} ${formatMs(phase.dur)} ms`;
    legend.append(item);
    phase.parts.forEach((part, index) => {
      const partItem = document.createElement("li");
      partItem.className = `part part-${index % 4} phase-${phase.name}`;
      partItem.dataset.part = part.name;
      partItem.textContent = `${part.name} ${formatMs(part.dur)} ms`;
      legend.append(partItem);
    });
  }
  bar.setAttribute("aria-label", phases.map((phase) => `${phase.name} ${formatMs(phase.dur)} ms`).join(", "));
  $("timing-summary").textContent =
    `Last frame: ${formatMs(total)} ms on the server, ${formatMs(roundTripMs)} ms round trip in the page.`;
}

// At most one /v1/stats request per STATS_MIN_INTERVAL_MS; a refresh asked for meanwhile runs once,
// at the end of the interval.
const stats = { lastRefresh: -Infinity, timer: 0, again: false };

function refreshStats() {
  if (stats.timer) {
    stats.again = true;
    return;
  }
  const wait = Math.max(0, stats.lastRefresh + STATS_MIN_INTERVAL_MS - performance.now());
  stats.timer = setTimeout(async () => {
    stats.lastRefresh = performance.now();
    try {
      showStats(await apiJson("/v1/stats"));
      clearError($("stats-error"));
    } catch (error) {
      showError($("stats-error"), "Statistics", describeFailure(error));
    } finally {
      stats.timer = 0;
      if (stats.again) {
        stats.again = false;
        refreshStats();
      }
    }
  }, wait);
}

function showStats(answer) {
  const rows = [];
  for (const [name, summary] of Object.entries(answer.phases || {})) {
    if (summary && typeof summary.count === "number") rows.push([name, summary]);
    else for (const [strategy, nested] of Object.entries(summary || {})) rows.push([`${name} · ${strategy}`, nested]);
  }
  const body = $("stats-table").tBodies[0];
  body.replaceChildren();
  for (const [name, summary] of rows.filter(([, summary]) => summary.count > 0)) {
    const row = body.insertRow();
    const header = document.createElement("th");
    header.scope = "row";
    header.textContent = name;
    row.append(header);
    row.insertCell().textContent = String(summary.count);
    for (const key of ["mean", "p50", "p95", "p99"]) row.insertCell().textContent = formatMs(summary[key]);
  }
  const gl = answer.gl || {};
  if (gl.renderer) $("server-status").textContent = `GL: ${gl.renderer}${gl.vendor ? ` (${gl.vendor})` : ""}`;
}

// ---- probes ----------------------------------------------------------------------------------------

const bakes = { serial: 0, shownKey: null, crossUrl: null };

function setupProbes(probes) {
  const select = $("probe");
  select.replaceChildren();
  for (const probe of probes) {
    select.append(new Option(probe.automatic ? `${probe.path} (automatic)` : probe.path, probe.path));
  }
  const none = probes.length === 0;
  select.disabled = none;
  $("bake").disabled = none;
  $("probe-status").textContent = none ? "This scene has no probes." : "";
  if ($("probe-panel").open && !none) bakeProbe();
}

function resetProbePanel() {
  bakes.serial += 1;
  bakes.shownKey = null;
  $("cross-figure").hidden = true;
  $("probe-downloads").replaceChildren();
  $("probe-facts").replaceChildren();
  $("probe-status").textContent = "";
  clearError($("probe-error"));
}

function bakeRequest() {
  return {
    scene: state.scene,
    probe: $("probe").value,
    time: state.time,
    size: Number($("bake-size").value),
    layout: $("bake-layout").value,
    format: $("bake-format").value,
    preset: $("bake-preset").value,
    exposure: Number($("bake-exposure").value) || 0,
    tonemap: $("bake-tonemap").value,
    strategy: state.options.strategy,
    reflections: state.options.reflections,
    lighting: state.options.lighting,
    bounces: Number(state.options.bounces),
  };
}

async function bakeProbe() {
  if (!sceneInfo || !$("probe").value) return;
  const request = bakeRequest();
  const serial = ++bakes.serial;
  bakes.shownKey = JSON.stringify(request);
  $("probe-panel").dataset.state = "baking";
  $("probe-status").textContent = `Baking ${request.probe} at t = ${request.time}, ${request.size} px faces…`;
  clearError($("probe-error"));
  try {
    const manifest = await apiJson("/v1/bakes", {
      method: "POST", headers: { "Content-Type": "application/json" }, body: JSON.stringify(request),
    });
    const crossUrl = manifest.urls.files["cross.png"];
    const blob = crossUrl ? await (await api(crossUrl)).blob() : null;
    if (serial !== bakes.serial) return;
    if (blob) await showCross(blob, manifest);
    else $("cross-figure").hidden = true; // only a cross in PNG is shown; the files are the links below
    showBakeDetails(manifest);
    refreshStats();
    $("probe-status").textContent = `Baked ${manifest.probe || request.probe} at t = ${request.time}.`;
    $("probe-panel").dataset.state = "ready";
  } catch (error) {
    if (serial !== bakes.serial) return;
    bakes.shownKey = null;
    $("probe-status").textContent = "";
    showError($("probe-error"), `Bake of ${request.probe}`, describeFailure(error));
    $("probe-panel").dataset.state = "error";
  }
}

async function showCross(blob, manifest) {
  const image = $("cross");
  bakes.crossUrl = await showBlob(image, blob, bakes.crossUrl);
  const size = manifest.face_size;
  image.dataset.faceSize = String(size);
  image.alt = `The six faces of ${manifest.probe || "the probe"} as a horizontal cross, ${size} px each`;
  $("cross-caption").textContent =
    `Horizontal cross, 4N × 3N = ${image.naturalWidth} × ${image.naturalHeight} (N = ${size}); ` +
    "transparent cells are unused.";
  $("cross-figure").hidden = false;
}

function vector(values) {
  return Array.isArray(values) ? `(${values.map((value) => Number(value).toFixed(2)).join(", ")})` : "none";
}

function boxText(box) {
  return box && box.min ? `${vector(box.min)} – ${vector(box.max)}` : "none (infinite)";
}

function showBakeDetails(manifest) {
  const phaseText = Object.entries(manifest.phases_ms || {}).filter(([, value]) => typeof value === "number")
    .map(([name, value]) => `${name} ${formatMs(value)}`).join(", ");
  setFacts($("probe-facts"), [
    ["bake id", manifest.id],
    ["time code", String(manifest.time_code)],
    ["capture position", vector(manifest.position)],
    ["proxy box", boxText(manifest.proxy_box)],
    ["influence box", boxText(manifest.influence_box)],
    ["face size", `${manifest.face_size} px`],
    ["strategy", (manifest.options && manifest.options.strategy_used) || "?"],
    ["phases (ms)", phaseText || "–"],
  ]);
  const links = [["Everything (.zip)", manifest.urls.zip, `${manifest.id}.zip`],
    ["manifest.json", manifest.urls.manifest, "manifest.json"],
    ["cross.png", manifest.urls.files["cross.png"], "cross.png"]];
  for (const face of FACE_NAMES) {
    if (manifest.urls.faces[face]) links.push([`${face}.exr`, manifest.urls.faces[face], `${face}.exr`]);
  }
  const faceFiles = new Set(FACE_NAMES.map((face) => `${face}.exr`).concat(["cross.png", "manifest.json"]));
  for (const name of manifest.files || []) {  // the preset's engine files and README.txt
    if (!faceFiles.has(name) && !name.endsWith(".png") && manifest.urls.files[name]) {
      links.push([name, manifest.urls.files[name], name]);
    }
  }
  const nav = $("probe-downloads");
  nav.replaceChildren();
  for (const [label, href, filename] of links) {
    const link = document.createElement("a");
    link.href = href;
    link.download = filename;
    link.textContent = label;
    link.addEventListener("click", downloadWithKey);
    nav.append(link);
  }
}

// A plain link cannot carry the API key: with a key, fetch the file and save it from a blob.
async function downloadWithKey(event) {
  if (!apiKey()) return;
  event.preventDefault();
  const link = event.currentTarget;
  try {
    const blob = await (await api(link.getAttribute("href"))).blob();
    const saver = document.createElement("a");
    saver.href = URL.createObjectURL(blob);
    saver.download = link.download;
    saver.click();
    setTimeout(() => URL.revokeObjectURL(saver.href), 10000);
  } catch (error) {
    showError($("probe-error"), `Download of ${link.download}`, describeFailure(error));
  }
}

// Opening the panel, or choosing another probe or size while it is open, bakes unless the cross
// shown is already of that request; the button bakes again (at the current time and options).
function bindProbePanel() {
  const bakeIfNew = () => {
    if ($("probe-panel").open && bakes.shownKey !== JSON.stringify(bakeRequest())) bakeProbe();
  };
  $("probe-panel").addEventListener("toggle", bakeIfNew);
  $("probe").addEventListener("change", bakeIfNew);
  $("bake-layout").addEventListener("change", () => {
    const exrOnly = $("bake-layout").selectedOptions[0].hasAttribute("data-exr-only");
    $("bake-format").querySelector("option[value=png]").disabled = exrOnly;
    if (exrOnly) $("bake-format").value = "exr";
  });
  for (const id of ["bake-size", "bake-layout", "bake-format", "bake-preset", "bake-exposure", "bake-tonemap"]) {
    $(id).addEventListener("change", bakeIfNew);
  }
  $("bake").addEventListener("click", bakeProbe);
}

// ---- uploads ---------------------------------------------------------------------------------------

async function uploadScene(file) {
  const form = new FormData();
  form.append("file", file, file.name);
  $("upload-status").textContent = `Uploading ${file.name}…`;
  $("upload-warnings").hidden = true;
  clearError($("upload-error"));
  let answer;
  try {
    answer = await apiJson("/v1/scenes", { method: "POST", body: form });
  } catch (error) {
    $("upload-status").textContent = "";
    showError($("upload-error"), `Upload of ${file.name}`, describeFailure(error));
    return;
  }
  const how = answer.created ? "uploaded as" : "was uploaded before:";
  $("upload-status").textContent = `${file.name} ${how} ${answer.id}, ${answer.warnings.length} warning(s).`;
  showUploadWarnings(answer.warnings);
  await loadSceneList();
  await loadScene(answer.id);
}

function showUploadWarnings(warnings) {
  const list = $("upload-warnings");
  list.replaceChildren();
  for (const warning of warnings) {
    const item = document.createElement("li");
    item.textContent = `${warning.prim}: ${warning.feature}: ${warning.detail}`;
    list.append(item);
  }
  list.hidden = warnings.length === 0;
}

function bindUploads() {
  const zone = $("upload-zone");
  $("upload").addEventListener("change", (event) => {
    if (event.target.files.length) uploadScene(event.target.files[0]);
    event.target.value = "";
  });
  zone.addEventListener("dragover", (event) => {
    event.preventDefault();
    zone.classList.add("dragging");
  });
  zone.addEventListener("dragleave", () => zone.classList.remove("dragging"));
  zone.addEventListener("drop", (event) => {
    event.preventDefault();
    zone.classList.remove("dragging");
    const [file] = event.dataTransfer.files;
    if (file) uploadScene(file);
  });
}

// ---- start -----------------------------------------------------------------------------------------

// The exposure inputs take the server's range: the minimum and maximum of its OpenAPI schema.
async function loadLimits() {
  let schemas;
  try {
    schemas = (await apiJson("/openapi.json")).components.schemas;
  } catch (ignored) {
    return; // the server's own 400 still refuses an exposure out of range
  }
  for (const [id, schema] of [["exposure", "RenderRequest"], ["bake-exposure", "BakeRequest"]]) {
    const exposure = schemas[schema].properties.exposure;
    $(id).min = String(exposure.minimum);
    $(id).max = String(exposure.maximum);
  }
}

async function start() {
  clearError($("frame-error"));
  let sceneIds;
  try {
    sceneIds = await loadSceneList();
  } catch (error) {
    showError($("frame-error"), "Scene list", describeFailure(error));
    showPlaceholder("No frame: the scene list could not be loaded.");
    $("server-status").textContent = "The server answered with an error.";
    return;
  }
  $("server-status").textContent = `${sceneIds.length} scene(s) on this server`;
  refreshStats();
  loadLimits();
  const sceneId = state.scene || (sceneIds.includes(FIRST_SCENE) ? FIRST_SCENE : sceneIds[0]);
  if (!sceneId) {
    showPlaceholder("This server has no scenes.");
    return;
  }
  await loadScene(sceneId);
}

document.addEventListener("DOMContentLoaded", () => {
  readUrl();
  syncControls();
  bindControls();
  bindProbePanel();
  bindUploads();
  $("stats-refresh").addEventListener("click", () => refreshStats());
  start();
});
