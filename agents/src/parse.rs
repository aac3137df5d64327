//! Parsers shared by every backend: pull the fenced code or JSON out of a reply and
//! check it. They never panic; a garbled reply gives a [`ParseError`] that says what
//! was wrong, phrased so it can be sent back to the model in a repair round.

use crate::context::{CurriculumAnalysis, Plan, RewardAnalysis};
use crate::tasks::{Curriculum, TaskWeight};
use ogr_sim::{Scenario, Task};
use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};

/// Why a reply could not be used.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ParseError {
    /// No fenced block of the wanted language.
    #[error("the reply has no ```{lang} code block")]
    NoBlock {
        /// The language wanted.
        lang: String,
    },
    /// More than one candidate block, so which one is meant is ambiguous.
    #[error("the reply has {count} ```{lang} code blocks; send exactly one")]
    MultipleBlocks {
        /// The language.
        lang: String,
        /// How many were found.
        count: usize,
    },
    /// A code fence opened and never closed.
    #[error("a ``` code fence opened on line {line} is never closed")]
    Unclosed {
        /// 1-based line of the opening fence.
        line: usize,
    },
    /// No JSON object anywhere in the reply.
    #[error("the reply contains no JSON object")]
    NoJson,
    /// The JSON does not parse.
    #[error("the JSON does not parse: {message}")]
    BadJson {
        /// serde_json's message (with line and column).
        message: String,
    },
    /// The JSON parses but has the wrong fields or types.
    #[error("the JSON does not have the expected shape: {message}")]
    WrongShape {
        /// serde_json's message naming the field.
        message: String,
    },
    /// A value is out of range or otherwise unusable.
    #[error("`{field}`: {message}")]
    Invalid {
        /// The field.
        field: String,
        /// What is wrong with it.
        message: String,
    },
}

/// A fenced code block of a reply.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct CodeBlock {
    /// The info string's first word, lower-cased ("rhai", "json", "" when none).
    pub lang: String,
    /// The rest of the info string ("context" in ```` ```json context ````).
    pub tag: String,
    /// The text between the fences.
    pub body: String,
}

/// Every fenced block of `text`, in order. A fence is a line starting with three or
/// more backticks; an unclosed one is an error.
pub fn code_blocks(text: &str) -> Result<Vec<CodeBlock>, ParseError> {
    let mut out = Vec::new();
    let mut open: Option<(usize, usize, String, String, Vec<&str>)> = None;
    for (i, line) in text.lines().enumerate() {
        let trimmed = line.trim_start();
        let ticks = trimmed.chars().take_while(|&c| c == '`').count();
        match &mut open {
            None if ticks >= 3 => {
                let info = trimmed[ticks..].trim();
                let mut words = info.splitn(2, char::is_whitespace);
                let lang = words.next().unwrap_or("").to_ascii_lowercase();
                let tag = words.next().unwrap_or("").trim().to_string();
                open = Some((i + 1, ticks, lang, tag, Vec::new()));
            }
            None => {}
            Some((_, n, _, _, body)) => {
                if ticks >= *n && trimmed[ticks..].trim().is_empty() {
                    let (_, _, lang, tag, body) = open.take().unwrap_or_default();
                    out.push(CodeBlock {
                        lang,
                        tag,
                        body: body.join("\n"),
                    });
                } else {
                    body.push(line);
                }
            }
        }
    }
    if let Some((line, ..)) = open {
        return Err(ParseError::Unclosed { line });
    }
    Ok(out)
}

/// The reward script of a generator's reply: the one ```rhai block (a lone ```rust
/// or unlabelled block defining `fn reward` is accepted too, as models often mislabel).
pub fn extract_rhai(text: &str) -> Result<String, ParseError> {
    let blocks = code_blocks(text)?;
    let rhai: Vec<&CodeBlock> = blocks.iter().filter(|b| b.lang == "rhai").collect();
    let chosen: Vec<&CodeBlock> = if rhai.is_empty() {
        blocks
            .iter()
            .filter(|b| {
                matches!(b.lang.as_str(), "" | "rust" | "rs" | "js") && b.body.contains("fn reward")
            })
            .collect()
    } else {
        rhai
    };
    match chosen.len() {
        0 => Err(ParseError::NoBlock {
            lang: "rhai".into(),
        }),
        1 => Ok(chosen[0].body.trim().to_string() + "\n"),
        n => Err(ParseError::MultipleBlocks {
            lang: "rhai".into(),
            count: n,
        }),
    }
}

