//! The memory's schema: one SQL migration per version, applied in order on open.

/// The schema version this code writes (one per migration, so adding a migration is
/// the whole change); older files are migrated on open.
pub const SCHEMA_VERSION: i64 = MIGRATIONS.len() as i64;

pub(super) const MIGRATIONS: &[&str] = &[
    // v1
    r#"
    CREATE TABLE runs (
        id INTEGER PRIMARY KEY, name TEXT NOT NULL, scenario TEXT NOT NULL,
        seed INTEGER NOT NULL, config TEXT NOT NULL, started TEXT NOT NULL);
    CREATE TABLE stages (
        run_id INTEGER NOT NULL REFERENCES runs(id), stage INTEGER NOT NULL,
        reward_objective TEXT, curriculum_objective TEXT, chosen_branch INTEGER,
        started TEXT NOT NULL, PRIMARY KEY (run_id, stage));
    CREATE TABLE branches (
        run_id INTEGER NOT NULL REFERENCES runs(id), stage INTEGER NOT NULL, branch INTEGER NOT NULL,
        seed INTEGER NOT NULL, parent_stage INTEGER, parent_branch INTEGER, policy_path TEXT,
        PRIMARY KEY (run_id, stage, branch));
    CREATE TABLE agent_calls (
        id INTEGER PRIMARY KEY, run_id INTEGER NOT NULL REFERENCES runs(id),
        stage INTEGER NOT NULL, branch INTEGER NOT NULL, item INTEGER NOT NULL, attempt INTEGER NOT NULL,
        role TEXT NOT NULL, backend TEXT NOT NULL, system TEXT NOT NULL,
        prompt TEXT NOT NULL, messages TEXT NOT NULL, images INTEGER NOT NULL,
        image_refs TEXT NOT NULL, temperature REAL NOT NULL, seed INTEGER NOT NULL,
        response TEXT, error TEXT, problem TEXT, parsed TEXT,
        latency_ms REAL, prompt_tokens INTEGER, completion_tokens INTEGER, created TEXT NOT NULL);
    CREATE INDEX agent_calls_role ON agent_calls(run_id, role, stage);
    CREATE TABLE reward_scripts (
        run_id INTEGER NOT NULL REFERENCES runs(id), stage INTEGER NOT NULL, branch INTEGER NOT NULL,
        origin TEXT NOT NULL, hash TEXT NOT NULL, script TEXT NOT NULL, components TEXT NOT NULL,
        PRIMARY KEY (run_id, stage, branch));
    CREATE TABLE curricula (
        run_id INTEGER NOT NULL REFERENCES runs(id), stage INTEGER NOT NULL, branch INTEGER NOT NULL,
        seq INTEGER NOT NULL, tasks TEXT NOT NULL, PRIMARY KEY (run_id, stage, branch, seq));
    CREATE TABLE episodes (
        id INTEGER PRIMARY KEY, run_id INTEGER NOT NULL REFERENCES runs(id),
        stage INTEGER NOT NULL, branch INTEGER NOT NULL, episode INTEGER NOT NULL,
        task TEXT NOT NULL, outcome TEXT NOT NULL, return REAL NOT NULL, length INTEGER NOT NULL,
        components INTEGER NOT NULL);
    CREATE INDEX episodes_branch ON episodes(run_id, stage, branch);
    CREATE TABLE episode_components (
        episode_id INTEGER NOT NULL REFERENCES episodes(id), component TEXT NOT NULL, total REAL NOT NULL,
        PRIMARY KEY (episode_id, component));
    CREATE TABLE evaluations (
        id INTEGER PRIMARY KEY, run_id INTEGER NOT NULL REFERENCES runs(id),
        stage INTEGER NOT NULL, branch INTEGER NOT NULL, task TEXT NOT NULL, episodes INTEGER NOT NULL,
        success_rate REAL NOT NULL, collision_rate REAL NOT NULL, timeout_rate REAL NOT NULL,
        off_road_rate REAL NOT NULL, mean_return REAL NOT NULL, mean_score REAL);
    CREATE TABLE clips (
        id INTEGER PRIMARY KEY, run_id INTEGER NOT NULL REFERENCES runs(id),
        stage INTEGER NOT NULL, branch INTEGER NOT NULL, task TEXT NOT NULL, outcome TEXT NOT NULL,
        path TEXT NOT NULL, frames TEXT NOT NULL);
    CREATE TABLE review_requests (
        run_id INTEGER NOT NULL REFERENCES runs(id), stage INTEGER NOT NULL, branch INTEGER NOT NULL,
        variable TEXT NOT NULL, proposal TEXT NOT NULL, compute TEXT, origin TEXT NOT NULL,
        request_id TEXT, PRIMARY KEY (run_id, stage, branch, variable));
    "#,
    // v2: the stage loop's lifecycle (completed stages, failed branches, faults).
    r#"
    ALTER TABLE stages ADD COLUMN completed TEXT;
    ALTER TABLE stages ADD COLUMN choice_note TEXT;
    ALTER TABLE branches ADD COLUMN failure TEXT;
    CREATE TABLE faults (
        id INTEGER PRIMARY KEY, run_id INTEGER NOT NULL REFERENCES runs(id),
        stage INTEGER NOT NULL, branch INTEGER, kind TEXT NOT NULL, message TEXT NOT NULL,
        created TEXT NOT NULL);
    "#,
    // v3: target tests (one row per target task; branch NULL: the policy the stage
    // started from).
    r#"
    CREATE TABLE target_tests (
        id INTEGER PRIMARY KEY, run_id INTEGER NOT NULL REFERENCES runs(id),
        stage INTEGER NOT NULL, branch INTEGER, task TEXT NOT NULL, episodes INTEGER NOT NULL,
        success_rate REAL NOT NULL, collision_rate REAL NOT NULL, timeout_rate REAL NOT NULL,
        off_road_rate REAL NOT NULL);
    "#,
    // v4: the reflection's pick of each stage, also when the stage kept the policy it
    // started from (`chosen_branch` NULL): the attempt the next stage plans from.
    r#"
    ALTER TABLE stages ADD COLUMN picked_branch INTEGER;
    "#,
    // v5: each target-test row's outcomes, one letter per episode in play order, so
    // that two policies of a stage compare episode by episode.
    r#"
    ALTER TABLE target_tests ADD COLUMN outcomes TEXT;
    "#,
    // v6: the evaluation a finished run ends with (`report.md`'s table), per density:
    // of the final policy (`policy` 'final', its checkpoint relative to the run
    // directory) and of the untrained one ('untrained').
    r#"
    CREATE TABLE final_evaluations (
        id INTEGER PRIMARY KEY, run_id INTEGER NOT NULL REFERENCES runs(id),
        policy TEXT NOT NULL, checkpoint TEXT NOT NULL, density TEXT NOT NULL,
        episodes INTEGER NOT NULL, success_rate REAL NOT NULL, collision_rate REAL NOT NULL,
        timeout_rate REAL NOT NULL, off_road_rate REAL NOT NULL);
    "#,
    // v7: the registry each stage read (a run may switch: a maintainer's file appears
    // while it is paused for review, or a resume finds another).
    r#"
    ALTER TABLE stages ADD COLUMN registry_source TEXT;
    ALTER TABLE stages ADD COLUMN registry_sha256 TEXT;
    "#,
];

/// The schema's migrations, oldest first (for tests that build an older file).
#[cfg(test)]
pub(crate) fn migrations() -> &'static [&'static str] {
    MIGRATIONS
}
