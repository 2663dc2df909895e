//! "Every default … published in the schema, which carries `default` for every numeric field" (issue 7), for every
//! request body of the OpenAPI document the service serves, and the published defaults are the parser's.
//!
//! - [`every_optional_numeric_request_field_publishes_its_default`]: every numeric property (a number or an
//!   integer, an array of them, or a `oneOf`/`anyOf` with such a branch) of every schema a request body reaches is
//!   either required, or carries a `default`, or — where the default is not one value (`null` meaning "the model's
//!   limits", "the controller's gain", "the nominal value") — says it in its description, as `Default: …`.
//! - [`published_defaults_are_what_the_parser_fills_in`]: for every property of `ExperimentSpec` and `StudySpec`
//!   with a `default`, the smallest document with that property's object present and the property absent parses
//!   (through `spec::parse`, as `POST /experiments` and `foftsim simulate` do) into a spec whose normalised form has
//!   exactly the published default there; and a property documented `Default: \`null\`` normalises to `null`.
//!
//! A field added to the schema is covered without editing this file.

use serde_json::{Map, Value, json};

fn doc() -> Value {
    serde_json::to_value(foftsim::api::openapi()).expect("document")
}

fn component<'a>(doc: &'a Value, reference: &str) -> (&'a Value, String) {
    let name = reference.trim_start_matches("#/components/schemas/").to_owned();
    (&doc["components"]["schemas"][&name], name)
}

fn types(node: &Value) -> Vec<&str> {
    match &node["type"] {
        Value::String(t) => vec![t.as_str()],
        Value::Array(ts) => ts.iter().filter_map(Value::as_str).collect(),
        _ => vec![],
    }
}

/// Whether a property's schema holds numbers: a number or integer, an array of them, or a union with such a branch
/// (a reference to a component is an object or an enum of ours, not a number).
fn numeric(doc: &Value, node: &Value) -> bool {
    if let Some(r) = node.get("$ref").and_then(Value::as_str) {
        let (target, _) = component(doc, r);
        // A named number alias would be numeric; our components are objects and string enums.
        return types(target).iter().any(|t| *t == "number" || *t == "integer");
    }
    let t = types(node);
    if t.contains(&"number") || t.contains(&"integer") {
        return true;
    }
    if t.contains(&"array") && node.get("items").is_some_and(|i| numeric(doc, i)) {
        return true;
    }
    ["oneOf", "anyOf", "allOf"]
        .iter()
        .any(|k| node.get(*k).and_then(Value::as_array).is_some_and(|v| v.iter().any(|b| numeric(doc, b))))
}

/// Every property of every schema reachable from `node`: (where, property name, its schema, whether required).
fn properties<'a>(
    doc: &'a Value,
    node: &'a Value,
    at: &str,
    seen: &mut Vec<String>,
    out: &mut Vec<(String, String, &'a Value, bool)>,
) {
    if let Some(r) = node.get("$ref").and_then(Value::as_str) {
        let (target, name) = component(doc, r);
        if !seen.contains(&name) {
            seen.push(name.clone());
            properties(doc, target, &name, seen, out);
        }
        return;
    }
    for k in ["oneOf", "anyOf", "allOf"] {
        for (i, branch) in node.get(k).and_then(Value::as_array).into_iter().flatten().enumerate() {
            properties(doc, branch, &format!("{at}/{k}/{i}"), seen, out);
        }
    }
    if let Some(items) = node.get("items") {
        properties(doc, items, &format!("{at}[]"), seen, out);
    }
    let required: Vec<&str> =
        node.get("required").and_then(Value::as_array).into_iter().flatten().filter_map(Value::as_str).collect();
    for (name, p) in node.get("properties").and_then(Value::as_object).into_iter().flatten() {
        out.push((at.to_owned(), name.clone(), p, required.contains(&name.as_str())));
        properties(doc, p, &format!("{at}.{name}"), seen, out);
    }
}

fn description(p: &Value) -> &str {
    p.get("description").and_then(Value::as_str).unwrap_or("")
}

