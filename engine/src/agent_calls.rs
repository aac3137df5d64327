//! The agents of a run and what their calls leave behind: the agents built from the
//! run's configuration, each call's key and seed, and every answer, exchange and fault
//! written to the memory as it happens. The stage loop and the branch worker (which
//! regenerates curricula within a stage) both call the agents through these.

use crate::memory::{Fault, Memory, MemoryError, RunId};
use crate::observer::Observer;
use crate::seeds::{derive_seed, CallItem};
use crate::train_config::TrainConfig;
use ogr_agents::agents::{AgentError, AgentSettings, Agents, Answer, Call};
use ogr_agents::prompts::Prompts;
use ogr_agents::Vlm;
use serde::Serialize;

/// The agents of a run configured by `cfg` over `vlm`.
pub fn agents<'a>(cfg: &TrainConfig, vlm: &'a dyn Vlm, prompts: &'a Prompts) -> Agents<'a> {
    let mut agents = Agents::new(vlm, prompts);
    agents.settings = AgentSettings {
        repair_rounds: cfg.repair_rounds,
        temperature: cfg.temperature,
        max_tokens: cfg.vlm.max_tokens.clone(),
        prompt_chars: cfg.vlm.prompt_chars.clone(),
        // Attached always; a backend sends them only where configured to.
        send_schema: true,
    };
    agents
}

/// The call of (stage, branch, item) of a run with master seed `seed`: its key and its
/// seed (an HTTP backend sends it folded into 0..2^31−1, `Sampling::wire_seed`).
pub fn call(seed: u64, stage: u32, branch: u32, item: CallItem) -> Call<'static> {
    let mut c = Call::text(stage, branch, derive_seed(seed, stage, branch, item));
    c.key.item = item.number();
    c
}

/// Where a run's agent calls are recorded.
#[derive(Clone, Copy)]
pub struct CallLog<'a> {
    /// The memory.
    pub memory: &'a Memory,
    /// The run.
    pub run: RunId,
    /// Told of every fault.
    pub observer: &'a dyn Observer,
    /// The backend that answered (named in fallback faults).
    pub vlm: &'a dyn Vlm,
}

impl CallLog<'_> {
    /// Records a fault (and tells the observer).
    pub fn fault(
        &self,
        stage: u32,
        branch: Option<u32>,
        kind: &str,
        message: String,
    ) -> Result<(), MemoryError> {
        self.observer.note(&format!(
            "stage {stage}{}: {kind}: {message}",
            branch.map_or(String::new(), |b| format!(" branch {b}"))
        ));
        self.memory.record_fault(
            self.run,
            &Fault {
                stage,
                branch,
                kind: kind.into(),
                message,
            },
        )
    }

    /// Records an answer's exchanges (with the parsed value) and returns the value; on
    /// an error records its exchanges and a `<role>-fallback` fault saying what happens
    /// instead (`fallback`), and returns None.
    pub fn settle<T: Serialize>(
        &self,
        stage: u32,
        branch: Option<u32>,
        result: Result<Answer<T>, AgentError>,
        fallback: &str,
    ) -> Result<Option<T>, MemoryError> {
        match result {
            Ok(a) => {
                let parsed = serde_json::to_value(&a.value).ok();
                self.memory
                    .record_exchanges(self.run, &a.exchanges, parsed.as_ref())?;
                Ok(Some(a.value))
            }
            Err(e) => {
                self.memory.record_exchanges(self.run, &e.exchanges, None)?;
                self.fault(
                    stage,
                    branch,
                    &format!("{}-fallback", e.role.name()),
                    format!("{e} (backend {}); {fallback}", self.vlm.name()),
                )?;
                Ok(None)
            }
        }
    }
}
