//! The seven roles: render the role's template with its context, call the VLM, parse
//! the reply, and on a parse or compile failure send the problem back for a bounded
//! repair round. Every call made is returned (as [`Exchange`]s) for the memory store,
//! on success and on failure alike.

use crate::budget::{
    dialogue_chars, excerpt, Budgeted, Dialog, PerRole, DEFAULT_MAX_TOKENS, DEFAULT_PROMPT_CHARS,
    REPAIR_EXCERPT,
};
use crate::context::*;
use crate::parse::{self, Reflection, RewardReply, Score, VariableProposal};
use crate::prompts::{PromptError, Prompts, RenderedPrompt, REPAIR_TAG};
use crate::tasks::Curriculum;
use crate::vlm::{
    CallKey, Message, Part, Role, Sampling, Speaker, Vlm, VlmError, VlmRequest, VlmResponse,
};
use ogr_sandbox::review::Proposal;
use ogr_sandbox::{
    check_and_compile_on, Limits, ObsRead, Registry, ReviewRequest, ReviewStore, RewardProgram,
    ScriptSource, Trial,
};
use ogr_sim::Scenario;
use serde::Serialize;

/// Settings shared by every role.
#[derive(Debug, Clone, PartialEq)]
pub struct AgentSettings {
    /// Repair rounds after a reply that does not parse or compile (paper setting: 2).
    pub repair_rounds: u32,
    /// Sampling temperature.
    pub temperature: f64,
    /// Most tokens per reply, by role.
    pub max_tokens: PerRole<u32>,
    /// Most characters per prompt (system, prompt and earlier dialogue), by role: the
    /// context is cut in [`crate::budget::CUT_ORDER`] to fit.
    pub prompt_chars: PerRole<usize>,
    /// Whether to attach the JSON schemas of structured roles to their requests (a
    /// backend sends them only where configured to).
    pub send_schema: bool,
}

impl Default for AgentSettings {
    fn default() -> Self {
        Self {
            repair_rounds: 2,
            temperature: 0.7,
            max_tokens: PerRole::uniform(DEFAULT_MAX_TOKENS),
            prompt_chars: PerRole::uniform(DEFAULT_PROMPT_CHARS),
            send_schema: false,
        }
    }
}

/// Where and how a role is called this time.
#[derive(Debug, Clone, Copy)]
pub struct Call<'i> {
    /// Stage, branch and item; the attempt field is set by the repair loop.
    pub key: CallKey,
    /// Sampling seed (N_G samples use different seeds).
    pub seed: u64,
    /// PNG frames to show (sampled clips; empty on the first stage).
    pub images: &'i [Vec<u8>],
}

impl Call<'static> {
    /// A call without images.
    pub fn text(stage: u32, branch: u32, seed: u64) -> Self {
        Self {
            key: CallKey {
                stage,
                branch,
                attempt: 0,
                item: 0,
            },
            seed,
            images: &[],
        }
    }
}

/// One VLM call and what came of it.
#[derive(Debug, Clone)]
pub struct Exchange {
    /// The request sent.
    pub request: VlmRequest,
    /// The reply, or why there was none.
    pub reply: Result<VlmResponse, VlmError>,
    /// Why the reply was not used (None when it was).
    pub problem: Option<String>,
    /// The backend's name.
    pub backend: String,
}

/// A parsed answer and the calls it took.
#[derive(Debug, Clone)]
pub struct Answer<T> {
    /// The parsed, checked value.
    pub value: T,
    /// Every call made, in order (the last one gave `value`).
    pub exchanges: Vec<Exchange>,
}

/// What went wrong.
#[derive(Debug, thiserror::Error)]
pub enum AgentErrorKind {
    /// The template failed to render.
    #[error(transparent)]
    Prompt(#[from] PromptError),
    /// The backend gave no reply.
    #[error(transparent)]
    Vlm(VlmError),
    /// Replies kept failing to parse or compile after every repair round.
    #[error("no usable reply after {attempts} attempt(s); last problem: {problem}")]
    Unusable {
        /// Calls made.
        attempts: u32,
        /// The last reply's problem.
        problem: String,
    },
    /// The smallest prompt the role can send (its context cut as far as it goes) is
    /// over the role's prompt budget: nothing was sent.
    #[error("the smallest prompt is {needed} characters, over the budget of {budget} ([vlm.prompt_chars]); nothing was sent: raise the budget to at least {needed} (and the server's context with it)")]
    OverBudget {
        /// Characters of the smallest prompt.
        needed: usize,
        /// The role's budget.
        budget: usize,
    },
    /// Replies compiled, but a [`RewardJudge`] rejected the last one after every repair
    /// round (the caller fails the branch rather than reuse an older reward).
    #[error(
        "the reward judge rejected every reply ({attempts} attempt(s)); last verdict: {problem}"
    )]
    Rejected {
        /// Calls made.
        attempts: u32,
        /// The last verdict.
        problem: String,
    },
}

