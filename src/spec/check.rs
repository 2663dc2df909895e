//! The check of a JSON value against the spec's JSON Schema, in one linear pass.
//!
//! The schema is the one the OpenAPI document publishes ([`super::schema::components`]), compiled once into a
//! small tree of nodes. Only the keywords that document uses are understood; any other keyword makes the
//! compilation fail (and a test with it), so the check can never silently accept what the document rejects.
//! Each node of the value is visited once against one node of the schema: a tagged `oneOf` is dispatched on its
//! tag, a nullable `oneOf` on null, so nothing is tried twice. The walk reports every problem with its JSON
//! pointer, up to [`MAX_REPORTED`] of them plus a count of the rest.

use std::sync::LazyLock;

use serde_json::{Map, Value};

use super::FieldError;
use super::ranges::Range;

/// The most problems listed; the rest are counted in a last entry.
pub const MAX_REPORTED: usize = 100;

/// Collects the problems of a spec.
#[derive(Debug, Default)]
pub(crate) struct Problems {
    errors: Vec<FieldError>,
    more: usize,
    /// Whether a problem of the JSON shape (a type, a tag, an unknown or missing field) was seen: then the value
    /// cannot be read into the spec's types, while a value out of its range can.
    shape: bool,
}

impl Problems {
    /// A problem of the document's shape (a field that must not be there): the value is not read into the spec.
    pub fn fail_shape(&mut self, pointer: impl Into<String>, message: impl Into<String>) {
        self.push(true, || pointer.into(), || message.into());
    }

    /// A problem of a value (its range, its length) at `pointer`.
    pub fn fail(&mut self, pointer: impl Into<String>, message: impl Into<String>) {
        self.push(false, || pointer.into(), || message.into());
    }

    fn push(&mut self, shape: bool, pointer: impl FnOnce() -> String, message: impl FnOnce() -> String) {
        self.shape |= shape;
        if self.errors.len() < MAX_REPORTED {
            self.errors.push(FieldError { pointer: pointer(), message: message() });
        } else {
            self.more += 1;
        }
    }

    /// Whether a problem was reported at `prefix` or below it.
    pub fn has_prefix(&self, prefix: &str) -> bool {
        self.errors.iter().any(|e| e.pointer.starts_with(prefix))
    }

    /// Whether a problem is already reported at `pointer`; rules between fields skip fields that have one.
    pub fn has(&self, pointer: &str) -> bool {
        self.errors.iter().any(|e| e.pointer == pointer)
    }

    pub fn is_empty(&self) -> bool {
        self.errors.is_empty()
    }

    /// Whether the list is at its cap: further problems are only counted.
    fn is_full(&self) -> bool {
        self.errors.len() >= MAX_REPORTED
    }

    pub fn has_shape_errors(&self) -> bool {
        self.shape
    }

    /// The problems, with a last entry counting those not listed.
    pub fn into_errors(mut self) -> Vec<FieldError> {
        if self.more > 0 {
            self.errors.push(FieldError {
                pointer: String::new(),
                message: format!("{} more problems are not listed", self.more),
            });
        }
        self.errors
    }
}

const NULL: u8 = 1;
const BOOLEAN: u8 = 2;
const NUMBER: u8 = 4;
const STRING: u8 = 8;
const ARRAY: u8 = 16;
const OBJECT: u8 = 32;

/// One compiled schema.
#[derive(Debug)]
struct Node {
    /// Allowed JSON types as a bit set; `None`: any.
    types: Option<u8>,
    /// `integer` without `number`: a number must be written without a fraction or exponent.
    integer: bool,
    reference: Option<usize>,
    one_of: Option<OneOf>,
    choices: Option<Vec<Value>>,
    range: Range,
    /// The bounds of `range` that are integers in the document, exactly: near 2⁶³ an f64 cannot tell
    /// 9223372036854775807 from 9223372036854775808.
    exact: (Option<i128>, Option<i128>),
    max_chars: Option<usize>,
    min_items: Option<usize>,
    max_items: Option<usize>,
    items: Option<usize>,
    /// In the document's order, which is the order of the struct's fields.
    properties: Vec<(String, usize)>,
    required: Vec<String>,
    closed: bool,
}

