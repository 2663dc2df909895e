//! Published figures are tested figures.
//!
//! Every `examples/*.json` runs through [`foftsim::runner::run_spec`]; its metrics, rounded to 3 significant digits
//! (C's `%.3g`), must equal the committed snapshot `tests/snapshots/examples.txt`. The README's scenario table and
//! its fixed-time-bounds sentence are generated from that snapshot, and must equal it too. So a change to the
//! numerics that moves a published figure fails here, and so does a hand edit of the README that no run supports.
//!
//! To accept a deliberate change of the figures, regenerate both and review the diff:
//!
//! ```sh
//! UPDATE_SNAPSHOTS=1 UPDATE_README=1 cargo test --release --test examples
//! ```

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use foftsim::result::Metrics;
use foftsim::runner::run_spec;
use foftsim::sim::run::NoObserver;
use foftsim::spec::{ExperimentSpec, Limits};

const SNAPSHOT: &str = "tests/snapshots/examples.txt";
const README: &str = "README.md";
const TABLE_START: &str =
    "<!-- scenario-table:start: generated from tests/snapshots/examples.txt by tests/examples.rs (UPDATE_README=1) -->";
const TABLE_END: &str = "<!-- scenario-table:end -->";
/// The bounds sentence is found by its words, so that the README keeps reading as one paragraph.
const BOUNDS_PREFIX: &str = "Fixed-time bounds of the default gains: ";
const BOUNDS_SUFFIX: &str = " —";

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn update(var: &str) -> bool {
    std::env::var_os(var).is_some_and(|v| v != "0" && !v.is_empty())
}

/// `x` with 3 significant digits, as C's `printf("%.3g")` (and Python's `'%.3g' %`) writes it: fixed notation for
/// exponents −4..2, otherwise `d.dde±XX`; trailing zeros and a trailing point dropped.
fn g3(x: f64) -> String {
    const DIGITS: i32 = 3;
    if x == 0.0 {
        return "0".to_string();
    }
    if !x.is_finite() {
        return format!("{x}");
    }
    // Rounding to 3 significant digits first decides the exponent (9.996e-5 becomes 1.00e-4).
    let sci = format!("{:.*e}", (DIGITS - 1) as usize, x);
    let (mantissa, exp) = sci.split_once('e').expect("`{:e}` always writes an exponent");
    let exp: i32 = exp.parse().expect("`{:e}` writes an integer exponent");
    if !(-4..DIGITS).contains(&exp) {
        let sign = if exp < 0 { '-' } else { '+' };
        format!("{}e{sign}{:02}", strip_zeros(mantissa), exp.abs())
    } else {
        strip_zeros(&format!("{:.*}", (DIGITS - 1 - exp) as usize, x)).to_string()
    }
}

fn strip_zeros(s: &str) -> &str {
    if s.contains('.') { s.trim_end_matches('0').trim_end_matches('.') } else { s }
}

#[test]
fn g3_formats_as_printf() {
    let cases = [
        (0.009_862, "0.00986"),
        (0.011_14, "0.0111"),
        (7.04e-5, "7.04e-05"),
        (0.000_124_4, "0.000124"),
        (41_234.0, "4.12e+04"),
        (38_012.0, "3.8e+04"),
        (654.2, "654"),
        (74.01, "74"),
        (0.25, "0.25"),
        (9.996e-5, "0.0001"),
        (999.7, "1e+03"),
        (-1.5, "-1.5"),
        (0.0, "0"),
    ];
    for (x, want) in cases {
        assert_eq!(g3(x), want, "g3({x:e})");
    }
}

fn joints(v: &[f64]) -> String {
    v.iter().map(|x| g3(*x)).collect::<Vec<_>>().join("/")
}

fn joints_opt(v: &[Option<f64>]) -> String {
    v.iter().map(|x| x.map_or_else(|| "null".to_string(), g3)).collect::<Vec<_>>().join("/")
}

/// One example's entry: its file, its name, and every metric as `key = joint1/joint2` at 3 significant digits.
/// The fixed-time bounds also carry the precision the README's sentence prints (they depend on the gains only).
fn entry(file: &str, name: &str, m: &Metrics) -> String {
    let mut s = String::new();
    let mut line = |k: &str, v: String| writeln!(s, "{k} = {v}").expect("writing to a String");
    line("file", file.to_string());
    line("name", name.to_string());
    line("steps", m.steps.to_string());
    line("iae", joints(&m.iae));
    line("ise", joints(&m.ise));
    line("itae", joints(&m.itae));
    line("rms_error", joints(&m.rms_error));
    line("rms_error_after_transient", joints_opt(&m.rms_error_after_transient));
    line("max_abs_error_after_transient", joints_opt(&m.max_abs_error_after_transient));
    line("settling_time", joints_opt(&m.settling_time));
    line("control_effort", joints(&m.control_effort));
    line("control_tv_rate", joints(&m.control_tv_rate));
    line("control_hf_rms", joints_opt(&m.control_hf_rms));
    line("max_abs_torque", joints(&m.max_abs_torque));
    match &m.fixed_time_bounds {
        Some(b) => {
            let [t1, t2, t3, total] = [b.t1, b.t2, b.t3, b.total].map(|x| x.expect("the examples' bounds are finite"));
            line("fixed_time_bounds", format!("t1 {t1:.1}, t2 {t2:.2}, t3 {t3:.2}, total {total:.1}"))
        }
        None => line("fixed_time_bounds", "null".to_string()),
    }
    s
}

