//! The lab node: our simulator's scenario played as a motion-capture lab would see it.
//!
//! The world steps every `dt` of simulated time (`lab.speedup` × wall time); between
//! steps each body's pose is extrapolated at its speed and published at `lab.rate_hz`
//! (`PoseStamped`, the body centre, lab units = world / `scale`), with Gaussian noise
//! and dropped poses as configured. The ego is the simulator's own car-like kinematic
//! model, driven by the latest `cmd_vel` (speed → acceleration over one step, yaw rate
//! → steering angle `atan(L ω / v)`; with `command = "ackermann"` the latest
//! `AckermannDriveStamped` on `ackermann_topic`, its steering angle read as that yaw
//! rate); the surrounding traffic drives itself. Episodes
//! are announced on `episode_topic`; the outcome is the simulator's.

use crate::config::{CommandKind, RosConfig};
use crate::error::NodeFailure;
use crate::msgs::{AckermannDriveStamped, Header, PoseStamped, StringMsg, Twist};
use crate::node::{Node, Publisher};
use ogr_sim::world::Outcome;
use ogr_sim::{Action, Env, Task};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// One episode's result in the lab.
#[derive(Debug, Clone)]
pub struct LabEpisode {
    /// The task.
    pub task: Task,
    /// Its seed.
    pub seed: u64,
    /// The simulator's outcome; None when the lab stopped it (a freeze test).
    pub outcome: Option<Outcome>,
    /// Steps played.
    pub steps: usize,
}

/// A fault to inject: stop publishing poses `after` simulated seconds into the first
/// episode (every body's, or only the surrounding body nearest the ego: a lost rigid
/// body) and time how long the drive node takes to command zero.
#[derive(Debug, Clone, Copy)]
pub struct Freeze {
    /// Simulated seconds into the first episode.
    pub after: f64,
    /// Only the surrounding vehicle nearest the ego goes silent.
    pub nearest_only: bool,
}

/// The surrounding body (index into [`bodies`]) nearest the ego.
fn nearest_other(state: &[Option<(f64, f64, f64, f64)>]) -> Option<usize> {
    let (ex, ey, _, _) = state.first().copied().flatten()?;
    state
        .iter()
        .enumerate()
        .skip(1)
        .filter_map(|(i, b)| b.map(|(x, y, _, _)| (i, (x - ex).hypot(y - ey))))
        .min_by(|a, b| a.1.total_cmp(&b.1))
        .map(|(i, _)| i)
}

/// What the lab reports.
#[derive(Debug, Clone, Default)]
pub struct LabReport {
    /// The episodes, in order.
    pub episodes: Vec<LabEpisode>,
    /// With a freeze: wall seconds from the last poses published to the first zero
    /// command received (None: no zero command came within 2 s).
    pub stop_after_freeze: Option<f64>,
    /// Poses published and dropped.
    pub poses: (u64, u64),
}

struct Command {
    twist: Twist,
    at: Option<Instant>,
}

/// A standard-normal draw.
fn normal(rng: &mut ChaCha8Rng) -> f64 {
    let u1: f64 = rng.random::<f64>().max(f64::MIN_POSITIVE);
    let u2: f64 = rng.random::<f64>();
    (-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * u2).cos()
}

/// Every body's centre `(x, y, yaw, speed)` now, in the world (ego first; inactive
/// surrounding vehicles as None).
fn bodies(env: &Env) -> Vec<Option<(f64, f64, f64, f64)>> {
    let Some(w) = env.world() else {
        return Vec::new();
    };
    let e = w.ego;
    let half = w.limits.wheelbase * 0.5;
    let mut out = vec![Some((
        e.x + e.psi.cos() * half,
        e.y + e.psi.sin() * half,
        e.psi,
        e.v,
    ))];
    for (v, p) in w.traffic.vehicles.iter().zip(&w.traffic.poses) {
        out.push(v.active.then_some((p.pos.x, p.pos.y, p.psi, v.v)));
    }
    out
}

