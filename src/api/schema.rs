//! A submitted spec as the API answers it: the spec's own parse and check ([`crate::spec::parse_checked`], the
//! same as `foftsim simulate`), with a syntax error as a 400 and every invalid field as a 422.

use axum::body::Bytes;

use super::error::ApiError;
use crate::spec::{self, ExperimentSpec, SpecError};

/// [`parse_spec`] on tokio's blocking pool: parsing and checking a body near the body limit takes milliseconds of
/// CPU, which must not hold an async thread (two such bodies on two cores froze every other request).
pub async fn parse_spec_off_thread(
    body: Bytes,
    limits: spec::Limits,
    models: crate::registry::ModelRegistry,
) -> Result<ExperimentSpec, ApiError> {
    tokio::task::spawn_blocking(move || {
        parse_spec_with(&body, &limits, &crate::models::Chain(models, crate::models::Builtins))
    })
    .await
    .map_err(|e| ApiError::Internal(anyhow::anyhow!("the spec check panicked: {e}")))?
}

/// Parses and validates a spec body: 400 for malformed JSON, 422 listing every invalid field.
pub fn parse_spec(body: &[u8], limits: &spec::Limits) -> Result<ExperimentSpec, ApiError> {
    parse_spec_with(body, limits, &crate::models::Builtins)
}

/// [`parse_spec`] with a spec's `model` resolved by `models` (registry ids, then the built-ins).
pub fn parse_spec_with(
    body: &[u8],
    limits: &spec::Limits,
    models: &dyn crate::models::ModelSource,
) -> Result<ExperimentSpec, ApiError> {
    spec::parse_checked_with(body, limits, models).map_err(|e| match e {
        SpecError::NotJson(e) => ApiError::bad_request("malformed-json", format!("the body is {e}")),
        SpecError::Invalid(errors) => ApiError::InvalidSpec(errors),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn syntax_is_a_400_and_a_bad_field_a_422() {
        let limits = spec::Limits::default();
        let e = parse_spec(b"not json", &limits).expect_err("not JSON");
        assert!(e.to_string().contains("not valid JSON at line 1, column 2"), "{e}");
        assert!(matches!(parse_spec(br#"{"plant": {"actual_scale": [1.1, null]}}"#, &limits),
            Err(ApiError::InvalidSpec(errors)) if errors[0].pointer == "/plant/actual_scale"));
        assert!(parse_spec(b"{}", &limits).is_ok());
    }
}