impl Default for Node {
    fn default() -> Self {
        Self {
            types: None,
            integer: false,
            reference: None,
            one_of: None,
            choices: None,
            range: Range::ANY,
            exact: (None, None),
            max_chars: None,
            min_items: None,
            max_items: None,
            items: None,
            properties: Vec::new(),
            required: Vec::new(),
            closed: false,
        }
    }
}

#[derive(Debug)]
enum OneOf {
    /// `oneOf` of objects told apart by the string property `property` (an internally tagged enum).
    Tagged { property: String, variants: Vec<(String, usize)> },
    /// `oneOf: [X, {type: null}]` where X does not accept null.
    Nullable(usize),
    /// `oneOf` of items that each accept one JSON type, all different (a per-joint gain: a number or an array):
    /// dispatched on the value's type.
    ByKind(Vec<(u8, usize)>),
}

#[derive(Debug)]
struct Compiled {
    nodes: Vec<Node>,
    root: usize,
}

static SPEC: LazyLock<Result<Compiled, String>> =
    LazyLock::new(|| compile(&super::schema::components(), super::schema::ROOT));

/// Checks `value` against the `ExperimentSpec` schema, adding every problem to `out`.
pub(crate) fn check_value(value: &Value, out: &mut Problems) {
    match &*SPEC {
        Ok(c) => Walker { nodes: &c.nodes, path: Vec::new(), out }.walk(c.root, value),
        Err(e) => out.push(true, String::new, || format!("internal error: the spec's schema does not compile: {e}")),
    }
}

fn compile(schemas: &Map<String, Value>, root: &str) -> Result<Compiled, String> {
    let mut c = Compiler { schemas, nodes: Vec::new(), named: Vec::new() };
    let root = c.named(root)?;
    Ok(Compiled { nodes: c.nodes, root })
}

struct Compiler<'a> {
    schemas: &'a Map<String, Value>,
    nodes: Vec<Node>,
    named: Vec<(String, usize)>,
}

/// Keywords that only annotate.
const ANNOTATIONS: [&str; 6] = ["description", "default", "example", "examples", "title", "format"];

