//! The spec's JSON Schema as the OpenAPI document publishes it, with the ranges of [`super::ranges`] and the
//! defaults of the `Default` impls written in.
//!
//! utoipa derives the schemas from the types; [`finish`] then makes three changes the derive macros cannot:
//!
//! - Internally tagged enums (`#[serde(tag = "type")]`) come out of utoipa as a `oneOf` of anonymous items:
//!   `allOf: [{$ref: Variant}, {type: {enum: [tag]}}]` for struct variants, inline objects for the others. Client
//!   generators (openapi-python-client) reject the `allOf` form; and since every variant of ours denies unknown
//!   fields (`additionalProperties: false` on the variant struct), no value satisfies `allOf` with a `type`
//!   property that the variant does not have. So each item becomes a named component `<Enum><Tag>` (e.g.
//!   `ControllerSpecFoftntsm`): one object with the variant's properties plus `type`, closed to other properties
//!   (unit variants such as `{"type": "paper"}` too, although serde alone would ignore extra fields), and the enum
//!   a `oneOf` of references with a `discriminator` on `type`. The JSON accepted and produced is unchanged.
//! - Every row of [`super::ranges::FIELDS`] becomes `minimum`/`maximum`/`exclusiveMinimum`/`exclusiveMaximum`,
//!   `minItems`/`maxItems` or `maxLength`, and a sentence of the field's description ("Allowed: (0, 1). Default:
//!   0.9."), so the doc comments carry neither.
//! - The range that an `int32`/`int64` format implies is spelled out ([`bound_integers`]).
//!
//! The same finished schemas are what [`super::check`] checks a spec against, so the service and its document
//! cannot disagree.

use serde_json::{Map, Value, json};
use utoipa::{PartialSchema, ToSchema};

use super::ExperimentSpec;
use super::ranges::{FIELDS, MAX_JOINTS, Range, Rule};

/// The component name of the whole spec.
pub const ROOT: &str = "ExperimentSpec";

/// `ExperimentSpec` and every component it refers to, finished.
pub fn components() -> Map<String, Value> {
    let mut map = derived();
    finish(&mut map);
    map
}

/// The schemas as utoipa derives them.
fn derived() -> Map<String, Value> {
    let mut list = Vec::new();
    <ExperimentSpec as ToSchema>::schemas(&mut list);
    list.push((<ExperimentSpec as ToSchema>::name().into_owned(), <ExperimentSpec as PartialSchema>::schema()));
    list.into_iter().filter_map(|(name, s)| Some((name, serde_json::to_value(s).ok()?))).collect()
}

/// Applies the rewrites to the component schemas of a document. Returns the rows of the range table that found
/// no field to apply to (a test keeps this empty).
pub fn finish(schemas: &mut Map<String, Value>) -> Vec<String> {
    let lifted = name_tagged_variants(schemas);
    let mut missing = Vec::new();
    for row in FIELDS {
        let targets = std::iter::once(row.schema)
            .chain(lifted.iter().filter(|(_, from)| from == row.schema).map(|(to, _)| to.as_str()))
            .collect::<Vec<_>>();
        let mut applied = false;
        for target in targets {
            if let Some(p) = schemas.get_mut(target).and_then(|s| s.pointer_mut(&format!("/properties/{}", row.field)))
            {
                apply(p, row.rule);
                applied = true;
            }
        }
        if !applied {
            missing.push(format!("{}.{}", row.schema, row.field));
        }
    }
    for s in schemas.values_mut() {
        bound_integers(s);
    }
    // Keep the components sorted by name, as utoipa writes them.
    let mut entries: Vec<(String, Value)> = std::mem::take(schemas).into_iter().collect();
    entries.sort_by(|a, b| a.0.cmp(&b.0));
    schemas.extend(entries);
    missing
}

/// A number as JSON: an integer where it is one, so that integer schemas get integer bounds.
fn bound(v: f64) -> Value {
    if v.fract() == 0.0 && v.abs() <= 9.007_199_254_740_992e15 { json!(v as i64) } else { json!(v) }
}

