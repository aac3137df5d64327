//! `[traffic]`, `[[vehicle]]` and `[[event]]`: the random traffic, the named vehicles
//! and their scripted events.

use super::reader::{Reader, Tbl};
use super::road::Shape;
use crate::scenario::spec::{
    EventAction, EventSpec, Flow, ModeSpeeds, NamedVehicle, StyleMix, TrafficSpec, Trigger,
};
use crate::scenario::Scenario;
use crate::vehicle::{DrivingStyle, CAR_LENGTH};
use toml::de::DeValue;
use toml::Spanned;

/// `[traffic]` for a road of family `road`.
pub(super) fn read_traffic(r: &mut Reader, top: &Tbl, road: &Shape) -> Option<TrafficSpec> {
    let t = r.table(top, "traffic", "traffic", true)?;
    let junction = road.kind == Scenario::Intersection;
    let straight = road.kind == Scenario::Overtaking;
    let mut allowed = vec![
        "counts",
        "placement_tries",
        "min_spacing_m",
        "initial_speed",
        "styles",
        "despawn",
    ];
    if junction {
        allowed.extend([
            "stop_short_m",
            "clear_behind_ego_m",
            "desired_speed",
            "approach_speed",
        ]);
    } else {
        allowed.extend(["spawn_m", "speed_modes"]);
        if straight {
            allowed.push("clear_of_ego_m");
        }
    }
    r.only(&t, &allowed);
    let counts = counts(r, &t);
    let tries = r.int(&t, "placement_tries", 1, 10_000);
    let spacing = r.num(&t, "min_spacing_m", CAR_LENGTH + 1.0, 500.0);
    let initial = r.span(&t, "initial_speed", 0.0, 1.5);
    let styles = styles(r, &t);
    if Reader::get(&t, "despawn").is_some() {
        // One rule today: a vehicle leaves when it runs off the end of its last lane.
        r.choice(&t, "despawn", &["road_end"]);
    }
    let flow = if junction {
        let approach = road.approach_m;
        let stop_short = r.num(&t, "stop_short_m", 0.0, approach - 1.0);
        let behind = r.num(&t, "clear_behind_ego_m", 0.0, 1_000.0);
        let desired = r.span(&t, "desired_speed", 0.0, 1.5);
        let approach_speed = r.span(&t, "approach_speed", 0.0, 1.5);
        Flow::Junction {
            stop_short_m: stop_short?,
            clear_behind_ego_m: behind?,
            desired_speed: desired?,
            approach_speed: approach_speed?,
        }
    } else {
        let length = road.length_m;
        let spawn = r.span(&t, "spawn_m", 0.0, length);
        let clear = if straight {
            r.table(&t, "clear_of_ego_m", "traffic.clear_of_ego_m", false)
                .map(|c| {
                    r.only(&c, &["same_lane", "other_lanes"]);
                    let same = r.num(&c, "same_lane", 0.0, 1_000.0);
                    let other = r.num(&c, "other_lanes", 0.0, 1_000.0);
                    same.zip(other)
                })
        } else {
            None
        };
        let modes = speed_modes(r, &t);
        let clear_of_ego_m = match clear {
            Some(c) => Some(c?),
            None => None,
        };
        Flow::Lanes {
            spawn_m: spawn?,
            clear_of_ego_m,
            speed_modes: modes?,
        }
    };
    Some(TrafficSpec {
        counts: counts?,
        placement_tries: tries?,
        min_spacing_m: spacing?,
        initial_speed: initial?,
        styles: styles?,
        flow,
    })
}

fn counts(r: &mut Reader, t: &Tbl) -> Option<[usize; 4]> {
    let c = r.table(t, "counts", "traffic.counts", true)?;
    let names = ["empty", "low", "medium", "high"];
    r.only(&c, &names);
    let got = names.map(|n| r.int(&c, n, 0, 200));
    Some([got[0]?, got[1]?, got[2]?, got[3]?])
}