/// The JSON object of a reply: the one ```json block; else the whole reply when it is
/// bare JSON (as servers return under `response_format`); else the span from the first
/// `{` to the last `}`.
pub fn extract_json(text: &str) -> Result<serde_json::Value, ParseError> {
    let blocks = code_blocks(text)?;
    let json: Vec<&CodeBlock> = blocks.iter().filter(|b| b.lang == "json").collect();
    let candidate = match json.len() {
        1 => json[0].body.clone(),
        0 => {
            let t = text.trim();
            if t.starts_with('{') || t.starts_with('[') {
                t.to_string()
            } else {
                match (t.find('{'), t.rfind('}')) {
                    (Some(a), Some(b)) if a < b => t[a..=b].to_string(),
                    _ => return Err(ParseError::NoJson),
                }
            }
        }
        n => {
            return Err(ParseError::MultipleBlocks {
                lang: "json".into(),
                count: n,
            })
        }
    };
    let value: serde_json::Value =
        serde_json::from_str(candidate.trim()).map_err(|e| ParseError::BadJson {
            message: e.to_string(),
        })?;
    if !value.is_object() {
        let what = match &value {
            serde_json::Value::Array(a) => format!("an array of {} item(s)", a.len()),
            _ => "not an object".into(),
        };
        return Err(ParseError::WrongShape {
            message: format!(
                "the JSON is {what}; expected one JSON object {{...}} with the fields asked for"
            ),
        });
    }
    Ok(value)
}

fn typed<T: DeserializeOwned>(text: &str) -> Result<T, ParseError> {
    let value = extract_json(text)?;
    serde_json::from_value(value).map_err(|e| ParseError::WrongShape {
        message: e.to_string(),
    })
}

fn non_empty(field: &str, s: &str) -> Result<(), ParseError> {
    if s.trim().is_empty() {
        return Err(ParseError::Invalid {
            field: field.into(),
            message: "is empty".into(),
        });
    }
    Ok(())
}

/// The range a plan's reward-change factor must lie in.
pub const PLAN_FACTOR_RANGE: std::ops::RangeInclusive<f64> = 0.25..=4.0;

/// Parse_O: the orchestrator's plan over `scenario`'s task set: non-empty objectives;
/// reward changes that name identifiers with a factor in [`PLAN_FACTOR_RANGE`], each
/// term once; focus tasks of the task set.
pub fn parse_plan(text: &str, scenario: Scenario) -> Result<Plan, ParseError> {
    let plan: Plan = typed(text)?;
    non_empty("reward_objective", &plan.reward_objective)?;
    non_empty("curriculum_objective", &plan.curriculum_objective)?;
    check_plan_directives(&plan, scenario)?;
    Ok(plan)
}

/// The checks of a plan's directives (its reward changes and focus tasks).
fn check_plan_directives(plan: &Plan, scenario: Scenario) -> Result<(), ParseError> {
    for (i, c) in plan.reward_changes.iter().enumerate() {
        if !ogr_sandbox::registry::is_identifier(&c.term) {
            return Err(ParseError::Invalid {
                field: format!("reward_changes[{i}].term"),
                message: format!("`{}` is not an identifier", c.term),
            });
        }
        if plan.reward_changes[..i].iter().any(|d| d.term == c.term) {
            return Err(ParseError::Invalid {
                field: format!("reward_changes[{i}].term"),
                message: format!("`{}` is listed twice", c.term),
            });
        }
        if !(c.factor.is_finite() && PLAN_FACTOR_RANGE.contains(&c.factor)) {
            return Err(ParseError::Invalid {
                field: format!("reward_changes[{i}].factor"),
                message: format!(
                    "{} is outside [{}, {}]",
                    c.factor,
                    PLAN_FACTOR_RANGE.start(),
                    PLAN_FACTOR_RANGE.end()
                ),
            });
        }
    }
    for (i, t) in plan.focus_tasks.iter().enumerate() {
        task_of(scenario, t).map_err(|message| ParseError::Invalid {
            field: format!("focus_tasks[{i}]"),
            message,
        })?;
    }
    Ok(())
}

/// The kinds a reward term may be.
pub const TERM_KINDS: [&str; 2] = ["dense", "terminal"];

