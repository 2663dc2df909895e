//! Checks a submitted spec against its JSON Schema in the OpenAPI document before serde sees it.
//!
//! serde is more lenient than the document in two ways that a client must not rely on: it reads a struct from a
//! JSON array of its fields in order (`"actual_scale": [1.1, null]`), and it ignores unknown fields next to
//! the tag of a unit variant (`{"type": "paper", "x": 1}`). Checking the shape against the very schema that
//! clients are generated from keeps the service and its document in agreement, and reports every shape error
//! at once with its JSON pointer. Ranges and cross-field rules are still [`crate::spec`]'s job.

use std::sync::LazyLock;

use serde_json::{Value, json};

use crate::spec::FieldError;

static VALIDATOR: LazyLock<Option<jsonschema::Validator>> = LazyLock::new(|| {
    let doc = serde_json::to_value(super::openapi()).ok()?;
    let schema = json!({
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "$ref": "#/components/schemas/ExperimentSpec",
        "components": {"schemas": doc.pointer("/components/schemas")?.clone()},
    });
    match jsonschema::draft202012::new(&schema) {
        Ok(v) => Some(v),
        Err(e) => {
            tracing::error!(error = %e, "the ExperimentSpec schema does not compile; shape checks are off");
            None
        }
    }
});

/// Every place where `value` does not match the `ExperimentSpec` schema, at most one per pointer.
pub fn check_spec_shape(value: &Value) -> Vec<FieldError> {
    let Some(validator) = VALIDATOR.as_ref() else {
        return vec![];
    };
    let mut out: Vec<FieldError> = Vec::new();
    for err in validator.iter_errors(value) {
        let pointer = err.instance_path().to_string();
        if out.iter().any(|e| e.pointer == pointer) {
            continue;
        }
        out.push(FieldError { pointer, message: format!("does not match the schema: {err}") });
    }
    // Report the innermost problems first: a pointer that is a prefix of another adds nothing.
    let pointers: Vec<String> = out.iter().map(|e| e.pointer.clone()).collect();
    out.retain(|e| !pointers.iter().any(|p| p != &e.pointer && p.starts_with(&format!("{}/", e.pointer))));
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn accepts_the_paper_scenarios() {
        assert!(check_spec_shape(&json!({})).is_empty());
        assert!(check_spec_shape(&json!({"controller": {"type": "ftsmc", "a": 2.0}})).is_empty());
        let normalised = serde_json::to_value(crate::spec::ExperimentSpec::default()).expect("serialises");
        assert_eq!(check_spec_shape(&normalised), vec![]);
    }

    #[test]
    fn rejects_what_serde_would_let_through() {
        let errs = check_spec_shape(&json!({"plant": {"actual_scale": [null, null]}}));
        assert_eq!(errs.len(), 1, "{errs:?}");
        assert_eq!(errs[0].pointer, "/plant/actual_scale");
        let errs = check_spec_shape(&json!({"reference": {"type": "sinusoids", "joints": [[]], "x": 1}}));
        assert!(errs.iter().any(|e| e.pointer == "/reference"), "{errs:?}");
    }

    #[test]
    fn reports_every_wrong_field() {
        let errs = check_spec_shape(&json!({"solver": {"dt": "fast"}, "name": 5}));
        let pointers: Vec<&str> = errs.iter().map(|e| e.pointer.as_str()).collect();
        assert!(pointers.contains(&"/solver/dt") && pointers.contains(&"/name"), "{pointers:?}");
    }
}
