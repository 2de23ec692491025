// The Leaflet map of one floor in local metres (L.CRS.Simple: x east, y north, no tiles).
// Rooms are SVG paths tagged data-space; views colour them through paint().

import { api, enc } from "./api.js";
import { NO_VALUE } from "./colors.js";

/* global L */

const ROOM_STYLE = { color: "#333333", weight: 1, fillOpacity: 0.75, fillColor: NO_VALUE };

export class FloorMap {
  /** @param {HTMLElement} el */
  constructor(el) {
    this.el = el;
    this.map = L.map(el, {
      crs: L.CRS.Simple,
      minZoom: -6,
      maxZoom: 6,
      zoomSnap: 0.25,
      attributionControl: false, // no tiles, nothing to attribute (licences: docs/ui.md)
      renderer: L.svg({ padding: 0.5 }),
    });
    this.map.setView([0, 0], 0); // a loaded map: layers are drawn (and tagged) as they are added
    L.control.scale({ metric: true, imperial: false, maxWidth: 160, position: "bottomleft" })
      .addTo(this.map);
    this.readout = this.addReadout();
    /** @type {Map<string, any>} room name -> Leaflet path */
    this.rooms = new Map();
    this.roomLayer = null;
    this.routeLayer = L.layerGroup();
    this.overlay = L.layerGroup().addTo(this.map); // per-view drawings (cells, positions)
    this.onRoomClick = (_name) => {};
    this.features = [];
  }

  addReadout() {
    const Readout = L.Control.extend({
      onAdd() {
        const div = L.DomUtil.create("div", "readout");
        div.id = "cursor-readout";
        div.textContent = "x — m, y — m";
        return div;
      },
    });
    const control = new Readout({ position: "bottomright" });
    control.addTo(this.map);
    const div = control.getContainer();
    this.map.on("mousemove", (e) => {
      div.textContent = `x ${e.latlng.lng.toFixed(1)} m, y ${e.latlng.lat.toFixed(1)} m`;
    });
    return div;
  }

  /** Load and draw the floor's spaces; resolves with the FeatureCollection. */
  async load(building, floor) {
    const fc = await api(`/v1/buildings/${enc(building)}/floors/${enc(floor)}/spaces`);
    if (this.roomLayer) this.roomLayer.remove();
    this.rooms.clear();
    this.overlay.clearLayers();
    this.features = fc.features;
    this.roomLayer = L.geoJSON(fc, {
      style: () => ({ ...ROOM_STYLE }),
      pointToLayer: (_f, latlng) => L.circleMarker(latlng, { ...ROOM_STYLE, radius: 5 }),
      onEachFeature: (feature, layer) => {
        const name = feature.properties.name;
        this.rooms.set(name, layer);
        layer.on("click", () => this.onRoomClick(name));
        layer.bindTooltip(name, { sticky: true });
      },
    }).addTo(this.map);
    for (const [name, layer] of this.rooms) {
      const path = layer.getElement();
      path.dataset.space = name;
      path.classList.add("room");
    }
    this.fit();
    return fc;
  }

  /** Re-measure the container (its width depends on the view) and show the whole floor. */
  fit() {
    this.map.invalidateSize({ pan: false });
    const bounds = this.roomLayer?.getBounds();
    if (bounds?.isValid()) this.map.fitBounds(bounds, { padding: [12, 12] });
    else this.map.setView([0, 0], 0);
  }

  /**
   * Colour every room: fillOf(name) -> {fill, value?}; value lands in data-value.
   * @param {(name: string) => {fill: string, value?: string|number|null}} fillOf
   */
  paint(fillOf) {
    for (const [name, layer] of this.rooms) {
      const { fill, value } = fillOf(name);
      layer.setStyle({ fillColor: fill });
      const path = layer.getElement();
      if (value === undefined || value === null) delete path.dataset.value;
      else path.dataset.value = String(value);
    }
  }

  /** Outline rooms: cell members solid, the site dashed; everything else plain. */
  outline(members, site, selected) {
    for (const [name, layer] of this.rooms) {
      const inCell = members.has(name);
      const path = layer.getElement();
      layer.setStyle({
        weight: name === selected ? 4 : inCell ? 2.5 : 1,
        color: inCell || name === site ? "#000000" : "#333333",
        dashArray: name === site && name !== selected ? "6 4" : null,
      });
      path.toggleAttribute("data-selected", name === selected);
      path.toggleAttribute("data-cell", inCell);
      path.toggleAttribute("data-site", name === site);
      if (inCell || name === site) layer.bringToFront();
    }
  }

  /** The route network of the floor as an overlay (edges tagged data-edge). */
  async showRoutes(building, floor, on) {
    this.routeLayer.clearLayers();
    if (!on) {
      this.routeLayer.remove();
      return 0;
    }
    const doc = await api(`/v1/buildings/${enc(building)}/routes?floor=${enc(floor)}`, {
      revalidate: true,
    });
    const lines = [];
    for (const f of doc.features) {
      if (f.geometry.type !== "LineString") continue;
      const latlngs = f.geometry.coordinates.map(([x, y]) => [y, x]);
      const line = L.polyline(latlngs, {
        color: f.properties.floor_diff ? "#d55e00" : "#0072b2",
        weight: 2,
        interactive: false,
      });
      this.routeLayer.addLayer(line);
      lines.push([f.id, line]);
    }
    this.routeLayer.addTo(this.map);
    for (const [id, line] of lines) {
      const path = line.getElement();
      path.classList.add("route-edge");
      path.dataset.edge = String(id);
    }
    const n = lines.length;
    return n;
  }
}