/// A judge's reason to send a compiled reward back: a text for the generator (with the
/// evidence) and data for the repair block's `judge` field.
#[derive(Debug, Clone, PartialEq)]
pub struct Rejection {
    /// What is wrong, with the evidence (e.g. a table of returns by outcome).
    pub problem: String,
    /// The same as data (e.g. `{"violations": [{"better": "timeout", "worse": "stopped"}]}`).
    pub data: serde_json::Value,
}

/// A check a generated reward must pass once it compiles and evaluates, before it may
/// train a branch (the engine's outcome-ordering audit is one). A rejected reward goes
/// back to the generator as a repair round.
pub trait RewardJudge: Sync {
    /// `Ok` to accept `program`, or why not.
    fn judge(&self, program: &mut RewardProgram) -> Result<(), Rejection>;

    /// Recorded frames a new script is checked on before it is judged (see
    /// `ogr_sandbox::check_on`); `None`: the registry's defaults alone.
    fn trial(&self) -> Option<&Trial> {
        None
    }
}

/// A judge that accepts every reward.
#[derive(Debug, Default, Clone, Copy)]
pub struct AcceptAll;

impl RewardJudge for AcceptAll {
    fn judge(&self, _: &mut RewardProgram) -> Result<(), Rejection> {
        Ok(())
    }
}

/// A role that could not produce a usable answer: the caller falls back (e.g. keeps
/// the previous reward) and records `exchanges`.
#[derive(Debug, thiserror::Error)]
#[error("{role} at {key}: {kind}")]
pub struct AgentError {
    /// The role.
    pub role: Role,
    /// The call's key (attempt 0).
    pub key: CallKey,
    /// What went wrong.
    pub kind: AgentErrorKind,
    /// Every call made.
    pub exchanges: Vec<Exchange>,
}

/// A variable a generated reward asked for that the registry lacks: becomes a review
/// request ([`file_reviews`]).
#[derive(Debug, Clone, PartialEq)]
pub struct ReviewDraft {
    /// The variable.
    pub variable: String,
    /// Proposed type, unit and meaning.
    pub proposal: Proposal,
    /// How to compute it, when the generator said.
    pub compute: Option<String>,
    /// The script that asked (its text).
    pub script: String,
    /// The script's origin name.
    pub origin: String,
    /// Where the script read it, when it did.
    pub read: Option<ObsRead>,
}

/// A reward that compiles against the registry and passes its check (see `generate_reward`).
#[derive(Debug, Clone, PartialEq)]
pub struct GeneratedReward {
    /// The Rhai text.
    pub script: String,
    /// Its origin name (`stage<S>-branch<B>.rhai`).
    pub origin: String,
    /// Its hash (as the sandbox computes it).
    pub hash: String,
    /// Component names, in order.
    pub components: Vec<String>,
    /// Variables it reads.
    pub reads: Vec<String>,
    /// Variables asked for along the way (by reads in rejected attempts or proposals).
    pub reviews: Vec<ReviewDraft>,
}

/// What the reward generator gave: its answer (or why none), and the variables its
/// attempts asked for in either case (review drafts: none is lost when it fails).
#[derive(Debug)]
pub struct RewardAttempt {
    /// The reward, or why none.
    pub answer: Result<Answer<GeneratedReward>, AgentError>,
    /// Every variable an attempt read or proposed that the registry lacks.
    pub reviews: Vec<ReviewDraft>,
}

enum Step<T> {
    Done(T),
    /// Fix the reply (counts against `repair_rounds`).
    Fix(String),
    /// A judge rejected the reply (counts against `repair_rounds`).
    Judged(Rejection),
    /// Do without these missing variables (one round).
    DoWithout(String, Vec<String>),
}

/// The roles, over one backend and one set of templates.
pub struct Agents<'a> {
    /// The backend.
    pub vlm: &'a dyn Vlm,
    /// The templates.
    pub prompts: &'a Prompts,
    /// Settings.
    pub settings: AgentSettings,
}