impl Compiler<'_> {
    fn named(&mut self, name: &str) -> Result<usize, String> {
        if let Some((_, i)) = self.named.iter().find(|(n, _)| n == name) {
            return Ok(*i);
        }
        let schema = self.schemas.get(name).ok_or_else(|| format!("no component `{name}`"))?;
        let index = self.nodes.len();
        self.nodes.push(Node::default());
        self.named.push((name.to_owned(), index));
        let node = self.node(schema).map_err(|e| format!("{name}: {e}"))?;
        self.nodes[index] = node;
        Ok(index)
    }

    fn add(&mut self, schema: &Value) -> Result<usize, String> {
        let node = self.node(schema)?;
        self.nodes.push(node);
        Ok(self.nodes.len() - 1)
    }

    fn reference(&mut self, r: &Value) -> Result<usize, String> {
        let name = r
            .as_str()
            .and_then(|r| r.strip_prefix("#/components/schemas/"))
            .ok_or_else(|| format!("unsupported $ref {r}"))?;
        self.named(name)
    }

    fn node(&mut self, schema: &Value) -> Result<Node, String> {
        let obj = schema.as_object().ok_or("a schema must be an object")?;
        let mut n = Node::default();
        let number = |v: &Value, k: &str| v.as_f64().ok_or(format!("`{k}` must be a number"));
        let count = |v: &Value, k: &str| v.as_u64().map(|u| u as usize).ok_or(format!("`{k}` must be a count"));
        for (key, v) in obj {
            match key.as_str() {
                "type" => {
                    let names: Vec<&str> = match v {
                        Value::String(s) => vec![s.as_str()],
                        Value::Array(a) => a.iter().filter_map(Value::as_str).collect(),
                        _ => return Err("bad `type`".into()),
                    };
                    let mut bits = 0;
                    for t in &names {
                        bits |= match *t {
                            "null" => NULL,
                            "boolean" => BOOLEAN,
                            "number" | "integer" => NUMBER,
                            "string" => STRING,
                            "array" => ARRAY,
                            "object" => OBJECT,
                            other => return Err(format!("unknown type `{other}`")),
                        };
                    }
                    n.types = Some(bits);
                    n.integer = names.contains(&"integer") && !names.contains(&"number");
                }
                "format" => {
                    // Integer formats are spelled out as bounds by `bound_integers`; the others are annotations.
                    if !matches!(v.as_str(), Some("double" | "float" | "int32" | "int64")) {
                        return Err(format!("unsupported format {v}"));
                    }
                }
                "$ref" => n.reference = Some(self.reference(v)?),
                "enum" => n.choices = Some(v.as_array().ok_or("`enum` must be an array")?.clone()),
                "minimum" | "exclusiveMinimum" => {
                    n.range.lo = number(v, key)?;
                    n.range.lo_open = key == "exclusiveMinimum";
                    n.exact.0 = as_i128(v);
                }
                "maximum" | "exclusiveMaximum" => {
                    n.range.hi = number(v, key)?;
                    n.range.hi_open = key == "exclusiveMaximum";
                    n.exact.1 = as_i128(v);
                }
                "maxLength" => n.max_chars = Some(count(v, key)?),
                "minItems" => n.min_items = Some(count(v, key)?),
                "maxItems" => n.max_items = Some(count(v, key)?),
                "items" => n.items = Some(self.add(v)?),
                "properties" => {
                    for (name, p) in v.as_object().ok_or("`properties` must be an object")? {
                        let i = self.add(p).map_err(|e| format!("{name}: {e}"))?;
                        n.properties.push((name.clone(), i));
                    }
                }
                "required" => {
                    n.required = v
                        .as_array()
                        .ok_or("bad `required`")?
                        .iter()
                        .filter_map(|r| r.as_str().map(String::from))
                        .collect();
                }
                "additionalProperties" => match v {
                    Value::Bool(b) => n.closed = !b,
                    _ => return Err("only a boolean `additionalProperties` is supported".into()),
                },
                "oneOf" => n.one_of = Some(self.one_of(v, obj.get("discriminator"))?),
                "discriminator" => {}
                k if ANNOTATIONS.contains(&k) => {}
                other => return Err(format!("unsupported keyword `{other}`")),
            }
        }
        if obj.contains_key("exclusiveMinimum") && obj.contains_key("minimum")
            || obj.contains_key("exclusiveMaximum") && obj.contains_key("maximum")
        {
            return Err("both an inclusive and an exclusive bound".into());
        }
        Ok(n)
    }

    fn one_of(&mut self, items: &Value, discriminator: Option<&Value>) -> Result<OneOf, String> {
        let items = items.as_array().ok_or("`oneOf` must be an array")?;
        if let Some(d) = discriminator {
            let property = d.get("propertyName").and_then(Value::as_str).ok_or("discriminator without propertyName")?;
            let mapping = d.get("mapping").and_then(Value::as_object).ok_or("discriminator without mapping")?;
            if mapping.len() != items.len() {
                return Err("the discriminator must map every item of `oneOf`".into());
            }
            let mut variants = Vec::new();
            for (tag, r) in mapping {
                if !items.iter().any(|i| i.get("$ref") == Some(r)) {
                    return Err(format!("the mapping of `{tag}` is not an item of `oneOf`"));
                }
                let target = self.reference(r)?;
                // The dispatch on the tag is the `oneOf` only if no other variant accepts this tag.
                let node = &self.nodes[target];
                let tag_node = node.properties.iter().find(|(p, _)| p == property).map(|(_, i)| &self.nodes[*i]);
                let pinned =
                    tag_node.and_then(|t| t.choices.as_ref()).is_some_and(|c| c == &[Value::String(tag.clone())]);
                if !pinned || !node.required.iter().any(|r| r == property) {
                    return Err(format!("variant `{tag}` does not require `{property}` to be `{tag}`"));
                }
                variants.push((tag.clone(), target));
            }
            return Ok(OneOf::Tagged { property: property.to_owned(), variants });
        }
        let is_null = |v: &Value| {
            v.as_object().is_some_and(|o| {
                o.get("type") == Some(&Value::String("null".into()))
                    && o.keys().all(|k| k == "type" || ANNOTATIONS.contains(&k.as_str()))
            })
        };
        match items.as_slice() {
            [a, b] if is_null(a) != is_null(b) => {
                let other = self.add(if is_null(a) { b } else { a })?;
                let mut n = other;
                while let Some(r) = self.nodes[n].reference {
                    n = r;
                }
                if self.nodes[n].types.is_none_or(|t| t & NULL != 0) {
                    return Err("a nullable `oneOf` whose other item also accepts null".into());
                }
                Ok(OneOf::Nullable(other))
            }
            _ => {
                // Each item accepts exactly one JSON type, and no two the same one.
                let mut by_kind = Vec::new();
                for item in items {
                    let n = self.add(item)?;
                    let mut at = n;
                    while let Some(r) = self.nodes[at].reference {
                        at = r;
                    }
                    match self.nodes[at].types {
                        Some(t) if t.count_ones() == 1 && !by_kind.iter().any(|(k, _)| k & t != 0) => {
                            by_kind.push((t, n))
                        }
                        _ => {
                            return Err(
                                "only tagged (with a discriminator), nullable and one-type-per-item `oneOf` are supported"
                                    .into(),
                            );
                        }
                    }
                }
                Ok(OneOf::ByKind(by_kind))
            }
        }
    }
}

