//! From bytes to a checked spec, parsing once: JSON syntax (with line and column in plain words), then the walk
//! against the schema ([`super::check`]), then serde from the parsed value, then the rules between fields.
//! `foftsim simulate` and `POST /experiments` both go through [`parse_checked`], so they accept the same
//! documents.

use std::cell::RefCell;
use std::fmt;

use serde::de::{self, DeserializeSeed, MapAccess, SeqAccess, Visitor};
use serde_json::{Map, Value};

use super::check::{Problems, check_value};
use super::{ExperimentSpec, FieldError, Limits};

/// Why a text is not a spec.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SpecError {
    /// The text is not JSON at all.
    #[error("{0}")]
    NotJson(JsonError),
    /// It is JSON, but not a valid spec: every problem with its pointer.
    #[error("{}", .0.iter().map(ToString::to_string).collect::<Vec<_>>().join("; "))]
    Invalid(Vec<FieldError>),
}

/// A JSON syntax error, where it is and what is wrong, in words.
#[derive(Debug, Clone, PartialEq)]
pub struct JsonError {
    /// 1-based; 0 when the text is not UTF-8.
    pub line: usize,
    pub column: usize,
    pub reason: String,
}

impl fmt::Display for JsonError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if self.line == 0 {
            write!(f, "not valid JSON: {}", self.reason)
        } else {
            write!(f, "not valid JSON at line {}, column {}: {}", self.line, self.column, self.reason)
        }
    }
}

impl From<serde_json::Error> for JsonError {
    fn from(e: serde_json::Error) -> Self {
        let raw = e.to_string();
        // serde_json appends " at line L column C"; the position is given separately.
        let msg = raw.rsplit_once(" at line ").map_or(raw.as_str(), |(m, _)| m);
        let reason = if e.is_eof() {
            "the text ends before the JSON value is complete".to_owned()
        } else if msg.starts_with("expected ident") {
            "unexpected word; JSON knows only true, false and null, and strings need double quotes".to_owned()
        } else if msg.starts_with("expected value") {
            "a value (a number, a string in double quotes, true, false, null, an array or an object) was expected"
                .to_owned()
        } else if msg.starts_with("trailing characters") {
            "there is more text after the JSON value".to_owned()
        } else if msg.starts_with("key must be a string") {
            "object keys must be strings in double quotes".to_owned()
        } else if msg.starts_with("trailing comma") {
            "a comma is followed by no value".to_owned()
        } else {
            msg.to_owned()
        };
        Self { line: e.line(), column: e.column(), reason }
    }
}

/// Parses and checks a spec: JSON syntax, shape, ranges, the rules between fields and `limits`.
pub fn parse_checked(text: &[u8], limits: &Limits) -> Result<ExperimentSpec, SpecError> {
    let spec = parse(text)?;
    spec.validate(limits).map_err(SpecError::Invalid)?;
    Ok(spec)
}

/// [`parse_checked`] with the models of `models` (the service's registry, the CLI's files).
pub fn parse_checked_with(
    text: &[u8],
    limits: &Limits,
    models: &dyn crate::models::ModelSource,
) -> Result<ExperimentSpec, SpecError> {
    let spec = parse(text)?;
    spec.validate_with(limits, models).map_err(SpecError::Invalid)?;
    Ok(spec)
}

/// Parses a spec and checks its shape (types, fields, tags); ranges and the rules between fields are
/// [`ExperimentSpec::validate`]'s.
pub fn parse(text: &[u8]) -> Result<ExperimentSpec, SpecError> {
    let value = parse_value(text)?;
    let mut problems = Problems::default();
    check_value(&value, &mut problems);
    // With a `model`, the paper arm's sections must be absent (not merely equal to their defaults).
    if let Some(obj) = value.as_object()
        && obj.get("model").is_some_and(|m| !m.is_null())
    {
        for section in super::PAPER_SECTIONS {
            if obj.contains_key(section) {
                problems.fail_shape(format!("/{section}"), super::with_model(section));
            }
        }
    }
    if problems.has_shape_errors() {
        return Err(SpecError::Invalid(problems.into_errors()));
    }
    // Values out of range still read into the types; `validate` then reports them with the rules between fields.
    // Except where the type cannot hold it (a negative seed for a u64): then the range problems the walk found
    // name the field and its range better than serde's "expected u64".
    serde_path_to_error::deserialize(value).map_err(|err| {
        if !problems.is_empty() {
            return SpecError::Invalid(problems.into_errors());
        }
        SpecError::Invalid(vec![FieldError {
            pointer: path_to_pointer(err.path()),
            message: err.into_inner().to_string(),
        }])
    })
}

/// [`parse`] with its first problem only, for callers that read specs this service wrote.
pub fn parse_json(text: &str) -> Result<ExperimentSpec, FieldError> {
    parse(text.as_bytes()).map_err(|e| match e {
        SpecError::NotJson(j) => FieldError { pointer: String::new(), message: format!("the spec is {j}") },
        SpecError::Invalid(mut errors) => {
            if errors.is_empty() {
                FieldError { pointer: String::new(), message: "invalid spec".into() }
            } else {
                errors.swap_remove(0)
            }
        }
    })
}

