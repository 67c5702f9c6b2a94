//! `bpmcal bench`: run time against error for every stage, and the
//! engine's own overhead, written to `bench/REPORT.md`.
//!
//! Each row names what it measures, its resolution, its wall time, its error
//! and the reference the error is measured against. Hardware and thread
//! count head the report.

pub mod engine;

use std::fmt::Write as _;

#[derive(Debug, Clone)]
pub struct Row {
    pub stage: String,
    pub case: String,
    pub resolution: String,
    pub time_s: f64,
    /// Relative error against `reference`, if the row has one.
    pub error: Option<f64>,
    pub reference: String,
    pub note: String,
}

pub fn median(v: &[f64]) -> f64 {
    let mut s = v.to_vec();
    s.sort_by(|a, b| a.partial_cmp(b).unwrap());
    if s.is_empty() {
        return f64::NAN;
    }
    s[s.len() / 2]
}

pub(crate) fn unique() -> u128 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_nanos())
        .unwrap_or(0)
}

fn cpu_model() -> String {
    std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("model name"))
                .map(|l| l.split(':').nth(1).unwrap_or("").trim().to_string())
        })
        .unwrap_or_else(|| "unknown CPU".into())
}

/// Which benchmark groups to run.
pub const GROUPS: &[&str] = &["engine"];

pub fn run(quick: bool, only: &[String]) -> Result<String, String> {
    let t0 = std::time::Instant::now();
    let mut rows = Vec::new();
    let want = |g: &str| only.is_empty() || only.iter().any(|o| o == g);
    if want("engine") {
        engine::run(quick, &mut rows)?;
    }
    Ok(render(&rows, quick, t0.elapsed().as_secs_f64()))
}

pub fn render(rows: &[Row], quick: bool, total_s: f64) -> String {
    let mut s = String::new();
    let threads = crate::pipeline::engine::default_threads();
    let _ = writeln!(s, "# bpmcal benchmark report\n");
    let _ = writeln!(
        s,
        "Command: `bpmcal bench{}` · machine: {} · {} cores available, {threads} threads · release build · total {:.1} s\n",
        if quick { " --quick" } else { "" },
        cpu_model(),
        crate::pipeline::engine::default_jobs(),
        total_s
    );
    let _ = writeln!(
        s,
        "| stage | case | resolution | time | error | reference | note |"
    );
    let _ = writeln!(s, "|---|---|---|---|---|---|---|");
    for r in rows {
        let t = if r.time_s < 1.0 {
            format!("{:.1} ms", r.time_s * 1e3)
        } else {
            format!("{:.2} s", r.time_s)
        };
        let e = r
            .error
            .map(|e| format!("{e:.2e}"))
            .unwrap_or_else(|| "–".into());
        let _ = writeln!(
            s,
            "| {} | {} | {} | {t} | {e} | {} | {} |",
            r.stage, r.case, r.resolution, r.reference, r.note
        );
    }
    s
}
