//! What a long command shows while it runs: on a terminal, an overall line (episodes of
//! the whole run, with the time left) over a progress bar per branch; plain lines
//! otherwise (`ogr train`, `ogr experiment`, `ogr branch run`).
//!
//! Every result line is printed above the bars (`MultiProgress::println`), so it stays
//! in the scrollback: a branch's bar is cleared when its line is printed, and a stage's
//! bars are gone before its `chose …` line.

use indicatif::{MultiProgress, ProgressBar, ProgressDrawTarget, ProgressStyle};
use ogr_engine::stage_loop::{Observer, StageSummary};
use std::io::IsTerminal;
use std::sync::Mutex;

/// Progress bars per branch and for the run on a terminal, plain lines otherwise.
pub struct Bars {
    mp: Option<MultiProgress>,
    state: Mutex<State>,
}

/// The bars of the stage in progress and what the overall line counts.
#[derive(Default)]
struct State {
    /// The run's line (episodes of every stage), once a stage has started.
    overall: Option<ProgressBar>,
    /// The stage in progress and the run's stage count.
    stage: u32,
    stages: u32,
    branches: u32,
    /// The branches' bars of the stage in progress (None once finished).
    bars: Vec<Option<ProgressBar>>,
    /// Each branch's episodes so far in this stage (at most its target).
    done: Vec<u64>,
    /// Episodes of a branch per stage.
    target: u64,
}

impl State {
    /// Episodes of the run: those of the stages before this one (a resumed run counts
    /// the stages it kept as done) and this stage's so far.
    fn position(&self) -> u64 {
        u64::from(self.stage.saturating_sub(1)) * u64::from(self.branches) * self.target
            + self.done.iter().sum::<u64>()
    }

    fn update_overall(&self) {
        if let Some(o) = &self.overall {
            if self.target > 0 {
                o.set_length(u64::from(self.stages) * u64::from(self.branches) * self.target);
            }
            o.set_position(self.position());
            o.set_prefix(format!("stage {}/{}", self.stage, self.stages));
        }
    }

    /// Clears the branches' bars that are still drawn.
    fn clear_bars(&mut self) {
        for bar in self.bars.iter_mut().filter_map(Option::take) {
            bar.finish_and_clear();
        }
    }
}

impl Bars {
    /// Bars on stderr when it is a terminal.
    pub fn new() -> Bars {
        let mp = std::io::stderr()
            .is_terminal()
            .then(|| MultiProgress::with_draw_target(ProgressDrawTarget::stderr()));
        Bars {
            mp,
            state: Mutex::new(State::default()),
        }
    }

    /// Bars drawn on `target` (tests draw on an emulated terminal).
    #[cfg(test)]
    fn on(target: ProgressDrawTarget) -> Bars {
        Bars {
            mp: Some(MultiProgress::with_draw_target(target)),
            state: Mutex::new(State::default()),
        }
    }

    fn state(&self) -> std::sync::MutexGuard<'_, State> {
        self.state.lock().unwrap_or_else(|e| e.into_inner())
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

fn style(template: &str) -> ProgressStyle {
    ProgressStyle::with_template(template)
        .unwrap_or_else(|_| ProgressStyle::default_bar())
        .progress_chars("=> ")
}

impl Observer for Bars {
    fn stage_started(&self, stage: u32, stages: u32, branches: u32) {
        let mut st = self.state();
        st.clear_bars();
        self.say(&format!("stage {stage}/{stages}: {branches} branch(es)"));
        let Some(mp) = &self.mp else { return };
        // A new run (an experiment runs several) starts its overall line afresh, drawn
        // once the first branch says how many episodes a stage has.
        if stage <= st.stage || stages != st.stages {
            if let Some(o) = st.overall.take() {
                o.finish_and_clear();
            }
            st.target = 0;
        }
        (st.stage, st.stages, st.branches) = (stage, stages, branches);
        st.done = vec![0; branches as usize];
        st.bars = (0..branches)
            .map(|b| {
                let bar = mp.add(ProgressBar::new(1));
                bar.set_style(style("  branch {prefix} [{bar:30}] {pos}/{len} episodes"));
                bar.set_prefix(b.to_string());
                Some(bar)
            })
            .collect();
        st.update_overall();
    }