enum Seg<'a> {
    Key(&'a str),
    Index(usize),
}

struct Walker<'a, 'o> {
    nodes: &'a [Node],
    path: Vec<Seg<'a>>,
    out: &'o mut Problems,
}

fn kind(v: &Value) -> u8 {
    match v {
        Value::Null => NULL,
        Value::Bool(_) => BOOLEAN,
        Value::Number(_) => NUMBER,
        Value::String(_) => STRING,
        Value::Array(_) => ARRAY,
        Value::Object(_) => OBJECT,
    }
}

fn describe(v: &Value) -> String {
    match v {
        Value::Null => "null".into(),
        Value::Bool(b) => format!("{b}"),
        Value::Number(n) => format!("{n}"),
        Value::String(_) => "a string".into(),
        Value::Array(_) => "an array".into(),
        Value::Object(_) => "an object".into(),
    }
}

fn expected(types: u8, integer: bool) -> String {
    let names = [
        (NUMBER, if integer { "an integer" } else { "a number" }),
        (STRING, "a string"),
        (OBJECT, "an object"),
        (ARRAY, "an array"),
        (BOOLEAN, "a boolean"),
        (NULL, "null"),
    ];
    names.iter().filter(|(b, _)| types & b != 0).map(|(_, n)| *n).collect::<Vec<_>>().join(" or ")
}

fn one_of_list<'a>(names: impl Iterator<Item = &'a str>) -> String {
    names.map(|n| format!("`{n}`")).collect::<Vec<_>>().join(", ")
}

fn is_integer(v: &Value) -> bool {
    v.is_u64() || v.is_i64()
}

fn as_i128(v: &Value) -> Option<i128> {
    v.as_i64().map(i128::from).or_else(|| v.as_u64().map(i128::from))
}

/// Whether a number lies in the node's range: integers exactly against integer bounds, the rest as f64.
fn in_range(node: &Node, v: &Value) -> bool {
    let r = &node.range;
    let f = v.as_f64().unwrap_or(f64::NAN);
    let Some(i) = as_i128(v) else { return r.contains(f) };
    let above = match node.exact.0 {
        Some(lo) => {
            if r.lo_open {
                i > lo
            } else {
                i >= lo
            }
        }
        None => {
            if r.lo_open {
                f > r.lo
            } else {
                f >= r.lo
            }
        }
    };
    let below = match node.exact.1 {
        Some(hi) => {
            if r.hi_open {
                i < hi
            } else {
                i <= hi
            }
        }
        None => {
            if r.hi_open {
                f < r.hi
            } else {
                f <= r.hi
            }
        }
    };
    above && below
}

/// What a range allows, in words. An integer's upper bound that only its format (int64) sets is left out: it is
/// not a rule of the spec, and 9223372036854775807 says less than "≥ 1".
fn allowed(r: &Range, integer: bool) -> String {
    if !integer {
        return format!("in {r}");
    }
    if r.hi >= i64::MAX as f64 && r.lo.is_finite() {
        return format!("an integer {} {}", if r.lo_open { ">" } else { "≥" }, r.lo);
    }
    format!("an integer in {r}")
}

/// The value of a number as the messages print it: integers as written, others as the f64 they are.
fn show(n: &serde_json::Number) -> String {
    if n.is_f64() { n.as_f64().map(|f| f.to_string()).unwrap_or_default() } else { n.to_string() }
}

