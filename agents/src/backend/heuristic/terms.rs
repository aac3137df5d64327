//! The heuristic reward generator's library of reward terms: named components, each
//! with a few alternative expressions over registry variables and a base weight.
//!
//! Every term is written on one scale ([`Scales`]), so that the outcomes of an episode
//! are ordered by construction — success > timeout > stopped > collision, the order
//! `ogr_engine::audit` checks on recorded episodes before a reward trains:
//!
//! * `progress` pays `{p}` (10 at emphasis 1) over the whole route, whatever its length;
//! * `terminal` pays `{s}` = 10 for a success and costs `{t}` ≥ 5 for a timeout;
//! * `collision` costs `{c}` for a collision or leaving the road: at least 30, and at
//!   least 10 more than a success can earn (`{p} + {s}`), so crashing never pays;
//! * dense shaping terms cost at most `{d}` = 0.01 × their weight per 0.1 s step (4 ×
//!   the weight over a 40 s timeout), and event terms (a lane change into a short gap)
//!   at most `{e}` = 0.05 × their weight per step while the event lasts; the weights of
//!   all shaping terms together are scaled to at most [`DENSE_BUDGET`], so the shaping of
//!   a whole episode cannot lift a timeout above a success or a collision above a stop.
//!
//! Safety terms are bounded and about the lanes that matter: the leader's time to
//! collision, and the gap to the vehicles of the lane a lane change moves into. The
//! variables they need best (`leader_ttc`, `target_lane_*`) are proposed to the registry
//! when it lacks them ([`Term::wants`]); until a maintainer adds them, the terms fall
//! back to forms over the variables the registry has.

/// One way to write a term: a Rhai expression with placeholders for the scales
/// (`{d}`, `{e}`, `{p}`, `{s}`, `{t}`, `{c}`, see `Scales`) and the variables it reads.
pub struct Variant {
    /// The expression.
    pub expr: &'static str,
    /// Variables it reads.
    pub reads: &'static [&'static str],
}

/// How a term enters the return.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kind {
    /// Route progress (`{p}` over the route).
    Progress,
    /// A shaping cost on every step (`{d}` per step at most).
    Dense,
    /// A shaping cost while an event lasts (`{e}` per step at most).
    Event,
    /// The outcome: success and timeout (`{s}`, `{t}`).
    Terminal,
    /// The collision cost (`{c}`).
    Collision,
}

impl Kind {
    /// "dense" or "terminal", as the reward analysis describes terms.
    pub fn name(self) -> &'static str {
        match self {
            Kind::Progress | Kind::Dense | Kind::Event => "dense",
            Kind::Terminal | Kind::Collision => "terminal",
        }
    }

    /// Whether the term is shaping (its weight counts against [`DENSE_BUDGET`]).
    pub fn shapes(self) -> bool {
        matches!(self, Kind::Dense | Kind::Event)
    }
}