    fn branch_progress(&self, _stage: u32, branch: u32, episodes: u32, target: u32) {
        let mut st = self.state();
        let first = st.target == 0;
        st.target = u64::from(target);
        if let Some(d) = st.done.get_mut(branch as usize) {
            *d = u64::from(episodes.min(target));
        }
        if let Some(Some(bar)) = st.bars.get(branch as usize) {
            bar.set_length(u64::from(target));
            bar.set_position(u64::from(episodes));
        }
        if first && st.overall.is_none() {
            if let Some(mp) = &self.mp {
                let o = mp.insert(0, ProgressBar::new(1));
                o.set_style(style(
                    "{prefix} [{bar:30}] {pos}/{len} episodes, {elapsed} elapsed, about {eta} left",
                ));
                st.overall = Some(o);
            }
        }
        st.update_overall();
        if first {
            // The time estimate counts from here: stages a resumed run kept are not
            // episodes played at this rate.
            if let Some(o) = &st.overall {
                o.reset_eta();
            }
        }
    }

    fn branch_finished(&self, stage: u32, branch: u32, line: &str) {
        let mut st = self.state();
        if let Some(bar) = st.bars.get_mut(branch as usize).and_then(Option::take) {
            bar.finish_and_clear();
        }
        let target = st.target;
        if let Some(d) = st.done.get_mut(branch as usize) {
            *d = target.max(*d);
        }
        st.update_overall();
        self.say(&format!("  stage {stage} branch {branch}: {line}"));
    }

