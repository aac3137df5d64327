//! What the agents cost, per stage and role: calls, repair rounds, calls without a
//! reply, fallbacks, the largest first prompt (characters) and the tokens the backend
//! counted. `ogr inspect` prints the table; the end-of-stage line uses [`stage_line`].

use crate::memory::{Memory, MemoryError, RunId};
use ogr_agents::Role;

/// One stage's use of one role.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct RoleUsage {
    /// Stage.
    pub stage: u32,
    /// Role (None only in [`stage_total`]'s sum).
    pub role: Option<Role>,
    /// Calls made (first asks and repair rounds).
    pub calls: u32,
    /// Repair rounds (calls after the first ask).
    pub repairs: u32,
    /// Calls the backend gave no reply to.
    pub errors: u32,
    /// Answers replaced by a fallback (the `<role>-fallback` faults).
    pub fallbacks: u32,
    /// The largest first prompt: characters of system text, earlier dialogue and prompt.
    pub max_prompt_chars: usize,
    /// Prompt tokens counted by the backend.
    pub prompt_tokens: u64,
    /// Reply tokens counted by the backend.
    pub completion_tokens: u64,
    /// Answered calls whose token counts the backend did not report (their tokens are
    /// unknown, not zero).
    pub uncounted: u32,
    /// The backends that answered (`openai:<model>`, `heuristic`, …), in the order
    /// they first did; a backend whose every call failed is not among them.
    pub backends: Vec<String>,
}

/// Every (stage, role) the run called, in stage then role order.
pub fn usage(memory: &Memory, run: RunId) -> Result<Vec<RoleUsage>, MemoryError> {
    let mut out: Vec<RoleUsage> = Vec::new();
    for c in memory.call_sizes(run)? {
        let i = entry(c.stage, c.role, &mut out);
        let u = &mut out[i];
        u.calls += 1;
        u.repairs += u32::from(c.attempt > 0);
        u.errors += u32::from(c.failed);
        if c.attempt == 0 {
            u.max_prompt_chars = u.max_prompt_chars.max(c.prompt_chars);
        }
        u.prompt_tokens += c.prompt_tokens.unwrap_or(0);
        u.completion_tokens += c.completion_tokens.unwrap_or(0);
        u.uncounted += u32::from(!c.failed && c.prompt_tokens.is_none());
        if !c.failed && !u.backends.contains(&c.backend) {
            u.backends.push(c.backend);
        }
    }
    for f in memory.faults(run)? {
        let role = f
            .kind
            .strip_suffix("-fallback")
            .and_then(|r| r.parse::<Role>().ok());
        if let Some(role) = role {
            let i = entry(f.stage, role, &mut out);
            out[i].fallbacks += 1;
        }
    }
    out.sort_by_key(|u| (u.stage, u.role));
    Ok(out)
}

/// The index of (stage, role) in `out`, added when missing.
fn entry(stage: u32, role: Role, out: &mut Vec<RoleUsage>) -> usize {
    match out
        .iter()
        .position(|u| u.stage == stage && u.role == Some(role))
    {
        Some(i) => i,
        None => {
            out.push(RoleUsage {
                stage,
                role: Some(role),
                ..RoleUsage::default()
            });
            out.len() - 1
        }
    }
}

/// The sum over the roles of `stage`.
pub fn stage_total(usage: &[RoleUsage], stage: u32) -> RoleUsage {
    usage.iter().filter(|u| u.stage == stage).fold(
        RoleUsage {
            stage,
            ..RoleUsage::default()
        },
        |mut t, u| {
            t.calls += u.calls;
            t.repairs += u.repairs;
            t.errors += u.errors;
            t.fallbacks += u.fallbacks;
            t.max_prompt_chars = t.max_prompt_chars.max(u.max_prompt_chars);
            t.prompt_tokens += u.prompt_tokens;
            t.completion_tokens += u.completion_tokens;
            t.uncounted += u.uncounted;
            for b in &u.backends {
                if !t.backends.contains(b) {
                    t.backends.push(b.clone());
                }
            }
            t
        },
    )
}

/// One line for the end of a stage: `VLM: 23 calls, 2 repairs, 1 fallback, 0 errors,
/// 41.2k prompt + 6.1k reply tokens, answered by openai:qwen2.5vl` (`tokens unknown`
/// when the backend counted none; `answered by none` when no call was answered).
pub fn stage_line(usage: &[RoleUsage], stage: u32) -> String {
    let t = stage_total(usage, stage);
    format!(
        "VLM: {} calls, {} repairs, {} fallbacks, {} errors, {}, answered by {}",
        t.calls,
        t.repairs,
        t.fallbacks,
        t.errors,
        t.tokens(),
        t.answered_by()
    )
}

impl RoleUsage {
    /// `41.2k prompt + 6.1k reply tokens`; `tokens unknown (not reported by the
    /// backend)` when no answered call was counted; with `(N call(s) not counted)` when
    /// some were not.
    pub fn tokens(&self) -> String {
        let answered = self.calls - self.errors;
        if self.uncounted > 0 && self.uncounted >= answered {
            return "tokens unknown (not reported by the backend)".into();
        }
        let mut s = format!(
            "{} prompt + {} reply tokens",
            thousands(self.prompt_tokens),
            thousands(self.completion_tokens)
        );
        if self.uncounted > 0 {
            s.push_str(&format!(" ({} call(s) not counted)", self.uncounted));
        }
        s
    }

    /// The backends that answered, joined (`none` when no call was answered).
    pub fn answered_by(&self) -> String {
        if self.backends.is_empty() {
            "none".into()
        } else {
            self.backends.join(", ")
        }
    }

    /// A token count for a table cell: the number, or `unknown` when no answered call
    /// was counted.
    fn cell(&self, n: u64) -> String {
        if self.uncounted > 0 && self.uncounted >= self.calls - self.errors {
            "unknown".into()
        } else {
            n.to_string()
        }
    }
}

/// The per-stage, per-role table (markdown).
pub fn table(usage: &[RoleUsage]) -> String {
    let mut s = String::from(
        "| stage | role | answered by | calls | repairs | errors | fallbacks | largest prompt (chars) | prompt tokens | reply tokens |\n|---|---|---|---|---|---|---|---|---|---|\n",
    );
    for u in usage {
        s.push_str(&format!(
            "| {} | {} | {} | {} | {} | {} | {} | {} | {} | {} |\n",
            u.stage,
            u.role.map_or("all", Role::name),
            u.answered_by(),
            u.calls,
            u.repairs,
            u.errors,
            u.fallbacks,
            u.max_prompt_chars,
            u.cell(u.prompt_tokens),
            u.cell(u.completion_tokens)
        ));
    }
    s
}

fn thousands(n: u64) -> String {
    if n >= 1000 {
        format!("{:.1}k", n as f64 / 1000.0)
    } else {
        n.to_string()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tokens_a_backend_did_not_count_are_unknown_not_zero() {
        let u = |uncounted, prompt_tokens| RoleUsage {
            calls: 3,
            errors: 1,
            uncounted,
            prompt_tokens,
            completion_tokens: prompt_tokens / 10,
            ..RoleUsage::default()
        };
        assert_eq!(
            u(2, 0).tokens(),
            "tokens unknown (not reported by the backend)"
        );
        assert_eq!(table(&[u(2, 0)]).matches("| unknown").count(), 2);
        assert_eq!(u(0, 4200).tokens(), "4.2k prompt + 420 reply tokens");
        assert_eq!(
            u(1, 4200).tokens(),
            "4.2k prompt + 420 reply tokens (1 call(s) not counted)"
        );
    }
}