fn example_files() -> Vec<PathBuf> {
    let mut files: Vec<PathBuf> = std::fs::read_dir(root().join("examples"))
        .expect("examples/ exists")
        .map(|e| e.expect("readable examples/ entry").path())
        .filter(|p| p.extension().is_some_and(|e| e == "json"))
        .collect();
    files.sort();
    files
}

/// Runs every example and renders the snapshot text.
fn run_examples() -> String {
    let files = example_files();
    assert!(!files.is_empty(), "no examples/*.json found");
    let mut out = String::from(
        "# Metrics of every examples/*.json through foftsim::runner::run_spec, 3 significant digits (%.3g), joint 1/joint 2.\n\
         # The README's scenario table is generated from this file. Regenerate (then review the diff):\n\
         #   UPDATE_SNAPSHOTS=1 UPDATE_README=1 cargo test --release --test examples\n",
    );
    for path in files {
        let file = path.file_name().and_then(|f| f.to_str()).expect("UTF-8 file name").to_string();
        let text = std::fs::read_to_string(&path).expect("readable example");
        let spec: ExperimentSpec =
            serde_json::from_str(&text).unwrap_or_else(|e| panic!("examples/{file} is not a valid spec: {e}"));
        let outcome = run_spec(&spec, &Limits::default(), &mut NoObserver)
            .unwrap_or_else(|e| panic!("examples/{file} failed to run: {e}"));
        let name = spec.name.clone().unwrap_or_else(|| file.clone());
        out.push('\n');
        out.push_str(&entry(&file, &name, &outcome.metrics));
    }
    out
}

/// The snapshot parsed back: one map of `key -> value` per example, in file order.
fn parse_snapshot(text: &str) -> Vec<Vec<(String, String)>> {
    text.split("\n\n")
        .map(|block| {
            block
                .lines()
                .filter(|l| !l.starts_with('#') && !l.trim().is_empty())
                .map(|l| {
                    let (k, v) = l.split_once(" = ").unwrap_or_else(|| panic!("snapshot line without ` = `: {l}"));
                    (k.to_string(), v.to_string())
                })
                .collect::<Vec<_>>()
        })
        .filter(|b| !b.is_empty())
        .collect()
}

fn get<'a>(entry: &'a [(String, String)], key: &str) -> &'a str {
    entry.iter().find(|(k, _)| k == key).map(|(_, v)| v.as_str()).unwrap_or_else(|| panic!("snapshot lacks {key}"))
}

/// "Paper Scenario 2 (FTSMC, noise)" → "Scenario 2, FTSMC (noise)": the row label is the example's own name.
fn row_label(name: &str) -> String {
    let name = name.strip_prefix("Paper ").unwrap_or(name);
    let Some((scenario, rest)) = name.split_once(" (") else { return name.to_string() };
    let inner = rest.strip_suffix(')').unwrap_or(rest);
    let mut parts = inner.split(", ");
    let controller = parts.next().unwrap_or_default();
    let extras: Vec<&str> = parts.collect();
    if extras.is_empty() {
        format!("{scenario}, {controller}")
    } else {
        format!("{scenario}, {controller} ({})", extras.join(", "))
    }
}

/// The README's table of the paper's scenarios, from the snapshot.
fn readme_table(snapshot: &[Vec<(String, String)>]) -> String {
    let columns = [
        ("IAE (rad·s)", "iae"),
        ("RMS q̄, t ≥ 5 s (rad)", "rms_error_after_transient"),
        ("max \\|q̄\\|, t ≥ 5 s (rad)", "max_abs_error_after_transient"),
        ("settling to 1e-3 rad (s)", "settling_time"),
        ("TV rate of τ (N·m/s)", "control_tv_rate"),
        ("HF rms of τ (N·m)", "control_hf_rms"),
        ("max \\|τ\\| (N·m)", "max_abs_torque"),
    ];
    let mut t = String::from("| run |");
    for (title, _) in columns {
        write!(t, " {title} |").expect("writing to a String");
    }
    t.push_str("\n|---|");
    t.push_str(&"---|".repeat(columns.len()));
    t.push('\n');
    for e in snapshot {
        write!(t, "| {} |", row_label(get(e, "name"))).expect("writing to a String");
        for (_, key) in columns {
            write!(t, " {} |", get(e, key)).expect("writing to a String");
        }
        t.push('\n');
    }
    t
}