    fn stage_finished(&self, s: &StageSummary) {
        let mut st = self.state();
        st.clear_bars();
        if s.stage == st.stages {
            if let Some(o) = st.overall.take() {
                o.finish_and_clear();
            }
        }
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

#[cfg(test)]
mod tests {
    use super::*;
    use indicatif::TermLike;
    use std::sync::Arc;

    /// A terminal emulated cell by cell (auto-wrap at the right margin, as indicatif
    /// expects): every row written stays, as in a scrollback, unless the cursor moves
    /// back up onto it and clears or rewrites it.
    #[derive(Debug, Default)]
    struct Screen {
        rows: Vec<Vec<char>>,
        row: usize,
        col: usize,
        wrap: bool,
    }

    const WIDTH: usize = 160;

    impl Screen {
        fn cell(&mut self) -> &mut char {
            while self.rows.len() <= self.row {
                self.rows.push(vec![' '; WIDTH]);
            }
            &mut self.rows[self.row][self.col]
        }

        fn put(&mut self, text: &str) {
            for c in text.chars() {
                match c {
                    '\r' => (self.col, self.wrap) = (0, false),
                    '\n' => (self.row, self.col, self.wrap) = (self.row + 1, 0, false),
                    c => {
                        if self.wrap {
                            (self.row, self.col, self.wrap) = (self.row + 1, 0, false);
                        }
                        *self.cell() = c;
                        if self.col + 1 == WIDTH {
                            self.wrap = true;
                        } else {
                            self.col += 1;
                        }
                    }
                }
            }
        }
    }

    #[derive(Debug, Clone, Default)]
    struct Term(Arc<Mutex<Screen>>);

    impl Term {
        /// The rows that hold text, right-trimmed.
        fn lines(&self) -> Vec<String> {
            let s = self.0.lock().unwrap();
            s.rows
                .iter()
                .map(|r| r.iter().collect::<String>().trim_end().to_string())
                .filter(|l| !l.is_empty())
                .collect()
        }

        fn with(&self, f: impl FnOnce(&mut Screen)) -> std::io::Result<()> {
            f(&mut self.0.lock().unwrap());
            Ok(())
        }
    }

    impl TermLike for Term {
        fn width(&self) -> u16 {
            WIDTH as u16
        }
        fn height(&self) -> u16 {
            50
        }
        fn move_cursor_up(&self, n: usize) -> std::io::Result<()> {
            self.with(|s| (s.row, s.wrap) = (s.row.saturating_sub(n), false))
        }
        fn move_cursor_down(&self, n: usize) -> std::io::Result<()> {
            self.with(|s| (s.row, s.wrap) = (s.row + n, false))
        }
        fn move_cursor_right(&self, n: usize) -> std::io::Result<()> {
            self.with(|s| s.col = (s.col + n).min(WIDTH - 1))
        }
        fn move_cursor_left(&self, n: usize) -> std::io::Result<()> {
            self.with(|s| s.col = s.col.saturating_sub(n))
        }
        fn write_line(&self, line: &str) -> std::io::Result<()> {
            self.with(|s| s.put(&format!("{line}\n")))
        }
        fn write_str(&self, text: &str) -> std::io::Result<()> {
            self.with(|s| s.put(text))
        }
        fn clear_line(&self) -> std::io::Result<()> {
            self.with(|s| {
                let _ = s.cell();
                let row = s.row;
                s.rows[row] = vec![' '; WIDTH];
                (s.col, s.wrap) = (0, false);
            })
        }
        fn flush(&self) -> std::io::Result<()> {
            Ok(())
        }
    }

    fn summary(stage: u32) -> StageSummary {
        StageSummary {
            stage,
            chosen: None,
            kept_parent: None,
            note: "every branch failed".into(),
            branches: Vec::new(),
            reviews: Vec::new(),
            faults: 0,
            agent_calls: None,
            seconds: 1.0,
        }
    }

    #[test]
    fn result_lines_stay_in_the_scrollback_and_no_bar_follows_a_stage_line() {
        let term = Term::default();
        let bars = Bars::on(ProgressDrawTarget::term_like_with_hz(
            Box::new(term.clone()),
            200,
        ));
        for stage in 1..=2 {
            bars.stage_started(stage, 2, 3);
            for e in [40, 80, 120] {
                for b in 0..3 {
                    bars.branch_progress(stage, b, e, 120);
                    std::thread::sleep(std::time::Duration::from_millis(6));
                }
            }
            // Mid-stage the overall line is drawn, with the time left.
            let now = term.lines();
            assert!(
                now.iter()
                    .any(|l| l.contains(&format!("stage {stage}/2 [")) && l.contains("left")),
                "{now:#?}"
            );
            for b in 0..3 {
                bars.branch_finished(
                    stage,
                    b,
                    &format!("{} episodes; test low/mode1: SR 30%", 120 + b),
                );
                std::thread::sleep(std::time::Duration::from_millis(6));
            }
            bars.stage_finished(&summary(stage));
        }
        let lines = term.lines();
        // Every result line is on the screen once, in order.
        let results: Vec<&String> = lines
            .iter()
            .filter(|l| l.contains("; test") || l.starts_with("stage "))
            .collect();
        let expected: Vec<String> = (1..=2)
            .flat_map(|s| {
                let mut v = vec![format!("stage {s}/2: 3 branch(es)")];
                v.extend((0..3).map(|b| {
                    format!(
                        "  stage {s} branch {b}: {} episodes; test low/mode1: SR 30%",
                        120 + b
                    )
                }));
                v.push(summary(s).line());
                v
            })
            .collect();
        assert_eq!(results, expected.iter().collect::<Vec<_>>(), "{lines:#?}");
        // No bar is left on the screen: a bar's text never repeats a result line's.
        assert!(
            lines
                .iter()
                .all(|l| !l.contains("episodes,") && !l.contains("] ")),
            "{lines:#?}"
        );
    }
}