impl<'a> Agents<'a> {
    /// Agents over `vlm` and `prompts` with default settings.
    pub fn new(vlm: &'a dyn Vlm, prompts: &'a Prompts) -> Self {
        Self {
            vlm,
            prompts,
            settings: AgentSettings::default(),
        }
    }

    /// Renders `role`'s prompt for `ctx` (what would be sent, for display and memory).
    pub fn render<C: Serialize>(&self, role: Role, ctx: &C) -> Result<RenderedPrompt, PromptError> {
        self.prompts.render(role, ctx)
    }

    /// The orchestrator: the stage's plan over `scenario`'s task set.
    pub fn orchestrate(
        &self,
        ctx: &OrchestratorContext,
        scenario: Scenario,
        call: Call<'_>,
    ) -> Result<Answer<Plan>, AgentError> {
        self.structured(Role::Orchestrator, ctx, call, parse::schema::plan(), |t| {
            parse::parse_plan(t, scenario)
        })
    }

    /// The reward analyst: a blueprint of reward terms.
    pub fn analyse_reward(
        &self,
        ctx: &RewardAnalystContext,
        call: Call<'_>,
    ) -> Result<Answer<RewardAnalysis>, AgentError> {
        self.structured(
            Role::RewardAnalyst,
            ctx,
            call,
            parse::schema::reward_analysis(),
            parse::parse_reward_analysis,
        )
    }

    /// The curriculum analyst: verdict and focus tasks over `scenario`'s task set.
    pub fn analyse_curriculum(
        &self,
        ctx: &CurriculumAnalystContext,
        scenario: Scenario,
        call: Call<'_>,
    ) -> Result<Answer<CurriculumAnalysis>, AgentError> {
        self.structured(
            Role::CurriculumAnalyst,
            ctx,
            call,
            parse::schema::curriculum_analysis(),
            |t| parse::parse_curriculum_analysis(t, scenario),
        )
    }

    /// The curriculum generator: task weights over `scenario`'s task set.
    pub fn generate_curriculum(
        &self,
        ctx: &CurriculumGeneratorContext,
        scenario: Scenario,
        call: Call<'_>,
    ) -> Result<Answer<Curriculum>, AgentError> {
        self.structured(
            Role::CurriculumGenerator,
            ctx,
            call,
            parse::schema::curriculum(),
            |t| parse::parse_curriculum(t, scenario),
        )
    }

    /// The scoring agent: one clip's behaviour score (`call.images` are its frames).
    pub fn score(&self, ctx: &ScorerContext, call: Call<'_>) -> Result<Answer<Score>, AgentError> {
        self.structured(
            Role::Scorer,
            ctx,
            call,
            parse::schema::score(),
            parse::parse_score,
        )
    }

    /// The reflection agent: the branch that seeds the next stage, by its id (an id
    /// not among `ctx.branches` goes back in a repair round that lists the valid ones).
    pub fn reflect(
        &self,
        ctx: &ReflectorContext,
        call: Call<'_>,
    ) -> Result<Answer<Reflection>, AgentError> {
        let offered: Vec<u32> = ctx.branches.iter().map(|b| b.branch).collect();
        self.structured(
            Role::Reflector,
            ctx,
            call,
            parse::schema::reflection(),
            |t| parse::parse_reflection(t, &offered),
        )
    }

    /// The reward generator: a script that compiles in the sandbox against `registry`
    /// and passes its check on the judge's recorded frames (or the registry's defaults
    /// when it has none: `RewardJudge::trial`). Compile errors go back with the caret excerpt
    /// (up to `repair_rounds` times); reads of missing variables become review drafts
    /// (in the answer's [`GeneratedReward::reviews`]) and one request to do without
    /// them. [`Agents::attempt_reward`] also gives the drafts of a failed generation.
    pub fn generate_reward(
        &self,
        ctx: &RewardGeneratorContext,
        registry: &Registry,
        limits: &Limits,
        judge: &dyn RewardJudge,
        call: Call<'_>,
    ) -> Result<Answer<GeneratedReward>, AgentError> {
        let RewardAttempt { answer, reviews } =
            self.attempt_reward(ctx, registry, limits, judge, call);
        answer.map(|mut a| {
            a.value.reviews = reviews;
            a
        })
    }

