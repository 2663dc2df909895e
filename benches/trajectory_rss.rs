//! Memory of full-resolution trajectory reads: prints the peak RSS of the service process, asserts nothing.
//!
//! Starts `foftsim serve` as its own process (the binary of this build, or `FOFTSIM_BIN`) on a temporary
//! database, stores a 10⁶-row result (a 500 s run at dt = 0.5 ms, every step kept), restarts the service so that
//! its peak RSS starts fresh, makes four concurrent full-resolution reads (two JSON, two CSV, bodies counted and
//! dropped as they arrive), and prints the service's `VmHWM` (peak resident set, /proc/<pid>/status) before and
//! after the reads. Target (issue 13): at most 300 MB.
//!
//! Run: `cargo bench --bench trajectory_rss`; the figure of another build: `FOFTSIM_BIN=path/to/foftsim cargo
//! bench --bench trajectory_rss`.

use std::net::TcpListener;
use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use futures_util::StreamExt;
use serde_json::{Value, json};

fn free_port() -> anyhow::Result<u16> {
    Ok(TcpListener::bind("127.0.0.1:0")?.local_addr()?.port())
}

/// A `kB` figure of /proc/<pid>/status, in MB.
fn status_mb(pid: u32, field: &str) -> anyhow::Result<f64> {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status"))?;
    let line = status.lines().find(|l| l.starts_with(field)).ok_or_else(|| anyhow::anyhow!("no {field}"))?;
    let kb: f64 = line.split_whitespace().nth(1).unwrap_or("0").parse()?;
    Ok(kb / 1024.0)
}

struct Service {
    child: Child,
    base: String,
}

impl Service {
    async fn start(bin: &str, db: &Path, client: &reqwest::Client) -> anyhow::Result<Self> {
        let port = free_port()?;
        let child = Command::new(bin)
            .args(["serve", "--bind", &format!("127.0.0.1:{port}"), "--workers", "1"])
            .args(["--max-output-points", "2000000", "--web-dir", "/nonexistent"])
            .arg("--database")
            .arg(format!("sqlite://{}", db.display()))
            .env("RUST_LOG", "error")
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()?;
        let base = format!("http://127.0.0.1:{port}");
        let deadline = Instant::now() + Duration::from_secs(30);
        while client.get(format!("{base}/healthz")).send().await.is_err() {
            anyhow::ensure!(Instant::now() < deadline, "the service did not start");
            tokio::time::sleep(Duration::from_millis(50)).await;
        }
        Ok(Self { child, base })
    }

    fn stop(mut self) -> anyhow::Result<()> {
        Command::new("kill").arg("-TERM").arg(self.child.id().to_string()).status()?;
        self.child.wait()?;
        Ok(())
    }
}

#[tokio::main]
async fn main() -> anyhow::Result<()> {
    let bin = std::env::var("FOFTSIM_BIN").unwrap_or_else(|_| env!("CARGO_BIN_EXE_foftsim").to_owned());
    let dir = tempfile::tempdir()?;
    let db = dir.path().join("rss.db");
    let client = reqwest::Client::new();

    let svc = Service::start(&bin, &db, &client).await?;
    let spec = json!({"name": "a million rows", "solver": {"duration": 500.0, "dt": 0.0005},
        "metrics": {"transient_time": 1.0}, "output": {"every": 1}});
    let t = Instant::now();
    let exp: Value = client.post(format!("{}/experiments", svc.base)).json(&spec).send().await?.json().await?;
    let id = exp["id"].as_str().ok_or_else(|| anyhow::anyhow!("submit failed: {exp}"))?.to_owned();
    loop {
        let exp: Value = client.get(format!("{}/experiments/{id}", svc.base)).send().await?.json().await?;
        match exp["status"].as_str() {
            Some("succeeded") => break,
            Some("queued" | "running") => tokio::time::sleep(Duration::from_millis(200)).await,
            _ => anyhow::bail!("the run did not succeed: {exp}"),
        }
    }
    println!("stored a 1 000 001-row result in {:.1} s", t.elapsed().as_secs_f64());
    svc.stop()?;

    let svc = Service::start(&bin, &db, &client).await?;
    let pid = svc.child.id();
    let idle = status_mb(pid, "VmHWM:")?;
    let t = Instant::now();
    let reads: Vec<_> = ["json", "json", "csv", "csv"]
        .into_iter()
        .map(|format| {
            let (client, url) = (client.clone(), format!("{}/experiments/{id}/trajectory?format={format}", svc.base));
            tokio::spawn(async move {
                let res = client.get(url).send().await?;
                anyhow::ensure!(res.status() == 200, "status {}", res.status());
                let mut stream = res.bytes_stream();
                let mut n = 0usize;
                while let Some(piece) = stream.next().await {
                    n += piece?.len();
                }
                Ok::<_, anyhow::Error>((format, n))
            })
        })
        .collect();
    for r in reads {
        let (format, n) = r.await??;
        println!("  {format}: {:.1} MB", n as f64 / 1e6);
    }
    let elapsed = t.elapsed();
    let peak = status_mb(pid, "VmHWM:")?;
    println!(
        "four concurrent full-resolution reads in {:.1} s: service peak RSS (VmHWM) {idle:.0} MB idle -> {peak:.0} MB \
         (target <= 300 MB)",
        elapsed.as_secs_f64()
    );
    svc.stop()?;
    Ok(())
}