impl<'a> Walker<'a, '_> {
    fn pointer(&self, extra: Option<&str>) -> String {
        let mut out = String::new();
        let key = |out: &mut String, k: &str| {
            out.push('/');
            out.push_str(&k.replace('~', "~0").replace('/', "~1"));
        };
        for seg in &self.path {
            match seg {
                Seg::Key(k) => key(&mut out, k),
                Seg::Index(i) => out.push_str(&format!("/{i}")),
            }
        }
        if let Some(k) = extra {
            key(&mut out, k);
        }
        out
    }

    // The pointer is built only for a problem that is listed: past the cap a problem costs a count.
    fn shape(&mut self, extra: Option<&str>, message: impl FnOnce() -> String) {
        if self.out.is_full() {
            return self.out.push(true, String::new, String::new);
        }
        let pointer = self.pointer(extra);
        self.out.push(true, || pointer, message);
    }

    fn value(&mut self, message: impl FnOnce() -> String) {
        if self.out.is_full() {
            return self.out.push(false, String::new, String::new);
        }
        let pointer = self.pointer(None);
        self.out.push(false, || pointer, message);
    }

    fn walk(&mut self, n: usize, v: &'a Value) {
        let nodes = self.nodes;
        let node = &nodes[n];
        if let Some(r) = node.reference {
            self.walk(r, v);
        }
        match &node.one_of {
            Some(OneOf::Nullable(x)) if !v.is_null() => self.walk(*x, v),
            Some(OneOf::ByKind(items)) => {
                let k = kind(v);
                match items.iter().find(|(t, _)| t & k != 0) {
                    Some((_, target)) => self.walk(*target, v),
                    None => {
                        let all = items.iter().fold(0, |a, (t, _)| a | t);
                        return self.shape(None, || format!("must be {}, got {}", expected(all, false), describe(v)));
                    }
                }
            }
            Some(OneOf::Tagged { property, variants }) => {
                let Some(obj) = v.as_object() else {
                    return self.shape(None, || format!("must be an object, got {}", describe(v)));
                };
                let tags = || one_of_list(variants.iter().map(|(t, _)| t.as_str()));
                match obj.get(property) {
                    None => self.shape(Some(property), || format!("is required: one of {}", tags())),
                    Some(tag) => match variants.iter().find(|(t, _)| Some(t.as_str()) == tag.as_str()) {
                        Some((_, target)) => self.walk(*target, v),
                        None => self.shape(Some(property), || {
                            let got = tag.as_str().map_or_else(|| describe(tag), |t| format!("`{t}`"));
                            format!("must be one of {}, got {got}", tags())
                        }),
                    },
                }
            }
            _ => {}
        }
        if let Some(types) = node.types
            && (types & kind(v) == 0 || node.integer && v.is_number() && !is_integer(v))
        {
            return self.shape(None, || format!("must be {}, got {}", expected(types, node.integer), describe(v)));
        }
        if let Some(choices) = &node.choices
            && !choices.contains(v)
        {
            return self.shape(None, || {
                let names = one_of_list(choices.iter().filter_map(Value::as_str));
                let got = v.as_str().map_or_else(|| describe(v), |s| format!("`{s}`"));
                format!("must be one of {names}, got {got}")
            });
        }
        match v {
            Value::Number(x) if !in_range(node, v) => {
                let over_format = node.exact.1.zip(as_i128(v)).is_some_and(|(hi, i)| i > hi);
                self.value(|| match node.exact.1 {
                    Some(hi) if over_format && node.range.hi >= i64::MAX as f64 => {
                        format!("must be an integer ≤ {hi}, got {}", show(x))
                    }
                    _ => format!("must be {}, got {}", allowed(&node.range, node.integer), show(x)),
                });
            }
            Value::String(s) => {
                if let Some(max) = node.max_chars {
                    let count = s.chars().count();
                    if count > max {
                        self.value(|| format!("must be at most {max} characters, got {count}"));
                    }
                }
            }
            Value::Array(items) => {
                let len = items.len();
                match (node.min_items, node.max_items) {
                    (Some(lo), Some(hi)) if lo == hi && len != lo => {
                        self.value(|| format!("must have exactly {lo} entries, got {len}"));
                    }
                    (Some(lo), _) if len < lo => self.value(|| format!("must have at least {lo} entries, got {len}")),
                    (_, Some(hi)) if len > hi => self.value(|| format!("must have at most {hi} entries, got {len}")),
                    _ => {}
                }
                if let Some(item) = node.items {
                    for (i, x) in items.iter().enumerate() {
                        self.path.push(Seg::Index(i));
                        self.walk(item, x);
                        self.path.pop();
                    }
                }
            }
            Value::Object(map) => {
                for r in &node.required {
                    if !map.contains_key(r) {
                        self.shape(Some(r), || "is required".into());
                    }
                }
                for (k, x) in map {
                    match node.properties.iter().find(|(p, _)| p == k) {
                        Some((_, child)) => {
                            self.path.push(Seg::Key(k));
                            self.walk(*child, x);
                            self.path.pop();
                        }
                        None if node.closed => self.shape(Some(k), || {
                            let names = one_of_list(node.properties.iter().map(|(p, _)| p.as_str()));
                            format!("unknown field `{k}`; expected one of {names}")
                        }),
                        None => {}
                    }
                }
            }
            _ => {}
        }
    }
}

