"""The sandbox from Python: check, evaluate, batches, audit, and errors that say where."""

import os
import re
import shutil
import subprocess
import tomllib

import numpy as np
import pytest

import ogr_rs
from ogr_rs import CompileError, EvalError, ObservationError, RegistryError, Reward

EXPERT = "engine/rewards/expert.rhai"
CASES = "engine/rewards/expert.cases.toml"


def test_a_reward_evaluated_from_python_gives_the_components_of_reward_test(root):
    reward = Reward.load(root / EXPERT)
    with open(root / CASES, "rb") as f:
        parsed = tomllib.load(f)
    reports = {name: (ok, vals) for name, ok, vals, _ in reward.test(root / CASES)}
    assert len(reports) >= 8
    compared = 0
    for case in parsed["case"]:
        if "error" in case:
            continue
        total, comps = reward.evaluate(case["obs"])
        ok, vals = reports[case["name"]]
        assert ok, case["name"]
        assert vals["total"] == total
        assert {k: v for k, v in vals.items() if k != "total"} == comps
        compared += 1
    assert compared >= 8


def _cli_lines(root):
    """`ogr reward test` on the expert reward, when the binary is at hand."""
    binary = os.environ.get("OGR_BIN") or shutil.which("ogr")
    if not binary:
        candidate = root / "target" / "debug" / "ogr"
        binary = str(candidate) if candidate.exists() else None
    if not binary:
        pytest.skip("no `ogr` binary (set OGR_BIN)")
    out = subprocess.run(
        [binary, "reward", "test", EXPERT, "--cases", CASES], cwd=root, capture_output=True, text=True, check=True
    ).stdout
    return [l for l in out.splitlines() if l.startswith("PASS")]


def test_the_components_match_the_command_line_output(root):
    lines = _cli_lines(root)
    reward = Reward.load(root / EXPERT)
    with open(root / CASES, "rb") as f:
        cases = {c["name"]: c for c in tomllib.load(f)["case"]}
    assert lines
    for line in lines:
        name, shown = re.match(r"PASS  (.*)  \[(.*)\]$", line).groups()
        if "error" in cases[name]:
            continue
        total, comps = reward.evaluate(cases[name]["obs"])
        printed = dict(kv.split("=") for kv in shown.split(" "))
        assert printed.pop("total") == f"{total:.4f}"
        assert printed == {k: f"{v:.4f}" for k, v in comps.items()}


def test_a_batch_gives_what_row_by_row_evaluation_gives():
    reward = Reward.expert()
    rng = np.random.default_rng(3)
    n = 257
    cols = {
        "ego_speed": rng.uniform(0, 30, n),
        "speed_limit": np.full(n, 20.0),
        "progress_step": rng.uniform(0, 3, n),
        "route_length": np.full(n, 300.0),
        "collision": rng.random(n) < 0.1,
    }
    totals, comps = reward.evaluate_batch(cols)
    assert totals.shape == (n,)
    for i in (0, 17, 256):
        t, c = reward.evaluate({k: v[i].item() for k, v in cols.items()})
        assert totals[i] == t
        assert {k: comps[k][i] for k in c} == c
    assert set(comps) == set(reward.components)


def test_check_reports_reads_missing_variables_and_files_review_requests(tmp_path):
    script = "fn reward(obs) { #{ speed: obs.ego_sped * 0.1, gap: obs.front_gap_time } }"
    report = ogr_rs.check(text=script, origin="typo.rhai", scenario=None)
    assert not report.ok and report.reward is None
    missing = {m.name: m for m in report.missing}
    assert "ego_sped" in missing
    assert missing["ego_sped"].line == 1
    assert "ego_speed" in missing["ego_sped"].suggestion
    filed = report.request_reviews(tmp_path)
    assert [v for v, _, new in filed if new] == [m.name for m in report.missing]
    assert len(list(tmp_path.glob("*.toml"))) == len(report.missing)


