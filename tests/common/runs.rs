//! What two runs are compared on: the tables of their memories that the same
//! configuration and seed must reproduce byte for byte, whoever ran the branches.

use std::path::Path;

/// The reproducible content of a run's memory, one line per row, table by table:
/// episodes with their component sums (returns as bit patterns), rewards, curricula,
/// branch tests, target tests, chosen branches and their notes, and every agent
/// call's prompt, reply and parsed value. Ids, times and paths are left out.
pub fn tables(memory: &Path) -> Vec<String> {
    let c = rusqlite::Connection::open(memory).unwrap();
    let queries = [
        "SELECT e.stage, e.branch, e.episode, e.task, e.outcome, CAST(e.return AS TEXT), e.length, group_concat(ec.component || '=' || ec.total, ';') FROM episodes e LEFT JOIN episode_components ec ON ec.episode_id = e.id GROUP BY e.id ORDER BY e.stage, e.branch, e.episode",
        "SELECT stage, branch, origin, hash, script, components FROM reward_scripts ORDER BY stage, branch",
        "SELECT stage, branch, seq, tasks FROM curricula ORDER BY stage, branch, seq",
        "SELECT stage, branch, task, episodes, success_rate, collision_rate, timeout_rate, off_road_rate, mean_return, mean_score FROM evaluations ORDER BY stage, branch, task",
        "SELECT stage, branch, task, episodes, success_rate, collision_rate, timeout_rate, off_road_rate FROM target_tests ORDER BY stage, branch, task",
        "SELECT stage, chosen_branch, choice_note, reward_objective, curriculum_objective FROM stages ORDER BY stage",
        "SELECT stage, branch, seed, failure FROM branches ORDER BY stage, branch",
        "SELECT stage, branch, item, attempt, role, prompt, response, parsed FROM agent_calls ORDER BY stage, branch, item, attempt, role",
        "SELECT stage, branch, kind FROM faults ORDER BY stage, branch, kind",
    ];
    let mut rows = Vec::new();
    for q in queries {
        let mut st = c.prepare(q).unwrap();
        let n = st.column_count();
        let mut r = st.query([]).unwrap();
        while let Some(row) = r.next().unwrap() {
            let cells: Vec<String> = (0..n)
                .map(|i| match row.get_ref(i).unwrap() {
                    rusqlite::types::ValueRef::Real(f) => format!("{:016x}", f.to_bits()),
                    v => format!("{v:?}"),
                })
                .collect();
            rows.push(format!("{q:.40}… | {}", cells.join(" | ")));
        }
    }
    rows
}

/// Panics naming the first row where two runs' tables differ.
pub fn assert_same(a: &Path, b: &Path) {
    let (ta, tb) = (tables(a), tables(b));
    for (i, (x, y)) in ta.iter().zip(&tb).enumerate() {
        assert_eq!(
            x,
            y,
            "row {i} differs between {} and {}",
            a.display(),
            b.display()
        );
    }
    assert_eq!(ta.len(), tb.len(), "row counts differ");
    assert!(ta.len() > 10, "too few rows to compare: {}", ta.len());
}
