// Floor-plan import (administrators): a dry run shows the repair report and the binds the
// new plan would orphan; only then can the same file be imported.

import { api, enc, withQuery } from "./api.js";
import { el } from "./legend.js";

const $ = (sel) => /** @type {any} */ (document.querySelector(sel));

const TYPES = {
  xml: "application/xml",
  json: "application/geo+json",
  geojson: "application/geo+json",
  dxf: "application/dxf",
};

export class ImportView {
  constructor(ctx) {
    this.ctx = ctx;
    this.checked = null; // the request a dry run has been shown for
    const form = $("#import-form");
    form.addEventListener("submit", (e) => {
      e.preventDefault();
      this.send(true);
    });
    $("#i-commit").addEventListener("click", () => this.send(false));
    form.addEventListener("input", () => {
      this.checked = null;
      $("#i-commit").disabled = true;
    });
  }

  leave() {}

  async render() {
    const input = $("#i-building");
    if (!input.value && this.ctx.building) input.value = this.ctx.building;
  }

  request() {
    const f = $("#import-form");
    const file = f.file.files[0];
    const ext = (file?.name.split(".").pop() || "").toLowerCase();
    const overrides = f.overrides.value
      .split("\n")
      .map((s) => s.trim())
      .filter(Boolean);
    return {
      file,
      building: f.building.value.trim(),
      type: TYPES[ext] || file?.type || "application/octet-stream",
      query: { format: f.format.value, units: f.units.value.trim() || "auto", override: overrides },
    };
  }

  async send(dryRun) {
    const req = dryRun ? this.request() : this.checked;
    const box = $("#import-result");
    const app = $("#app");
    if (!req || !req.file || !req.building) return;
    app.dataset.ready = "false";
    box.replaceChildren(el("p", {}, dryRun ? "Checking …" : "Importing …"));
    try {
      const path = withQuery(`/v1/admin/buildings/${enc(req.building)}/floorplan`, {
        ...req.query,
        dry_run: dryRun ? "true" : "false",
      });
      const out = await api(path, { method: "POST", body: req.file, contentType: req.type });
      this.show(out);
      this.checked = dryRun ? req : null;
      $("#i-commit").disabled = !dryRun;
      if (!dryRun) {
        this.ctx.building = req.building;
        await this.ctx.reloadBuildings();
        window.dispatchEvent(new CustomEvent("oil:rerender", { detail: { reload: true } }));
      }
    } catch (err) {
      box.replaceChildren(el("p", { role: "alert", class: "error" }, `Import refused: ${err.message}`));
      $("#i-commit").disabled = true;
    } finally {
      app.dataset.ready = "true";
    }
  }

  show(out) {
    const issues = out.report || out.issues || [];
    const orphans = out.orphaned_binds || [];
    const summary = `${out.dry_run ? "Dry run" : "Imported"}: ${out.building}, plan version ${out.plan_version}, ${out.floors} floors, ${out.spaces} spaces, ${out.portals} portals.`;
    const table = el(
      "table",
      { class: "report" },
      el("caption", {}, `Repair report (${issues.length} entries)`),
      el("thead", {}, el("tr", {}, ...["Severity", "Code", "Space", "Message"].map((h) => el("th", { scope: "col" }, h)))),
      el(
        "tbody",
        {},
        ...issues.map((i) =>
          el("tr", { "data-severity": i.severity }, el("td", {}, i.severity), el("td", {}, i.code ?? ""), el("td", {}, i.space ?? ""), el("td", {}, i.message ?? "")),
        ),
      ),
    );
    const orphanList = orphans.length
      ? el("ul", { class: "orphans" }, ...orphans.map((o) => el("li", { "data-bind-id": o.id }, `${o.space}: bind ${o.id}`)))
      : el("p", {}, "No bind would be orphaned.");
    $("#import-result").replaceChildren(
      el("p", { "data-dry-run": String(Boolean(out.dry_run)), class: "import-summary" }, summary),
      table,
      el("h3", {}, `Binds orphaned by this plan: ${orphans.length}`),
      orphanList,
    );
  }
}
