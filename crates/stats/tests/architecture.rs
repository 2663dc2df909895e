//! The statistics crate's dependency rule: pure functions on slices, so only special functions (statrs without
//! its default features, libm) and thiserror. It is on the cold-build path of the service, and statrs' defaults
//! would add nalgebra 0.35 and rand 0.10 beside the workspace's own versions.

#[test]
fn the_stats_crate_depends_only_on_special_functions() {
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
    assert_eq!(deps, ["libm", "statrs", "thiserror"], "dependencies of foftsim-stats");

    let workspace = include_str!("../../../Cargo.toml");
    let statrs = workspace.lines().find(|l| l.starts_with("statrs ")).unwrap_or_default();
    assert!(statrs.contains("default-features = false"), "statrs must stay without its default features: {statrs}");
}
