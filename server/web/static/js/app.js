// The page: login, who am I, building and floor, the views (hash routes #/map, #/binds,
// #/import, #/live). #app and #map carry data-ready="true" once the current view has
// drawn the current floor (data-view, data-building and data-floor say which).

import { api, clearToken, enc, getToken, setToken } from "./api.js";
import { FloorMap } from "./floormap.js";
import { MapView } from "./view-map.js";
import { BindsView } from "./view-binds.js";
import { ImportView } from "./view-import.js";
import { LiveView } from "./view-live.js";

const $ = (sel) => /** @type {HTMLElement} */ (document.querySelector(sel));
const $$ = (sel) => /** @type {NodeListOf<HTMLElement>} */ (document.querySelectorAll(sel));

const ctx = {
  me: null,
  building: null,
  floors: [], // [{name, level, ...}], top floor first
  floor: null,
  map: /** @type {FloorMap|null} */ (null),
  /** views call this after changing the plan (import) */
  reloadBuildings: async () => {
    await loadBuildings();
    drawFloorSwitch();
  },
};

const views = {
  map: new MapView(ctx),
  binds: new BindsView(ctx),
  import: new ImportView(ctx),
  live: new LiveView(ctx),
};
const ADMIN_VIEWS = new Set(["binds", "import"]);
let current = null;
let generation = 0; // a newer render makes an older one's completion moot

function setReady(ready) {
  $("#workspace").dataset.view = current || "";
  for (const el of [$("#app"), $("#map")]) {
    el.dataset.ready = String(ready);
    el.dataset.view = current || "";
    el.dataset.building = ctx.building || "";
    el.dataset.floor = ctx.floor || "";
  }
}

/** The header: who is logged in (an earlier error or notice is cleared). */
function showWho(note = "") {
  const box = $("#who");
  box.textContent = `${ctx.me.name} (${ctx.me.role})${note}`;
  box.removeAttribute("role");
}

function showError(err) {
  const box = $("#who");
  box.textContent = `Error: ${err.message}`;
  box.setAttribute("role", "alert");
  console.error(err.stack || err);
}

// ------------------------------------------------------------------ login

function showLogin(message) {
  generation += 1;
  if (current) views[current].leave();
  current = null;
  $("#login").hidden = false;
  $("#workspace").hidden = true;
  $("#nav").hidden = true;
  $("#logout").hidden = true;
  $("#who").textContent = "";
  $("#login-error").textContent = message || "";
  $("#app").dataset.ready = "login";
  $("#token").focus();
}

/** Why the token typed in was refused: expired (a new one is needed) or not accepted. */
function refusedAtLogin(err) {
  return err.expired
    ? "That token has expired: ask an administrator for a new one."
    : "That token was not accepted.";
}

async function start() {
  if (!getToken()) return showLogin("");
  try {
    ctx.me = await api("/v1/me");
  } catch (err) {
    return showLogin(err.status === 401 ? refusedAtLogin(err) : err.message);
  }
  const admin = ctx.me.role === "admin";
  document.body.dataset.role = ctx.me.role;
  showWho();
  for (const a of $$("#nav [data-admin]")) a.hidden = !admin;
  $("#login").hidden = true;
  $("#workspace").hidden = false;
  $("#nav").hidden = false;
  $("#logout").hidden = false;
  if (!ctx.map) {
    ctx.map = new FloorMap($("#map"));
    ctx.map.onRoomClick = (name) => current && views[current].roomClicked?.(name);
  }
  ctx.map.map.invalidateSize();
  try {
    await loadBuildings();
    await route();
  } catch (err) {
    if (err.status !== 401) showError(err); // e.g. a 5xx or no network: said, not swallowed
  }
}

$("#login-form").addEventListener("submit", (e) => {
  e.preventDefault();
  const input = /** @type {HTMLInputElement} */ ($("#token"));
  setToken(input.value.trim());
  input.value = "";
  start();
});

$("#logout").addEventListener("click", () => {
  clearToken();
  showLogin("Logged out.");
});

window.addEventListener("oil:unauthorized", (e) => {
  clearToken();
  showLogin(
    /** @type {CustomEvent} */ (e).detail?.expired
      ? "Your token has expired (401): ask an administrator for a new one, then log in again."
      : "The server did not accept the token (401): log in again.",
  );
});

// ------------------------------------------------------------------ building and floor