fn set_range(schema: &mut Value, r: Range) {
    if r.lo.is_finite() {
        schema[if r.lo_open { "exclusiveMinimum" } else { "minimum" }] = bound(r.lo);
    }
    if r.hi.is_finite() {
        schema[if r.hi_open { "exclusiveMaximum" } else { "maximum" }] = bound(r.hi);
    }
}

/// A default value in prose: numbers as Rust prints them (28, 0.001), arrays in brackets.
fn prose(v: &Value) -> String {
    match v {
        Value::Number(n) => n.as_f64().map_or_else(|| n.to_string(), |f| f.to_string()),
        Value::Array(a) => format!("[{}]", a.iter().map(prose).collect::<Vec<_>>().join(", ")),
        Value::String(s) => format!("`{s}`"),
        other => other.to_string(),
    }
}

fn apply(p: &mut Value, rule: Rule) {
    let is_integer = p.get("type").and_then(Value::as_str) == Some("integer");
    let sentence = match rule {
        Rule::Number(r) => {
            set_range(p, r);
            format!("Allowed: {}{r}.", if is_integer { "an integer in " } else { "" })
        }
        Rule::Each { range, len } => {
            p["minItems"] = json!(len);
            p["maxItems"] = json!(len);
            if let Some(items) = p.get_mut("items") {
                set_range(items, range);
            }
            format!("Allowed: {len} entries, one per joint, each in {range}.")
        }
        Rule::Lists { len, max_each } => {
            p["minItems"] = json!(len);
            p["maxItems"] = json!(len);
            if let Some(items) = p.get_mut("items") {
                items["maxItems"] = json!(max_each);
            }
            format!("Allowed: {len} lists, one per joint, of at most {max_each} terms each.")
        }
        Rule::MaxChars(n) => {
            p["maxLength"] = json!(n);
            format!("Allowed: at most {n} characters.")
        }
        Rule::Exactly { range, len } => {
            p["minItems"] = json!(len);
            p["maxItems"] = json!(len);
            if let Some(items) = p.get_mut("items") {
                set_range(items, range);
            }
            format!("Allowed: {len} entries, each in {range}.")
        }
        Rule::Joints(range) => {
            p["minItems"] = json!(1);
            p["maxItems"] = json!(MAX_JOINTS);
            if let Some(items) = p.get_mut("items") {
                set_range(items, range);
            }
            format!("Allowed: one entry per joint of the model, each in {range}.")
        }
        Rule::PerJoint(range) | Rule::UrdfOrPerJoint(range) => {
            // The derived schema (a reference, possibly nullable) is replaced by the inline `oneOf` with the
            // ranges: one shared component could not carry each field's own range.
            let mut number = json!({"type": "number", "format": "double"});
            set_range(&mut number, range);
            let array = json!({"type": "array", "items": number.clone(), "minItems": 1, "maxItems": MAX_JOINTS});
            let mut items = vec![number, array];
            let urdf = matches!(rule, Rule::UrdfOrPerJoint(_));
            if urdf {
                items.insert(0, json!({"type": "string", "enum": ["urdf"]}));
            }
            // An `Option` field (derived as a nullable `oneOf`) stays nullable.
            let nullable =
                p.get("oneOf").and_then(Value::as_array).is_some_and(|o| o.iter().any(|i| i["type"] == "null"))
                    || p.get("type").and_then(Value::as_array).is_some_and(|t| t.iter().any(|x| x == "null"));
            if nullable {
                items.push(json!({"type": "null"}));
            }
            let description = p.get("description").or_else(|| p.pointer("/oneOf/0/description")).cloned();
            // The derived default (the `Default` impl's value, e.g. `RobotNoise`'s 0.001) is kept.
            let default = p.get("default").cloned();
            *p = json!({ "oneOf": items });
            if let Some(d) = description {
                p["description"] = d;
            }
            if let Some(d) = default {
                p["default"] = d;
            }
            if urdf {
                format!("Allowed: `urdf`, one number for all joints, or one per joint, each in {range}.")
            } else {
                format!("Allowed: one number for all joints, or one per joint, each in {range}.")
            }
        }
        Rule::JointLists { max_each } => {
            p["minItems"] = json!(1);
            p["maxItems"] = json!(MAX_JOINTS);
            if let Some(items) = p.get_mut("items") {
                items["maxItems"] = json!(max_each);
            }
            format!("Allowed: one list per joint of the model, of at most {max_each} terms each.")
        }
    };
    let default = p.get("default").filter(|d| !d.is_null()).map(|d| format!(" Default: {}.", prose(d)));
    let text = match p.get("description").and_then(Value::as_str) {
        Some(d) => format!("{d} {sentence}{}", default.unwrap_or_default()),
        None => format!("{sentence}{}", default.unwrap_or_default()),
    };
    p["description"] = Value::String(text);
}