    /// [`Agents::generate_reward`], with the variables every attempt asked for beside
    /// the answer, whether or not one attempt succeeded.
    pub fn attempt_reward(
        &self,
        ctx: &RewardGeneratorContext,
        registry: &Registry,
        limits: &Limits,
        judge: &dyn RewardJudge,
        call: Call<'_>,
    ) -> RewardAttempt {
        let origin = format!("stage{}-branch{}.rhai", call.key.stage, call.key.branch);
        let mut reviews: Vec<ReviewDraft> = Vec::new();
        let accept = |text: &str, reviews: &mut Vec<ReviewDraft>| -> Step<GeneratedReward> {
            let RewardReply { script, proposals } = match parse::parse_reward_reply(text) {
                Ok(r) => r,
                Err(e) => return Step::Fix(e.to_string()),
            };
            for p in &proposals {
                if registry.index_of(&p.name).is_none() {
                    add_draft(reviews, draft(p, &script, &origin, None));
                }
            }
            let source = ScriptSource::rhai(origin.clone(), script.clone());
            // Judged on the judge's recorded frames (a failure there, or a mean cost
            // over the budget, goes back for repair), else on the registry's defaults.
            let no_frames = Trial::default();
            let trial = judge.trial().unwrap_or(&no_frames);
            let (missing, program) = match check_and_compile_on(&source, registry, limits, trial) {
                Err(e) => {
                    return Step::Fix(format!(
                        "The script does not compile:\n{}",
                        e.render(&script)
                    ))
                }
                Ok((c, program)) => (c.missing, program),
            };
            if !missing.is_empty() {
                let names: Vec<String> = missing.iter().map(|m| m.name.clone()).collect();
                for m in missing {
                    let p = proposals
                        .iter()
                        .find(|p| p.name == m.name)
                        .cloned()
                        .unwrap_or(VariableProposal {
                            name: m.name.clone(),
                            ty: None,
                            unit: None,
                            meaning: None,
                            compute: None,
                        });
                    add_draft(reviews, draft(&p, &script, &origin, Some(m)));
                }
                return Step::DoWithout(
                    format!(
                        "the script reads variables the registry lacks: {}",
                        names.join(", ")
                    ),
                    names,
                );
            }
            let Some(mut program) = program else {
                return Step::Fix(
                    "The script does not compile: no program although nothing is missing".into(),
                );
            };
            if let Err(r) = judge.judge(&mut program) {
                return Step::Judged(r);
            }
            Step::Done(GeneratedReward {
                origin: origin.clone(),
                hash: source.hash(),
                components: program.components().to_vec(),
                reads: program.reads().iter().map(|r| r.name.clone()).collect(),
                script,
                reviews: Vec::new(),
            })
        };
        let (rendered, ctx) = match self.fit(Role::RewardGenerator, ctx) {
            Ok(fitted) => fitted,
            Err(e) => {
                return RewardAttempt {
                    answer: Err(self.error(Role::RewardGenerator, call.key, e.into(), Vec::new())),
                    reviews,
                }
            }
        };
        let answer = self.converse(
            Role::RewardGenerator,
            rendered,
            &ctx.dialogue,
            call,
            None,
            |t| accept(t, &mut reviews),
        );
        RewardAttempt { answer, reviews }
    }

    fn error(
        &self,
        role: Role,
        key: CallKey,
        kind: AgentErrorKind,
        exchanges: Vec<Exchange>,
    ) -> AgentError {
        AgentError {
            role,
            key,
            kind,
            exchanges,
        }
    }

    /// `role`'s prompt for `ctx` within the role's prompt budget: the context cut in
    /// [`crate::budget::CUT_ORDER`] until the prompt fits or nothing is left to cut.
    /// Returns the prompt and the context it was rendered from.
    pub fn fit<C: Budgeted>(
        &self,
        role: Role,
        ctx: &C,
    ) -> Result<(RenderedPrompt, C), PromptError> {
        let budget = self.settings.prompt_chars.get(role);
        let mut ctx = ctx.clone();
        loop {
            let rendered = self.prompts.render(role, &ctx)?;
            let size = rendered.system.len() + rendered.user.len() + dialogue_chars(ctx.dialogue());
            if size <= budget || ctx.cut_next().is_none() {
                return Ok((rendered, ctx));
            }
        }
    }

    fn structured<C: Budgeted, T>(
        &self,
        role: Role,
        ctx: &C,
        call: Call<'_>,
        schema: serde_json::Value,
        parse: impl Fn(&str) -> Result<T, parse::ParseError>,
    ) -> Result<Answer<T>, AgentError> {
        let (rendered, ctx) = self
            .fit(role, ctx)
            .map_err(|e| self.error(role, call.key, e.into(), Vec::new()))?;
        let schema = self.settings.send_schema.then_some(schema);
        self.converse(
            role,
            rendered,
            ctx.dialogue(),
            call,
            schema,
            |text| match parse(text) {
                Ok(v) => Step::Done(v),
                Err(e) => Step::Fix(e.to_string()),
            },
        )
    }