/// A variable the registry may lack, as the generator proposes it: name, type, unit,
/// meaning and how to compute it.
pub type Wanted = [&'static str; 5];

/// A reward term.
pub struct Term {
    /// Component name.
    pub name: &'static str,
    /// What it means (for the analysis).
    pub meaning: &'static str,
    /// How it enters the return.
    pub kind: Kind,
    /// Nominal range of its episode sum at emphasis 1 (what the analysis reports).
    pub range: [f64; 2],
    /// Weight at emphasis 1.
    pub base_weight: f64,
    /// In every blueprint the analyst writes (the others join for one kind of scenario,
    /// or once driving is refined).
    pub core: bool,
    /// Alternatives, the best first.
    pub variants: &'static [Variant],
    /// Variables the registry may lack that the best variant needs; proposed for review
    /// whenever the registry lacks one of them.
    pub wants: &'static [Wanted],
}

/// The most the weights of all shaping terms may add up to.
pub const DENSE_BUDGET: f64 = 2.5;
/// Per-step cost of a dense term at weight 1.
pub const DENSE_STEP: f64 = 0.01;
/// Per-step cost of an event term at weight 1.
pub const EVENT_STEP: f64 = 0.05;
/// What progress pays over the whole route at emphasis 1.
pub const PROGRESS_TOTAL: f64 = 10.0;
/// What a success pays.
pub const SUCCESS: f64 = 10.0;
/// What a timeout costs at emphasis 1.
pub const TIMEOUT: f64 = 5.0;
/// What a collision costs at emphasis 1.
pub const COLLISION: f64 = 30.0;

const LEADER_TTC: Wanted = [
    "leader_ttc",
    "float",
    "s",
    "Time to collision with the leader in the ego's lane at the current speeds (10 when none or not closing).",
    "signal leader_ttc: bumper gap to the ego lane's leader over the closing speed along the lane",
];
const TARGET_REAR_GAP: Wanted = [
    "target_lane_rear_gap",
    "float",
    "m",
    "Bumper gap to the nearest vehicle behind in the lane the ego is moving into (the target lane during a lane change, else its own; 100 when none).",
    "signal target_lane_rear_gap",
];
const TARGET_REAR_CLOSING: Wanted = [
    "target_lane_rear_closing",
    "float",
    "m/s",
    "How fast that vehicle behind closes in: its speed minus the ego's along the lane (0 when none).",
    "signal target_lane_rear_closing",
];
const TARGET_FRONT_GAP: Wanted = [
    "target_lane_front_gap",
    "float",
    "m",
    "Bumper gap to the nearest vehicle ahead in the lane the ego is moving into (100 when none).",
    "signal target_lane_front_gap",
];

/// The library.
pub const TERMS: &[Term] = &[
    Term {
        name: "progress",
        meaning: "distance gained along the route, 10 over the whole route",
        kind: Kind::Progress,
        range: [0.0, 10.0],
        base_weight: 1.0,
        core: true,
        variants: &[
            Variant { expr: "{p} * clamp(obs.progress_step / max(obs.route_length, 1.0), -0.05, 0.05)", reads: &["progress_step", "route_length"] },
            Variant { expr: "{p} * obs.progress_step / max(obs.route_length, 1.0)", reads: &["progress_step", "route_length"] },
        ],
        wants: &[],
    },
    Term {
        name: "speed",
        meaning: "a cost for driving below the speed limit or above it",
        kind: Kind::Dense,
        range: [-4.0, 0.0],
        base_weight: 0.6,
        core: true,
        variants: &[
            Variant {
                expr: "if obs.speed_ratio <= 1.0 { -{d} * (1.0 - obs.speed_ratio) } else { -{d} * min(3.0 * (obs.speed_ratio - 1.0), 1.0) }",
                reads: &["speed_ratio"],
            },
            Variant { expr: "-{d} * min(abs(obs.speed_ratio - 0.9) / 0.9, 1.0)", reads: &["speed_ratio"] },
        ],
        wants: &[],
    },
    Term {
        name: "leader_safety",
        meaning: "a bounded cost while the time to collision with the leader in the ego's lane is short",
        kind: Kind::Dense,
        range: [-4.0, 0.0],
        base_weight: 0.6,
        core: true,
        variants: &[
            Variant { expr: "-{d} * clamp((3.0 - obs.leader_ttc) / 3.0, 0.0, 1.0)", reads: &["leader_ttc"] },
            Variant {
                expr: "if obs.front_rel_speed < 0.0 { -{d} * clamp(1.0 + 3.0 * obs.front_rel_speed / max(obs.front_gap, 1.0), 0.0, 1.0) } else { 0.0 }",
                reads: &["front_rel_speed", "front_gap"],
            },
        ],
        wants: &[LEADER_TTC],
    },
    Term {
        name: "headway",
        meaning: "keeping at least a two-second gap to the vehicle ahead",
        kind: Kind::Dense,
        range: [-4.0, 0.0],
        base_weight: 0.4,
        core: true,
        variants: &[
            Variant {
                expr: "if obs.front_gap / max(obs.ego_speed, 1.0) < 2.0 { -{d} * (2.0 - obs.front_gap / max(obs.ego_speed, 1.0)) / 2.0 } else { 0.0 }",
                reads: &["front_gap", "ego_speed"],
            },
            Variant {
                expr: "if obs.front_gap < 2.0 * obs.ego_speed { -{d} * (1.0 - obs.front_gap / max(2.0 * obs.ego_speed, 1.0)) } else { 0.0 }",
                reads: &["front_gap", "ego_speed"],
            },
        ],
        wants: &[],
    },
    Term {
        name: "lane_keeping",
        meaning: "staying near the lane centre and aligned with it",
        kind: Kind::Dense,
        range: [-4.0, 0.0],
        base_weight: 0.3,
        core: true,
        variants: &[
            Variant {
                expr: "-{d} * min(min(abs(obs.lane_offset), 2.0) / 2.0 + abs(obs.heading_error), 1.0)",
                reads: &["lane_offset", "heading_error"],
            },
            Variant {
                expr: "-{d} * min(min(obs.lane_offset * obs.lane_offset, 4.0) / 4.0 + min(abs(obs.heading_error), 1.0), 1.0)",
                reads: &["lane_offset", "heading_error"],
            },
        ],
        wants: &[],
    },
    Term {
        name: "comfort",
        meaning: "smooth longitudinal and steering inputs",
        kind: Kind::Dense,
        range: [-4.0, 0.0],
        base_weight: 0.2,
        core: true,
        variants: &[
            Variant {
                expr: "-{d} * (min(abs(obs.ego_jerk), 20.0) / 40.0 + min(abs(obs.steering_rate), 2.0) / 4.0)",
                reads: &["ego_jerk", "steering_rate"],
            },
            Variant {
                expr: "-{d} * (min(obs.ego_accel * obs.ego_accel, 25.0) / 50.0 + min(abs(obs.yaw_rate), 1.0) / 2.0)",
                reads: &["ego_accel", "yaw_rate"],
            },
        ],
        wants: &[],
    },
    Term {
        name: "collision",
        meaning: "a collision or leaving the road costs more than a successful episode earns",
        kind: Kind::Collision,
        range: [-30.0, 0.0],
        base_weight: 1.0,
        core: true,
        variants: &[Variant {
            expr: "if obs.collision || obs.off_road { -{c} } else { 0.0 }",
            reads: &["collision", "off_road"],
        }],
        wants: &[],
    },
    Term {
        name: "terminal",
        meaning: "a bonus on success, a penalty on timeout",
        kind: Kind::Terminal,
        range: [-5.0, 10.0],
        base_weight: 1.0,
        core: true,
        variants: &[Variant {
            expr: "if obs.success { {s} } else if obs.timeout { -{t} } else { 0.0 }",
            reads: &["success", "timeout"],
        }],
        wants: &[],
    },
    Term {
        name: "gap_acceptance",
        meaning: "a cost for changing lanes into a gap too short for the vehicles of the target lane",
        kind: Kind::Event,
        range: [-3.0, 0.0],
        base_weight: 0.5,
        core: false,
        variants: &[
            Variant {
                expr: "if obs.lane_change { -{e} * min(clamp(1.0 - obs.target_lane_rear_gap / (5.0 + 1.5 * max(obs.target_lane_rear_closing, 0.0)), 0.0, 1.0) + clamp(1.0 - obs.target_lane_front_gap / 5.0, 0.0, 1.0), 1.0) } else { 0.0 }",
                reads: &["lane_change", "target_lane_rear_gap", "target_lane_rear_closing", "target_lane_front_gap"],
            },
            Variant {
                expr: "if obs.lane_change && !obs.left_lane_free && !obs.right_lane_free { -{e} } else { 0.0 }",
                reads: &["lane_change", "left_lane_free", "right_lane_free"],
            },
        ],
        wants: &[TARGET_REAR_GAP, TARGET_REAR_CLOSING, TARGET_FRONT_GAP],
    },
    Term {
        name: "lateral_comfort",
        meaning: "low lateral acceleration in lane changes and turns",
        kind: Kind::Dense,
        range: [-4.0, 0.0],
        base_weight: 0.2,
        core: false,
        variants: &[Variant { expr: "-{d} * min(abs(obs.lateral_accel), 5.0) / 5.0", reads: &["lateral_accel"] }],
        wants: &[[
            "lateral_accel",
            "float",
            "m/s^2",
            "Lateral acceleration of the ego in its own frame.",
            "ego_speed * yaw_rate (or the vehicle model's lateral acceleration directly)",
        ]],
    },
    Term {
        name: "lane_change",
        meaning: "a small cost while changing lanes, so changes are purposeful",
        kind: Kind::Dense,
        range: [-4.0, 0.0],
        base_weight: 0.2,
        core: false,
        variants: &[
            Variant { expr: "if obs.lane_change { -{d} } else { 0.0 }", reads: &["lane_change"] },
            Variant { expr: "if obs.lane_change && obs.front_gap > 60.0 { -{d} } else { 0.0 }", reads: &["lane_change", "front_gap"] },
        ],
        wants: &[],
    },
    Term {
        name: "yielding",
        meaning: "not pressing into the conflict area when another vehicle is close",
        kind: Kind::Dense,
        range: [-4.0, 0.0],
        base_weight: 0.5,
        core: false,
        variants: &[Variant {
            expr: "if obs.in_intersection && obs.min_ttc < 2.5 { -{d} * (2.5 - obs.min_ttc) / 2.5 } else { 0.0 }",
            reads: &["in_intersection", "min_ttc"],
        }],
        wants: &[],
    },
];

/// The names of the [`Term::core`] terms, in library order.
pub fn core_names() -> impl Iterator<Item = &'static str> {
    TERMS.iter().filter(|t| t.core).map(|t| t.name)
}