/// The numeric request fields of `doc` without a `default` or a `Default: …` sentence, and how many numeric fields
/// there are.
fn missing_defaults(doc: &Value) -> (Vec<String>, usize) {
    let mut roots = vec![];
    for (path, ops) in doc["paths"].as_object().expect("paths") {
        for (method, op) in ops.as_object().expect("operations") {
            for (ctype, content) in op.pointer("/requestBody/content").and_then(Value::as_object).into_iter().flatten()
            {
                roots.push((format!("{method} {path} ({ctype})"), &content["schema"]));
            }
        }
    }
    assert!(roots.len() >= 4, "request bodies: {:?}", roots.iter().map(|r| &r.0).collect::<Vec<_>>());
    let (mut seen, mut props) = (vec![], vec![]);
    for (_, schema) in &roots {
        properties(doc, schema, "", &mut seen, &mut props);
    }
    for needed in ["ExperimentSpec", "RobotSpec", "RobotNoise", "JointGains", "StudySpec"] {
        assert!(seen.iter().any(|s| s == needed), "{needed} is not reached from a request body: {seen:?}");
    }
    let mut numeric_count = 0;
    let mut missing = vec![];
    for (at, name, p, required) in &props {
        if !numeric(doc, p) {
            continue;
        }
        numeric_count += 1;
        let has_default = p.get("default").is_some_and(|d| !d.is_null());
        if !required && !has_default && !description(p).contains("Default: ") {
            missing.push(format!("{at}.{name}: {:?}", description(p)));
        }
    }
    (missing, numeric_count)
}

#[test]
fn every_optional_numeric_request_field_publishes_its_default() {
    let doc = doc();
    let (missing, numeric_count) = missing_defaults(&doc);
    eprintln!("{numeric_count} numeric properties in the request bodies");
    assert!(numeric_count >= 90, "the walk found only {numeric_count} numeric properties");
    assert!(
        missing.is_empty(),
        "{} numeric request fields have no `default` and no `Default: …` in their description:\n{}",
        missing.len(),
        missing.join("\n")
    );
    // The walk finds a field that loses its default (as `RobotNoise`'s per-joint values did before the schema kept
    // them): take one away and it is named.
    let mut bad = doc.clone();
    let p = bad.pointer_mut("/components/schemas/RobotNoise/properties/position_std").expect("position_std");
    p.as_object_mut().expect("object").remove("default");
    p["description"] = json!("Standard deviation on measured q.");
    let (missing, _) = missing_defaults(&bad);
    assert_eq!(missing.len(), 1, "{missing:?}");
    assert!(missing[0].starts_with("RobotNoise.position_std"), "{missing:?}");
}

/// A value the shape check accepts for a schema, for the required fields around the one under test: its default,
/// else its first enum value, else something within its bounds.
fn sample(doc: &Value, node: &Value) -> Value {
    if let Some(r) = node.get("$ref").and_then(Value::as_str) {
        return sample(doc, component(doc, r).0);
    }
    if let Some(d) = node.get("default").filter(|d| !d.is_null()) {
        return d.clone();
    }
    if let Some(e) = node.pointer("/enum/0") {
        return e.clone();
    }
    if let Some(first) =
        node.get("oneOf").and_then(Value::as_array).and_then(|v| v.iter().find(|b| b["type"] != "null"))
    {
        return sample(doc, first);
    }
    let t = types(node);
    let bound = |k: &str| node.get(k).and_then(Value::as_f64);
    if t.contains(&"object") {
        return Value::Object(required_members(doc, node));
    }
    if t.contains(&"array") {
        let n = node.get("minItems").and_then(Value::as_u64).unwrap_or(0);
        return Value::Array((0..n).map(|_| sample(doc, &node["items"])).collect());
    }
    if t.contains(&"integer") {
        return json!(bound("minimum").map_or(1, |m| m as i64).max(1));
    }
    if t.contains(&"number") {
        let lo = bound("minimum").or(bound("exclusiveMinimum")).unwrap_or(0.0);
        let hi = bound("maximum").or(bound("exclusiveMaximum")).unwrap_or(lo + 2.0);
        return json!(0.5 * (lo + hi));
    }
    if t.contains(&"string") {
        return json!("x");
    }
    if t.contains(&"boolean") {
        return json!(false);
    }
    Value::Null
}

fn required_members(doc: &Value, node: &Value) -> Map<String, Value> {
    let mut obj = Map::new();
    for name in node.get("required").and_then(Value::as_array).into_iter().flatten().filter_map(Value::as_str) {
        obj.insert(name.to_owned(), sample(doc, &node["properties"][name]));
    }
    obj
}

/// A property to check: the path of names (`None`: the first array item) and the objects on the way.
struct Case<'a> {
    path: Vec<Option<String>>,
    /// The object schema at each `Some` step (where that name is a property), and the array schema at each `None`.
    nodes: Vec<&'a Value>,
    schema: &'a Value,
}

fn resolve<'a>(doc: &'a Value, node: &'a Value) -> (&'a Value, Option<String>) {
    match node.get("$ref").and_then(Value::as_str) {
        Some(r) => {
            let (target, name) = component(doc, r);
            (resolve(doc, target).0, Some(name))
        }
        None => (node, None),
    }
}

