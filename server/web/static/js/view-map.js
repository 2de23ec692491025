// The map view: rooms coloured by coverage (or by one access point), the selected room's
// Voronoi cell and nearest bound room (§3.1.1), the route network, the room table.

import { api, enc } from "./api.js";
import { COVERAGE, NO_VALUE, dbmScale, percentScale } from "./colors.js";
import { categoryLegend, el, scaleLegend } from "./legend.js";

const $ = (sel) => /** @type {any} */ (document.querySelector(sel));
const $$ = (sel) => /** @type {NodeListOf<HTMLElement>} */ (document.querySelectorAll(sel));

export class MapView {
  constructor(ctx) {
    this.ctx = ctx;
    this.coverage = null;
    this.status = new Map(); // room -> bound | nodata | unlocalizable
    this.values = new Map(); // room -> value shown in the table (AP layer)
    this.selected = null;
    $("#layer").addEventListener("change", () => this.rerender());
    $("#bssid").addEventListener("change", () => this.rerender());
    for (const r of document.querySelectorAll('input[name="ap-metric"]')) {
      r.addEventListener("change", () => this.rerender());
    }
    $("#show-routes").addEventListener("change", () => this.rerender());
  }

  /** Re-run render under the app's ready flag. */
  rerender() {
    window.dispatchEvent(new CustomEvent("oil:rerender"));
  }

  leave() {}

  async render(fresh) {
    const { building, floor, map } = this.ctx;
    this.selected = null;
    $("#selection").replaceChildren();
    if (!building || !floor) return;
    const [coverage] = await Promise.all([
      api(`/v1/buildings/${enc(building)}/floors/${enc(floor)}/coverage`, { revalidate: true }),
      map.showRoutes(building, floor, $("#show-routes").checked),
    ]);
    if (!fresh()) return;
    this.coverage = coverage;
    this.classify(coverage);
    const layer = $("#layer").value;
    $("#ap-controls").hidden = layer !== "ap";
    if (layer === "ap") await this.paintAccessPoint(fresh);
    else this.paintCoverage();
    this.drawTable(layer);
  }

  classify(coverage) {
    const sites = new Set(coverage.cells.map((c) => c.site));
    this.status.clear();
    for (const name of this.ctx.map.rooms.keys()) {
      const inDiagram = Object.hasOwn(coverage.site_of, name);
      this.status.set(name, sites.has(name) ? "bound" : inDiagram ? "nodata" : "unlocalizable");
    }
  }

  paintCoverage() {
    const { map } = this.ctx;
    map.paint((name) => {
      const s = this.status.get(name);
      return { fill: COVERAGE[s].color, value: s };
    });
    map.outline(new Set(), null, null);
    const cov = this.coverage;
    const counts = {
      bound: cov.bound,
      nodata: cov.spaces - cov.bound,
      unlocalizable: map.rooms.size - cov.spaces,
    };
    categoryLegend(
      $("#legend"),
      `Coverage: ${cov.bound} of ${cov.spaces} localizable rooms bound`,
      Object.entries(COVERAGE).map(([key, c]) => ({ key, ...c, count: counts[key] })),
    );
  }

  async paintAccessPoint(fresh) {
    const { building, floor, map } = this.ctx;
    const base = `/v1/buildings/${enc(building)}/floors/${enc(floor)}/access-points`;
    const list = await api(base, { revalidate: true });
    if (!fresh()) return;
    const select = $("#bssid");
    const keep = select.value;
    select.replaceChildren(
      ...list.access_points.map(
        (a) => new Option(`${a.bssid} (${a.spaces} rooms, ${a.mean_dbm.toFixed(0)} dBm)`, a.bssid),
      ),
    );
    if (list.access_points.some((a) => a.bssid === keep)) select.value = keep;
    this.values.clear();
    if (!select.value) {
      map.paint(() => ({ fill: NO_VALUE, value: null }));
      $("#legend").replaceChildren(el("p", {}, "No access point heard on this floor yet."));
      return;
    }
    const doc = await api(`${base}/${enc(select.value)}`, { revalidate: true });
    if (!fresh()) return;
    const metric = $('input[name="ap-metric"]:checked').value;
    const by = new Map(doc.spaces.map((s) => [s.space, s[metric]]));
    const scale = metric === "mean_dbm" ? dbmScale([...by.values()]) : percentScale();
    const show = (v) => (metric === "mean_dbm" ? `${v.toFixed(1)} dBm` : `${Math.round(v * 100)} %`);
    for (const [k, v] of by) this.values.set(k, show(v));
    map.paint((name) =>
      by.has(name) ? { fill: scale.color(by.get(name)), value: by.get(name) } : { fill: NO_VALUE, value: null },
    );
    map.outline(new Set(), null, null);
    scaleLegend(
      $("#legend"),
      `${select.value}: ${metric === "mean_dbm" ? "mean signal" : "detection rate"} in ${by.size} rooms`,
      scale,
      [el("p", {}, "Rooms in light grey have not heard this access point.")],
    );
  }

  drawTable(layer) {
    const rows = [...this.ctx.map.rooms.keys()].sort().map((name) => {
      const f = this.ctx.map.features.find((x) => x.properties.name === name);
      const button = el("button", { type: "button", class: "link" }, name);
      button.addEventListener("click", () => this.roomClicked(name));
      return el(
        "tr",
        { "data-space": name },
        el("th", { scope: "row" }, button),
        el("td", {}, f ? f.properties.category : ""),
        el("td", {}, COVERAGE[this.status.get(name)].label),
        el("td", {}, layer === "ap" ? this.values.get(name) ?? "—" : ""),
      );
    });
    $("#value-col").textContent = layer === "ap" ? "Access point" : "Value";
    $("#room-table tbody").replaceChildren(...rows);
  }

  /** Select a room: outline its Voronoi cell and mark the nearest bound room. */
  roomClicked(name) {
    const cov = this.coverage;
    if (!cov) return;
    this.selected = name;
    const site = cov.site_of[name] ?? null;
    const cell = cov.cells.find((c) => c.site === site);
    const members = new Set(cell ? [cell.site, ...cell.unbound] : []);
    this.ctx.map.outline(members, site, name);
    const box = $("#selection");
    let text;
    if (this.status.get(name) === "unlocalizable") {
      text = `${name} is not localizable (it takes no part in coverage).`;
    } else if (!cell) {
      text = `${name}: no room of this floor has accepted binds yet, so it is in no cell.`;
    } else if (site === name) {
      text = `${name} has accepted binds; its Voronoi cell holds ${cell.n} unbound rooms (r = ${cell.r.toFixed(1)} m).`;
    } else {
      text = `${name} is in the Voronoi cell of ${site}, its nearest bound room (the cell holds ${cell.n} unbound rooms, r = ${cell.r.toFixed(1)} m).`;
    }
    box.replaceChildren(el("h3", {}, "Selected room"), el("p", { "data-site": site ?? "" }, text));
    for (const tr of $$("#room-table tbody tr")) {
      tr.classList.toggle("selected", tr.dataset.space === name);
    }
  }
}
