//! "Every validation message names the JSON pointer and the allowed range" (ARCHITECTURE.md), for every numeric
//! field of the published schema: the test reads the `ExperimentSpec` schema from the OpenAPI document the service
//! serves, walks it (through `$ref`, nullable `oneOf`s, tagged variants and per-joint arrays), and for each bound
//! of each number or integer (`minimum`, `exclusiveMinimum`, `maximum`, `exclusiveMaximum`) builds the smallest
//! spec with a value just outside it. `parse_checked` — the one path from bytes to a spec that `POST
//! /experiments` (422) and `foftsim simulate` share — must reject it with an error at that pointer whose message
//! names the range as the document states it. A field added to the schema is covered without editing this file.

use foftsim::spec::{Limits, SpecError, parse_checked};
use serde_json::{Map, Value, json};

/// A numeric leaf of the schema: the path from the spec root (`None` = an array element, index 0), the tags of
/// the variants on the way (path prefix → `type` value), and the leaf's schema.
struct Leaf {
    path: Vec<Option<String>>,
    tags: Vec<(usize, String)>,
    schema: Value,
}

fn resolve<'a>(doc: &'a Value, node: &'a Value) -> &'a Value {
    match node.get("$ref").and_then(Value::as_str) {
        Some(r) => {
            let name = r.trim_start_matches("#/components/schemas/");
            resolve(doc, &doc["components"]["schemas"][name])
        }
        None => node,
    }
}

fn walk(
    doc: &Value,
    node: &Value,
    path: &mut Vec<Option<String>>,
    tags: &mut Vec<(usize, String)>,
    out: &mut Vec<Leaf>,
) {
    let node = resolve(doc, node);
    if let Some(variants) = node.get("oneOf").and_then(Value::as_array) {
        for v in variants {
            if v.get("type") != Some(&json!("null")) {
                walk(doc, v, path, tags, out);
            }
        }
        return;
    }
    let types: Vec<&str> = match &node["type"] {
        Value::String(t) => vec![t.as_str()],
        Value::Array(ts) => ts.iter().filter_map(Value::as_str).collect(),
        _ => vec![],
    };
    if types.contains(&"object") {
        let props = node["properties"].as_object().cloned().unwrap_or_default();
        let tag = props.get("type").and_then(|t| t["enum"].as_array()).and_then(|e| e.first()).and_then(Value::as_str);
        let pushed = tag.map(|t| tags.push((path.len(), t.to_owned()))).is_some();
        for (name, child) in &props {
            path.push(Some(name.clone()));
            walk(doc, child, path, tags, out);
            path.pop();
        }
        if pushed {
            tags.pop();
        }
    } else if types.contains(&"array") {
        path.push(None);
        walk(doc, &node["items"], path, tags, out);
        path.pop();
    } else if types.contains(&"number") || types.contains(&"integer") {
        out.push(Leaf { path: path.clone(), tags: tags.clone(), schema: node.clone() });
    }
}

/// The smallest spec with `value` at `leaf`'s path: objects on the way (with their variant's `type`), arrays of two
/// entries (one per joint: both get the value where the entries are numbers, the second stays empty where they are
/// lists of terms).
fn build(leaf: &Leaf, depth: usize, value: &Value) -> Value {
    if depth == leaf.path.len() {
        return value.clone();
    }
    let inner = build(leaf, depth + 1, value);
    match &leaf.path[depth] {
        Some(name) => {
            let mut obj = Map::new();
            if let Some((_, tag)) = leaf.tags.iter().find(|(at, _)| *at == depth) {
                obj.insert("type".into(), json!(tag));
            }
            obj.insert(name.clone(), inner);
            Value::Object(obj)
        }
        None if depth + 1 == leaf.path.len() => json!([inner.clone(), inner]),
        None => json!([inner, []]),
    }
}

fn pointer(leaf: &Leaf) -> String {
    leaf.path.iter().map(|p| format!("/{}", p.as_deref().unwrap_or("0"))).collect()
}

