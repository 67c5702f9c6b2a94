//! Progress on stderr, so stdout carries only the run's result.
//!
//! - On a terminal: indicatif bars (an overall bar plus one per running
//!   stage).
//! - Not on a terminal (a log file, a pipe, a batch job): plain lines that
//!   stay true in a file: one line per instance that runs, fails or is not
//!   started, as it settles (its name, status, wall time and one summary
//!   value), and a heartbeat line every `BPMCAL_HEARTBEAT_S` seconds
//!   (default 60) naming what is still running and for how long. Cached
//!   instances are counted, not listed (a no-op rerun of 10⁶ instances
//!   would otherwise write 10⁶ lines).
//! - `--json`: nothing at all.

use std::collections::{BTreeMap, HashMap};
use std::io::Write;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Mutex;
use std::time::{Duration, Instant};

use indicatif::{MultiProgress, ProgressBar, ProgressDrawTarget, ProgressStyle};
use serde_json::Value as Json;

use super::outcome::{InstanceReport, Status};
use super::runner::relock;
use super::stage::Pace;

/// How progress is shown.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ProgressMode {
    Off,
    /// indicatif bars (stdout is a terminal).
    Bars,
    /// One line per settled instance plus heartbeats (stdout is not a terminal).
    Lines,
}

/// The heartbeat interval of line mode: `BPMCAL_HEARTBEAT_S` seconds
/// (fractions allowed), default 60.
pub const HEARTBEAT_ENV: &str = "BPMCAL_HEARTBEAT_S";

pub fn heartbeat_interval() -> Duration {
    std::env::var(HEARTBEAT_ENV)
        .ok()
        .and_then(|v| v.parse::<f64>().ok())
        .filter(|s| s.is_finite() && *s > 0.0)
        .map_or(Duration::from_secs(60), Duration::from_secs_f64)
}

pub struct ProgressUi {
    multi: Option<MultiProgress>,
    overall: Mutex<Option<ProgressBar>>,
    bars: Mutex<HashMap<String, ProgressBar>>,
    lines: Option<LineLog>,
}

/// The state behind line mode.
struct LineLog {
    t0: Instant,
    total: AtomicU64,
    settled: AtomicU64,
    cached: AtomicU64,
    /// Instances being computed (or submitted), with when they started.
    running: Mutex<BTreeMap<String, Instant>>,
}

/// Handle a stage uses to report its inner progress: its bar and the
/// [`Pace`] the bar's style shows (shared by its clones).
#[derive(Clone)]
pub struct StageBar(Option<(ProgressBar, std::sync::Arc<std::sync::atomic::AtomicU8>)>);

/// A stage bar's look for each [`Pace`]: a count and the time elapsed for
/// steps of uneven cost, a percentage and the time left for a steady one.
fn stage_style(pace: Pace) -> ProgressStyle {
    let t = match pace {
        Pace::Steps => "{prefix:>12} [{bar:30}] {pos}/{len} {elapsed:>4} {msg}",
        Pace::Steady => "{prefix:>12} [{bar:30}] {percent:>3}% eta {eta} {msg}",
    };
    ProgressStyle::with_template(t)
        .unwrap()
        .progress_chars("=> ")
}

impl StageBar {
    pub fn update(&self, done: u64, total: u64, msg: &str, pace: Pace) {
        if let Some((b, shown)) = &self.0 {
            if shown.swap(pace as u8, Ordering::Relaxed) != pace as u8 {
                b.set_style(stage_style(pace));
            }
            b.set_length(total.max(1));
            b.set_position(done.min(total));
            b.set_message(msg.to_string());
        }
    }
}

/// A line on stderr; a closed stderr is not an error of the run.
fn say(line: &str) {
    let mut e = std::io::stderr().lock();
    let _ = writeln!(e, "{line}");
}

/// A summary value as a short word (numbers to 4 significant digits).
fn short(v: &Json) -> Option<String> {
    match v {
        Json::Number(n) if n.is_f64() => n.as_f64().map(four_digits),
        Json::Number(n) => Some(n.to_string()),
        Json::Bool(b) => Some(b.to_string()),
        Json::String(s) if s.len() <= 40 => Some(s.clone()),
        _ => None,
    }
}

/// `x` to 4 significant digits (scientific outside 1e-3 … 1e9).
fn four_digits(x: f64) -> String {
    let a = x.abs();
    if a == 0.0 || !a.is_finite() {
        return format!("{x}");
    }
    if !(1e-3..1e9).contains(&a) {
        return format!("{x:.3e}");
    }
    let decimals = (3 - a.log10().floor() as i32).max(0) as usize;
    format!("{x:.decimals$}")
}

impl ProgressUi {
    /// Bars when `enabled`, else nothing.
    pub fn new(enabled: bool) -> Self {
        ProgressUi::with_mode(if enabled {
            ProgressMode::Bars
        } else {
            ProgressMode::Off
        })
    }

    pub fn with_mode(mode: ProgressMode) -> Self {
        let multi = (mode == ProgressMode::Bars)
            .then(|| MultiProgress::with_draw_target(ProgressDrawTarget::stderr()));
        let lines = (mode == ProgressMode::Lines).then(|| LineLog {
            t0: Instant::now(),
            total: AtomicU64::new(0),
            settled: AtomicU64::new(0),
            cached: AtomicU64::new(0),
            running: Mutex::new(BTreeMap::new()),
        });
        ProgressUi {
            multi,
            overall: Mutex::new(None),
            bars: Mutex::new(HashMap::new()),
            lines,
        }
    }