async function loadBuildings() {
  const buildings = await api("/v1/buildings");
  const select = /** @type {HTMLSelectElement} */ ($("#building"));
  select.replaceChildren(
    ...buildings.map((b) => new Option(`${b.name} (${b.floor_count} floors)`, b.name)),
  );
  const keep = buildings.find((b) => b.name === ctx.building);
  ctx.building = keep ? keep.name : buildings[0]?.name ?? null;
  select.value = ctx.building ?? "";
  await loadFloors();
}

async function loadFloors() {
  ctx.floors = [];
  if (ctx.building) {
    const floors = await api(`/v1/buildings/${enc(ctx.building)}/floors`);
    ctx.floors = floors.sort((a, b) => b.level - a.level); // top floor on top
  }
  const keep = ctx.floors.find((f) => f.name === ctx.floor);
  ctx.floor = keep ? keep.name : ctx.floors.at(-1)?.name ?? null; // start on the ground
  drawFloorSwitch();
}

function drawFloorSwitch() {
  const list = $("#floor-list");
  list.replaceChildren(
    ...ctx.floors.map((f) => {
      const b = document.createElement("button");
      b.type = "button";
      b.setAttribute("role", "radio");
      b.dataset.floor = f.name;
      b.textContent = `${f.name} (level ${f.level})`;
      const on = f.name === ctx.floor;
      b.setAttribute("aria-checked", String(on));
      b.tabIndex = on ? 0 : -1;
      b.addEventListener("click", () => selectFloor(f.name, false));
      return b;
    }),
  );
}

/** Move up (+1) or down (-1) one floor. */
function stepFloor(delta, focus) {
  const i = ctx.floors.findIndex((f) => f.name === ctx.floor);
  const j = Math.min(ctx.floors.length - 1, Math.max(0, i - delta)); // list is top first
  if (j !== i) selectFloor(ctx.floors[j].name, focus);
}

async function selectFloor(name, focus) {
  ctx.floor = name;
  drawFloorSwitch();
  if (focus) /** @type {HTMLElement} */ ($(`#floor-list [data-floor="${CSS.escape(name)}"]`)).focus();
  await render();
}

$("#floor-list").addEventListener("keydown", (e) => {
  const keys = { ArrowUp: 1, ArrowRight: 1, ArrowDown: -1, ArrowLeft: -1 };
  if (e.key in keys) {
    e.preventDefault();
    stepFloor(keys[e.key], true);
  }
});

document.addEventListener("keydown", (e) => {
  if ($("#workspace").hidden) return;
  const tag = /** @type {HTMLElement} */ (e.target).tagName;
  if (["INPUT", "SELECT", "TEXTAREA"].includes(tag)) return;
  if (e.key === "PageUp" || e.key === "PageDown") {
    e.preventDefault();
    stepFloor(e.key === "PageUp" ? 1 : -1, false);
  }
});

$("#building").addEventListener("change", async (e) => {
  ctx.building = /** @type {HTMLSelectElement} */ (e.target).value;
  ctx.floor = null;
  await loadFloors();
  await render();
});

// ------------------------------------------------------------------ views

let loaded = ""; // building and floor the map shows

async function render(force = false) {
  const mine = ++generation;
  setReady(false);
  try {
    const view = views[current];
    const key = JSON.stringify([ctx.building, ctx.floor]);
    if (ctx.building && ctx.floor && (force || key !== loaded)) {
      loaded = "";
      await ctx.map.load(ctx.building, ctx.floor);
      loaded = key;
    }
    if (mine !== generation) return;
    if (!ctx.floor && current !== "import") {
      showWho(": no building with floors yet");
    } else {
      showWho(); // the notice or error of an earlier render no longer holds
      await view.render(() => mine === generation);
    }
    if (mine === generation) setReady(true);
  } catch (err) {
    if (err.status !== 401) showError(err);
  }
}

async function route() {
  if (!ctx.me) return;
  let name = (location.hash.match(/^#\/(\w+)/) || [])[1] || "map";
  if (!(name in views) || (ADMIN_VIEWS.has(name) && ctx.me.role !== "admin")) name = "map";
  if (current && current !== name) views[current].leave();
  current = name;
  for (const a of $$("#nav a")) {
    if (a.dataset.view === name) a.setAttribute("aria-current", "page");
    else a.removeAttribute("aria-current");
  }
  for (const s of $$("[data-panel]")) s.hidden = s.dataset.panel !== name;
  $("#workspace").dataset.view = name; // the panel's width depends on the view
  ctx.map.fit();
  await render();
}

window.addEventListener("hashchange", () => route());
window.addEventListener("oil:rerender", (e) =>
  render(Boolean(/** @type {CustomEvent} */ (e).detail?.reload)),
);

start();
