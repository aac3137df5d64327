//! Progress reports of a run: the CLI draws bars from them; tests ignore them.

use crate::summary::StageSummary;

/// Progress reports (the CLI draws bars from them; tests ignore them).
pub trait Observer: Sync {
    /// A stage starts.
    fn stage_started(&self, _stage: u32, _stages: u32, _branches: u32) {}
    /// A branch has trained `episodes` of `target` episodes.
    fn branch_progress(&self, _stage: u32, _branch: u32, _episodes: u32, _target: u32) {}
    /// A branch has finished (trained and tested, or failed).
    fn branch_finished(&self, _stage: u32, _branch: u32, _line: &str) {}
    /// A stage is complete.
    fn stage_finished(&self, _summary: &StageSummary) {}
    /// Something worth telling the user.
    fn note(&self, _message: &str) {}
}

/// An observer that reports nothing.
#[derive(Debug, Default)]
pub struct Quiet;
impl Observer for Quiet {}
