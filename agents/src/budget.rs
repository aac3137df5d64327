//! What one call may spend: prompt characters and reply tokens, per role
//! ([`PerRole`]), and the order in which a context is cut to fit its prompt budget
//! ([`Budgeted`], [`CUT_ORDER`]).
//!
//! A prompt is measured as the characters of its system text, its rendered user
//! prompt and the earlier dialogue sent before it. While it is over budget the first
//! cut of [`CUT_ORDER`] that still applies is made and the prompt rendered again; when
//! no cut applies the prompt goes as it is. What is never cut: the task, the variables,
//! the analysts' conclusions, the reward used last stage and the metrics.

use crate::context::*;
use crate::vlm::Role;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// A value for every role: `default`, and overrides by role name (`scorer = 512`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PerRole<T> {
    /// The value of every role without an override.
    pub default: T,
    /// Overrides, by role.
    #[serde(flatten)]
    pub roles: BTreeMap<Role, T>,
}

impl<T: Copy> PerRole<T> {
    /// `value` for every role.
    pub fn uniform(value: T) -> Self {
        Self {
            default: value,
            roles: BTreeMap::new(),
        }
    }

    /// The value of `role`.
    pub fn get(&self, role: Role) -> T {
        self.roles.get(&role).copied().unwrap_or(self.default)
    }
}

/// Reply tokens of every role by default (the limit of every call before it was
/// configurable).
pub const DEFAULT_MAX_TOKENS: u32 = 2048;

/// Prompt characters of every role by default: about 6,000 tokens, which with the
/// default reply limit fits an 8k-token context (vLLM's and llama.cpp's usual
/// `--max-model-len` / `-c` for a small model; Ollama needs `OLLAMA_CONTEXT_LENGTH=8192`,
/// its default being smaller). The paper schedule's largest prompt, the reward
/// generator's at stage 5, is about 19,000.
pub const DEFAULT_PROMPT_CHARS: usize = 24_000;

/// The cuts, first made first.
pub const CUT_ORDER: [Cut; 5] = [
    Cut::OlderTurns,
    Cut::ShortenLastReply,
    Cut::LastTurn,
    Cut::OldestHistory,
    Cut::Trends,
];

/// One way of making a context smaller.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Cut {
    /// Drop the oldest earlier exchange while more than one is left.
    OlderTurns,
    /// Shorten the one earlier reply left to its first [`SHORT_REPLY`] characters.
    ShortenLastReply,
    /// Drop the last earlier exchange.
    LastTurn,
    /// Drop the oldest finished stage of the orchestrator's history while more than
    /// one is left.
    OldestHistory,
    /// Drop the per-window trends of the reward components (their mean, min and max
    /// stay).
    Trends,
}

/// The characters an earlier reply keeps under [`Cut::ShortenLastReply`].
pub const SHORT_REPLY: usize = 1500;

/// What ends a reply shortened by [`Cut::ShortenLastReply`].
const SHORTENED: &str = "\n[… the rest of this earlier reply is left out]";

impl Cut {
    /// What the cut removes, for the record.
    pub fn describe(self) -> &'static str {
        match self {
            Cut::OlderTurns => "an older exchange",
            Cut::ShortenLastReply => "the end of the previous reply",
            Cut::LastTurn => "the previous exchange",
            Cut::OldestHistory => "the oldest stage of the history",
            Cut::Trends => "the component trends",
        }
    }
}

/// A context the budget can cut.
pub trait Budgeted: Serialize + Clone {
    /// Earlier exchanges sent before the prompt.
    fn dialogue(&self) -> &[Turn] {
        &[]
    }
    /// The same, to cut.
    fn dialogue_mut(&mut self) -> Option<&mut Vec<Turn>> {
        None
    }
    /// The orchestrator's history of finished stages.
    fn history_mut(&mut self) -> Option<&mut Vec<StageRecord>> {
        None
    }
    /// Reward-component trajectories.
    fn trajectories_mut(&mut self) -> Option<&mut Vec<ComponentTrajectory>> {
        None
    }

    /// Makes `cut` if it applies; whether it did.
    fn cut(&mut self, cut: Cut) -> bool {
        match cut {
            Cut::OlderTurns => match self.dialogue_mut() {
                Some(d) if d.len() > 1 => {
                    d.remove(0);
                    true
                }
                _ => false,
            },
            Cut::ShortenLastReply => match self.dialogue_mut() {
                Some(d)
                    if d.len() == 1
                        && !d[0].reply.ends_with(SHORTENED)
                        && d[0].reply.chars().count() > SHORT_REPLY =>
                {
                    let head: String = d[0].reply.chars().take(SHORT_REPLY).collect();
                    d[0].reply = head + SHORTENED;
                    true
                }
                _ => false,
            },
            Cut::LastTurn => match self.dialogue_mut() {
                Some(d) if !d.is_empty() => {
                    d.clear();
                    true
                }
                _ => false,
            },
            Cut::OldestHistory => match self.history_mut() {
                Some(h) if h.len() > 1 => {
                    h.remove(0);
                    true
                }
                _ => false,
            },
            Cut::Trends => match self.trajectories_mut() {
                Some(t) if t.iter().any(|c| !c.trend.is_empty()) => {
                    t.iter_mut().for_each(|c| c.trend.clear());
                    true
                }
                _ => false,
            },
        }
    }

    /// Makes the first cut of [`CUT_ORDER`] that applies; which one, if any.
    fn cut_next(&mut self) -> Option<Cut> {
        CUT_ORDER.into_iter().find(|&c| self.cut(c))
    }
}

