// Colour scales. Categories: Okabe & Ito's colour-blind-safe palette. Quantities: viridis
// (sequential, perceptually uniform, readable with every common colour-vision deficiency),
// in discrete steps so that the legend's swatches are exactly the colours on the map.

export const COVERAGE = {
  bound: { color: "#009E73", label: "has accepted binds" },
  nodata: { color: "#E69F00", label: "no data yet" },
  unlocalizable: { color: "#9a9a9a", label: "not localizable" },
};

/** Fill of a room that has no value in the current layer. */
export const NO_VALUE = "#f2f2f2";

/** Viridis at 8 evenly spaced points, dark (low) to light (high). */
export const VIRIDIS = [
  "#440154", "#46327e", "#365c8d", "#277f8e", "#1fa187", "#4ac16d", "#a0da39", "#fde725",
];

/**
 * A stepped sequential scale over [lo, hi].
 * @param {number} lo
 * @param {number} hi
 * @param {{unit: string, format: (v: number) => string}} how
 */
export function stepScale(lo, hi, how) {
  const n = VIRIDIS.length;
  const span = hi - lo || 1;
  const index = (v) => Math.min(n - 1, Math.max(0, Math.floor(((v - lo) / span) * n)));
  return {
    lo,
    hi,
    unit: how.unit,
    color: (v) => VIRIDIS[index(v)],
    // the boundaries between the steps: n + 1 ticks
    ticks: Array.from({ length: n + 1 }, (_, i) => how.format(lo + (span * i) / n)),
    steps: VIRIDIS.map((color, i) => ({
      color,
      from: how.format(lo + (span * i) / n),
      to: how.format(lo + (span * (i + 1)) / n),
    })),
  };
}

/** The dBm scale of one access point: from the weakest room's value (down to whole 5 dB) in
 * steps of whole dB, so that every tick is an integer. */
export function dbmScale(values) {
  const lo = Math.floor(Math.min(...values) / 5) * 5;
  const step = Math.max(1, Math.ceil((Math.max(...values) - lo) / VIRIDIS.length));
  const hi = lo + step * VIRIDIS.length;
  return stepScale(lo, hi, { unit: "dBm", format: (v) => `${Math.round(v)}` });
}

/** A ratio in [0, 1] shown in per cent. */
export function percentScale() {
  return stepScale(0, 1, { unit: "%", format: (v) => `${Math.round(v * 100)}` });
}