/// Reads JSON into a value, refusing a key that appears twice in one object (serde refuses it for a struct, and
/// JSON leaves its meaning open), reported at its pointer.
fn parse_value(text: &[u8]) -> Result<Value, SpecError> {
    if let Err(e) = std::str::from_utf8(text) {
        return Err(SpecError::NotJson(JsonError {
            line: 0,
            column: 0,
            reason: format!("the text is not UTF-8 (at byte {})", e.valid_up_to()),
        }));
    }
    let state = RefCell::new(State::default());
    let mut de = serde_json::Deserializer::from_slice(text);
    let parsed = Seed(&state).deserialize(&mut de).and_then(|v| de.end().map(|()| v));
    match parsed {
        Ok(v) => Ok(v),
        Err(e) => match state.into_inner().duplicate {
            Some(pointer) => Err(SpecError::Invalid(vec![FieldError {
                pointer,
                message: "appears more than once in its object".into(),
            }])),
            None => Err(SpecError::NotJson(e.into())),
        },
    }
}

#[derive(Default)]
struct State {
    path: Vec<Seg>,
    duplicate: Option<String>,
}

/// One step of the path to the value being read. An index is kept as a number: formatting one per array element
/// cost more than the parse itself for a large array.
enum Seg {
    Key(String),
    Index(usize),
}

impl fmt::Display for Seg {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Key(k) => write!(f, "/{}", escape(k)),
            Self::Index(i) => write!(f, "/{i}"),
        }
    }
}

#[derive(Clone, Copy)]
struct Seed<'s>(&'s RefCell<State>);

impl<'de> DeserializeSeed<'de> for Seed<'_> {
    type Value = Value;
    fn deserialize<D: de::Deserializer<'de>>(self, d: D) -> Result<Value, D::Error> {
        d.deserialize_any(self)
    }
}

impl<'de> Visitor<'de> for Seed<'_> {
    type Value = Value;

    fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str("a JSON value")
    }
    fn visit_bool<E>(self, v: bool) -> Result<Value, E> {
        Ok(Value::Bool(v))
    }
    fn visit_i64<E>(self, v: i64) -> Result<Value, E> {
        Ok(Value::from(v))
    }
    fn visit_u64<E>(self, v: u64) -> Result<Value, E> {
        Ok(Value::from(v))
    }
    fn visit_f64<E>(self, v: f64) -> Result<Value, E> {
        Ok(serde_json::Number::from_f64(v).map_or(Value::Null, Value::Number))
    }
    fn visit_str<E>(self, v: &str) -> Result<Value, E> {
        Ok(Value::String(v.to_owned()))
    }
    fn visit_string<E>(self, v: String) -> Result<Value, E> {
        Ok(Value::String(v))
    }
    fn visit_unit<E>(self) -> Result<Value, E> {
        Ok(Value::Null)
    }
    fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<Value, A::Error> {
        let mut out = Vec::new();
        loop {
            self.0.borrow_mut().path.push(Seg::Index(out.len()));
            let next = seq.next_element_seed(self);
            self.0.borrow_mut().path.pop();
            match next? {
                Some(v) => out.push(v),
                None => return Ok(Value::Array(out)),
            }
        }
    }
    fn visit_map<A: MapAccess<'de>>(self, mut map: A) -> Result<Value, A::Error> {
        let mut out = Map::new();
        while let Some(key) = map.next_key::<String>()? {
            if out.contains_key(&key) {
                let mut st = self.0.borrow_mut();
                let pointer: String =
                    st.path.iter().map(ToString::to_string).chain([format!("/{}", escape(&key))]).collect();
                st.duplicate = Some(pointer);
                return Err(de::Error::custom(format!("duplicate key `{key}`")));
            }
            self.0.borrow_mut().path.push(Seg::Key(key.clone()));
            let value = map.next_value_seed(self);
            self.0.borrow_mut().path.pop();
            out.insert(key, value?);
        }
        Ok(Value::Object(out))
    }
}

fn escape(key: &str) -> String {
    key.replace('~', "~0").replace('/', "~1")
}

fn path_to_pointer(path: &serde_path_to_error::Path) -> String {
    use serde_path_to_error::Segment;
    let mut out = String::new();
    for seg in path.iter() {
        match seg {
            Segment::Seq { index } => out.push_str(&format!("/{index}")),
            Segment::Map { key } => out.push_str(&format!("/{}", escape(key))),
            Segment::Enum { variant } => out.push_str(&format!("/{variant}")),
            Segment::Unknown => {}
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn syntax_errors_say_where_in_words() {
        let Err(SpecError::NotJson(e)) = parse(b"not json") else { panic!("accepted") };
        assert_eq!((e.line, e.column), (1, 2));
        assert_eq!(e.to_string(), format!("not valid JSON at line 1, column 2: {}", e.reason));
        assert!(e.reason.contains("true, false and null"), "{e}");
        let Err(SpecError::NotJson(e)) = parse(b"{\"solver\": ") else { panic!("accepted") };
        assert!(e.reason.contains("ends before"), "{e}");
        let Err(SpecError::NotJson(e)) = parse(b"{} x") else { panic!("accepted") };
        assert!(e.reason.contains("more text"), "{e}");
        let Err(SpecError::NotJson(e)) = parse(b"{\"name\": \"\xff\"}") else { panic!("accepted") };
        assert!(e.to_string().contains("not UTF-8"), "{e}");
    }

    #[test]
    fn a_key_given_twice_is_refused_at_its_pointer() {
        let Err(SpecError::Invalid(errors)) = parse(br#"{"controller": {"k1": 1, "k1": 2}}"#) else {
            panic!("accepted")
        };
        assert_eq!(
            errors,
            vec![FieldError {
                pointer: "/controller/k1".into(),
                message: "appears more than once in its object".into()
            }]
        );
    }
}
