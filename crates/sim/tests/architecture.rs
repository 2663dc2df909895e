//! The core's dependency rule, stated where a reader of the crate looks for it. Cargo already enforces that this
//! crate cannot reach axum, sqlx, tokio, utoipa or serde (they are not in its graph); this test keeps the graph
//! itself from growing: a new dependency of the core is a decision to make in review, not by accident.

#[test]
fn the_core_depends_only_on_numerics() {
    let manifest = include_str!("../Cargo.toml");
    let mut section = String::new();
    let mut deps = Vec::new();
    for line in manifest.lines().map(str::trim) {
        if line.starts_with('[') {
            section = line.to_string();
        } else if section == "[dependencies]" && !line.is_empty() && !line.starts_with('#') {
            let name = line.split(['.', '=', ' ']).next().unwrap_or_default();
            deps.push(name.to_string());
        }
    }
    deps.sort();
    assert_eq!(deps, ["libm", "nalgebra", "rand", "rand_chacha", "thiserror"], "dependencies of foftsim-sim");
}