fn styles(r: &mut Reader, t: &Tbl) -> Option<StyleMix> {
    let Some(s) = r.table(t, "styles", "traffic.styles", false) else {
        return Reader::get(t, "styles")
            .is_none()
            .then_some(StyleMix::PAPER);
    };
    r.only(&s, &["aggressive", "normal", "conservative"]);
    let a = r.num(&s, "aggressive", 0.0, 1.0);
    let n = r.num(&s, "normal", 0.0, 1.0);
    let c = r.num(&s, "conservative", 0.0, 1.0);
    let mix = StyleMix {
        aggressive: a?,
        normal: n?,
        conservative: c?,
    };
    let sum = mix.aggressive + mix.normal + mix.conservative;
    if (sum - 1.0).abs() > 1e-9 {
        r.problem(
            s.line,
            "traffic.styles",
            format!("the shares sum to {sum}, not 1"),
        );
        return None;
    }
    Some(mix)
}

fn speed_modes(r: &mut Reader, t: &Tbl) -> Option<[ModeSpeeds; 3]> {
    let m = r.table(t, "speed_modes", "traffic.speed_modes", true)?;
    let names = ["mode0", "mode1", "mode2"];
    r.only(&m, &names);
    let paths = names.map(|n| format!("traffic.speed_modes.{n}"));
    let mut out = [None; 3];
    for (k, name) in names.iter().enumerate() {
        let Some(mt) = r.table(&m, name, &paths[k], true) else {
            continue;
        };
        r.only(&mt, &["ahead", "behind"]);
        let ahead = r.span(&mt, "ahead", 0.0, 1.5);
        let behind = r.span(&mt, "behind", 0.0, 1.5);
        out[k] = ahead
            .zip(behind)
            .map(|(ahead, behind)| ModeSpeeds { ahead, behind });
    }
    Some([out[0]?, out[1]?, out[2]?])
}

/// The tables of array `key` (`[[key]]`), each with its path `key[i]`.
fn array_tables<'a, 'i>(
    r: &mut Reader,
    top: &Tbl<'a, 'i>,
    key: &str,
) -> Vec<(String, &'a Spanned<DeValue<'i>>)> {
    let Some(v) = Reader::get(top, key) else {
        return Vec::new();
    };
    match v.get_ref() {
        DeValue::Array(a) => a
            .iter()
            .enumerate()
            .map(|(i, item)| (format!("{key}[{i}]"), item))
            .collect(),
        _ => {
            let line = r.line(v.span().start);
            r.problem(line, key, format!("expected [[{key}]] tables"));
            Vec::new()
        }
    }
}

/// `[[vehicle]]`: named vehicles on a straight road's or an on-ramp's main lanes; the
/// valid ones, and every name given (so an event naming a faulty one is not faulted).
pub(super) fn read_vehicles(
    r: &mut Reader,
    top: &Tbl,
    road: &Shape,
) -> (Vec<NamedVehicle>, Vec<String>) {
    let items = array_tables(r, top, "vehicle");
    if road.kind == Scenario::Intersection {
        if let Some((_, v)) = items.first() {
            let line = r.line(v.span().start);
            r.problem(
                line,
                "vehicle",
                "named vehicles need a straight road or an on-ramp",
            );
        }
        return (Vec::new(), Vec::new());
    }
    let mut names = Vec::new();
    let (lanes, length) = (road.lanes, road.length_m);
    let styles = ["aggressive", "normal", "conservative"];
    let mut out: Vec<(NamedVehicle, u32)> = Vec::new();
    for (path, v) in &items {
        let Some(t) = r.table_of(v, path) else {
            continue;
        };
        r.only(&t, &["name", "lane", "s_m", "speed_mps", "style"]);
        let name = r.string(&t, "name");
        if let Some((n, _)) = &name {
            names.push(n.clone());
        }
        let lane = r.int(&t, "lane", 0, lanes - 1);
        let s_m = r.num(&t, "s_m", 0.0, length);
        let speed = r.num(&t, "speed_mps", 0.0, 70.0);
        let style = if Reader::get(&t, "style").is_some() {
            r.choice(&t, "style", &styles).map(|i| {
                [
                    DrivingStyle::Aggressive,
                    DrivingStyle::Normal,
                    DrivingStyle::Conservative,
                ][i]
            })
        } else {
            Some(DrivingStyle::Normal)
        };
        let (Some((name, line)), Some(lane), Some(s_m), Some(speed_mps), Some(style)) =
            (name, lane, s_m, speed, style)
        else {
            continue;
        };
        if let Some((_, l)) = out.iter().find(|(o, _)| o.name == name) {
            r.problem(
                line,
                format!("{path}.name"),
                format!("duplicate: `{name}` is already defined at line {l}"),
            );
            continue;
        }
        if let Some((ego_lane, ego_s)) = road
            .ego_start
            .filter(|&(l, s)| l == lane && (s - s_m).abs() < CAR_LENGTH + 2.0)
        {
            let msg = format!(
                "on the ego's lane {ego_lane}, less than {} m from its start at {ego_s} m",
                CAR_LENGTH + 2.0
            );
            r.problem(t.line, format!("{path}.s_m"), msg);
            continue;
        }
        if let Some((o, _)) = out
            .iter()
            .find(|(o, _)| o.lane == lane && (o.s_m - s_m).abs() < CAR_LENGTH + 1.0)
        {
            let msg = format!(
                "overlaps vehicle `{}` (same lane, less than {} m apart)",
                o.name,
                CAR_LENGTH + 1.0
            );
            r.problem(t.line, format!("{path}.s_m"), msg);
            continue;
        }
        out.push((
            NamedVehicle {
                name,
                lane,
                s_m,
                speed_mps,
                style,
            },
            line,
        ));
    }
    (out.into_iter().map(|(v, _)| v).collect(), names)
}

