//! `[road]` and `[ego]`: the road family, its geometry, and the ego's start and goal.

use super::reader::{Reader, Tbl};
use crate::scenario::spec::{
    IntersectionEgo, IntersectionRoad, OnRampEgo, OnRampRoad, RoadSpec, StraightEgo, StraightRoad,
};
use crate::scenario::Scenario;

/// The road families a file may name.
const KINDS: [&str; 3] = ["straight", "on_ramp", "intersection"];
/// Longest road or arm a file may ask for (m).
const MAX_LENGTH: f64 = 10_000.0;
/// Highest speed limit a file may set (m/s).
const MAX_LIMIT: f64 = 70.0;

/// What the other sections need to know of the road, even when some of its fields are
/// wrong (then the loosest value, so their own checks still run).
#[derive(Debug, Clone, Copy)]
pub(super) struct Shape {
    /// The family.
    pub kind: Scenario,
    /// Main-road lanes (straight, on-ramp).
    pub lanes: usize,
    /// Main-road length (straight, on-ramp) (m).
    pub length_m: f64,
    /// Approach length from an arm's end to its stop line (intersection) (m).
    pub approach_m: f64,
    /// A straight road's ego lane and start station, when valid.
    pub ego_start: Option<(usize, f64)>,
}

/// `[road]` and `[ego]`: the road (`None` when either has a problem, recorded) and its
/// shape (`None` when not even the family is known).
pub(super) fn read(r: &mut Reader, top: &Tbl) -> (Option<RoadSpec>, Option<Shape>) {
    let Some(road) = r.table(top, "road", "road", true) else {
        return (None, None);
    };
    let ego = r.table(top, "ego", "ego", true);
    let Some(kind) = r.choice(&road, "kind", &KINDS) else {
        return (None, None);
    };
    // Without `[ego]`, its fields are read from an empty table: each is reported once.
    let empty = toml::de::DeTable::new();
    let e = ego.unwrap_or(Tbl {
        table: &empty,
        path: "ego",
        line: road.line,
    });
    let (spec, shape) = match kind {
        0 => straight(r, &road, &e),
        1 => on_ramp(r, &road, &e),
        _ => intersection(r, &road, &e),
    };
    (spec.filter(|_| ego.is_some()), Some(shape))
}

fn straight(r: &mut Reader, t: &Tbl, e: &Tbl) -> (Option<RoadSpec>, Shape) {
    r.only(t, &["kind", "lanes", "length_m", "speed_limit_mps"]);
    let lanes = r.int(t, "lanes", 1, 8);
    let length_m = r.num(t, "length_m", 50.0, MAX_LENGTH);
    let speed_limit_mps = r.num(t, "speed_limit_mps", 1.0, MAX_LIMIT);
    r.only(e, &["lane", "start_m", "speed", "goal_distance_m"]);
    let lane = r.int(e, "lane", 0, 7);
    let start_m = r.num(e, "start_m", 0.0, MAX_LENGTH);
    let speed = r.span(e, "speed", 0.0, 1.5);
    let goal = r.num(e, "goal_distance_m", 1.0, MAX_LENGTH);
    let shape = Shape {
        kind: Scenario::Overtaking,
        lanes: lanes.unwrap_or(8),
        length_m: length_m.unwrap_or(MAX_LENGTH),
        approach_m: MAX_LENGTH,
        ego_start: lane.zip(start_m),
    };
    (
        straight_spec(
            r,
            e,
            lanes,
            length_m,
            speed_limit_mps,
            lane,
            start_m,
            speed,
            goal,
        ),
        shape,
    )
}

#[allow(clippy::too_many_arguments)]
fn straight_spec(
    r: &mut Reader,
    e: &Tbl,
    lanes: Option<usize>,
    length_m: Option<f64>,
    speed_limit_mps: Option<f64>,
    lane: Option<usize>,
    start_m: Option<f64>,
    speed: Option<(f64, f64)>,
    goal: Option<f64>,
) -> Option<RoadSpec> {
    let road = StraightRoad {
        lanes: lanes?,
        length_m: length_m?,
        speed_limit_mps: speed_limit_mps?,
    };
    let (lane, start_m, goal_distance_m) = (lane?, start_m?, goal?);
    let mut ok = true;
    if lane >= road.lanes {
        r.problem(
            e.line,
            "ego.lane",
            format!(
                "the road has {} lanes (0 to {})",
                road.lanes,
                road.lanes - 1
            ),
        );
        ok = false;
    }
    if start_m + goal_distance_m > road.length_m {
        let msg = format!(
            "start_m + goal_distance_m = {} is beyond the road's end ({} m)",
            start_m + goal_distance_m,
            road.length_m
        );
        r.problem(e.line, "ego.goal_distance_m", msg);
        ok = false;
    }
    let ego = StraightEgo {
        lane,
        start_m,
        speed: speed?,
        goal_distance_m,
    };
    ok.then_some(RoadSpec::Straight(road, ego))
}