#[cfg(test)]
mod tests {
    use serde_json::json;

    use super::*;

    fn check(v: Value) -> Vec<FieldError> {
        let mut p = Problems::default();
        check_value(&v, &mut p);
        p.into_errors()
    }

    #[test]
    fn the_published_schema_compiles() {
        if let Err(e) = &*SPEC {
            panic!("{e}");
        }
    }

    #[test]
    fn unknown_keywords_are_refused_rather_than_ignored() {
        let schemas = json!({"A": {"type": "string", "pattern": "^a"}});
        let err = compile(schemas.as_object().expect("object"), "A").expect_err("pattern is not supported");
        assert!(err.contains("pattern"), "{err}");
        // An untagged oneOf is understood only when each item takes one JSON type of its own (dispatched on it).
        let schemas = json!({"A": {"oneOf": [{"type": "string"}, {"type": "string", "maxLength": 2}]}});
        assert!(compile(schemas.as_object().expect("object"), "A").is_err(), "two items of one type");
        let schemas = json!({"A": {"oneOf": [{"type": "string", "maxLength": 2}, {"type": "number", "minimum": 0}]}});
        let c = compile(schemas.as_object().expect("object"), "A").expect("one type per item");
        let problems = |v: Value| {
            let mut out = Problems::default();
            Walker { nodes: &c.nodes, path: Vec::new(), out: &mut out }.walk(c.root, &v);
            out.into_errors()
        };
        assert_eq!(problems(json!("ab")), vec![]);
        assert_eq!(problems(json!(3)), vec![]);
        assert!(problems(json!("abc"))[0].message.contains("at most 2 characters"));
        assert!(problems(json!(-1))[0].message.contains("[0, inf)"));
        assert!(problems(json!([1]))[0].message.contains("must be a number or a string, got an array"));
    }

    #[test]
    fn integer_bounds_are_exact() {
        let errors = check(json!({"output": {"every": 9_223_372_036_854_775_808_u64}}));
        assert_eq!(errors.len(), 1, "{errors:?}");
        assert_eq!(errors[0].pointer, "/output/every");
        assert_eq!(check(json!({"output": {"every": 9_223_372_036_854_775_807_u64}})), vec![]);
        assert_eq!(check(json!({"noise": {"seed": 9_007_199_254_740_991_u64}})), vec![]);
        assert_eq!(check(json!({"noise": {"seed": 9_007_199_254_740_992_u64}})).len(), 1);
    }

    #[test]
    fn the_normalised_default_spec_passes() {
        let v = serde_json::to_value(crate::spec::ExperimentSpec::default()).expect("serialises");
        assert_eq!(check(v), vec![]);
    }

    #[test]
    fn the_number_of_reported_problems_is_capped() {
        let q: Vec<&str> = vec!["x"; 1000];
        let errors = check(json!({"initial_state": {"q": q}}));
        assert_eq!(errors.len(), MAX_REPORTED + 1);
        assert_eq!(errors[MAX_REPORTED].pointer, "");
        // One length problem and 1000 type problems: 100 are listed, 901 counted.
        assert_eq!(errors[MAX_REPORTED].message, "901 more problems are not listed");
    }
}