/// Spells out the range that an `int32`/`int64` format implies (`maximum` 2³¹−1 / 2⁶³−1, and `minimum` unless
/// given), so that JSON Schema validators, which ignore formats, agree with the generators that honour them.
pub fn bound_integers(v: &mut Value) {
    match v {
        Value::Object(map) => {
            let is_integer = match map.get("type") {
                Some(Value::String(t)) => t == "integer",
                Some(Value::Array(ts)) => ts.iter().any(|t| t == "integer"),
                _ => false,
            };
            let bounds = match map.get("format").and_then(Value::as_str) {
                Some("int32") => Some((i64::from(i32::MIN), i64::from(i32::MAX))),
                Some("int64") => Some((i64::MIN, i64::MAX)),
                _ => None,
            };
            if let (true, Some((lo, hi))) = (is_integer, bounds) {
                if !map.contains_key("exclusiveMaximum") {
                    map.entry("maximum").or_insert(json!(hi));
                }
                if !map.contains_key("exclusiveMinimum") {
                    map.entry("minimum").or_insert(json!(lo));
                }
            }
            map.values_mut().for_each(bound_integers);
        }
        Value::Array(items) => items.iter_mut().for_each(bound_integers),
        _ => {}
    }
}

fn camel(tag: &str) -> String {
    tag.split('_')
        .map(|part| {
            let mut chars = part.chars();
            chars.next().map(|c| c.to_uppercase().chain(chars).collect::<String>()).unwrap_or_default()
        })
        .collect()
}

/// Lifts the variants of tagged enums into named components; returns (new component, component it copies) for
/// the struct variants.
fn name_tagged_variants(schemas: &mut Map<String, Value>) -> Vec<(String, String)> {
    let originals = schemas.clone();
    let mut lifted = Vec::new();
    let mut copies = Vec::new();
    for (name, schema) in schemas.iter_mut() {
        let Some(items) = schema.get_mut("oneOf").and_then(Value::as_array_mut) else {
            continue;
        };
        let mut mapping = Map::new();
        for item in items.iter_mut() {
            let Some((tag, mut named, from)) = variant_object(item, &originals) else {
                continue;
            };
            // `type` first among the required fields, then the variant's own.
            let mut required = vec![Value::String("type".into())];
            if let Some(own) = named.get("required").and_then(Value::as_array) {
                required.extend(own.iter().filter(|r| *r != "type").cloned());
            }
            named["required"] = Value::Array(required);
            // Every variant is closed: serde's `deny_unknown_fields` rejects unknown fields of struct variants,
            // and the check against this schema rejects them beside a unit variant (`{"type": "paper", "x": 1}`),
            // which serde alone would accept and drop.
            named["additionalProperties"] = Value::Bool(false);
            if let Some(desc) = item.get("description") {
                named["description"] = desc.clone();
            }
            let component = format!("{name}{}", camel(&tag));
            let reference = format!("#/components/schemas/{component}");
            mapping.insert(tag, Value::String(reference.clone()));
            if let Some(from) = from {
                copies.push((component.clone(), from));
            }
            lifted.push((component, named));
            *item = json!({ "$ref": reference });
        }
        if !mapping.is_empty() && mapping.len() == items.len() {
            schema["discriminator"] = json!({ "propertyName": "type", "mapping": mapping });
        }
    }
    for (component, named) in lifted {
        schemas.insert(component, named);
    }
    copies
}

