//! Prompt templates, one minijinja file per role (`prompts/<role>.j2`), embedded in
//! the binary and overridable from a directory. Each template has a `system` block
//! (role assignment) and a `user` block (context injection and memory integration);
//! every user prompt ends with the role's context as a ```` ```json context ```` block,
//! the numbers a model — or the heuristic backend — works from.

use crate::vlm::Role;
use minijinja::{Environment, UndefinedBehavior};
use serde::Serialize;
use std::path::Path;

/// The embedded templates, by role.
pub const EMBEDDED: [(Role, &str); 7] = [
    (
        Role::Orchestrator,
        include_str!("../../prompts/orchestrator.j2"),
    ),
    (
        Role::RewardAnalyst,
        include_str!("../../prompts/reward-analyst.j2"),
    ),
    (
        Role::CurriculumAnalyst,
        include_str!("../../prompts/curriculum-analyst.j2"),
    ),
    (
        Role::RewardGenerator,
        include_str!("../../prompts/reward-generator.j2"),
    ),
    (
        Role::CurriculumGenerator,
        include_str!("../../prompts/curriculum-generator.j2"),
    ),
    (Role::Scorer, include_str!("../../prompts/scorer.j2")),
    (Role::Reflector, include_str!("../../prompts/reflector.j2")),
];

/// The tag of the data block every user prompt ends with.
pub const CONTEXT_TAG: &str = "context";

/// The tag of the data block a repair request ends with (`{"error": ..., "missing": [...]}`).
pub const REPAIR_TAG: &str = "repair";

/// A template that does not load or render.
#[derive(Debug, thiserror::Error)]
pub enum PromptError {
    /// An override file could not be read.
    #[error("{}: {source}", path.display())]
    Read {
        /// The file.
        path: std::path::PathBuf,
        /// What failed.
        #[source]
        source: std::io::Error,
    },
    /// A template has a syntax error or failed to render (undefined variable, ...).
    #[error("prompt template {name}: {message}")]
    Template {
        /// The template name (`<role>.j2`).
        name: String,
        /// minijinja's message, with the line.
        message: String,
    },
}

/// The system and user text of one prompt.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RenderedPrompt {
    /// Role assignment.
    pub system: String,
    /// Context and task.
    pub user: String,
}

/// The loaded templates.
pub struct Prompts {
    env: Environment<'static>,
}

impl std::fmt::Debug for Prompts {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Prompts").finish_non_exhaustive()
    }
}

fn template_name(role: Role) -> String {
    format!("{}.j2", role.name())
}

impl Prompts {
    /// The templates built into the binary.
    pub fn embedded() -> Self {
        Self::build(EMBEDDED.iter().map(|(r, s)| (*r, s.to_string())))
            .expect("embedded templates are tested to parse")
    }

    /// The embedded templates, with any `<role>.j2` found in `dir` replacing its own.
    pub fn with_overrides(dir: &Path) -> Result<Self, PromptError> {
        let mut sources = Vec::new();
        for (role, text) in EMBEDDED {
            let path = dir.join(template_name(role));
            let text = if path.exists() {
                std::fs::read_to_string(&path).map_err(|source| PromptError::Read {
                    path: path.clone(),
                    source,
                })?
            } else {
                text.to_string()
            };
            sources.push((role, text));
        }
        Self::build(sources)
    }

    fn build(sources: impl IntoIterator<Item = (Role, String)>) -> Result<Self, PromptError> {
        let mut env = Environment::new();
        env.set_undefined_behavior(UndefinedBehavior::Strict);
        env.set_trim_blocks(true);
        env.set_lstrip_blocks(true);
        for (role, text) in sources {
            let name = template_name(role);
            for block in ["system", "user"] {
                if !text.contains(&format!("block {block} "))
                    && !text.contains(&format!("block {block}%"))
                {
                    return Err(PromptError::Template {
                        name,
                        message: format!("has no {{% block {block} %}}"),
                    });
                }
            }
            env.add_template_owned(name.clone(), text)
                .map_err(|e| PromptError::Template {
                    name,
                    message: describe(&e),
                })?;
        }
        Ok(Self { env })
    }

    /// Renders `role`'s template with `ctx` (its fields, plus `data`: `ctx` as JSON).
    /// What the prompt shows whole is not repeated, escaped, in `data`: the `dialogue`
    /// (sent as earlier messages) and any multi-line text field the template printed
    /// verbatim (the reward used last stage, in its ```` ```rhai ```` block).
    pub fn render<C: Serialize>(&self, role: Role, ctx: &C) -> Result<RenderedPrompt, PromptError> {
        let name = template_name(role);
        let mut value = serde_json::to_value(ctx).map_err(|e| PromptError::Template {
            name: name.clone(),
            message: e.to_string(),
        })?;
        tidy(&mut value);
        let mut shown = vec!["dialogue".to_string()];
        let first = self.render_with(&name, &value, &shown)?;
        if let serde_json::Value::Object(map) = &value {
            for (k, v) in map {
                if v.as_str()
                    .is_some_and(|t| t.contains('\n') && first.user.contains(t))
                {
                    shown.push(k.clone());
                }
            }
        }
        if shown.len() == 1 {
            return Ok(first);
        }
        self.render_with(&name, &value, &shown)
    }

    /// Renders template `name` with `value` and `data` (value without the `omit` fields).
    fn render_with(
        &self,
        name: &str,
        value: &serde_json::Value,
        omit: &[String],
    ) -> Result<RenderedPrompt, PromptError> {
        let err = |e: minijinja::Error| PromptError::Template {
            name: name.to_string(),
            message: describe(&e),
        };
        let mut data_value = value.clone();
        if let serde_json::Value::Object(map) = &mut data_value {
            for k in omit {
                map.remove(k);
            }
        }
        let data = serde_json::to_string(&data_value).unwrap_or_default();
        let mut value = value.clone();
        if let serde_json::Value::Object(map) = &mut value {
            map.insert("data".into(), serde_json::Value::String(data));
        }
        let template = self.env.get_template(name).map_err(err)?;
        let mut captured = template.render_captured(&value).map_err(err)?;
        let (system, user) = captured
            .with_state_mut(|state| (state.render_block("system"), state.render_block("user")));
        let system = system.map_err(err)?.trim().to_string();
        let user = user.map_err(err)?.trim().to_string() + "\n";
        Ok(RenderedPrompt { system, user })
    }
}

fn describe(e: &minijinja::Error) -> String {
    let mut s = e.to_string();
    if let Some(line) = e.line() {
        s.push_str(&format!(" (line {line})"));
    }
    let mut src = std::error::Error::source(e);
    while let Some(inner) = src {
        s.push_str(&format!(": {inner}"));
        src = inner.source();
    }
    s
}

/// Rounds every float to 4 decimals (and whole floats to integers) so prompts carry
/// `28.8`, not `28.799999999999997`.
fn tidy(v: &mut serde_json::Value) {
    match v {
        serde_json::Value::Number(n) if n.is_f64() => {
            if let Some(x) = n.as_f64() {
                let r = (x * 10_000.0).round() / 10_000.0;
                *v = if r.fract() == 0.0 && r.abs() < 9.0e15 {
                    serde_json::Value::from(r as i64)
                } else {
                    serde_json::Number::from_f64(r)
                        .map_or(serde_json::Value::Null, serde_json::Value::Number)
                };
            }
        }
        serde_json::Value::Array(a) => a.iter_mut().for_each(tidy),
        serde_json::Value::Object(o) => o.values_mut().for_each(tidy),
        _ => {}
    }
}
