#!/usr/bin/env python3
"""Usage: scripts/run_digest.py RUN/memory.sqlite

Prints what a run decided and recorded, without times, ids or paths: episodes with
their component sums, rewards, curricula, agent replies, tests, clips, choices, faults.
Two runs that print the same are the same run (used for the byte-identical checks)."""
import sqlite3, sys
db = sqlite3.connect(sys.argv[1])
q = lambda sql: db.execute(sql).fetchall()
out = []
out += [("stage",) + r for r in q("SELECT stage, reward_objective, curriculum_objective, chosen_branch, picked_branch, choice_note FROM stages ORDER BY stage")]
out += [("branch",) + r for r in q("SELECT stage, branch, seed, parent_stage, parent_branch, failure FROM branches ORDER BY stage, branch")]
out += [("reward",) + r for r in q("SELECT stage, branch, origin, hash, components FROM reward_scripts ORDER BY stage, branch")]
out += [("curriculum",) + r for r in q("SELECT stage, branch, seq, tasks FROM curricula ORDER BY stage, branch, seq")]
out += [("episode",) + r for r in q("SELECT stage, branch, episode, task, outcome, return, length, components FROM episodes ORDER BY stage, branch, episode")]
out += [("component",) + r for r in q("SELECT e.stage, e.branch, e.episode, c.component, c.total FROM episode_components c JOIN episodes e ON e.id = c.episode_id ORDER BY e.stage, e.branch, e.episode, c.component")]
out += [("call",) + r for r in q("SELECT stage, branch, item, attempt, role, seed, response, error, parsed FROM agent_calls ORDER BY stage, branch, item, attempt, role, id")]
out += [("eval",) + r for r in q("SELECT stage, branch, task, episodes, success_rate, collision_rate, timeout_rate, mean_score FROM evaluations ORDER BY stage, branch, id")]
out += [("target",) + r for r in q("SELECT stage, branch, task, episodes, success_rate, collision_rate, timeout_rate FROM target_tests ORDER BY stage, branch, id")]
out += [("clip",) + r for r in q("SELECT stage, branch, task, outcome FROM clips ORDER BY stage, branch, id")]
out += [("fault",) + r for r in q("SELECT stage, branch, kind, message FROM faults ORDER BY stage, id")]
for r in out:
    print(r)
