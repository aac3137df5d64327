//! What a long command shows while it runs: a progress bar per branch on a terminal,
//! plain lines otherwise (`ogr train`, `ogr experiment`, `ogr branch run`).

use indicatif::{MultiProgress, ProgressBar, ProgressStyle};
use ogr_engine::stage_loop::{Observer, StageSummary};
use std::io::IsTerminal;
use std::sync::Mutex;

/// Progress bars per branch on a terminal, plain lines otherwise.
pub struct Bars {
    mp: Option<MultiProgress>,
    bars: Mutex<Vec<ProgressBar>>,
}

impl Bars {
    /// Bars on stderr when it is a terminal.
    pub fn new() -> Bars {
        Bars {
            mp: std::io::stderr().is_terminal().then(MultiProgress::new),
            bars: Mutex::new(Vec::new()),
        }
    }

    fn say(&self, line: &str) {
        match &self.mp {
            Some(mp) => {
                let _ = mp.println(line);
            }
            None => println!("{line}"),
        }
    }
}

impl Observer for Bars {
    fn stage_started(&self, stage: u32, stages: u32, branches: u32) {
        self.say(&format!("stage {stage}/{stages}: {branches} branch(es)"));
        let Some(mp) = &self.mp else { return };
        let style =
            ProgressStyle::with_template("  branch {prefix} [{bar:30}] {pos}/{len} episodes {msg}")
                .unwrap_or_else(|_| ProgressStyle::default_bar())
                .progress_chars("=> ");
        let mut bars = self.bars.lock().unwrap_or_else(|e| e.into_inner());
        bars.clear();
        for b in 0..branches {
            let bar = mp.add(ProgressBar::new(1));
            bar.set_style(style.clone());
            bar.set_prefix(b.to_string());
            bars.push(bar);
        }
    }

    fn branch_progress(&self, _stage: u32, branch: u32, episodes: u32, target: u32) {
        if let Some(bar) = self
            .bars
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .get(branch as usize)
        {
            bar.set_length(u64::from(target));
            bar.set_position(u64::from(episodes));
        }
    }

    fn branch_finished(&self, stage: u32, branch: u32, line: &str) {
        match self
            .bars
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .get(branch as usize)
        {
            Some(bar) => bar.finish_with_message(line.to_string()),
            None => println!("  stage {stage} branch {branch}: {line}"),
        }
    }

    fn stage_finished(&self, s: &StageSummary) {
        self.say(&s.line());
        for (variable, id) in &s.reviews {
            self.say(&format!(
                "  review request {id}: a generated reward wants `{variable}` (see `ogr review show {id}`)"
            ));
        }
    }

    fn note(&self, message: &str) {
        self.say(&format!("  {message}"));
    }
}
