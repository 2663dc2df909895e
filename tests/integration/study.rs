//! Studies without HTTP or database: validation (a table of study fragment → pointer and message), expansion
//! (grid size and order, pairing, determinism of random designs, Latin-hypercube stratification).

#![allow(clippy::unwrap_used, clippy::type_complexity)]

use foftsim::spec::Limits;
use foftsim::study::plan::{cdf, norm_cdf, norm_quantile};
use foftsim::study::{Distribution, Plan, StudySpec};
use serde_json::{Value, json};

fn study(v: Value) -> StudySpec {
    serde_json::from_value(v).expect("a study spec")
}

fn plan(v: Value) -> Plan {
    let p = Plan::new(study(v), &Limits::default(), 100_000).expect("a valid study");
    p.check_children().expect("valid children");
    p
}

fn errors(v: Value, cap: u64) -> Vec<(String, String)> {
    let res = Plan::new(study(v), &Limits::default(), cap).and_then(|p| p.check_children());
    res.expect_err("rejected").into_iter().map(|e| (e.pointer, e.message)).collect()
}

#[test]
fn invalid_studies_name_the_field_or_the_child() {
    // (study, cap, pointer, words the message must contain)
    let cases: Vec<(Value, u64, &str, &str)> = vec![
        (
            json!({"axes": [{"pointer": "/controller/beta", "values": [0.5]}, {"pointer": "/controller/nope", "values": [1]}]}),
            100,
            "/axes/1/pointer",
            "`/controller/nope` does not exist in the normalised base spec",
        ),
        (json!({"axes": [{"pointer": "controller", "values": [1]}]}), 100, "/axes/0/pointer", "must be a JSON pointer"),
        (json!({"axes": [{"pointer": "/controller/beta", "values": []}]}), 100, "/axes/0/values", "1 to 10000 values"),
        (
            json!({"axes": [{"pointer": "/controller/beta"}]}),
            100,
            "/axes/0/values",
            "grid design needs a list of values",
        ),
        (
            json!({"design": {"kind": "random", "samples": 3, "seed": 1}, "axes": [{"pointer": "/controller/beta", "values": [0.5]}]}),
            100,
            "/axes/0/distribution",
            "needs a distribution",
        ),
        (
            json!({"design": {"kind": "random", "samples": 0, "seed": 1}}),
            100,
            "/design/samples",
            "must be in [1, 100000], got 0",
        ),
        (
            json!({"design": {"kind": "latin_hypercube", "samples": 4, "seed": 1},
                "axes": [{"pointer": "/controller/beta", "distribution": {"kind": "uniform", "low": 0.9, "high": 0.1}}]}),
            100,
            "/axes/0/distribution/high",
            "must be greater than low = 0.9",
        ),
        (
            json!({"design": {"kind": "random", "samples": 4, "seed": 1},
                "axes": [{"pointer": "/controller/k1", "distribution": {"kind": "log_uniform", "low": 0, "high": 1}}]}),
            100,
            "/axes/0/distribution/low",
            "must be in (0, inf)",
        ),
        (
            json!({"design": {"kind": "random", "samples": 4, "seed": 1},
                "axes": [{"pointer": "/controller/k1", "distribution": {"kind": "normal", "mean": 1, "std": -1}}]}),
            100,
            "/axes/0/distribution/std",
            "must be in (0, inf), got -1",
        ),
        (json!({"variants": [{"name": "a"}, {"name": "a"}]}), 100, "/variants/1/name", "`a` names two variants"),
        (json!({"variants": [{"name": "bad name"}]}), 100, "/variants/0/name", "1 to 64 characters"),
        (json!({"variants": []}), 100, "/variants", "at least one variant"),
        (
            json!({"variants": [{"name": "x", "set": {"/controller/zeta_typo": 1}}]}),
            100,
            "/variants/0/set/~1controller~1zeta_typo",
            "does not exist in the normalised base spec",
        ),
        (
            json!({"variants": [{"name": "x", "set": {"/controller": {"type": "pid"}}}]}),
            100,
            "/variants/0/set",
            "variant x: /controller/type",
        ),
        (json!({"replicates": {"count": 3}}), 100, "/replicates/pointer", "set `base.noise`"),
        (json!({"replicates": {"count": 0}}), 100, "/replicates/count", "must be in [1, 100000], got 0"),
        (json!({"base": {"solver": {"dt": "x"}}}), 100, "/base/solver/dt", ""),
        // The base is checked as an experiment, even where the replicates replace the field.
        (
            json!({"base": {"noise": {"seed": 9_223_372_036_854_775_808_u64}}, "replicates": {"count": 2}}),
            100,
            "/base/noise/seed",
            "must be an integer in [0, 9007199254740992)",
        ),
        (
            json!({"base": {"controller": {"type": "foftntsm", "k1": -1}}}),
            100,
            "/base/controller/k1",
            "must be in (0, ",
        ),
        (
            json!({"base": {"noise": {}}, "replicates": {"count": 1000},
                "variants": [{"name": "a"}, {"name": "b"}]}),
            1500,
            "",
            "the study has 2000 runs (1 cells × 2 variants × 1000 replicates), more than the limit of 1500",
        ),
        // A child's own problem: every child is checked as POST /experiments checks a spec.
        (
            json!({"axes": [{"pointer": "/controller/k1", "values": [1.0, -1.0]}], "variants": [{"name": "foftntsm"}]}),
            100,
            "/controller/k1",
            "cell 1, variant foftntsm: /controller/k1 must be in (0, 1000000]",
        ),
        (
            json!({"axes": [{"pointer": "/plant/params/m2", "values": [1.0, -1.0]}],
                "variants": [{"name": "foftntsm"}, {"name": "ftsmc", "set": {"/controller": {"type": "ftsmc"}}}]}),
            100,
            "/plant/params/m2",
            "cell 1, variant foftntsm: /plant/params/m2 must be in (0, 1000000]",
        ),
        (
            json!({"axes": [{"pointer": "/controller/k1", "values": [1.0]}],
                "variants": [{"name": "foftntsm"}, {"name": "ftsmc", "set": {"/controller": {"type": "ftsmc"}}}]}),
            100,
            "/axes/0/pointer",
            "`/controller/k1` does not exist in the normalised spec of variant ftsmc",
        ),
        (
            json!({"axes": [{"pointer": "/plant/actual_scale/m2", "values": [1.0]}]}),
            100,
            "/axes/0/pointer",
            "(`/plant/actual_scale` is null there: set it in `base`",
        ),
        (
            json!({"axes": [{"pointer": "/controller/beta", "values": [0.5, 1.5, 2.5]}]}),
            100,
            "/controller/beta",
            "cell 1, variant base: /controller/beta must be in (0, 1)",
        ),
    ];
    for (i, (s, cap, pointer, words)) in cases.into_iter().enumerate() {
        let errs = errors(s.clone(), cap);
        assert!(
            errs.iter().any(|(p, m)| p == pointer && m.contains(words)),
            "case {i}: {s}\nexpected {pointer:?} with {words:?}, got {errs:?}"
        );
    }
}

