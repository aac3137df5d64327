//! The `agent_calls` table: every exchange with a VLM as it happened, the previous
//! round's dialogue of a role, and the parsed answers `ogr inspect` tells.

use super::{now, Memory, MemoryError, RunId};
use ogr_agents::agents::Exchange;
use ogr_agents::context::Turn;
use ogr_agents::{Part, Role};
use rusqlite::params;

impl Memory {
    /// Records one agent call: the rendered prompt, images (as references: `image_refs`
    /// names the frame files shown, in order), the reply or error, the parsed output,
    /// latency and tokens. Returns the call's row id.
    pub fn record_call(
        &self,
        run: RunId,
        exchange: &Exchange,
        parsed: Option<&serde_json::Value>,
        image_refs: &[String],
    ) -> Result<i64, MemoryError> {
        let req = &exchange.request;
        let messages: Vec<serde_json::Value> = req
            .messages
            .iter()
            .map(|m| {
                let parts: Vec<serde_json::Value> = m
                    .parts
                    .iter()
                    .map(|p| match p {
                        Part::Text(t) => serde_json::json!({"text": t}),
                        Part::Png(b) => serde_json::json!({"png_bytes": b.len()}),
                    })
                    .collect();
                serde_json::json!({"role": m.role, "parts": parts})
            })
            .collect();
        let (response, error, latency, pt, ct) = match &exchange.reply {
            Ok(r) => (
                Some(r.text.clone()),
                None,
                Some(r.latency.as_secs_f64() * 1000.0),
                r.usage.prompt_tokens.map(|x| x as i64),
                r.usage.completion_tokens.map(|x| x as i64),
            ),
            Err(e) => (None, Some(e.to_string()), None, None, None),
        };
        let c = self.conn();
        c.execute(
            "INSERT INTO agent_calls (run_id, stage, branch, item, attempt, role, backend, system, prompt, messages, images, image_refs,
                 temperature, seed, response, error, problem, parsed, latency_ms, prompt_tokens, completion_tokens, created)
             VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9, ?10, ?11, ?12, ?13, ?14, ?15, ?16, ?17, ?18, ?19, ?20, ?21, ?22)",
            params![
                run.0,
                req.key.stage,
                req.key.branch,
                req.key.item,
                req.key.attempt,
                req.role.name(),
                exchange.backend,
                req.system,
                req.last_user_text(),
                serde_json::Value::Array(messages).to_string(),
                req.image_count() as i64,
                serde_json::to_string(image_refs).unwrap_or_default(),
                req.sampling.temperature,
                req.sampling.seed as i64,
                response,
                error,
                exchange.problem,
                parsed.map(|v| v.to_string()),
                latency,
                pt,
                ct,
                now()
            ],
        )
        .map_err(|e| self.err(e))?;
        Ok(c.last_insert_rowid())
    }

    /// Records every exchange of an answer or error; `parsed` goes with the last.
    pub fn record_exchanges(
        &self,
        run: RunId,
        exchanges: &[Exchange],
        parsed: Option<&serde_json::Value>,
    ) -> Result<(), MemoryError> {
        for (i, x) in exchanges.iter().enumerate() {
            let last = i + 1 == exchanges.len();
            self.record_call(
                run,
                x,
                if last && x.problem.is_none() {
                    parsed
                } else {
                    None
                },
                &[],
            )?;
        }
        Ok(())
    }

    /// The previous round's dialogue of `role`: the calls of the latest stage before
    /// `stage` on `branch`, as (prompt, reply) turns in order (failed calls left out).
    pub fn previous_dialogue(
        &self,
        run: RunId,
        role: Role,
        stage: u32,
        branch: u32,
    ) -> Result<Vec<Turn>, MemoryError> {
        let prev: Option<u32> = self
            .conn()
            .query_row(
                "SELECT MAX(stage) FROM agent_calls WHERE run_id = ?1 AND role = ?2 AND stage < ?3 AND branch = ?4",
                params![run.0, role.name(), stage, branch],
                |r| r.get(0),
            )
            .map_err(|e| self.err(e))?;
        let Some(prev) = prev else {
            return Ok(Vec::new());
        };
        self.rows(
            "SELECT prompt, response FROM agent_calls WHERE run_id = ?1 AND role = ?2 AND stage = ?3 AND branch = ?4
               AND response IS NOT NULL ORDER BY id",
            params![run.0, role.name(), prev, branch],
            |r| {
                Ok(Turn {
                    prompt: r.get(0)?,
                    reply: r.get(1)?,
                })
            },
        )
    }

    /// Number of agent calls recorded in a run for `role`.
    pub fn call_count(&self, run: RunId, role: Role) -> Result<u32, MemoryError> {
        self.conn()
            .query_row(
                "SELECT COUNT(*) FROM agent_calls WHERE run_id = ?1 AND role = ?2",
                params![run.0, role.name()],
                |r| r.get(0),
            )
            .map_err(|e| self.err(e))
    }

    /// The parsed answers of `role` in `stage`: (branch, item, parsed JSON), in call
    /// order (what `ogr inspect` tells).
    pub fn parsed_answers(
        &self,
        run: RunId,
        stage: u32,
        role: Role,
    ) -> Result<Vec<(u32, u32, serde_json::Value)>, MemoryError> {
        let rows = self.rows(
            "SELECT branch, item, parsed FROM agent_calls WHERE run_id = ?1 AND stage = ?2 AND role = ?3 AND parsed IS NOT NULL ORDER BY id",
            params![run.0, stage, role.name()],
            |r| {
                Ok((
                    r.get::<_, u32>(0)?,
                    r.get::<_, u32>(1)?,
                    r.get::<_, String>(2)?,
                ))
            },
        )?;
        rows.into_iter()
            .map(|(b, i, text)| {
                serde_json::from_str(&text)
                    .map(|v| (b, i, v))
                    .map_err(|e| self.corrupt("agent_calls.parsed", e))
            })
            .collect()
    }

    /// One row per agent call of the run, in order, as the usage tallies read it.
    pub fn call_sizes(&self, run: RunId) -> Result<Vec<CallSize>, MemoryError> {
        let rows = self.rows(
            "SELECT stage, role, attempt, system, messages, error IS NOT NULL, prompt_tokens, completion_tokens, backend
               FROM agent_calls WHERE run_id = ?1 ORDER BY id",
            params![run.0],
            |r| {
                Ok((
                    r.get::<_, u32>(0)?,
                    r.get::<_, String>(1)?,
                    r.get::<_, u32>(2)?,
                    r.get::<_, String>(3)?,
                    r.get::<_, String>(4)?,
                    r.get::<_, bool>(5)?,
                    r.get::<_, Option<i64>>(6)?,
                    r.get::<_, Option<i64>>(7)?,
                    r.get::<_, String>(8)?,
                ))
            },
        )?;
        rows.into_iter()
            .map(
                |(stage, role, attempt, system, messages, failed, pt, ct, backend)| {
                    let role: Role = role.parse().map_err(|e: ogr_agents::vlm::UnknownRole| {
                        MemoryError::Corrupt {
                            path: self.path().to_string(),
                            what: "agent_calls.role",
                            message: e.to_string(),
                        }
                    })?;
                    let messages: serde_json::Value = serde_json::from_str(&messages)
                        .map_err(|e| self.corrupt("agent_calls.messages", e))?;
                    let text: usize = messages
                        .as_array()
                        .into_iter()
                        .flatten()
                        .flat_map(|m| m["parts"].as_array().into_iter().flatten())
                        .filter_map(|p| p["text"].as_str())
                        .map(str::len)
                        .sum();
                    Ok(CallSize {
                        stage,
                        role,
                        attempt,
                        prompt_chars: system.len() + text,
                        failed,
                        prompt_tokens: pt.map(|x| x.max(0) as u64),
                        completion_tokens: ct.map(|x| x.max(0) as u64),
                        backend,
                    })
                },
            )
            .collect()
    }
}

/// The size and outcome of one recorded agent call.
#[derive(Debug, Clone, PartialEq)]
pub struct CallSize {
    /// Stage.
    pub stage: u32,
    /// Role.
    pub role: Role,
    /// Attempt within the repair loop (0 = first ask).
    pub attempt: u32,
    /// Characters of the system text and every text part sent.
    pub prompt_chars: usize,
    /// The backend gave no reply.
    pub failed: bool,
    /// Prompt tokens, where the backend counted them.
    pub prompt_tokens: Option<u64>,
    /// Reply tokens, where the backend counted them.
    pub completion_tokens: Option<u64>,
    /// The backend asked (`openai:<model>`, `heuristic`, …).
    pub backend: String,
}