/// The tag, a single object schema of one `oneOf` item of a tagged enum, and the component it copies, if any.
fn variant_object(item: &Value, originals: &Map<String, Value>) -> Option<(String, Value, Option<String>)> {
    if let Some(parts) = item.get("allOf").and_then(Value::as_array) {
        let tag_schema = parts.get(1)?.pointer("/properties/type")?.clone();
        let tag = tag_schema.pointer("/enum/0")?.as_str()?.to_owned();
        let target = parts.first()?.get("$ref")?.as_str()?.strip_prefix("#/components/schemas/")?;
        let mut named = originals.get(target)?.clone();
        named.get_mut("properties")?.as_object_mut()?.insert("type".into(), tag_schema);
        return Some((tag, named, Some(target.to_owned())));
    }
    if item.get("type").and_then(Value::as_str) == Some("object") {
        let tag = item.pointer("/properties/type/enum/0")?.as_str()?.to_owned();
        return Some((tag, item.clone(), None));
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lifts_both_kinds_of_variant() {
        let mut v = json!({
            "A": {"type": "object", "properties": {"x": {"type": "number"}}, "additionalProperties": false},
            "E": {"oneOf": [
                {"allOf": [{"$ref": "#/components/schemas/A"},
                           {"type": "object", "required": ["type"],
                            "properties": {"type": {"type": "string", "enum": ["a_b"]}}}]},
                {"type": "object", "required": ["type"], "properties": {"type": {"type": "string", "enum": ["c"]}}}
            ]}
        });
        let s = v.as_object_mut().expect("object");
        assert_eq!(name_tagged_variants(s), vec![("EAB".to_owned(), "A".to_owned())]);
        assert_eq!(s["E"]["oneOf"][0]["$ref"], "#/components/schemas/EAB");
        assert_eq!(s["E"]["oneOf"][1]["$ref"], "#/components/schemas/EC");
        assert_eq!(s["E"]["discriminator"]["mapping"]["c"], "#/components/schemas/EC");
        assert_eq!(s["EAB"]["properties"]["x"]["type"], "number");
        assert_eq!(s["EAB"]["properties"]["type"]["enum"][0], "a_b");
        assert_eq!(s["EAB"]["required"][0], "type");
        assert_eq!(s["EAB"]["additionalProperties"], false, "a struct variant is closed");
        assert_eq!(s["EC"]["additionalProperties"], false, "a unit variant is closed too");
    }

    #[test]
    fn every_row_of_the_range_table_lands_in_the_schema() {
        let mut map = derived();
        assert_eq!(finish(&mut map), Vec::<String>::new());
    }

    #[test]
    fn beta_carries_its_range_and_default() {
        let c = components();
        let beta = &c["ControllerSpecFoftntsm"]["properties"]["beta"];
        assert_eq!(beta["exclusiveMinimum"], 0);
        assert_eq!(beta["exclusiveMaximum"], 1);
        assert_eq!(beta["default"], 0.9);
        let d = beta["description"].as_str().expect("description");
        assert!(d.ends_with("Allowed: (0, 1). Default: 0.9."), "{d}");
        assert!(d.contains("ω₂·β < 1"), "the cross-field rule is described: {d}");
        let seed = &c["NoiseSpec"]["properties"]["seed"];
        assert_eq!(seed["minimum"], 0);
        assert_eq!(seed["exclusiveMaximum"], 9_007_199_254_740_992_i64);
        assert!(seed.get("maximum").is_none(), "{seed}");
    }
}