#[test]
fn one_problem_of_many_children_is_listed_once() {
    // Both variants' children and every bad value: identical problems (pointer and message without the label) once.
    let errs = errors(json!({"axes": [{"pointer": "/controller/beta", "values": [1.5, 1.5, 0.5]}]}), 100);
    assert_eq!(errs.len(), 1, "{errs:?}");
    assert!(errs[0].1.starts_with("cell 0, variant base: "), "{errs:?}");
}

#[test]
fn a_grid_is_the_cartesian_product_and_variants_are_paired() {
    let p = plan(json!({
        "name": "g",
        "base": {"noise": {}, "plant": {"actual_scale": {}}},
        "axes": [{"pointer": "/noise/position_std/0", "values": [0.7, 0.8, 0.9]}, {"pointer": "/plant/actual_scale/m2", "values": [0.8, 1.2]}],
        "variants": [{"name": "foftntsm"}, {"name": "ftsmc", "set": {"/controller": {"type": "ftsmc"}}}],
        "replicates": {"count": 4, "base_seed": 10}
    }));
    assert_eq!(p.cells.len(), 6);
    assert_eq!(p.total, 6 * 2 * 4);
    // First axis slowest.
    let cells: Vec<(f64, f64)> = p.cells.iter().map(|c| (c[0].as_f64().unwrap(), c[1].as_f64().unwrap())).collect();
    assert_eq!(cells, vec![(0.7, 0.8), (0.7, 1.2), (0.8, 0.8), (0.8, 1.2), (0.9, 0.8), (0.9, 1.2)]);
    let mut seen = std::collections::HashSet::new();
    let mut by_pair: std::collections::HashMap<(u64, u64), Vec<(u32, Option<u64>, Vec<(String, Value)>)>> =
        Default::default();
    let mut cache = Default::default();
    for k in 0..p.total {
        let c = p.checked_child(k, &mut cache).expect("child");
        assert_eq!(c.index, k);
        assert_eq!(p.index(c.key), k);
        assert!(seen.insert((c.key.cell, c.key.variant, c.key.replicate)), "every key once");
        // The child spec carries its axis values and seed; the variant decides the controller.
        let v = serde_json::to_value(&c.spec).unwrap();
        for (ptr, val) in &c.axes {
            assert_eq!(v.pointer(ptr), Some(val), "{ptr}");
        }
        assert_eq!(v.pointer("/noise/seed"), Some(&json!(10 + c.key.replicate)));
        assert_eq!(v["controller"]["type"], json!(["foftntsm", "ftsmc"][c.key.variant as usize]));
        // The same child rebuilt on the slow path is the same spec.
        assert_eq!(p.child(k).expect("child").spec, c.spec);
        by_pair.entry((c.key.cell, c.key.replicate)).or_default().push((c.key.variant, c.seed, c.axes.clone()));
    }
    assert_eq!(seen.len() as u64, p.total);
    // Paired: each (cell, replicate) has both variants with the same seed and the same axis values.
    for (key, runs) in &by_pair {
        assert_eq!(runs.len(), 2, "{key:?}");
        assert_eq!(runs[0].1, runs[1].1);
        assert_eq!(runs[0].2, runs[1].2);
    }
    // Variant fastest, then cell, then replicate.
    assert_eq!((p.key(0).variant, p.key(1).variant, p.key(2).cell, p.key(12).replicate), (0, 1, 1, 1));
}