def test_check_on_reference_frames_compiles_and_costs_the_script(root):
    report = ogr_rs.check(root / EXPERT)
    assert report.ok
    assert report.components == Reward.expert().components
    assert report.runtime.startswith("rhai")
    assert report.cost_mean is not None and report.cost_mean <= report.cost_budget
    assert "speed_ratio" in [r.name for r in report.reads]
    total, _ = report.reward.evaluate({"ego_speed": 10.0, "speed_limit": 20.0, "route_length": 300.0})
    assert np.isfinite(total)


def test_a_webassembly_reward_runs_in_the_sandbox():
    wat = """(module
      (import "obs" "ego_speed" (func $s (result f64)))
      (import "reward" "progress" (func $p (param f64)))
      (func (export "reward") (call $p (f64.mul (call $s) (f64.const 0.5)))))"""
    reward = Reward.from_wasm(wat)
    assert reward.runtime == "wasm"
    assert reward.evaluate({"ego_speed": 8.0}) == (4.0, {"progress": 4.0})


def test_a_compile_error_names_file_line_and_column():
    with pytest.raises(CompileError) as e:
        Reward.from_text("fn reward(obs) {\n  let x = ;\n  #{ a: 1.0 }\n}", origin="broken.rhai")
    assert e.value.file == "broken.rhai"
    assert e.value.line == 2
    assert e.value.column is not None
    assert "^" in e.value.rendered


def test_an_evaluation_error_names_its_class_component_and_line():
    reward = Reward.from_text(
        "fn reward(obs) {\n  #{ ok: 1.0, boom: 1 / (obs.lane_index - obs.lane_index) }\n}", origin="div.rhai"
    )
    with pytest.raises(EvalError) as e:
        reward.evaluate({"lane_index": 1})
    assert e.value.kind == "arithmetic"
    assert e.value.file == "div.rhai"
    assert e.value.line == 2


def test_a_runaway_loop_is_stopped_by_the_limits():
    reward = Reward.from_text(
        "fn reward(obs) { let x = 0.0; loop { x += 1.0; } #{ a: x } }", limits={"max_operations": 10000}
    )
    with pytest.raises(EvalError) as e:
        reward.evaluate({})
    assert e.value.kind in ("budget", "timeout")


def test_a_batch_error_names_its_row():
    reward = Reward.from_text("fn reward(obs) { #{ a: 10 / obs.lane_index } }")
    with pytest.raises(EvalError) as e:
        reward.evaluate_batch({"lane_index": np.array([1, 2, 0, 3])})
    assert e.value.row == 2 and e.value.kind == "arithmetic"


def test_bad_observations_name_the_variable():
    reward = Reward.expert()
    with pytest.raises(ObservationError) as e:
        reward.evaluate({"ego_sped": 1.0})
    assert e.value.field == "ego_sped"
    with pytest.raises(ObservationError) as e:
        reward.evaluate({"collision": 2.5})
    assert e.value.field == "collision"


def test_an_invalid_registry_names_file_line_and_field(tmp_path):
    path = tmp_path / "registry.toml"
    path.write_text('[[variable]]\nname = "ego_speed"\ntype = "floot"\nunit = "m/s"\ndescription = "x"\nsource = "ego_speed"\n')
    with pytest.raises(RegistryError) as e:
        ogr_rs.Registry.load(path)
    assert e.value.file.endswith("registry.toml")
    assert e.value.line >= 1
    assert e.value.field == "type"
    assert e.value.problems


def test_the_audit_orders_the_outcomes_of_the_expert_reward():
    audit = Reward.expert().audit("overtaking", controller="pure-pursuit")
    assert audit["ordered"], audit["markdown"]
    outcomes = [c["outcome"] for c in audit["classes"]]
    assert outcomes[0] == "success"
    assert "order: right" in audit["markdown"]


def test_errors_pickle_with_their_fields():
    import pickle

    with pytest.raises(CompileError) as e:
        Reward.from_text("fn reward(obs) { ", origin="cut.rhai")
    back = pickle.loads(pickle.dumps(e.value))
    assert (back.file, back.line) == (e.value.file, e.value.line)
