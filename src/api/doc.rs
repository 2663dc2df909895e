//! Final touches to the generated OpenAPI document that the derive macros cannot express.
//!
//! Internally tagged enums (`#[serde(tag = "type")]`) come out of utoipa as a `oneOf` of anonymous items:
//! `allOf: [{$ref: Variant}, {type: {enum: [tag]}}]` for struct variants, inline objects for the others. Client
//! generators (openapi-python-client) reject the `allOf` form; and since every variant of ours denies unknown
//! fields (`additionalProperties: false` on the variant struct), no value satisfies `allOf` with a `type`
//! property that the variant does not have. So each item becomes a named component `<Enum><Tag>` (e.g.
//! `ControllerSpecFoftntsm`): one object with the variant's properties plus `type`, closed to other properties
//! where serde is (struct variants; unit variants such as `{"type": "paper"}` ignore extra fields), and the enum
//! a `oneOf` of references with a `discriminator` on `type`. The JSON accepted and produced is unchanged.

use serde_json::{Map, Value, json};

/// Applies the rewrites; returns the document unchanged if it does not round-trip through JSON.
pub fn finish(doc: utoipa::openapi::OpenApi) -> utoipa::openapi::OpenApi {
    let Ok(mut v) = serde_json::to_value(&doc) else {
        return doc;
    };
    name_tagged_variants(&mut v);
    bound_integers(&mut v);
    serde_json::from_value(v).unwrap_or(doc)
}

/// Spells out the range that an `int32`/`int64` format implies (`maximum` 2³¹−1 / 2⁶³−1, and `minimum` unless
/// given), so that JSON Schema validators, which ignore formats, agree with the generators that honour them.
fn bound_integers(v: &mut Value) {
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
                map.entry("maximum").or_insert(json!(hi));
                map.entry("minimum").or_insert(json!(lo));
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

fn name_tagged_variants(v: &mut Value) {
    let Some(schemas) = v.pointer_mut("/components/schemas").and_then(Value::as_object_mut) else {
        return;
    };
    let originals = schemas.clone();
    let mut lifted = Vec::new();
    for (name, schema) in schemas.iter_mut() {
        let Some(items) = schema.get_mut("oneOf").and_then(Value::as_array_mut) else {
            continue;
        };
        let mut mapping = Map::new();
        for item in items.iter_mut() {
            let Some((tag, mut named)) = variant_object(item, &originals) else {
                continue;
            };
            // `type` first among the required fields, then the variant's own.
            let mut required = vec![Value::String("type".into())];
            if let Some(own) = named.get("required").and_then(Value::as_array) {
                required.extend(own.iter().filter(|r| *r != "type").cloned());
            }
            named["required"] = Value::Array(required);
            // serde's `deny_unknown_fields` rejects unknown fields of struct variants, but a unit variant
            // (`{"type": "paper"}`) accepts and ignores them: say exactly that.
            let fields = named.get("properties").and_then(Value::as_object).map_or(0, Map::len);
            if fields > 1 {
                named["additionalProperties"] = Value::Bool(false);
            } else if let Some(obj) = named.as_object_mut() {
                obj.remove("additionalProperties");
            }
            if let Some(desc) = item.get("description") {
                named["description"] = desc.clone();
            }
            let component = format!("{name}{}", camel(&tag));
            let reference = format!("#/components/schemas/{component}");
            mapping.insert(tag, Value::String(reference.clone()));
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
    // Keep the components sorted by name, as utoipa writes them.
    let mut entries: Vec<(String, Value)> = std::mem::take(schemas).into_iter().collect();
    entries.sort_by(|a, b| a.0.cmp(&b.0));
    schemas.extend(entries);
}

/// The tag and a single object schema of one `oneOf` item of a tagged enum, if it is one.
fn variant_object(item: &Value, originals: &Map<String, Value>) -> Option<(String, Value)> {
    if let Some(parts) = item.get("allOf").and_then(Value::as_array) {
        let tag_schema = parts.get(1)?.pointer("/properties/type")?.clone();
        let tag = tag_schema.pointer("/enum/0")?.as_str()?.to_owned();
        let target = parts.first()?.get("$ref")?.as_str()?.strip_prefix("#/components/schemas/")?;
        let mut named = originals.get(target)?.clone();
        named.get_mut("properties")?.as_object_mut()?.insert("type".into(), tag_schema);
        return Some((tag, named));
    }
    if item.get("type").and_then(Value::as_str) == Some("object") {
        let tag = item.pointer("/properties/type/enum/0")?.as_str()?.to_owned();
        return Some((tag, item.clone()));
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lifts_both_kinds_of_variant() {
        let mut v = json!({"components": {"schemas": {
            "A": {"type": "object", "properties": {"x": {"type": "number"}}, "additionalProperties": false},
            "E": {"oneOf": [
                {"allOf": [{"$ref": "#/components/schemas/A"},
                           {"type": "object", "required": ["type"],
                            "properties": {"type": {"type": "string", "enum": ["a_b"]}}}]},
                {"type": "object", "required": ["type"], "properties": {"type": {"type": "string", "enum": ["c"]}}}
            ]}
        }}});
        name_tagged_variants(&mut v);
        let s = &v["components"]["schemas"];
        assert_eq!(s["E"]["oneOf"][0]["$ref"], "#/components/schemas/EAB");
        assert_eq!(s["E"]["oneOf"][1]["$ref"], "#/components/schemas/EC");
        assert_eq!(s["E"]["discriminator"]["mapping"]["c"], "#/components/schemas/EC");
        assert_eq!(s["EAB"]["properties"]["x"]["type"], "number");
        assert_eq!(s["EAB"]["properties"]["type"]["enum"][0], "a_b");
        assert_eq!(s["EAB"]["required"][0], "type");
        assert_eq!(s["EAB"]["additionalProperties"], false, "a struct variant is closed");
        assert!(s["EC"].get("additionalProperties").is_none(), "a unit variant ignores extra fields");
    }
}