/// Runs `episodes` (task, seed) in turn, waiting first (up to 30 s) for a drive node
/// to subscribe; announces `done` at the end.
pub fn run_lab(
    cfg: &RosConfig,
    env: &mut Env,
    dt: f64,
    episodes: &[(Task, u64)],
    freeze: Option<Freeze>,
    shutdown: &AtomicBool,
    log: &mut dyn FnMut(&str),
) -> Result<LabReport, NodeFailure> {
    let node = Node::new("/ogr_lab", &cfg.master, &cfg.host)?;
    let ego_pub = node.advertise::<PoseStamped>(&cfg.bodies.ego)?;
    let others: Vec<Publisher<PoseStamped>> = cfg
        .bodies
        .others
        .iter()
        .map(|t| node.advertise(t))
        .collect::<Result<_, _>>()?;
    let announce = node.advertise::<StringMsg>(&cfg.episode_topic)?;
    let cmd = Arc::new(Mutex::new(Command {
        twist: Twist::default(),
        at: None,
    }));
    let sink = cmd.clone();
    let set = move |twist: Twist, at: Instant| {
        *sink.lock().unwrap() = Command {
            twist,
            at: Some(at),
        };
    };
    match cfg.command {
        CommandKind::Twist => node.subscribe::<Twist, _>(&cfg.cmd_vel, set),
        CommandKind::Ackermann => {
            // The speed and steering angle of a vehicle of the trained wheelbase in lab
            // units, as the yaw rate the ego's model takes.
            let wheelbase = ogr_sim::vehicle::BicycleLimits::default().wheelbase / cfg.scale;
            node.subscribe::<AckermannDriveStamped, _>(&cfg.ackermann_topic, move |a, at| {
                set(a.to_twist(wheelbase), at)
            })
        }
    }?;
    let wait_until = Instant::now() + Duration::from_secs(30);
    while announce.subscribers() == 0 || ego_pub.subscribers() == 0 {
        if Instant::now() > wait_until || shutdown.load(Ordering::Relaxed) {
            node.shutdown();
            return Err(NodeFailure::NoDriveNode {
                topic: cfg.episode_topic.clone(),
            });
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    // Let the drive node's remaining subscriptions connect.
    std::thread::sleep(Duration::from_millis(300));
    let mut rng = ChaCha8Rng::seed_from_u64(cfg.lab.seed);
    let mut report = LabReport::default();
    let mut obs = vec![0f32; env.observation_len()];
    let scale = cfg.scale;
    let pose_period = 1.0 / cfg.lab.rate_hz;
    let lab_start = Instant::now();
    let sim_clock = |at: Instant| (at - lab_start).as_secs_f64() * cfg.lab.speedup;
    let mut seq = 0u32;
    for (index, &(task, seed)) in episodes.iter().enumerate() {
        if shutdown.load(Ordering::Relaxed) {
            break;
        }
        env.reset(seed, task, &mut obs)?;
        let nbodies = bodies(env).len();
        if nbodies - 1 > others.len() {
            log(&format!(
                "lab: episode {index} has {} surrounding vehicles, {} rigid bodies are configured: the rest are not published",
                nbodies - 1,
                others.len()
            ));
        }
        announce.publish(&StringMsg(format!("start {index} {task} {seed}")));
        let t0 = sim_clock(Instant::now());
        let mut t_step = t0;
        let mut state = bodies(env);
        let mut outcome = None;
        let mut steps = 0usize;
        let mut frozen_at: Option<Instant> = None;
        let mut next_pose = Instant::now();
        let mut last_pose = Instant::now();
        let mut freeze_ref = Instant::now();
        let mut frozen_body: Option<usize> = None;
        loop {
            if shutdown.load(Ordering::Relaxed) {
                break;
            }
            let now = Instant::now();
            let t = sim_clock(now);
            if let (Some(f), None, 0) = (freeze, frozen_at, index) {
                if t - t0 >= f.after {
                    frozen_at = Some(now);
                    freeze_ref = last_pose;
                    if f.nearest_only {
                        frozen_body = nearest_other(&state);
                        let topic = frozen_body.and_then(|i| cfg.bodies.others.get(i - 1));
                        log(&format!("lab: silencing the nearest body {topic:?}"));
                    }
                    cmd.lock().unwrap().at = None;
                }
            }
            if let Some(fa) = frozen_at {
                let c = cmd.lock().unwrap();
                if c.at.is_some_and(|a| a > fa) && c.twist == Twist::default() {
                    report.stop_after_freeze = c.at.map(|a| (a - freeze_ref).as_secs_f64());
                    break;
                }
                if (now - fa).as_secs_f64() > 2.0 {
                    break;
                }
            }
            // World steps due by now.
            while t - t_step >= dt {
                let c = cmd.lock().unwrap().twist;
                let w = env.world().ok_or(NodeFailure::NotReset)?;
                let (v, wl) = (w.ego.v, w.limits.wheelbase);
                let v_cmd = c.linear[0] * scale;
                let accel = (v_cmd - v) / dt;
                let steer = (wl * c.angular[2] / v.max(0.5)).atan();
                let step = env.step_with(Action::CRUISE, &mut obs, |w, _| {
                    w.step(accel, steer);
                    Ok(())
                })?;
                steps += 1;
                t_step += dt;
                state = bodies(env);
                if step.outcome.is_some() {
                    outcome = step.outcome;
                    break;
                }
            }
            if outcome.is_some() {
                break;
            }
            if (frozen_at.is_none() || frozen_body.is_some()) && now >= next_pose {
                let ahead = t - t_step;
                let header = Header::at(seq, t, "world");
                seq = seq.wrapping_add(1);
                for (i, b) in state.iter().enumerate() {
                    let Some((x, y, yaw, v)) = *b else { continue };
                    if frozen_body == Some(i) {
                        continue;
                    }
                    let publisher = if i == 0 {
                        &ego_pub
                    } else {
                        match others.get(i - 1) {
                            Some(p) => p,
                            None => continue,
                        }
                    };
                    report.poses.0 += 1;
                    if cfg.lab.dropout > 0.0 && rng.random::<f64>() < cfg.lab.dropout {
                        report.poses.1 += 1;
                        continue;
                    }
                    let (px, py) = (x + yaw.cos() * v * ahead, y + yaw.sin() * v * ahead);
                    let n = cfg.lab.noise_position;
                    let (nx, ny) = if n > 0.0 {
                        (n * normal(&mut rng), n * normal(&mut rng))
                    } else {
                        (0.0, 0.0)
                    };
                    let nyaw = if cfg.lab.noise_yaw > 0.0 {
                        cfg.lab.noise_yaw * normal(&mut rng)
                    } else {
                        0.0
                    };
                    publisher.publish(&PoseStamped::planar(
                        header.clone(),
                        px / scale + nx,
                        py / scale + ny,
                        yaw + nyaw,
                    ));
                }
                last_pose = Instant::now();
                next_pose += Duration::from_secs_f64(pose_period);
                if next_pose < now {
                    next_pose = now;
                }
            }
            std::thread::sleep(Duration::from_micros(200));
        }
        let name = outcome.map_or("stopped", Outcome::name);
        announce.publish(&StringMsg(format!("end {index} {name}")));
        log(&format!(
            "lab: episode {index} {task} seed {seed}: {name} after {steps} steps"
        ));
        report.episodes.push(LabEpisode {
            task,
            seed,
            outcome,
            steps,
        });
        *cmd.lock().unwrap() = Command {
            twist: Twist::default(),
            at: None,
        };
        std::thread::sleep(Duration::from_millis(150));
    }
    announce.publish(&StringMsg("done".into()));
    std::thread::sleep(Duration::from_millis(100));
    node.shutdown();
    Ok(report)
}