/// The reward analyst's blueprint: at least one term, each `dense` or `terminal`, identifiers as names, finite
/// ranges with min ≤ max, emphasis in [0, 10].
pub fn parse_reward_analysis(text: &str) -> Result<RewardAnalysis, ParseError> {
    let mut a: RewardAnalysis = typed(text)?;
    for (i, t) in a.terms.iter_mut().enumerate() {
        let kind = t.kind.trim().to_ascii_lowercase();
        if !TERM_KINDS.contains(&kind.as_str()) {
            return Err(ParseError::Invalid {
                field: format!("terms[{i}].kind"),
                message: format!(
                    "`{}` is not a kind of term: expected \"dense\" (paid every step) or \"terminal\" (paid once, at the episode's end)",
                    t.kind
                ),
            });
        }
        t.kind = kind;
    }
    if a.terms.is_empty() {
        return Err(ParseError::Invalid {
            field: "terms".into(),
            message: "lists no reward term".into(),
        });
    }
    for (i, t) in a.terms.iter().enumerate() {
        if !ogr_sandbox::registry::is_identifier(&t.name) {
            return Err(ParseError::Invalid {
                field: format!("terms[{i}].name"),
                message: format!("`{}` is not an identifier", t.name),
            });
        }
        if !(t.range[0].is_finite() && t.range[1].is_finite() && t.range[0] <= t.range[1]) {
            return Err(ParseError::Invalid {
                field: format!("terms[{i}].range"),
                message: "must be two finite numbers [min, max] with min <= max".into(),
            });
        }
        if !(0.0..=10.0).contains(&t.emphasis) {
            return Err(ParseError::Invalid {
                field: format!("terms[{i}].emphasis"),
                message: format!("{} is outside [0, 10]", t.emphasis),
            });
        }
    }
    Ok(a)
}

/// The curriculum analyst's assessment.
pub fn parse_curriculum_analysis(
    text: &str,
    scenario: Scenario,
) -> Result<CurriculumAnalysis, ParseError> {
    let a: CurriculumAnalysis = typed(text)?;
    for (i, t) in a.focus_tasks.iter().enumerate() {
        task_of(scenario, t).map_err(|message| ParseError::Invalid {
            field: format!("focus_tasks[{i}]"),
            message,
        })?;
    }
    Ok(a)
}

fn task_of(scenario: Scenario, s: &str) -> Result<Task, String> {
    let task: Task = s.parse().map_err(|e: ogr_sim::SimError| e.to_string())?;
    scenario.check_task(&task).map_err(|e| e.to_string())?;
    Ok(task)
}

#[derive(Deserialize)]
struct CurriculumReply {
    tasks: Vec<ReplyTaskWeight>,
}

/// A task weight as a model wrote it: the task still text, checked against the
/// scenario with the field named.
#[derive(Deserialize)]
struct ReplyTaskWeight {
    task: String,
    weight: f64,
}

/// Parse_C: a curriculum over `scenario`'s task set. Every task must belong to it,
/// appear once, and carry a finite non-negative weight; the weights must not all be 0.
pub fn parse_curriculum(text: &str, scenario: Scenario) -> Result<Curriculum, ParseError> {
    let reply: CurriculumReply = typed(text)?;
    if reply.tasks.is_empty() {
        return Err(ParseError::Invalid {
            field: "tasks".into(),
            message: "is empty".into(),
        });
    }
    let mut seen = Vec::new();
    let mut total = 0.0;
    let mut tasks = Vec::new();
    for (i, tw) in reply.tasks.iter().enumerate() {
        let task = task_of(scenario, &tw.task).map_err(|message| ParseError::Invalid {
            field: format!("tasks[{i}].task"),
            message,
        })?;
        if seen.contains(&task) {
            return Err(ParseError::Invalid {
                field: format!("tasks[{i}].task"),
                message: format!("{task} is listed twice"),
            });
        }
        seen.push(task);
        if !(tw.weight.is_finite() && tw.weight >= 0.0) {
            return Err(ParseError::Invalid {
                field: format!("tasks[{i}].weight"),
                message: format!("{} is not a finite non-negative number", tw.weight),
            });
        }
        total += tw.weight;
        tasks.push(TaskWeight {
            task,
            weight: tw.weight,
        });
    }
    if total <= 0.0 {
        return Err(ParseError::Invalid {
            field: "tasks".into(),
            message: "all weights are 0".into(),
        });
    }
    for t in &mut tasks {
        t.weight /= total;
    }
    Ok(Curriculum { tasks })
}

