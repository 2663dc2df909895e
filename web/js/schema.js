// The experiment spec's ranges, defaults and descriptions, read from the service's own OpenAPI document
// (GET /openapi.json), so that the form carries no copy of them: src/spec/ranges.rs is the only place they are
// written. Symbols, labels and units stay in spec-form.js as presentation.

/** Fetches the document and returns the spec's component schemas. */
export async function loadSpecSchema(url = '/openapi.json') {
  const res = await fetch(url, { headers: { accept: 'application/json' } });
  if (!res.ok) throw new Error(`GET ${url}: ${res.status}`);
  const doc = await res.json();
  return new SpecSchema(doc.components?.schemas ?? {});
}

/** Bounds at or beyond this are the ones an int64 format implies, not a rule of the spec. */
const FORMAT_BOUND = 2 ** 62;

/** A number as a person reads it in a hint: 1e6, 1e-5, 2⁵³, −100. */
export function compact(x) {
  if (x === 2 ** 53) return '2⁵³';
  const a = Math.abs(x);
  const s = a !== 0 && (a >= 1e4 || a < 1e-3) ? x.toExponential().replace('e+', 'e') : String(x);
  return s.replace(/^-/, '−');
}

/** The allowed interval of a number schema in words: "(0, 1)", "[0, 1e6]", "> 0", "integer ≥ 1"; '' if none. */
export function rangeText(s) {
  if (!s) return '';
  const lo = s.exclusiveMinimum ?? s.minimum;
  const hiRaw = s.exclusiveMaximum ?? s.maximum;
  const hi = hiRaw !== undefined && Math.abs(hiRaw) >= FORMAT_BOUND ? undefined : hiRaw;
  const loOpen = s.exclusiveMinimum !== undefined;
  const hiOpen = s.exclusiveMaximum !== undefined;
  const int = s.type === 'integer' ? 'integer ' : '';
  if (lo !== undefined && hi !== undefined) return `${int}${loOpen ? '(' : '['}${compact(lo)}, ${compact(hi)}${hiOpen ? ')' : ']'}`;
  if (lo !== undefined) return `${int}${loOpen ? '>' : '≥'} ${compact(lo)}`;
  if (hi !== undefined) return `${int}${hiOpen ? '<' : '≤'} ${compact(hi)}`;
  return int.trim();
}

export class SpecSchema {
  constructor(schemas) {
    this.schemas = schemas;
  }

  /** The schema of property `key` of component `component`; with `index`, that of its array items. */
  prop(component, key) {
    const p = this.schemas[component]?.properties?.[key];
    if (!p) throw new Error(`the service's spec schema has no ${component}.${key}`);
    return p;
  }

  /**
   * What the form shows of a field: {range, def, description}. With `index`, the field is entry `index` of an
   * array whose items carry the range and whose default is an array.
   */
  field(component, key, index) {
    const p = this.prop(component, key);
    const number = index === undefined ? p : p.items;
    const def = index === undefined ? p.default : p.default?.[index];
    return { range: rangeText(number), def: def ?? null, description: p.description ?? '' };
  }
}