fn cases<'a>(
    doc: &'a Value,
    node: &'a Value,
    path: &mut Vec<Option<String>>,
    nodes: &mut Vec<&'a Value>,
    stack: &mut Vec<String>,
    out: &mut Vec<Case<'a>>,
) {
    let (node, name) = resolve(doc, node);
    if let Some(name) = &name {
        // A study's `base` is an `ExperimentSpec`, checked from its own root.
        if stack.contains(name) || (name == "ExperimentSpec" && !path.is_empty()) {
            return;
        }
        stack.push(name.clone());
    }
    if let Some(branches) = node.get("oneOf").and_then(Value::as_array) {
        for b in branches.iter().filter(|b| b["type"] != "null") {
            cases(doc, b, path, nodes, stack, out);
        }
    }
    let t = types(node);
    if t.contains(&"object") {
        for (prop, schema) in node.get("properties").and_then(Value::as_object).into_iter().flatten() {
            path.push(Some(prop.clone()));
            nodes.push(node);
            out.push(Case { path: path.clone(), nodes: nodes.clone(), schema });
            cases(doc, schema, path, nodes, stack, out);
            nodes.pop();
            path.pop();
        }
    } else if t.contains(&"array") && node.get("items").is_some() {
        path.push(None);
        nodes.push(node);
        cases(doc, &node["items"], path, nodes, stack, out);
        nodes.pop();
        path.pop();
    }
    if name.is_some() {
        stack.pop();
    }
}

/// The smallest document with the case's object present (its required members filled in) and the property absent.
fn build(doc: &Value, case: &Case, depth: usize) -> Value {
    let last = depth + 1 == case.path.len();
    match &case.path[depth] {
        Some(name) => {
            let mut obj = required_members(doc, case.nodes[depth]);
            obj.remove(name);
            if !last {
                obj.insert(name.clone(), build(doc, case, depth + 1));
            }
            Value::Object(obj)
        }
        None => {
            let array = case.nodes[depth];
            let n = array.get("minItems").and_then(Value::as_u64).unwrap_or(1).max(1);
            let item = build(doc, case, depth + 1);
            Value::Array((0..n).map(|_| item.clone()).collect())
        }
    }
}

fn pointer(case: &Case) -> String {
    case.path.iter().map(|p| format!("/{}", p.as_deref().unwrap_or("0"))).collect()
}

/// JSON equality with numbers compared as numbers (utoipa writes 0.0 where serde_json writes 0).
fn same(a: &Value, b: &Value) -> bool {
    match (a, b) {
        (Value::Number(x), Value::Number(y)) => x.as_f64() == y.as_f64(),
        (Value::Array(x), Value::Array(y)) => x.len() == y.len() && x.iter().zip(y).all(|(a, b)| same(a, b)),
        (Value::Object(x), Value::Object(y)) => {
            x.len() == y.len() && x.iter().all(|(k, v)| y.get(k).is_some_and(|w| same(v, w)))
        }
        _ => a == b,
    }
}

/// Every published default of `doc` that the parser does not fill in, and how many defaults and documented nulls
/// were checked.
fn defaults_against_the_parser(doc: &Value) -> (Vec<String>, usize, usize) {
    let experiment = |mut v: Value| -> Result<Value, String> {
        // The `robot` section is read (and normalised) only in a run on a model.
        if v.get("robot").is_some() {
            v["model"] = json!("ur5");
        }
        let spec = foftsim::spec::parse(v.to_string().as_bytes()).map_err(|e| e.to_string())?;
        serde_json::to_value(&spec).map_err(|e| e.to_string())
    };
    let study = |v: Value| -> Result<Value, String> {
        let spec: foftsim::study::StudySpec = serde_json::from_value(v).map_err(|e| e.to_string())?;
        serde_json::to_value(&spec).map_err(|e| e.to_string())
    };
    type Parse<'a> = &'a dyn Fn(Value) -> Result<Value, String>;
    let roots: [(&str, Parse); 2] = [("ExperimentSpec", &experiment), ("StudySpec", &study)];
    let (mut checked, mut nulls, mut failures) = (0, 0, vec![]);
    for (root, parse) in roots {
        let mut all = vec![];
        let node = &doc["components"]["schemas"][root];
        cases(doc, node, &mut vec![], &mut vec![], &mut vec![root.to_owned()], &mut all);
        for case in &all {
            let default = case.schema.get("default").filter(|d| !d.is_null());
            let null_documented = description(case.schema).contains("Default: `null`");
            if default.is_none() && !null_documented {
                continue;
            }
            let at = pointer(case);
            let input = build(doc, case, 0);
            let normalised = match parse(input.clone()) {
                Ok(v) => v,
                Err(e) => {
                    failures.push(format!("{root}{at}: {input} does not parse: {e}"));
                    continue;
                }
            };
            let got = normalised.pointer(&at).cloned().unwrap_or(Value::Null);
            match default {
                Some(d) => {
                    checked += 1;
                    if !same(d, &got) {
                        failures.push(format!("{root}{at}: published default {d}, the parser fills in {got}"));
                    }
                }
                None => {
                    nulls += 1;
                    if !got.is_null() {
                        failures.push(format!("{root}{at}: documented `Default: null`, the parser fills in {got}"));
                    }
                }
            }
        }
    }
    (failures, checked, nulls)
}