    fn converse<T>(
        &self,
        role: Role,
        rendered: RenderedPrompt,
        dialogue: &[Turn],
        call: Call<'_>,
        schema: Option<serde_json::Value>,
        mut accept: impl FnMut(&str) -> Step<T>,
    ) -> Result<Answer<T>, AgentError> {
        let mut messages = Vec::new();
        for turn in dialogue {
            messages.push(Message::user(turn.prompt.clone()));
            messages.push(Message::assistant(turn.reply.clone()));
        }
        let mut parts = vec![Part::Text(rendered.user)];
        parts.extend(call.images.iter().map(|png| Part::Png(png.clone())));
        messages.push(Message {
            role: Speaker::User,
            parts,
        });
        let mut dialog = Dialog {
            system: rendered.system,
            messages,
            prompt_at: 2 * dialogue.len(),
        };
        let budget = self.settings.prompt_chars.get(role);
        let backend = self.vlm.name();
        let mut exchanges = Vec::new();
        let mut fixes = 0;
        let mut did_without = false;
        for attempt in 0.. {
            // Every request within the role's prompt budget, repair rounds included.
            dialog.hold_budget(budget);
            if dialog.chars() > budget {
                let kind = AgentErrorKind::OverBudget {
                    needed: dialog.chars(),
                    budget,
                };
                return Err(self.error(role, call.key, kind, exchanges));
            }
            let request = VlmRequest {
                role,
                system: dialog.system.clone(),
                messages: dialog.messages.clone(),
                sampling: Sampling {
                    temperature: self.settings.temperature,
                    seed: call.seed,
                    max_tokens: self.settings.max_tokens.get(role),
                },
                response_schema: schema.clone(),
                key: CallKey {
                    attempt,
                    ..call.key
                },
            };
            let reply = self.vlm.call(&request);
            let (text, truncated) = match &reply {
                Ok(r) => (r.text.clone(), r.truncated),
                Err(e) => {
                    let e = e.clone();
                    // A request over the server's context, or with images it does not
                    // take: smaller, and again.
                    let shrunk = (e.is_context_limit() || e.image_refusal().is_some())
                        .then(|| dialog.shrink())
                        .flatten();
                    // An empty reply: asked again, as a repair round.
                    let empty = matches!(e, VlmError::EmptyChoices { .. })
                        && fixes < self.settings.repair_rounds;
                    let problem = match &shrunk {
                        Some(what) => format!("{e} (the request is sent again without {what})"),
                        None => e.to_string(),
                    };
                    exchanges.push(Exchange {
                        request,
                        reply,
                        problem: Some(problem),
                        backend: backend.clone(),
                    });
                    if shrunk.is_some() {
                        continue;
                    }
                    if empty {
                        fixes += 1;
                        // Said after the last user message (no empty assistant turn, and
                        // the roles still alternate).
                        let again =
                            repair_message(&format!("Your reply was empty ({e})."), &[], None);
                        match dialog.messages.last_mut() {
                            Some(m) if m.role == Speaker::User => m.parts.push(Part::Text(again)),
                            _ => dialog.messages.push(Message::user(again)),
                        }
                        continue;
                    }
                    return Err(self.error(role, call.key, AgentErrorKind::Vlm(e), exchanges));
                }
            };
            let step = accept(&text);
            let mut judge_data = None;
            let (problem, repair, missing) = match step {
                Step::Done(value) => {
                    exchanges.push(Exchange {
                        request,
                        reply,
                        problem: None,
                        backend,
                    });
                    return Ok(Answer { value, exchanges });
                }
                Step::Fix(p) => {
                    fixes += 1;
                    let out_of_rounds = fixes > self.settings.repair_rounds;
                    let p = if truncated {
                        cut_off(request.sampling.max_tokens, &p)
                    } else {
                        p
                    };
                    (p, !out_of_rounds, Vec::new())
                }
                Step::Judged(r) => {
                    fixes += 1;
                    let out_of_rounds = fixes > self.settings.repair_rounds;
                    judge_data = Some(r.data);
                    (r.problem, !out_of_rounds, Vec::new())
                }
                Step::DoWithout(p, names) => {
                    let first = !did_without;
                    did_without = true;
                    (p, first, names)
                }
            };
            exchanges.push(Exchange {
                request,
                reply,
                problem: Some(problem.clone()),
                backend: backend.clone(),
            });
            if !repair {
                let attempts = attempt + 1;
                let kind = if judge_data.is_some() {
                    AgentErrorKind::Rejected { attempts, problem }
                } else {
                    AgentErrorKind::Unusable { attempts, problem }
                };
                return Err(self.error(role, call.key, kind, exchanges));
            }
            // The reply goes back as an excerpt at most (`hold_budget` shortens it
            // further when the budget needs).
            dialog
                .messages
                .push(Message::assistant(excerpt(&text, REPAIR_EXCERPT)));
            dialog.messages.push(Message::user(repair_message(
                &problem,
                &missing,
                judge_data.as_ref(),
            )));
        }
        unreachable!("the repair loop returns")
    }
}