/// Parse_S: a behaviour score of one clip.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Score {
    /// 0 (dangerous or useless) to 10 (safe, efficient, smooth).
    pub score: f64,
    /// Why.
    pub reasons: Vec<String>,
}

/// Parses a score in [0, 10].
pub fn parse_score(text: &str) -> Result<Score, ParseError> {
    let s: Score = typed(text)?;
    if !(s.score.is_finite() && (0.0..=10.0).contains(&s.score)) {
        return Err(ParseError::Invalid {
            field: "score".into(),
            message: format!("{} is outside [0, 10]", s.score),
        });
    }
    Ok(s)
}

/// Parse_R: the reflection agent's choice.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Reflection {
    /// The id of the chosen branch (as the prompt lists it).
    pub chosen: u32,
    /// Why.
    pub reasons: Vec<String>,
    /// Why that branch, in one sentence.
    #[serde(default)]
    pub why: String,
}

/// Parses a choice among the branches `offered` (their ids, as the prompt lists them):
/// an id not offered is an error that lists the valid ones.
pub fn parse_reflection(text: &str, offered: &[u32]) -> Result<Reflection, ParseError> {
    let r: Reflection = typed(text)?;
    if !offered.contains(&r.chosen) {
        let ids: Vec<String> = offered.iter().map(u32::to_string).collect();
        return Err(ParseError::Invalid {
            field: "chosen".into(),
            message: if offered.is_empty() {
                format!("branch {} was not offered: no branch is", r.chosen)
            } else {
                format!(
                    "branch {} was not offered; answer with one of the branch ids {}",
                    r.chosen,
                    ids.join(", ")
                )
            },
        });
    }
    Ok(r)
}

/// A new observation variable a generator asks for.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct VariableProposal {
    /// Name it would be read by.
    pub name: String,
    /// "float", "int" or "bool".
    #[serde(rename = "type", default)]
    pub ty: Option<String>,
    /// Unit.
    #[serde(default)]
    pub unit: Option<String>,
    /// Meaning.
    #[serde(default)]
    pub meaning: Option<String>,
    /// How the host could compute it.
    #[serde(default)]
    pub compute: Option<String>,
}

#[derive(Deserialize)]
struct ProposalBlock {
    #[serde(default)]
    new_variables: Vec<VariableProposal>,
}

/// The ```json block of a reward reply: `{"new_variables": [...]}`; a bare array of
/// proposals (objects with a `name`) is read as that list; anything else (an array of
/// examples, a number) is refused with what the block must be.
fn proposal_block(body: &str) -> Result<ProposalBlock, ParseError> {
    const WANTED: &str = "the one ```json block a reward reply may hold is an object {\"new_variables\": [{\"name\": …, \"type\": …, \"unit\": …, \"meaning\": …}]}; leave examples and other JSON out";
    let value: serde_json::Value = serde_json::from_str(body).map_err(|e| ParseError::BadJson {
        message: format!("new_variables block: {e}"),
    })?;
    let value = match value {
        serde_json::Value::Array(items)
            if !items.is_empty()
                && items
                    .iter()
                    .all(|i| i.get("name").is_some_and(|n| n.is_string())) =>
        {
            serde_json::json!({ "new_variables": items })
        }
        serde_json::Value::Array(items) => {
            return Err(ParseError::WrongShape {
                message: format!(
                    "the ```json block is an array of {} item(s), not an object: {WANTED}",
                    items.len()
                ),
            })
        }
        v if !v.is_object() => {
            return Err(ParseError::WrongShape {
                message: format!("the ```json block is not an object: {WANTED}"),
            })
        }
        v => v,
    };
    serde_json::from_value(value).map_err(|e| ParseError::WrongShape {
        message: format!("new_variables block: {e}; {WANTED}"),
    })
}

/// A reward generator's reply: the script and the variables it proposes, from a
/// ```json block `{"new_variables": [...]}` and from `// @var name: type [unit] meaning`
/// comments in the script.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RewardReply {
    /// The Rhai script text.
    pub script: String,
    /// Proposed new variables.
    pub proposals: Vec<VariableProposal>,
}