#[test]
fn published_defaults_are_what_the_parser_fills_in() {
    let doc = doc();
    let (failures, checked, nulls) = defaults_against_the_parser(&doc);
    eprintln!("{checked} published defaults and {nulls} documented nulls checked against the parser");
    assert!(checked >= 60 && nulls >= 20, "only {checked} defaults and {nulls} nulls checked");
    assert!(failures.is_empty(), "{} problems:\n{}", failures.len(), failures.join("\n"));
    // A published default the parser does not fill in is named: β's, and a noise default of the robot.
    let mut bad = doc.clone();
    bad["components"]["schemas"]["ControllerSpecFoftntsm"]["properties"]["beta"]["default"] = json!(0.8);
    bad["components"]["schemas"]["RobotNoise"]["properties"]["velocity_std"]["default"] = json!(0.5);
    let (failures, _, _) = defaults_against_the_parser(&bad);
    assert_eq!(failures.len(), 2, "{failures:?}");
    assert!(failures[0].contains("/controller/beta: published default 0.8, the parser fills in 0.9"), "{failures:?}");
    assert!(
        failures[1].contains("/robot/noise/velocity_std: published default 0.5, the parser fills in 0.01"),
        "{failures:?}"
    );
}

/// The optional numeric query parameters of every operation: (operation, name, schema, description).
fn numeric_query_parameters(doc: &Value) -> Vec<(String, String, &Value, String)> {
    let mut out = vec![];
    for (path, ops) in doc["paths"].as_object().expect("paths") {
        for (method, op) in ops.as_object().expect("operations") {
            for param in op.get("parameters").and_then(Value::as_array).into_iter().flatten() {
                let required = param.get("required").and_then(Value::as_bool).unwrap_or(false);
                if param["in"] == "query" && !required && numeric(doc, &param["schema"]) {
                    let name = param["name"].as_str().expect("a parameter's name").to_owned();
                    out.push((format!("{method} {path}"), name, &param["schema"], description(param).to_owned()));
                }
            }
        }
    }
    out
}

/// The same rule for the query parameters (page sizes, point counts, the bands' cell): each publishes its default,
/// or says in words what its absence means; and the page sizes and the poses' count publish the constants their
/// handlers check against (utoipa takes literals for `maximum`, so these are the guard against two numbers
/// drifting apart).
#[test]
fn every_optional_numeric_query_parameter_publishes_its_default_and_range() {
    use foftsim::api::poses::{POSES_DEFAULT, POSES_MAX, POSES_MIN};
    use foftsim::api::types::{LIST_PAGE, RUNS_PAGE};
    let doc = doc();
    let params = numeric_query_parameters(&doc);
    assert!(
        params.len() >= 7,
        "numeric query parameters: {:?}",
        params.iter().map(|p| (&p.0, &p.1)).collect::<Vec<_>>()
    );
    let missing: Vec<String> = params
        .iter()
        .filter(|(_, _, schema, text)| schema.get("default").is_none_or(Value::is_null) && !text.contains("Default: "))
        .map(|(op, name, _, text)| format!("{op} ?{name}: {text:?}"))
        .collect();
    assert!(missing.is_empty(), "query parameters without a default:\n{}", missing.join("\n"));

    let mut limits = 0;
    for (op, name, schema, _) in &params {
        let expected = match (op.as_str(), name.as_str()) {
            ("get /studies/{id}/runs", "limit") => Some((1, RUNS_PAGE.max, RUNS_PAGE.default)),
            (_, "limit") => Some((1, LIST_PAGE.max, LIST_PAGE.default)),
            ("get /experiments/{id}/poses", "max_points") => Some((POSES_MIN, POSES_MAX, POSES_DEFAULT)),
            _ => None,
        };
        if let Some((min, max, default)) = expected {
            limits += 1;
            assert_eq!(
                (&schema["minimum"], &schema["maximum"], &schema["default"]),
                (&json!(min), &json!(max), &json!(default)),
                "{op} ?{name}: the published minimum, maximum and default are not the handler's"
            );
        }
    }
    assert_eq!(limits, 5, "four lists' limit and the poses' max_points");
}
