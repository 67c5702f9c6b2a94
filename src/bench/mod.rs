//! `bpmcal bench`: run time against error for every stage, and the
//! engine's own overhead, written to `bench/REPORT.md`.
//!
//! Each row names what it measures, its resolution, its wall time, its error
//! and the reference the error is measured against. Hardware and thread
//! count head the report.

pub mod calibration;
pub mod compression;
pub mod elastic;
pub mod engine;
pub mod fem;
pub mod fuzz;
pub mod lammps_peer;
pub mod packing;
pub mod post_peak_peer;
pub mod skips;
pub mod stress;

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

static EXE: std::sync::OnceLock<Result<std::path::PathBuf, String>> = std::sync::OnceLock::new();

/// A private copy of this binary for the groups that spawn `bpmcal run`: the
/// target directory is shared, and a rebuild during the bench would replace
/// (and, for `current_exe`, delete) the running binary. Copied at bench start.
pub fn exe() -> Result<std::path::PathBuf, String> {
    EXE.get_or_init(|| {
        let src = std::env::current_exe().map_err(|e| e.to_string())?;
        let dst = std::env::temp_dir().join(format!("bpmcal-bench-exe-{}", std::process::id()));
        std::fs::copy(&src, &dst).map_err(|e| format!("copying {}: {e}", src.display()))?;
        Ok(dst)
    })
    .clone()
}

/// `bpmcal run FILE --json --store store` in `dir` with `args`: the document and the
/// process wall time.
pub fn run_cli(
    dir: &std::path::Path,
    file: &str,
    args: &[&str],
) -> Result<(serde_json::Value, f64), String> {
    let exe = exe()?;
    let (o, wall, _) = timed(|| {
        std::process::Command::new(&exe)
            .args(["run", file, "--json", "--store", "store"])
            .args(args)
            .current_dir(dir)
            .output()
    });
    let o = o.map_err(|e| e.to_string())?;
    if !o.status.success() {
        return Err(format!(
            "bpmcal run {file} {args:?}: {}",
            String::from_utf8_lossy(&o.stderr).trim()
        ));
    }
    let doc = serde_json::from_slice(&o.stdout).map_err(|e| e.to_string())?;
    Ok((doc, wall))
}

/// The 1-minute load average (first field of /proc/loadavg), or "?".
pub fn loadavg() -> String {
    std::fs::read_to_string("/proc/loadavg")
        .ok()
        .and_then(|s| s.split_whitespace().next().map(str::to_string))
        .unwrap_or_else(|| "?".into())
}

/// The share of the machine's CPU time the hypervisor gave to others
/// ("steal", /proc/stat) since [`StealMeter::start`]: what a load average
/// inside a virtual machine does not show.
pub struct StealMeter {
    start: Option<(u64, u64)>,
}

impl StealMeter {
    pub fn start() -> Self {
        StealMeter {
            start: Self::read(),
        }
    }

    /// (steal, total) jiffies of all CPUs.
    fn read() -> Option<(u64, u64)> {
        let text = std::fs::read_to_string("/proc/stat").ok()?;
        let line = text.lines().next()?.strip_prefix("cpu ")?;
        // user nice system idle iowait irq softirq steal (guest time is in user)
        let f: Vec<u64> = line
            .split_whitespace()
            .take(8)
            .map(|x| x.parse().ok())
            .collect::<Option<_>>()?;
        (f.len() == 8).then(|| (f[7], f.iter().sum()))
    }

    /// Steal over total CPU time since the start, 0..1 (NaN when /proc/stat
    /// cannot be read).
    pub fn share(&self) -> f64 {
        match (self.start, Self::read()) {
            (Some((s0, t0)), Some((s1, t1))) if t1 > t0 => (s1 - s0) as f64 / (t1 - t0) as f64,
            _ => f64::NAN,
        }
    }
}

/// User + system CPU time of this process (s), from /proc/self/stat
/// (clock ticks assumed 100 Hz, the Linux default).
pub fn cpu_seconds() -> f64 {
    let Ok(s) = std::fs::read_to_string("/proc/self/stat") else {
        return f64::NAN;
    };
    // fields after the parenthesised command name; utime, stime are 14, 15
    let rest = s.rsplit_once(')').map(|(_, r)| r).unwrap_or("");
    let f: Vec<&str> = rest.split_whitespace().collect();
    let tick = |k: usize| {
        f.get(k)
            .and_then(|v| v.parse::<f64>().ok())
            .unwrap_or(f64::NAN)
    };
    (tick(11) + tick(12)) / 100.0
}

