// Number and text formatting shared by the table, the legend and the history list.

const SUBS = '₀₁₂₃₄₅₆₇₈₉';
/** A joint number as a subscript: 1 → ₁, 12 → ₁₂. */
export const sub = (n) => String(n).split('').map((d) => SUBS[Number(d)] ?? d).join('');

/** Formats a number with 4 significant digits: plain notation in [1e-3, 1e5), exponent notation outside. */
export function fmt(v) {
  if (v === null || v === undefined) return '—';
  if (typeof v !== 'number') return String(v);
  if (Number.isNaN(v)) return 'NaN';
  if (!Number.isFinite(v)) return v > 0 ? '∞' : '−∞';
  if (v === 0) return '0';
  const a = Math.abs(v);
  if (a >= 1e-3 && a < 1e5) return String(Number(v.toPrecision(4)));
  return v.toExponential(3).replace(/\.?0+e/, 'e').replace('e+', 'e');
}

/** Parses text written by {@link fmt} back into a number (used by the browser test and the CSV export). */
export function parseFmt(text) {
  const t = text.trim().replace('−', '-');
  if (t === '∞') return Infinity;
  if (t === '—' || t === '') return null;
  return Number(t);
}

/**
 * Okabe–Ito colours (safe for the common colour-vision deficiencies): blue and its neighbours for FoFtNTSM, vermilion
 * and warm ones for FTSMC, so the controller shows at a glance (the charts, the metrics and the study's band plots).
 */
export const PALETTE = {
  foftntsm: ['#0072B2', '#009E73', '#56B4E9', '#000000'],
  ftsmc: ['#D55E00', '#E69F00', '#CC79A7', '#8C510A'],
};

export function controllerLabel(type) {
  return type === 'foftntsm' ? 'FoFtNTSM' : type === 'ftsmc' ? 'FTSMC' : String(type ?? '?');
}

/** The last 8 hex digits of an id: ids are UUIDv7, whose leading digits are the (shared) creation time. */
export function shortId(id) {
  return String(id).replace(/-/g, '').slice(-8);
}

/** A short human name for an experiment: its own name, else controller and id. */
export function expName(exp) {
  return exp.name || `${controllerLabel(exp.spec?.controller?.type)} ${shortId(exp.id)}`;
}

export function fmtTime(iso) {
  if (!iso) return '';
  const d = new Date(iso);
  if (Number.isNaN(d.getTime())) return String(iso);
  return d.toLocaleString(undefined, { month: 'short', day: 'numeric', hour: '2-digit', minute: '2-digit', second: '2-digit', hour12: false });
}

export function slug(s) {
  return String(s).toLowerCase().replace(/[^a-z0-9]+/g, '-').replace(/^-|-$/g, '').slice(0, 40) || 'experiment';
}

/** Creates an element: h('div', {class: 'x', onclick: f}, child, 'text'). */
export function h(tag, attrs = {}, ...children) {
  const el = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs ?? {})) {
    if (v === undefined || v === null || v === false) continue;
    if (k.startsWith('on') && typeof v === 'function') el.addEventListener(k.slice(2), v);
    else if (k === 'class') el.className = v;
    else if (k === 'dataset') Object.assign(el.dataset, v);
    else if (k === 'style' && typeof v === 'object') Object.assign(el.style, v);
    else if (v === true) el.setAttribute(k, '');
    else el.setAttribute(k, String(v));
  }
  for (const c of children.flat(Infinity)) {
    if (c === null || c === undefined || c === false) continue;
    el.append(c instanceof Node ? c : document.createTextNode(String(c)));
  }
  return el;
}