    pub fn mode(&self) -> ProgressMode {
        if self.multi.is_some() {
            ProgressMode::Bars
        } else if self.lines.is_some() {
            ProgressMode::Lines
        } else {
            ProgressMode::Off
        }
    }

    pub fn overall(&self, total: u64) {
        if let Some(l) = &self.lines {
            l.total.store(total, Ordering::Relaxed);
        }
        if let Some(m) = &self.multi {
            let b = m.add(ProgressBar::new(total));
            b.set_style(
                ProgressStyle::with_template(
                    "{prefix:>12} [{bar:30}] {pos}/{len} instances  {elapsed_precise}",
                )
                .unwrap()
                .progress_chars("=> "),
            );
            b.set_prefix("pipeline");
            // the elapsed time ticks while long instances run
            b.enable_steady_tick(std::time::Duration::from_secs(1));
            *relock(&self.overall) = Some(b);
        }
    }

    /// An instance starts computing (or its SLURM job is submitted).
    pub fn started(&self, id: &str) {
        if let Some(l) = &self.lines {
            relock(&l.running).insert(id.to_string(), Instant::now());
        }
    }

    /// An instance settled: the overall bar moves; in line mode, a line for
    /// an instance that ran, failed or was not started. `key_value` is the
    /// summary value to show (the stage's first declared summary key).
    pub fn settled(&self, r: &InstanceReport, key_value: Option<(&str, &Json)>) {
        if let Some(b) = relock(&self.overall).as_ref() {
            b.inc(1);
        }
        let Some(l) = &self.lines else {
            return;
        };
        let done = l.settled.fetch_add(1, Ordering::Relaxed) + 1;
        let started = relock(&l.running).remove(&r.instance);
        let word = match r.status {
            Status::Cached => {
                l.cached.fetch_add(1, Ordering::Relaxed);
                return;
            }
            // Dry runs and targets print their plan on stdout.
            Status::WouldRun => return,
            Status::Skipped if !is_stop(r) => return,
            Status::Ran => "ran",
            Status::Failed => "FAILED",
            Status::Skipped => "skipped",
        };
        let total = l.total.load(Ordering::Relaxed);
        let mut line = format!("bpmcal: {done}/{total} {word} {}", r.instance);
        if let Some(t) = started {
            line.push_str(&format!(" in {:.2} s", t.elapsed().as_secs_f64()));
        }
        if r.status == Status::Ran {
            if let Some(v) = key_value.and_then(|(k, v)| short(v).map(|s| format!("{k} = {s}"))) {
                line.push_str(&format!(" ({v})"));
            }
        } else if let Some(why) = &r.reason {
            line.push_str(&format!(": {why}"));
        }
        say(&line);
    }

    /// The heartbeat line of line mode (None in the other modes).
    pub fn heartbeat_line(&self) -> Option<String> {
        let l = self.lines.as_ref()?;
        let running = relock(&l.running);
        let mut line = format!(
            "bpmcal: {}/{} settled ({} cached) after {:.0} s",
            l.settled.load(Ordering::Relaxed),
            l.total.load(Ordering::Relaxed),
            l.cached.load(Ordering::Relaxed),
            l.t0.elapsed().as_secs_f64()
        );
        if !running.is_empty() {
            let shown: Vec<String> = running
                .iter()
                .take(8)
                .map(|(id, t)| format!("{id} for {:.0} s", t.elapsed().as_secs_f64()))
                .collect();
            line.push_str(&format!("; running: {}", shown.join(", ")));
            if running.len() > shown.len() {
                line.push_str(&format!(" and {} more", running.len() - shown.len()));
            }
        }
        Some(line)
    }

    /// Print the heartbeat (line mode only).
    pub fn heartbeat(&self) {
        if let Some(line) = self.heartbeat_line() {
            say(&line);
        }
    }

    pub fn stage_bar(&self, id: &str) -> StageBar {
        let Some(m) = &self.multi else {
            return StageBar(None);
        };
        let b = m.add(ProgressBar::new(1));
        b.set_style(stage_style(Pace::Steps));
        b.set_prefix(id.to_string());
        relock(&self.bars).insert(id.to_string(), b.clone());
        StageBar(Some((
            b,
            std::sync::Arc::new(std::sync::atomic::AtomicU8::new(Pace::Steps as u8)),
        )))
    }

    pub fn finish_stage(&self, id: &str) {
        if let Some(b) = relock(&self.bars).remove(id) {
            b.finish_and_clear();
        }
    }

    pub fn clear(&self) {
        if let Some(b) = relock(&self.overall).take() {
            b.finish_and_clear();
        }
    }
}

/// A skip that a log reader must see: not started after a failure.
fn is_stop(r: &InstanceReport) -> bool {
    r.reason
        .as_deref()
        .is_some_and(|m| m.starts_with("not started"))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn summary_values_are_shown_to_four_significant_digits() {
        assert_eq!(four_digits(5.123456), "5.123");
        assert_eq!(four_digits(31.52611e9), "3.153e10");
        assert_eq!(four_digits(0.0123456), "0.01235");
        assert_eq!(four_digits(1234.5678), "1235");
        assert_eq!(four_digits(-0.5), "-0.5000");
        assert_eq!(four_digits(0.0), "0");
        assert_eq!(short(&Json::from(420)).as_deref(), Some("420"));
        assert_eq!(
            short(&Json::from("exact_specimen")).as_deref(),
            Some("exact_specimen")
        );
        assert_eq!(short(&serde_json::json!([1, 2])), None);
    }
}