/// Peak resident set size of this process (MB), /proc/self/status VmHWM.
pub fn peak_rss_mb() -> Option<f64> {
    let s = std::fs::read_to_string("/proc/self/status").ok()?;
    let l = s.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kb: f64 = l.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb / 1024.0)
}

/// Current resident set size of this process (MB), /proc/self/status VmRSS.
pub fn rss_mb() -> Option<f64> {
    let s = std::fs::read_to_string("/proc/self/status").ok()?;
    let l = s.lines().find(|l| l.starts_with("VmRSS:"))?;
    let kb: f64 = l.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb / 1024.0)
}

/// Resets the peak RSS counter (writes 5 to /proc/self/clear_refs); false
/// when the kernel refuses, in which case VmHWM is the process peak so far.
pub fn reset_peak_rss() -> bool {
    std::fs::write("/proc/self/clear_refs", "5").is_ok()
}

/// Runs `f`, returning its value, wall time and CPU time (s).
pub fn timed<T>(f: impl FnOnce() -> T) -> (T, f64, f64) {
    let c0 = cpu_seconds();
    let t0 = std::time::Instant::now();
    let v = f();
    (v, t0.elapsed().as_secs_f64(), cpu_seconds() - c0)
}

/// The standard row note: `extra`, CPU time, rayon threads and machine load.
pub fn note(extra: &str, cpu_s: f64) -> String {
    let mut s = String::new();
    if !extra.is_empty() {
        s.push_str(extra);
        s.push_str("; ");
    }
    if cpu_s.is_finite() {
        let _ = write!(s, "CPU {cpu_s:.2} s; ");
    }
    let _ = write!(
        s,
        "{} threads, load {}",
        rayon::current_num_threads(),
        loadavg()
    );
    s
}