#[test]
fn a_ftsmc_variant_gets_ftsmc_defaults_and_its_own_axes() {
    // An axis on an FTSMC-only field exists only in the FTSMC variant: named with the variant.
    let errs = errors(
        json!({"axes": [{"pointer": "/controller/gamma1", "values": [1.5]}],
               "variants": [{"name": "ftsmc", "set": {"/controller": {"type": "ftsmc"}}}, {"name": "foftntsm"}]}),
        100,
    );
    assert_eq!(errs[0].0, "/axes/0/pointer");
    assert!(errs[0].1.contains("normalised spec of variant foftntsm"), "{errs:?}");
    let p = plan(json!({"axes": [{"pointer": "/controller/gamma1", "values": [1.7, 1.9]}],
                        "variants": [{"name": "ftsmc", "set": {"/controller": {"type": "ftsmc"}}}]}));
    let c = p.child(1).unwrap();
    let v = serde_json::to_value(&c.spec).unwrap();
    assert_eq!(v["controller"]["gamma1"], json!(1.9));
    assert!(v["controller"]["gamma2"].is_number(), "FTSMC defaults filled in: {v}");
    // Without noise and one replicate, no seed is written.
    assert_eq!(c.seed, None);
}

fn sampled(kind: &str, samples: u64, seed: u64) -> Plan {
    plan(json!({
        "base": {"plant": {"actual_scale": {}}},
        "design": {"kind": kind, "samples": samples, "seed": seed},
        "axes": [
            {"pointer": "/controller/beta", "distribution": {"kind": "uniform", "low": 0.6, "high": 0.95}},
            {"pointer": "/controller/k1", "distribution": {"kind": "log_uniform", "low": 0.1, "high": 10.0}},
            {"pointer": "/plant/actual_scale/m2", "distribution": {"kind": "normal", "mean": 1.0, "std": 0.1, "low": 0.8, "high": 1.3}}
        ]
    }))
}

#[test]
fn random_designs_are_deterministic_and_inside_their_bounds() {
    for kind in ["random", "latin_hypercube"] {
        let a = sampled(kind, 50, 7);
        let b = sampled(kind, 50, 7);
        let c = sampled(kind, 50, 8);
        assert_eq!(a.cells, b.cells, "{kind}: same spec, same cells");
        assert_ne!(a.cells, c.cells, "{kind}: another seed, other cells");
        for cell in &a.cells {
            let x: Vec<f64> = cell.iter().map(|v| v.as_f64().unwrap()).collect();
            assert!(
                (0.6..0.95).contains(&x[0]) && (0.1..=10.0).contains(&x[1]) && (0.8..=1.3).contains(&x[2]),
                "{x:?}"
            );
        }
        // Child specs too, bit for bit.
        assert_eq!(a.child(17).unwrap().spec, b.child(17).unwrap().spec);
    }
}