/// The term called `name`.
pub fn term(name: &str) -> Option<&'static Term> {
    TERMS.iter().find(|t| t.name == name)
}

/// `x` as a Rhai float literal (always with a decimal point).
pub fn lit(x: f64) -> String {
    let s = format!("{x:.4}");
    let s = s.trim_end_matches('0');
    if s.ends_with('.') {
        format!("{s}0")
    } else {
        s.to_string()
    }
}

/// The numbers a reward's placeholders take (see the module documentation).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Scales {
    /// What progress pays over the route.
    pub progress: f64,
    /// What a success pays.
    pub success: f64,
    /// What a timeout costs.
    pub timeout: f64,
    /// What a collision costs.
    pub collision: f64,
}

impl Scales {
    /// The scales for these emphases (1 = the library's defaults), with the collision
    /// cost kept at least 10 above what a success can earn.
    pub fn new(progress: f64, timeout: f64, collision: f64) -> Scales {
        let progress = PROGRESS_TOTAL * progress.clamp(0.5, 2.0);
        let collision = (COLLISION * collision.clamp(1.0, 3.0)).max(progress + SUCCESS + 10.0);
        Scales {
            progress,
            success: SUCCESS,
            timeout: TIMEOUT * timeout.clamp(1.0, 1.6),
            collision,
        }
    }
}

