//! Final touches to the generated OpenAPI document that the derive macros cannot express.
//!
//! The spec's schemas are finished by [`crate::spec::schema::finish`] (tagged variants as named components, the
//! ranges and defaults of every field), the same function that finishes the schema a submitted spec is checked
//! against; and every `int32`/`int64` in the document gets the bounds its format implies.

/// Applies the rewrites; returns the document unchanged if it does not round-trip through JSON.
pub fn finish(doc: utoipa::openapi::OpenApi) -> utoipa::openapi::OpenApi {
    let Ok(mut v) = serde_json::to_value(&doc) else {
        return doc;
    };
    if let Some(schemas) = v.pointer_mut("/components/schemas").and_then(serde_json::Value::as_object_mut) {
        crate::spec::schema::finish(schemas);
    }
    crate::spec::schema::bound_integers(&mut v);
    match serde_json::from_value::<utoipa::openapi::OpenApi>(v) {
        Ok(mut finished) => {
            set_axis_values(&mut finished);
            finished
        }
        Err(e) => {
            // A test fails on this (the published document would lack the ranges and the named variants).
            tracing::error!(error = %e, "the finished OpenAPI document does not read back; publishing it unfinished");
            doc
        }
    }
}

/// `Axis.values` as [`crate::study::axis_values_schema`] (see there why it is set on the read-back document).
fn set_axis_values(doc: &mut utoipa::openapi::OpenApi) {
    use utoipa::openapi::RefOr;
    use utoipa::openapi::schema::Schema;
    if let Some(components) = doc.components.as_mut()
        && let Some(RefOr::T(Schema::Object(axis))) = components.schemas.get_mut("Axis")
        && let Some(values) = axis.properties.get_mut("values")
    {
        *values = RefOr::T(Schema::Array(crate::study::axis_values_schema()));
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn the_document_publishes_the_schema_specs_are_checked_against() {
        // utoipa drops a `default: null` when it reads the finished document back; the check ignores defaults.
        fn without_null_defaults(v: &mut serde_json::Value) {
            match v {
                serde_json::Value::Object(m) => {
                    m.retain(|k, x| !(k == "default" && x.is_null()));
                    m.values_mut().for_each(without_null_defaults);
                }
                serde_json::Value::Array(a) => a.iter_mut().for_each(without_null_defaults),
                _ => {}
            }
        }
        let doc = serde_json::to_value(super::super::openapi()).expect("json");
        for (name, mut schema) in crate::spec::schema::components() {
            without_null_defaults(&mut schema);
            assert_eq!(doc.pointer(&format!("/components/schemas/{name}")), Some(&schema), "component {name}");
        }
    }
}