/// Characters of the earlier exchanges of `dialogue`.
pub fn dialogue_chars(dialogue: &[Turn]) -> usize {
    dialogue
        .iter()
        .map(|t| t.prompt.len() + t.reply.len())
        .sum()
}

/// The `dialogue` accessors of a context type, plus any other field it can cut.
macro_rules! budgeted {
    ($ty:ty $(, $method:ident => $field:ident: $fty:ty)*) => {
        impl Budgeted for $ty {
            fn dialogue(&self) -> &[Turn] {
                &self.dialogue
            }
            fn dialogue_mut(&mut self) -> Option<&mut Vec<Turn>> {
                Some(&mut self.dialogue)
            }
            $(fn $method(&mut self) -> Option<&mut Vec<$fty>> {
                Some(&mut self.$field)
            })*
        }
    };
}

budgeted!(OrchestratorContext, history_mut => history: StageRecord);
budgeted!(RewardAnalystContext, trajectories_mut => trajectories: ComponentTrajectory);
budgeted!(RewardGeneratorContext, trajectories_mut => trajectories: ComponentTrajectory);
budgeted!(CurriculumAnalystContext);
budgeted!(CurriculumGeneratorContext);

impl Budgeted for ScorerContext {}
impl Budgeted for ReflectorContext {}

/// The most characters of a reply a repair round sends back (the start of the
/// reply; [`Dialog::hold_budget`] shortens it further when the budget needs).
pub const REPAIR_EXCERPT: usize = 4000;

/// The fewest characters of the previous reply a repair round keeps before the
/// earlier dialogue is dropped instead.
pub const MIN_EXCERPT: usize = 300;

/// What ends an excerpt.
const EXCERPTED: &str = "\n[… the rest of this reply is left out]";

/// `text` whole when it has at most `max` characters, else its first `max`
/// characters and a line saying the rest is left out.
pub fn excerpt(text: &str, max: usize) -> String {
    if text.chars().count() <= max {
        return text.to_string();
    }
    let head: String = text.chars().take(max).collect();
    head + EXCERPTED
}

/// One call's messages as they are sent: the system text, the earlier dialogue, the
/// prompt (at `prompt_at`) and the repair rounds after it, measured as the prompt
/// budget counts (bytes of every text).
#[derive(Debug, Clone)]
pub struct Dialog {
    /// The system text.
    pub system: String,
    /// Earlier dialogue, the prompt, the repair rounds.
    pub messages: Vec<crate::vlm::Message>,
    /// Index of the prompt in `messages`.
    pub prompt_at: usize,
}

impl Dialog {
    /// Characters of the system text and every message's text.
    pub fn chars(&self) -> usize {
        self.system.len() + self.messages.iter().map(|m| m.text().len()).sum::<usize>()
    }

    /// Cuts the dialogue until it is within `budget` or nothing is left to cut: older
    /// repair rounds (the last one stays), then the previous reply down to
    /// [`MIN_EXCERPT`] characters, then the earlier dialogue before the prompt, oldest
    /// first. The prompt and the last repair request are never cut.
    pub fn hold_budget(&mut self, budget: usize) {
        use crate::vlm::{Part, Speaker};
        while self.chars() > budget {
            let after = self.messages.len() - self.prompt_at - 1;
            if after > 2 {
                self.messages
                    .drain(self.prompt_at + 1..self.prompt_at + after - 1);
                continue;
            }
            let over = self.chars() - budget;
            let reply = self.messages[self.prompt_at + 1..]
                .iter_mut()
                .rev()
                .find(|m| m.role == Speaker::Assistant)
                .filter(|m| m.text().chars().count() > MIN_EXCERPT + EXCERPTED.len());
            if let Some(m) = reply {
                let text = m.text();
                let keep = text
                    .len()
                    .saturating_sub(over + EXCERPTED.len())
                    .max(MIN_EXCERPT);
                m.parts = vec![Part::Text(excerpt(&text, keep))];
                if m.text().len() < text.len() {
                    continue;
                }
            }
            if self.prompt_at >= 2 {
                self.messages.drain(0..2);
                self.prompt_at -= 2;
                continue;
            }
            return;
        }
    }

    /// Makes the request smaller after a server refused it as over its context: the
    /// images, else the earlier dialogue, else the older repair rounds, else the
    /// previous reply down to [`MIN_EXCERPT`]. What was dropped, or `None` when
    /// nothing is left to drop.
    pub fn shrink(&mut self) -> Option<&'static str> {
        use crate::vlm::{Part, Speaker};
        if self.messages.iter().any(|m| m.image_count() > 0) {
            for m in &mut self.messages {
                m.parts.retain(|p| !matches!(p, Part::Png(_)));
            }
            return Some("its images");
        }
        if self.prompt_at > 0 {
            self.messages.drain(0..self.prompt_at);
            self.prompt_at = 0;
            return Some("the earlier dialogue");
        }
        let after = self.messages.len() - 1;
        if after > 2 {
            self.messages.drain(1..after - 1);
            return Some("the older repair rounds");
        }
        let reply = self
            .messages
            .iter_mut()
            .find(|m| m.role == Speaker::Assistant)
            .filter(|m| m.text().chars().count() > MIN_EXCERPT + EXCERPTED.len())?;
        let text = reply.text();
        reply.parts = vec![Part::Text(excerpt(&text, MIN_EXCERPT))];
        Some("most of the previous reply")
    }
}