fn on_ramp(r: &mut Reader, t: &Tbl, e: &Tbl) -> (Option<RoadSpec>, Shape) {
    r.only(
        t,
        &[
            "kind",
            "main_lanes",
            "length_m",
            "speed_limit_mps",
            "ramp_speed_limit_mps",
            "ramp_start_m",
            "ramp_offset_m",
            "merge_start_m",
            "merge_end_m",
            "obstacle_at_end",
        ],
    );
    let main_lanes = r.int(t, "main_lanes", 2, 2);
    let length_m = r.num(t, "length_m", 50.0, MAX_LENGTH);
    let limit = r.num(t, "speed_limit_mps", 1.0, MAX_LIMIT);
    let ramp_limit = r.num(t, "ramp_speed_limit_mps", 1.0, MAX_LIMIT);
    let ramp_start = r.num(t, "ramp_start_m", 0.0, MAX_LENGTH);
    let offset = r.num(t, "ramp_offset_m", 0.0, 200.0);
    let merge_start = r.num(t, "merge_start_m", 0.0, MAX_LENGTH);
    let merge_end = r.num(t, "merge_end_m", 0.0, MAX_LENGTH);
    let obstacle = r.boolean(t, "obstacle_at_end");
    r.only(
        e,
        &[
            "start_after_m",
            "start_before_end_m",
            "speed",
            "goal_station_m",
        ],
    );
    let after = r.num(e, "start_after_m", 0.0, MAX_LENGTH);
    let before = r.num(e, "start_before_end_m", 0.0, MAX_LENGTH);
    let speed = r.span(e, "speed", 0.0, 1.5);
    let goal = r.num(e, "goal_station_m", 0.0, MAX_LENGTH);
    let shape = Shape {
        kind: Scenario::Merging,
        lanes: 2,
        length_m: length_m.unwrap_or(MAX_LENGTH),
        approach_m: MAX_LENGTH,
        ego_start: None,
    };
    let spec = (|| {
        main_lanes?;
        let road = OnRampRoad {
            length_m: length_m?,
            speed_limit_mps: limit?,
            ramp_speed_limit_mps: ramp_limit?,
            ramp_start_m: ramp_start?,
            ramp_offset_m: offset?,
            merge_start_m: merge_start?,
            merge_end_m: merge_end?,
            obstacle_at_end: obstacle?,
        };
        let ego = OnRampEgo {
            start_after_m: after?,
            start_before_end_m: before?,
            speed: speed?,
            goal_station_m: goal?,
        };
        let mut ok = true;
        let mut bad = |r: &mut Reader, line: u32, field: &str, msg: String| {
            r.problem(line, field, msg);
            ok = false;
        };
        if !(road.ramp_start_m < road.merge_start_m && road.merge_start_m < road.merge_end_m) {
            bad(
                r,
                t.line,
                "road.merge_start_m",
                "need ramp_start_m < merge_start_m < merge_end_m".into(),
            );
        }
        if road.merge_end_m > road.length_m {
            bad(
                r,
                t.line,
                "road.merge_end_m",
                format!("beyond the road's end ({} m)", road.length_m),
            );
        }
        if !(road.merge_end_m < ego.goal_station_m && ego.goal_station_m <= road.length_m) {
            bad(
                r,
                e.line,
                "ego.goal_station_m",
                "must lie past merge_end_m and on the road".into(),
            );
        }
        // The ramp is at least as long as its chord; the ego's start range must fit on it.
        let chord = (road.merge_start_m - road.ramp_start_m).hypot(road.ramp_offset_m);
        if ego.start_after_m + ego.start_before_end_m >= chord {
            let msg = format!("start_after_m + start_before_end_m must be below the ramp's length (at least {chord:.1} m)");
            bad(r, e.line, "ego.start_before_end_m", msg);
        }
        ok.then_some(RoadSpec::OnRamp(road, ego))
    })();
    (spec, shape)
}

fn intersection(r: &mut Reader, t: &Tbl, e: &Tbl) -> (Option<RoadSpec>, Shape) {
    r.only(
        t,
        &[
            "kind",
            "junction_half_m",
            "arm_end_m",
            "speed_limit_mps",
            "conflict_clearance_m",
        ],
    );
    let half = r.num(t, "junction_half_m", 8.0, 100.0);
    let arm_end = r.num(t, "arm_end_m", 20.0, MAX_LENGTH);
    let limit = r.num(t, "speed_limit_mps", 1.0, MAX_LIMIT);
    let clearance = r.num(t, "conflict_clearance_m", 0.5, 10.0);
    r.only(e, &["start_m", "speed", "goal_on_exit_m"]);
    let start = r.span(e, "start_m", 0.0, MAX_LENGTH);
    let speed = r.span(e, "speed", 0.0, 1.5);
    let goal = r.num(e, "goal_on_exit_m", 1.0, MAX_LENGTH);
    let shape = Shape {
        kind: Scenario::Intersection,
        lanes: 2,
        length_m: MAX_LENGTH,
        approach_m: match (arm_end, half) {
            (Some(a), Some(h)) if a > h => a - h,
            _ => MAX_LENGTH,
        },
        ego_start: None,
    };
    let spec = (|| {
        let road = IntersectionRoad {
            junction_half_m: half?,
            arm_end_m: arm_end?,
            speed_limit_mps: limit?,
            conflict_clearance_m: clearance?,
        };
        let ego = IntersectionEgo {
            start_m: start?,
            speed: speed?,
            goal_on_exit_m: goal?,
        };
        let approach = road.arm_end_m - road.junction_half_m;
        let mut ok = true;
        if approach < 20.0 {
            r.problem(
                t.line,
                "road.arm_end_m",
                "arms must reach at least 20 m beyond the junction",
            );
            ok = false;
        } else if ego.start_m.1 > approach {
            r.problem(
                e.line,
                "ego.start_m",
                format!("beyond the stop line ({approach} m from the arm's end)"),
            );
            ok = false;
        }
        if ego.goal_on_exit_m > approach {
            r.problem(
                e.line,
                "ego.goal_on_exit_m",
                format!("beyond the exit arm's end ({approach} m)"),
            );
            ok = false;
        }
        ok.then_some(RoadSpec::Intersection(road, ego))
    })();
    (spec, shape)
}