/// `[[event]]`: triggers and actions of named vehicles.
pub(super) fn read_events(
    r: &mut Reader,
    top: &Tbl,
    vehicles: &[NamedVehicle],
    all_names: &[String],
) -> Option<Vec<EventSpec>> {
    let items = array_tables(r, top, "event");
    let names: Vec<&str> = all_names.iter().map(String::as_str).collect();
    let actions = ["brake", "change_lane", "cut_in"];
    let mut out = Vec::new();
    let mut ok = true;
    for (path, v) in &items {
        let Some(t) = r.table_of(v, path) else {
            ok = false;
            continue;
        };
        r.only(
            &t,
            &[
                "vehicle",
                "at_time_s",
                "ego_within_m",
                "action",
                "decel_mps2",
                "to_speed_mps",
                "direction",
            ],
        );
        let vehicle = r.string(&t, "vehicle").and_then(|(n, line)| {
            if names.is_empty() {
                r.problem(line, format!("{path}.vehicle"), "no [[vehicle]] is defined");
                return None;
            }
            r.choice_of(&n, line, &format!("{path}.vehicle"), &names)?;
            vehicles.iter().position(|v| v.name == n)
        });
        let trigger = match (
            Reader::get(&t, "at_time_s"),
            Reader::get(&t, "ego_within_m"),
        ) {
            (Some(_), None) => r.num(&t, "at_time_s", 0.0, 10_000.0).map(Trigger::Time),
            (None, Some(_)) => r
                .num(&t, "ego_within_m", 0.0, 1_000.0)
                .map(Trigger::EgoWithin),
            _ => {
                r.problem(
                    t.line,
                    path.as_str(),
                    "give exactly one trigger: at_time_s or ego_within_m",
                );
                None
            }
        };
        let action = r.choice(&t, "action", &actions).and_then(|a| {
            let extra: &[&str] = match a {
                0 => &["direction"],
                1 => &["decel_mps2", "to_speed_mps"],
                _ => &["direction", "decel_mps2", "to_speed_mps"],
            };
            for key in extra {
                if Reader::get(&t, key).is_some() {
                    let msg = format!("not used by action `{}`", actions[a]);
                    r.problem(t.line, format!("{path}.{key}"), msg);
                }
            }
            match a {
                0 => {
                    let decel = r.num(&t, "decel_mps2", 0.1, 12.0);
                    let to = r.num(&t, "to_speed_mps", 0.0, 70.0);
                    decel
                        .zip(to)
                        .map(|(decel_mps2, to_speed_mps)| EventAction::Brake {
                            decel_mps2,
                            to_speed_mps,
                        })
                }
                1 => r
                    .choice(&t, "direction", &["left", "right"])
                    .map(|d| EventAction::ChangeLane { left: d == 0 }),
                _ => Some(EventAction::CutIn),
            }
        });
        match (vehicle, trigger, action) {
            (Some(vehicle), Some(trigger), Some(action)) => out.push(EventSpec {
                vehicle,
                trigger,
                action,
            }),
            _ => ok = false,
        }
    }
    ok.then_some(out)
}
