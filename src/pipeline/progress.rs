//! Terminal progress (indicatif): an overall bar plus one line per running
//! stage. Disabled in `--json` mode and when stdout is not a terminal, so
//! nothing but the JSON document reaches stdout.

use std::collections::HashMap;
use std::sync::Mutex;

use indicatif::{MultiProgress, ProgressBar, ProgressDrawTarget, ProgressStyle};

pub struct ProgressUi {
    multi: Option<MultiProgress>,
    overall: Mutex<Option<ProgressBar>>,
    bars: Mutex<HashMap<String, ProgressBar>>,
}

/// Handle a stage uses to report its inner progress.
#[derive(Clone)]
pub struct StageBar(Option<ProgressBar>);

impl StageBar {
    pub fn update(&self, done: u64, total: u64, msg: &str) {
        if let Some(b) = &self.0 {
            b.set_length(total.max(1));
            b.set_position(done.min(total));
            b.set_message(msg.to_string());
        }
    }
}

impl ProgressUi {
    pub fn new(enabled: bool) -> Self {
        let multi = enabled.then(|| MultiProgress::with_draw_target(ProgressDrawTarget::stderr()));
        ProgressUi {
            multi,
            overall: Mutex::new(None),
            bars: Mutex::new(HashMap::new()),
        }
    }

    pub fn overall(&self, total: u64) {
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
            *self.overall.lock().unwrap() = Some(b);
        }
    }

    pub fn tick(&self) {
        if let Some(b) = self.overall.lock().unwrap().as_ref() {
            b.inc(1);
        }
    }

    pub fn stage_bar(&self, id: &str) -> StageBar {
        let Some(m) = &self.multi else {
            return StageBar(None);
        };
        let b = m.add(ProgressBar::new(1));
        b.set_style(
            ProgressStyle::with_template("{prefix:>12} [{bar:30}] {percent:>3}% eta {eta} {msg}")
                .unwrap()
                .progress_chars("=> "),
        );
        b.set_prefix(id.to_string());
        self.bars.lock().unwrap().insert(id.to_string(), b.clone());
        StageBar(Some(b))
    }

    pub fn finish_stage(&self, id: &str) {
        if let Some(b) = self.bars.lock().unwrap().remove(id) {
            b.finish_and_clear();
        }
    }

    pub fn clear(&self) {
        if let Some(b) = self.overall.lock().unwrap().take() {
            b.finish_and_clear();
        }
    }
}
