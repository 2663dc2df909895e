//! Writes the OpenAPI document to `openapi/openapi.json` (or the path given as the only argument).
//!
//! Run after changing a handler or a wire type: `cargo run --bin gen-openapi`.

use anyhow::Context;

fn main() -> anyhow::Result<()> {
    let path = std::env::args()
        .nth(1)
        .unwrap_or_else(|| concat!(env!("CARGO_MANIFEST_DIR"), "/openapi/openapi.json").to_owned());
    let json = foftsim::api::openapi_json();
    if let Some(dir) = std::path::Path::new(&path).parent() {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    std::fs::write(&path, json).with_context(|| format!("writing {path}"))?;
    println!("wrote {path}");
    Ok(())
}