/// The variant's expression with a term of weight `w` filled in on `scales`.
pub fn fill(variant: &Variant, w: f64, scales: &Scales) -> String {
    variant
        .expr
        .replace("{d}", &lit(DENSE_STEP * w))
        .replace("{e}", &lit(EVENT_STEP * w))
        .replace("{p}", &lit(scales.progress))
        .replace("{s}", &lit(scales.success))
        .replace("{t}", &lit(scales.timeout))
        .replace("{c}", &lit(scales.collision))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_placeholder_is_filled_and_every_shaping_term_is_bounded() {
        let scales = Scales::new(1.0, 1.0, 1.0);
        for t in TERMS {
            for v in t.variants {
                let e = fill(v, 1.0, &scales);
                for ph in ["{d}", "{e}", "{p}", "{s}", "{t}", "{c}"] {
                    assert!(!e.contains(ph), "{}: {e}", t.name);
                }
                // A shaping term's coefficient is one of the per-step scales.
                if t.kind.shapes() {
                    assert!(
                        e.contains(&lit(DENSE_STEP)) || e.contains(&lit(EVENT_STEP)),
                        "{}: {e}",
                        t.name
                    );
                }
            }
            // Wanted variables are read by the best variant.
            for w in t.wants {
                assert!(t.variants[0].reads.contains(&w[0]), "{}: {}", t.name, w[0]);
            }
        }
    }

    #[test]
    fn a_collision_costs_more_than_a_success_can_earn() {
        for p in [0.5, 1.0, 2.0, 5.0] {
            for c in [0.2, 1.0, 3.0] {
                let s = Scales::new(p, 1.0, c);
                assert!(s.collision >= s.progress + s.success + 10.0, "{s:?}");
                assert!(s.timeout < s.success, "{s:?}");
            }
        }
    }
}