/// A row for a peer or case that could not run.
pub fn skipped(stage: &str, case: &str, why: &str) -> Row {
    Row {
        stage: stage.into(),
        case: case.into(),
        resolution: "–".into(),
        time_s: 0.0,
        error: None,
        reference: "–".into(),
        note: format!("skipped: {why}"),
    }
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
/// `packing` runs first so that its peak-RSS rows are not masked by heap the
/// allocator retained from earlier groups.
pub const GROUPS: &[&str] = &[
    "packing",
    "fem",
    "elastic",
    "compression",
    "post-peak",
    "calibration",
    "skips",
    "stress",
    "fuzz",
    "engine",
];

/// Time-against-error plots, one per stage with at least two rows that
/// have an error: `DIR/STAGE_time_error.{png,svg}` (log–log), one series per
/// case (a case's resolutions joined by a line). Returns the stems written.
pub fn plots(rows: &[Row], dir: &std::path::Path) -> Vec<String> {
    use crate::figures::{scatter_with_fit, LogAxes, Marker, Series, Style, MARKERS, PALETTE};
    let mut written = Vec::new();
    let mut stages: Vec<&str> = rows.iter().map(|r| r.stage.as_str()).collect();
    stages.dedup();
    for st in stages {
        let pts: Vec<&Row> = rows
            .iter()
            .filter(|r| r.stage == st && r.time_s > 0.0 && r.error.is_some_and(|e| e > 0.0))
            .collect();
        if pts.len() < 2 {
            continue;
        }
        // Series key: the case without its per-row detail.
        let key = |c: &str| {
            c.split(" to ")
                .next()
                .unwrap_or(c)
                .split(" (")
                .next()
                .unwrap_or(c)
                .to_string()
        };
        let mut names: Vec<String> = pts.iter().map(|r| key(&r.case)).collect();
        names.dedup();
        names.sort();
        names.dedup();
        let series: Vec<Series> = names
            .iter()
            .enumerate()
            .map(|(k, n)| {
                let mut p: Vec<(f64, f64)> = pts
                    .iter()
                    .filter(|r| &key(&r.case) == n)
                    .map(|r| (r.time_s, r.error.unwrap()))
                    .collect();
                p.sort_by(|a, b| a.0.total_cmp(&b.0));
                let marker: Marker = MARKERS[k % MARKERS.len()];
                Series {
                    name: n.clone(),
                    points: p,
                    style: Style::line_points(PALETTE[k % PALETTE.len()], marker),
                }
            })
            .collect();
        let stem = dir.join(format!("{st}_time_error"));
        let title = format!("{st}: run time against error");
        if scatter_with_fit(
            &stem,
            &title,
            "wall time (s)",
            "relative error",
            &series,
            &[],
            LogAxes { x: true, y: true },
        )
        .is_ok()
        {
            written.push(format!("{st}_time_error"));
        }
    }
    written
}

/// Refuse a group name that is not a bench group (bad input, before
/// anything runs).
pub fn check_groups(only: &[String]) -> Result<(), String> {
    for g in only {
        if !GROUPS.contains(&g.as_str()) {
            return Err(format!(
                "--only {g}: unknown bench group (groups: {})",
                GROUPS.join(", ")
            ));
        }
    }
    Ok(())
}

pub fn run(quick: bool, only: &[String]) -> Result<String, String> {
    run_with_plots(quick, only, None)
}

/// Run the groups; with `plot_dir`, also write the time-against-error plots
/// there and link them from the report.
pub fn run_with_plots(
    quick: bool,
    only: &[String],
    plot_dir: Option<&std::path::Path>,
) -> Result<String, String> {
    let t0 = std::time::Instant::now();
    let mut rows = Vec::new();
    let want = |g: &str| only.is_empty() || only.iter().any(|o| o == g);
    check_groups(only)?;
    let _ = exe();
    let mut stress_rows = Vec::new();
    for g in GROUPS {
        if !want(g) {
            continue;
        }
        eprintln!("bench: group {g} (load {})", loadavg());
        let r = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| match *g {
            "fem" => fem::run(quick, &mut rows),
            "elastic" => elastic::run(quick, &mut rows),
            "packing" => packing::run(quick, &mut rows),
            "compression" => compression::run(quick, &mut rows),
            "post-peak" => post_peak_peer::run(quick, &mut rows),
            "calibration" => calibration::run_group(quick, &mut rows),
            "skips" => skips::run(quick, &mut rows),
            "stress" => stress::run(quick, &mut stress_rows),
            "fuzz" => fuzz::run(quick, &mut rows),
            _ => engine::run(quick, &mut rows),
        }))
        .unwrap_or_else(|_| Err("panicked (see stderr)".into()));
        if let Err(e) = r {
            rows.push(Row {
                stage: (*g).into(),
                case: "group failed".into(),
                resolution: "–".into(),
                time_s: 0.0,
                error: None,
                reference: "–".into(),
                note: e,
            });
        }
    }
    if let Some(Ok(p)) = EXE.get() {
        let _ = std::fs::remove_file(p);
    }
    let mut s = render(&rows, quick, t0.elapsed().as_secs_f64());
    if let Some(d) = plot_dir {
        let stems = plots(&rows, d);
        if !stems.is_empty() {
            s.push_str("\n## Time against error\n\n");
            for st in stems {
                s.push_str(&format!("![{st}]({st}.png) ([SVG]({st}.svg))\n\n"));
            }
        }
    }
    if !stress_rows.is_empty() {
        s.push_str(&stress::render(&stress_rows));
    }
    Ok(s)
}

pub fn render(rows: &[Row], quick: bool, total_s: f64) -> String {
    let mut s = String::new();
    let threads = crate::pipeline::runner::default_threads();
    let _ = writeln!(s, "# bpmcal benchmark report\n");
    let _ = writeln!(
        s,
        "Command: `bpmcal bench{}` · machine: {} · {} cores available, {threads} threads · release build · total {:.1} s\n",
        if quick { " --quick" } else { "" },
        cpu_model(),
        crate::pipeline::runner::default_jobs(),
        total_s
    );
    let _ = writeln!(
        s,
        "| stage | case | resolution | time | error | reference | note |"
    );
    let _ = writeln!(s, "|---|---|---|---|---|---|---|");
    for r in rows {
        let t = if r.time_s <= 0.0 {
            "–".to_string()
        } else if r.time_s < 1.0 {
            format!("{:.1} ms", r.time_s * 1e3)
        } else {
            format!("{:.2} s", r.time_s)
        };
        let e = r
            .error
            .map(|e| format!("{e:.2e}"))
            .unwrap_or_else(|| "–".into());
        let c = |x: &str| x.replace('|', "\\|");
        let _ = writeln!(
            s,
            "| {} | {} | {} | {t} | {e} | {} | {} |",
            c(&r.stage),
            c(&r.case),
            c(&r.resolution),
            c(&r.reference),
            c(&r.note)
        );
    }
    s
}