/// "T₁ = 1103.5 s (Eq. 25), T₂ = 20.13 s (Eq. 35), T₃ = 17.74 s, total 1141.4 s" from the default FoFtNTSM example.
fn bounds_sentence(snapshot: &[Vec<(String, String)>]) -> String {
    let e = snapshot
        .iter()
        .find(|e| get(e, "file") == "scenario1-foftntsm.json")
        .expect("the snapshot has scenario1-foftntsm.json");
    let b = get(e, "fixed_time_bounds");
    let field = |k: &str| -> &str {
        b.split(", ")
            .find_map(|p| p.strip_prefix(k).and_then(|v| v.strip_prefix(' ')))
            .unwrap_or_else(|| panic!("fixed_time_bounds lacks {k}: {b}"))
    };
    format!(
        "T₁ = {} s (Eq. 25), T₂ = {} s (Eq. 35), T₃ = {} s, total {} s",
        field("t1"),
        field("t2"),
        field("t3"),
        field("total")
    )
}

/// Replaces the text between `start` and `end` (exclusive) in `doc`; panics if either is missing.
fn splice(doc: &str, start: &str, end: &str, body: &str) -> String {
    let a = doc.find(start).unwrap_or_else(|| panic!("README.md lacks {start:?}")) + start.len();
    let b = a + doc[a..].find(end).unwrap_or_else(|| panic!("README.md lacks {end:?} after {start:?}"));
    format!("{}{}{}", &doc[..a], body, &doc[b..])
}

fn between<'a>(doc: &'a str, start: &str, end: &str) -> &'a str {
    let a = doc.find(start).unwrap_or_else(|| panic!("README.md lacks {start:?}")) + start.len();
    let b = a + doc[a..].find(end).unwrap_or_else(|| panic!("README.md lacks {end:?} after {start:?}"));
    &doc[a..b]
}

fn read(path: &Path) -> String {
    std::fs::read_to_string(path).unwrap_or_else(|e| panic!("reading {}: {e}", path.display()))
}

#[test]
fn example_metrics_match_the_snapshot() {
    let got = run_examples();
    let path = root().join(SNAPSHOT);
    if update("UPDATE_SNAPSHOTS") {
        std::fs::create_dir_all(path.parent().expect("snapshot dir")).expect("creating tests/snapshots");
        std::fs::write(&path, &got).expect("writing the snapshot");
        return;
    }
    let want = read(&path);
    if got != want {
        let diff: Vec<String> = want
            .lines()
            .zip(got.lines())
            .filter(|(w, g)| w != g)
            .map(|(w, g)| format!("  snapshot: {w}\n  now:      {g}"))
            .collect();
        panic!(
            "the examples' metrics differ from {SNAPSHOT} at 3 significant digits:\n{}\n\
             If the change is intended, regenerate with \
             `UPDATE_SNAPSHOTS=1 UPDATE_README=1 cargo test --release --test examples` and review the diff.",
            if diff.is_empty() { "  (different number of lines)".to_string() } else { diff.join("\n") }
        );
    }
}

#[test]
fn readme_figures_match_the_snapshot() {
    // While the snapshot is being rewritten by the other test, build from the fresh runs instead of racing it.
    let text = if update("UPDATE_SNAPSHOTS") { run_examples() } else { read(&root().join(SNAPSHOT)) };
    let snapshot = parse_snapshot(&text);
    let table = format!("\n{}\n", readme_table(&snapshot));
    let bounds = bounds_sentence(&snapshot);
    let path = root().join(README);
    let doc = read(&path);
    if update("UPDATE_README") {
        let doc = splice(&doc, TABLE_START, TABLE_END, &table);
        let doc = splice(&doc, BOUNDS_PREFIX, BOUNDS_SUFFIX, &bounds);
        std::fs::write(&path, doc).expect("writing README.md");
        return;
    }
    assert_eq!(
        between(&doc, TABLE_START, TABLE_END),
        table,
        "README.md's scenario table differs from {SNAPSHOT}; regenerate it with `UPDATE_README=1 cargo test --release --test examples`"
    );
    assert_eq!(
        between(&doc, BOUNDS_PREFIX, BOUNDS_SUFFIX),
        bounds,
        "README.md's fixed-time bounds differ from {SNAPSHOT}; regenerate with `UPDATE_README=1 cargo test --release --test examples`"
    );
}

#[test]
fn row_labels_read_as_in_the_readme() {
    assert_eq!(row_label("Paper Scenario 1 (FoFtNTSM)"), "Scenario 1, FoFtNTSM");
    assert_eq!(row_label("Paper Scenario 2 (FTSMC, noise)"), "Scenario 2, FTSMC (noise)");
    assert_eq!(row_label("my run"), "my run");
}
