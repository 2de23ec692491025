// Legends and small DOM helpers shared by the views.

/** An element with text and attributes. */
export function el(tag, attrs = {}, ...children) {
  const node = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs)) {
    if (v === undefined || v === null || v === false) continue;
    if (k === "class") node.className = v;
    else if (k.startsWith("data-")) node.dataset[k.slice(5).replace(/-(\w)/g, (_, c) => c.toUpperCase())] = v;
    else node.setAttribute(k, v === true ? "" : String(v));
  }
  for (const c of children) node.append(c instanceof Node ? c : String(c ?? ""));
  return node;
}

/** A swatch whose colour is set through the CSSOM (the CSP forbids style attributes). */
export function swatch(color) {
  const s = el("span", { class: "swatch", "aria-hidden": "true" });
  s.style.backgroundColor = color;
  return s;
}

/**
 * A categorical legend: entries [{key, color, label, count}] as a list.
 * @param {HTMLElement} box
 */
export function categoryLegend(box, title, entries) {
  box.replaceChildren(
    el("h3", {}, title),
    el(
      "ul",
      { class: "legend-items" },
      ...entries.map((e) =>
        el(
          "li",
          { "data-key": e.key },
          swatch(e.color),
          el("span", { class: "legend-label" }, e.label),
          " ",
          el("span", { class: "count", "data-count": e.count }, String(e.count)),
        ),
      ),
    ),
  );
}

/**
 * A stepped sequential legend (colors.stepScale) with its ticks and unit.
 * @param {HTMLElement} box
 */
export function scaleLegend(box, title, scale, extra = []) {
  const bar = el("div", { class: "scale-bar", "aria-hidden": "true" }, ...scale.steps.map((s) => swatch(s.color)));
  const ticks = el("div", { class: "scale-ticks", "aria-hidden": "true" }, ...scale.ticks.map((t) => el("span", {}, t)));
  const list = el(
    "ul",
    { class: "sr-only" },
    ...scale.steps.map((s) => el("li", {}, `${s.from} to ${s.to} ${scale.unit}`)),
  );
  box.replaceChildren(
    el("h3", {}, title),
    bar,
    ticks,
    el("p", { class: "scale-unit", "data-unit": scale.unit }, `unit: ${scale.unit}`),
    list,
    ...extra,
  );
}

export const fmtTime = (iso) => (iso ? iso.replace("T", " ").replace(/(\.\d+)?(Z|\+00:00)$/, "") : "");

/** A datetime-local value (read as UTC) to ISO 8601, or "" when empty. */
export const utcInput = (value) => (value ? new Date(`${value}Z`).toISOString() : "");
