//! The heuristic reward generator's library of reward terms: named components, each
//! with a few alternative expressions over registry variables and a base weight.

/// One way to write a term: a Rhai expression with `{w}` (the weight) and `{w10}`
/// (ten times it), and the variables it reads.
pub struct Variant {
    /// The expression.
    pub expr: &'static str,
    /// Variables it reads.
    pub reads: &'static [&'static str],
}

/// A reward term.
pub struct Term {
    /// Component name.
    pub name: &'static str,
    /// What it means (for the analysis).
    pub meaning: &'static str,
    /// "dense" or "terminal".
    pub kind: &'static str,
    /// Nominal per-step range at weight 1.
    pub range: [f64; 2],
    /// Weight at emphasis 1.
    pub base_weight: f64,
    /// In every blueprint the analyst writes (the others join for one kind of scenario,
    /// or once driving is refined).
    pub core: bool,
    /// Alternatives.
    pub variants: &'static [Variant],
    /// A variable the registry may lack that an ideal form of this term needs, with its
    /// proposal (type, unit, meaning, how to compute).
    pub wants: Option<[&'static str; 5]>,
}

/// The library.
pub const TERMS: &[Term] = &[
    Term {
        name: "progress",
        meaning: "distance gained along the route this step",
        kind: "dense",
        range: [-1.0, 1.0],
        base_weight: 1.0,
        core: true,
        variants: &[
            Variant { expr: "{w} * clamp(obs.progress_step / 2.5, -1.0, 1.0)", reads: &["progress_step"] },
            Variant { expr: "{w} * tanh(obs.progress_step / 2.0)", reads: &["progress_step"] },
        ],
        wants: None,
    },
    Term {
        name: "speed",
        meaning: "tracking the speed limit without exceeding it",
        kind: "dense",
        range: [-1.0, 1.0],
        base_weight: 0.5,
        core: true,
        variants: &[
            Variant {
                expr: "if obs.speed_ratio <= 1.0 { {w} * obs.speed_ratio } else { {w} * (1.0 - 3.0 * (obs.speed_ratio - 1.0)) }",
                reads: &["speed_ratio"],
            },
            Variant { expr: "-{w} * min(abs(obs.speed_ratio - 0.9), 1.0)", reads: &["speed_ratio"] },
        ],
        wants: None,
    },
    Term {
        name: "safety",
        meaning: "keeping time to collision large; a collision costs much more",
        kind: "dense",
        range: [-10.0, 0.0],
        base_weight: 1.0,
        core: true,
        variants: &[
            Variant {
                expr: "if obs.collision { -{w10} } else { -{w} * exp(-clamp(obs.min_ttc, 0.0, 10.0) / 1.5) }",
                reads: &["collision", "min_ttc"],
            },
            Variant {
                expr: "if obs.collision { -{w10} } else if obs.min_ttc < 3.0 { -{w} * (3.0 - obs.min_ttc) / 3.0 } else { 0.0 }",
                reads: &["collision", "min_ttc"],
            },
            Variant {
                expr: "if obs.collision { -{w10} } else { -{w} * clamp(1.0 - obs.nearest_vehicle_distance / 10.0, 0.0, 1.0) }",
                reads: &["collision", "nearest_vehicle_distance"],
            },
        ],
        wants: None,
    },
    Term {
        name: "headway",
        meaning: "keeping at least a two-second gap to the vehicle ahead",
        kind: "dense",
        range: [-1.0, 0.0],
        base_weight: 0.5,
        core: true,
        variants: &[
            Variant {
                expr: "if obs.front_gap / max(obs.ego_speed, 1.0) < 2.0 { -{w} * (2.0 - obs.front_gap / max(obs.ego_speed, 1.0)) / 2.0 } else { 0.0 }",
                reads: &["front_gap", "ego_speed"],
            },
            Variant {
                expr: "if obs.front_gap < 2.0 * obs.ego_speed { -{w} * (1.0 - obs.front_gap / max(2.0 * obs.ego_speed, 1.0)) } else { 0.0 }",
                reads: &["front_gap", "ego_speed"],
            },
        ],
        wants: None,
    },
    Term {
        name: "lane_keeping",
        meaning: "staying near the lane centre and aligned with it",
        kind: "dense",
        range: [-1.0, 0.0],
        base_weight: 0.3,
        core: true,
        variants: &[
            Variant {
                expr: "-{w} * (min(abs(obs.lane_offset), 2.0) / 2.0 + abs(obs.heading_error))",
                reads: &["lane_offset", "heading_error"],
            },
            Variant {
                expr: "-{w} * min(obs.lane_offset * obs.lane_offset, 4.0) / 4.0 - {w} * min(abs(obs.heading_error), 1.0)",
                reads: &["lane_offset", "heading_error"],
            },
        ],
        wants: None,
    },
    Term {
        name: "comfort",
        meaning: "smooth longitudinal and steering inputs",
        kind: "dense",
        range: [-1.0, 0.0],
        base_weight: 0.2,
        core: true,
        variants: &[
            Variant {
                expr: "-{w} * (min(abs(obs.ego_jerk), 20.0) / 20.0 + min(abs(obs.steering_rate), 2.0) / 4.0)",
                reads: &["ego_jerk", "steering_rate"],
            },
            Variant {
                expr: "-{w} * (min(obs.ego_accel * obs.ego_accel, 25.0) / 25.0 + min(abs(obs.yaw_rate), 1.0) / 2.0)",
                reads: &["ego_accel", "yaw_rate"],
            },
        ],
        wants: None,
    },
    Term {
        name: "lateral_comfort",
        meaning: "low lateral acceleration in lane changes and turns",
        kind: "dense",
        range: [-1.0, 0.0],
        base_weight: 0.2,
        core: false,
        variants: &[Variant { expr: "-{w} * min(abs(obs.lateral_accel), 5.0) / 5.0", reads: &["lateral_accel"] }],
        wants: Some([
            "lateral_accel",
            "float",
            "m/s^2",
            "Lateral acceleration of the ego in its own frame.",
            "ego_speed * yaw_rate (or the vehicle model's lateral acceleration directly)",
        ]),
    },
    Term {
        name: "lane_change",
        meaning: "a small cost per lane change, so changes are purposeful",
        kind: "dense",
        range: [-1.0, 0.0],
        base_weight: 0.1,
        core: false,
        variants: &[
            Variant { expr: "if obs.lane_change { -{w} } else { 0.0 }", reads: &["lane_change"] },
            Variant { expr: "if obs.lane_change && obs.front_gap > 60.0 { -{w} } else { 0.0 }", reads: &["lane_change", "front_gap"] },
        ],
        wants: None,
    },
    Term {
        name: "yielding",
        meaning: "not pressing into the conflict area when another vehicle is close",
        kind: "dense",
        range: [-1.0, 0.0],
        base_weight: 0.5,
        core: false,
        variants: &[Variant {
            expr: "if obs.in_intersection && obs.min_ttc < 2.5 { -{w} * (2.5 - obs.min_ttc) / 2.5 } else { 0.0 }",
            reads: &["in_intersection", "min_ttc"],
        }],
        wants: None,
    },
    Term {
        name: "terminal",
        meaning: "bonus on success; penalties on collision, leaving the road and timeout; a small time cost",
        kind: "terminal",
        range: [-10.0, 10.0],
        base_weight: 1.0,
        core: true,
        variants: &[Variant {
            expr: "if obs.success { {w10} } else if obs.collision || obs.off_road { -{w10} } else if obs.timeout { -{t5} } else { -{t001} }",
            reads: &["success", "collision", "off_road", "timeout"],
        }],
        wants: None,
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

/// The variant's expression with weights filled in. `time_weight` scales the timeout
/// penalty and time cost of the terminal term (the progress emphasis).
pub fn fill(variant: &Variant, w: f64, time_weight: f64) -> String {
    variant
        .expr
        .replace("{w10}", &lit(10.0 * w))
        .replace("{t5}", &lit(5.0 * time_weight))
        .replace("{t001}", &lit(0.01 * time_weight))
        .replace("{w}", &lit(w))
}