/// The problem of a reply the server cut off at the token limit.
fn cut_off(max_tokens: u32, problem: &str) -> String {
    format!(
        "Your reply was cut off at the limit of {max_tokens} tokens before it was complete ({problem}). \
         Answer again, shorter: no explanation beyond a sentence or two, only the required block."
    )
}

fn repair_message(problem: &str, missing: &[String], judge: Option<&serde_json::Value>) -> String {
    let mut s = String::new();
    if judge.is_some() {
        s.push_str("Your reward compiles, but it was evaluated on recorded reference episodes and rewards the wrong outcomes:\n\n");
        s.push_str(problem);
        s.push_str("\n\nWrite the reward again so that a success returns more than a timeout, a timeout more than standing still, and standing still more than a collision (for example: make the collision cost exceed what a whole successful episode earns, and keep per-step shaping small against progress).\n");
    } else if missing.is_empty() {
        s.push_str("Your reply could not be used:\n\n");
        s.push_str(problem);
        s.push_str("\n\nAnswer again in the required format, fixing this problem.\n");
    } else {
        s.push_str(&format!(
            "Your reward reads variables that are not in the registry: {}. They have been filed for human review and may exist in a later stage. For now, write the reward again without them, using only the listed variables (describe any variable you still want in a new_variables JSON block).\n",
            missing.join(", ")
        ));
    }
    let data = match judge {
        Some(j) => serde_json::json!({"error": problem, "missing": missing, "judge": j}),
        None => serde_json::json!({"error": problem, "missing": missing}),
    };
    s.push_str(&format!("\n```json {REPAIR_TAG}\n{data}\n```\n"));
    s
}

fn draft(p: &VariableProposal, script: &str, origin: &str, read: Option<ObsRead>) -> ReviewDraft {
    ReviewDraft {
        variable: p.name.clone(),
        proposal: Proposal {
            ty: p.ty.clone(),
            unit: p.unit.clone(),
            meaning: p.meaning.clone(),
        },
        compute: p.compute.clone(),
        script: script.to_string(),
        origin: origin.to_string(),
        read,
    }
}

fn add_draft(all: &mut Vec<ReviewDraft>, d: ReviewDraft) {
    if let Some(existing) = all.iter_mut().find(|x| x.variable == d.variable) {
        if existing.read.is_none() {
            existing.read = d.read;
        }
        existing.proposal.ty = existing.proposal.ty.take().or(d.proposal.ty);
        existing.proposal.unit = existing.proposal.unit.take().or(d.proposal.unit);
        existing.proposal.meaning = existing.proposal.meaning.take().or(d.proposal.meaning);
        existing.compute = existing.compute.take().or(d.compute);
    } else {
        all.push(d);
    }
}

/// Files `drafts` as review requests in `store` (the script is named `script_path`
/// there). Returns each request and whether it is new.
pub fn file_reviews(
    store: &ReviewStore,
    drafts: &[ReviewDraft],
    script_path: &str,
) -> Result<Vec<(ReviewRequest, bool)>, ogr_sandbox::review::ReviewError> {
    drafts
        .iter()
        .map(|d| {
            let read = d.read.clone().unwrap_or(ObsRead {
                name: d.variable.clone(),
                pos: Default::default(),
            });
            let mut proposal = d.proposal.clone();
            if let Some(c) = &d.compute {
                let meaning = proposal.meaning.take().unwrap_or_default();
                proposal.meaning = Some(format!("{meaning} (compute: {c})").trim().to_string());
            }
            let hash = ScriptSource::rhai(d.origin.clone(), d.script.clone()).hash();
            store.file(&read, proposal, script_path, &hash, &d.origin)
        })
        .collect()
}