/// Parse_R for rewards: the fenced script and any proposals (a malformed proposal
/// block is an error; a missing one is fine).
pub fn parse_reward_reply(text: &str) -> Result<RewardReply, ParseError> {
    let script = extract_rhai(text)?;
    let mut proposals: Vec<VariableProposal> = Vec::new();
    let blocks = code_blocks(text)?;
    let json: Vec<&CodeBlock> = blocks.iter().filter(|b| b.lang == "json").collect();
    if json.len() > 1 {
        return Err(ParseError::MultipleBlocks {
            lang: "json".into(),
            count: json.len(),
        });
    }
    if let Some(b) = json.first() {
        let block = proposal_block(b.body.trim())?;
        for (i, p) in block.new_variables.iter().enumerate() {
            if !ogr_sandbox::registry::is_identifier(&p.name) {
                return Err(ParseError::Invalid {
                    field: format!("new_variables[{i}].name"),
                    message: format!("`{}` is not an identifier", p.name),
                });
            }
        }
        proposals.extend(block.new_variables);
    }
    for (name, p) in ogr_sandbox::review::proposals(&script) {
        if let Some(existing) = proposals.iter_mut().find(|q| q.name == name) {
            existing.ty = existing.ty.take().or(p.ty);
            existing.unit = existing.unit.take().or(p.unit);
            existing.meaning = existing.meaning.take().or(p.meaning);
        } else {
            proposals.push(VariableProposal {
                name,
                ty: p.ty,
                unit: p.unit,
                meaning: p.meaning,
                compute: None,
            });
        }
    }
    Ok(RewardReply { script, proposals })
}

/// JSON schemas of the structured replies, for `response_format`.
pub mod schema {
    use serde_json::{json, Value};

    /// Plan: objectives, diagnosis, reward changes, pace and focus tasks.
    pub fn plan() -> Value {
        json!({"type": "object", "required": ["reward_objective", "curriculum_objective", "diagnosis", "reward_changes", "pace", "focus_tasks"],
            "properties": {"reward_objective": {"type": "string"}, "curriculum_objective": {"type": "string"},
                "diagnosis": {"type": "string"},
                "reward_changes": {"type": "array", "items": {"type": "object", "required": ["term", "factor"],
                    "properties": {"term": {"type": "string"}, "factor": {"type": "number", "minimum": 0.25, "maximum": 4}}}},
                "pace": {"type": "string", "enum": ["advance", "hold", "retreat"]},
                "focus_tasks": {"type": "array", "items": {"type": "string"}}}})
    }
    /// Reward analysis: diagnosis + terms.
    pub fn reward_analysis() -> Value {
        json!({"type": "object", "required": ["diagnosis", "terms"], "properties": {
            "diagnosis": {"type": "string"}, "serves_plan": {"type": "string"},
            "terms": {"type": "array", "items": {"type": "object",
                "required": ["name", "meaning", "kind", "range", "emphasis"],
                "properties": {"name": {"type": "string"}, "meaning": {"type": "string"},
                    "kind": {"type": "string", "enum": ["dense", "terminal"]},
                    "range": {"type": "array", "items": {"type": "number"}, "minItems": 2, "maxItems": 2},
                    "emphasis": {"type": "number", "minimum": 0, "maximum": 10}}}}}})
    }
    /// Curriculum analysis: assessment, verdict, focus tasks.
    pub fn curriculum_analysis() -> Value {
        json!({"type": "object", "required": ["assessment", "verdict", "focus_tasks"], "properties": {
            "assessment": {"type": "string"}, "serves_plan": {"type": "string"},
            "verdict": {"type": "string", "enum": ["advance", "hold", "retreat"]},
            "focus_tasks": {"type": "array", "items": {"type": "string"}}}})
    }
    /// Curriculum: task weights over t_ij.
    pub fn curriculum() -> Value {
        json!({"type": "object", "required": ["tasks"], "properties": {
            "tasks": {"type": "array", "minItems": 1, "items": {"type": "object", "required": ["task", "weight"],
                "properties": {"task": {"type": "string"}, "weight": {"type": "number", "minimum": 0}}}}}})
    }
    /// Score: 0–10 with reasons.
    pub fn score() -> Value {
        json!({"type": "object", "required": ["score", "reasons"], "properties": {
            "score": {"type": "number", "minimum": 0, "maximum": 10},
            "reasons": {"type": "array", "items": {"type": "string"}}}})
    }
    /// Reflection: the chosen branch's id with reasons and a one-sentence why.
    pub fn reflection() -> Value {
        json!({"type": "object", "required": ["chosen", "reasons", "why"], "properties": {
            "chosen": {"type": "integer", "minimum": 0}, "why": {"type": "string"},
            "reasons": {"type": "array", "items": {"type": "string"}}}})
    }
}