#[test]
fn latin_hypercube_hits_each_stratum_once_per_axis() {
    let n = 40;
    let p = sampled("latin_hypercube", n, 3);
    let dists: Vec<Distribution> = p.spec.axes.iter().map(|a| a.distribution.clone().unwrap()).collect();
    for (a, d) in dists.iter().enumerate() {
        let mut strata: Vec<usize> =
            p.cells.iter().map(|c| (cdf(d, c[a].as_f64().unwrap()) * n as f64).floor() as usize).collect();
        strata.sort_unstable();
        assert_eq!(strata, (0..n as usize).collect::<Vec<_>>(), "axis {a}");
    }
    // Random sampling does not stratify (with 40 draws, some stratum is hit twice: would fail for LHS).
    let r = sampled("random", n, 3);
    let mut strata: Vec<usize> =
        r.cells.iter().map(|c| (cdf(&dists[0], c[0].as_f64().unwrap()) * n as f64).floor() as usize).collect();
    strata.sort_unstable();
    strata.dedup();
    assert!(strata.len() < n as usize);
}

#[test]
fn the_normal_quantile_inverts_the_cdf() {
    // Values from scipy.stats.norm.ppf(p) for p = 0.001, 0.025, 0.5, 0.975, 0.999999.
    let table = [
        (0.001, -3.090232306167813),
        (0.025, -1.959963984540054),
        (0.5, 0.0),
        (0.975, 1.959963984540054),
        (0.999999, 4.753424308817087),
    ];
    for (p, z) in table {
        assert!((norm_quantile(p) - z).abs() < 1e-9, "p = {p}: {} vs {z}", norm_quantile(p));
        assert!((norm_cdf(z) - p).abs() < 1e-12);
    }
}

#[test]
fn the_study_schema_carries_the_ranges_the_validator_uses() {
    let doc = serde_json::to_value(foftsim::api::openapi()).unwrap();
    let s = &doc["components"]["schemas"];
    assert_eq!(s["Replicates"]["properties"]["count"]["maximum"], json!(foftsim::study::MAX_REPLICATES));
    assert_eq!(s["Replicates"]["properties"]["count"]["minimum"], json!(1));
    let design = serde_json::to_string(&s["Design"]).unwrap();
    assert!(design.contains(&format!("\"maximum\":{}", foftsim::study::MAX_SAMPLES)), "{design}");
    // utoipa writes no item bounds for `Option<Vec<Value>>`: the description states them.
    let values = s["Axis"]["properties"]["values"]["description"].as_str().unwrap();
    assert!(values.contains("1 to 10 000"), "{values}");
    assert_eq!(foftsim::study::MAX_VALUES, 10_000);
}

#[test]
fn the_cli_runs_a_study_and_prints_its_summary() {
    let dir = std::env::temp_dir().join(format!("foftsim-study-cli-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("s.json");
    let spec = json!({
        "base": {"solver": {"duration": 0.2}, "metrics": {"transient_time": 0.1}, "noise": {}},
        "variants": [{"name": "foftntsm"}, {"name": "ftsmc", "set": {"/controller": {"type": "ftsmc"}}}],
        "replicates": {"count": 3}
    });
    std::fs::write(&path, spec.to_string()).unwrap();
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_foftsim"))
        .args(["study", path.to_str().unwrap(), "--workers", "2"])
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    assert!(out.stderr.is_empty(), "no progress bar when stderr is not a terminal");
    let summary: Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(summary["counts"]["succeeded"], 6);
    let iae = summary["metrics"]
        .as_array()
        .unwrap()
        .iter()
        .find(|m| m["metric"] == "iae" && m["variant"] == "ftsmc")
        .unwrap();
    assert_eq!(iae["summary"]["n"], 3);
    assert_eq!(summary["comparisons"][0]["n_pairs"], 3);
    std::fs::write(&path, json!({"replicates": {"count": 0}}).to_string()).unwrap();
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_foftsim"))
        .args(["study", path.to_str().unwrap()])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("/replicates/count: must be in [1, 100000], got 0"));
    std::fs::remove_dir_all(&dir).ok();
}