/// Out-of-range values with the text the message must contain.
fn cases(schema: &Value) -> Vec<(Value, String)> {
    let integer = schema["type"] == "integer";
    let num = |k: &str| schema.get(k).and_then(Value::as_f64);
    let (lo, lo_open) = match (num("minimum"), num("exclusiveMinimum")) {
        (_, Some(x)) => (Some(x), true),
        (Some(x), None) => (Some(x), false),
        _ => (None, true),
    };
    let (hi, hi_open) = match (num("maximum"), num("exclusiveMaximum")) {
        (_, Some(x)) => (Some(x), true),
        (Some(x), None) => (Some(x), false),
        _ => (None, true),
    };
    // An integer's maximum of i64::MAX is the format's bound, not a range: it is named "≥ lo", or "≤ i64::MAX".
    let hi = hi.filter(|h| !(integer && *h >= i64::MAX as f64));
    let range = match (lo, hi) {
        (Some(l), Some(h)) => format!("{}{l}, {h}{}", if lo_open { '(' } else { '[' }, if hi_open { ')' } else { ']' }),
        (Some(l), None) if integer => format!("{} {l}", if lo_open { '>' } else { '≥' }),
        (Some(l), None) => format!("{}{l}, inf)", if lo_open { '(' } else { '[' }),
        (None, Some(h)) => format!("(-inf, {h}{}", if hi_open { ')' } else { ']' }),
        (None, None) => return vec![],
    };
    let value = |x: f64| if integer { json!(x as i64) } else { json!(x) };
    let mut out = vec![];
    if let Some(l) = lo {
        let x = if lo_open {
            l
        } else if integer {
            l - 1.0
        } else {
            l - (0.5 * l.abs()).max(1e-3)
        };
        out.push((value(x), range.clone()));
    }
    if let Some(h) = hi {
        let x = if hi_open {
            h
        } else if integer {
            h + 1.0
        } else {
            h + (0.5 * h.abs()).max(1.0)
        };
        out.push((value(x), range.clone()));
    }
    out
}

#[test]
fn every_range_message_names_the_published_range() {
    let doc = serde_json::to_value(foftsim::api::openapi()).expect("document");
    let mut leaves = vec![];
    walk(&doc, &doc["components"]["schemas"]["ExperimentSpec"], &mut vec![], &mut vec![], &mut leaves);
    let limits = Limits::default();
    let mut checked = 0;
    let mut failures = vec![];
    for leaf in &leaves {
        let at = pointer(leaf);
        for (value, range) in cases(&leaf.schema) {
            let spec = build(leaf, 0, &value);
            let errors = match parse_checked(spec.to_string().as_bytes(), &limits) {
                Err(SpecError::Invalid(errors)) => errors,
                Err(other) => panic!("{spec}: {other:?}"),
                Ok(_) => {
                    failures.push(format!("{spec}: accepted"));
                    continue;
                }
            };
            checked += 1;
            match errors.iter().find(|e| e.pointer == at) {
                Some(e) if e.message.contains(&range) && e.message.contains("got") => {}
                Some(e) => failures.push(format!("{at} = {value}: message `{}` does not name {range}", e.message)),
                None => failures.push(format!("{at} = {value}: no error at the pointer, only {errors:?}")),
            }
        }
    }
    eprintln!("{} numeric fields, {checked} out-of-range values checked", leaves.len());
    assert!(leaves.len() >= 40 && checked >= 60, "the walk found {} fields, {checked} cases", leaves.len());
    assert!(failures.is_empty(), "{} problems:\n{}", failures.len(), failures.join("\n"));
}

/// Every integer the document publishes has bounds its `format` can hold. A `u32` parameter is published by utoipa
/// as `int32`; with `maximum: 4294967295` the two disagree, and a client (or schemathesis) takes 2^31 as invalid
/// while the server accepts it. Walks the whole document: parameters, bodies and responses.
#[test]
fn integer_bounds_fit_their_format() {
    fn visit(node: &Value, at: &str, bad: &mut Vec<String>, seen: &mut usize) {
        match node {
            Value::Object(map) => {
                if map.get("type") == Some(&json!("integer")) {
                    *seen += 1;
                    let (lo, hi) = match map.get("format").and_then(Value::as_str) {
                        Some("int32") => (f64::from(i32::MIN), f64::from(i32::MAX)),
                        Some("int64") => (i64::MIN as f64, i64::MAX as f64),
                        _ => (f64::NEG_INFINITY, f64::INFINITY),
                    };
                    for key in ["minimum", "maximum", "exclusiveMinimum", "exclusiveMaximum"] {
                        if let Some(v) = map.get(key).and_then(Value::as_f64)
                            && !(lo..=hi).contains(&v)
                        {
                            bad.push(format!("{at}: {key} {v} outside its format {:?}", map.get("format")));
                        }
                    }
                }
                for (k, v) in map {
                    visit(v, &format!("{at}/{k}"), bad, seen);
                }
            }
            Value::Array(items) => {
                for (i, v) in items.iter().enumerate() {
                    visit(v, &format!("{at}/{i}"), bad, seen);
                }
            }
            _ => {}
        }
    }
    let doc = serde_json::to_value(foftsim::api::openapi()).expect("document");
    let (mut bad, mut seen) = (vec![], 0);
    visit(&doc, "", &mut bad, &mut seen);
    assert!(seen >= 10, "only {seen} integer schemas found");
    assert!(bad.is_empty(), "{}", bad.join("\n"));
}
