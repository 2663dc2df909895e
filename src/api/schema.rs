//! A submitted spec as the API answers it: the spec's own parse and check ([`crate::spec::parse_checked`], the
//! same as `foftsim simulate`), with a syntax error as a 400 and every invalid field as a 422.

use super::error::ApiError;
use crate::spec::{self, ExperimentSpec, SpecError};

/// Parses and validates a spec body: 400 for malformed JSON, 422 listing every invalid field.
pub fn parse_spec(body: &[u8], limits: &spec::Limits) -> Result<ExperimentSpec, ApiError> {
    spec::parse_checked(body, limits).map_err(|e| match e {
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
