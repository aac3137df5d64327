//! The drive node: motion-capture poses in, `cmd_vel` out.
//!
//! * Each rigid body's `PoseStamped` stream feeds a [`Track`] (velocity from the
//!   stamps). At every simulation step of wall time (`dt / lab.speedup`) the tracks,
//!   scaled into the trained world, become an [`ExternalState`]; the simulator's own
//!   [`Env::step_with`] turns it into the observation, signals and outcome (one code
//!   path with training), and the policy decides every `decision_interval` steps.
//! * The decision's reference path (the MPC's reference) is followed by pure pursuit,
//!   computed and published in the ego's pose callback, so a command answers each pose
//!   without waiting for the step (or the MPC's command, `controller = "mpc"`).
//! * A watchdog publishes a zero command and holds it for the rest of the episode when
//!   the ego's pose is stale, when a surrounding body near the ego goes silent (a lost
//!   rigid body), and on shutdown.

use crate::config::{CommandKind, Controller, RosConfig};
use crate::error::NodeFailure;
use crate::msgs::{AckermannDriveStamped, StringMsg, Twist};
use crate::node::{Node, Publisher};
use crate::pursuit;
use crate::tracks::Track;
use ogr_policy::{ActMode, Learner};
use ogr_sim::world::external::{Anchor, ExternalState, VehicleState};
use ogr_sim::{Action, Env, Task};
use std::sync::atomic::{AtomicBool, AtomicU32, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// One episode as the drive node saw it.
#[derive(Debug, Clone)]
pub struct DriveEpisode {
    /// The lab's episode number.
    pub index: u32,
    /// The task.
    pub task: String,
    /// Its seed.
    pub seed: u64,
    /// The drive node's own verdict (`success`, `collision`, …, `stopped: why`, or
    /// `running` when the lab ended it first).
    pub verdict: String,
    /// The lab's verdict, as announced.
    pub lab: String,
}

/// A safety stop.
#[derive(Debug, Clone)]
pub struct SafetyStop {
    /// Why.
    pub reason: String,
    /// Seconds from the last pose of the body concerned to the zero command.
    pub after_last_pose: f64,
}

/// What the drive node reports when it ends.
#[derive(Debug, Clone, Default)]
pub struct DriveReport {
    /// The episodes.
    pub episodes: Vec<DriveEpisode>,
    /// Pose-to-command latency of each command published in a pose callback (s).
    pub latencies: Vec<f64>,
    /// The safety stops.
    pub stops: Vec<SafetyStop>,
}

/// What the callbacks, the watchdog and the step loop share.
struct Shared {
    tracks: Vec<Track>,
    /// The reference path (trained world), rear-axle states.
    path: Vec<[f64; 4]>,
    /// An episode is being driven.
    active: bool,
    /// Why the vehicle is held stopped (until the next episode).
    stopped: Option<String>,
    /// Announcements not handled yet.
    inbox: Vec<String>,
    latencies: Vec<f64>,
    stops: Vec<SafetyStop>,
}

/// The velocity command's publisher, of the configured message type.
enum CommandOut {
    /// `geometry_msgs/Twist` as computed.
    Twist(Publisher<Twist>),
    /// `ackermann_msgs/AckermannDriveStamped` for a vehicle of this wheelbase (m, lab),
    /// numbered in order.
    Ackermann(Publisher<AckermannDriveStamped>, f64, AtomicU32),
}

impl CommandOut {
    fn publish(&self, twist: &Twist) {
        match self {
            CommandOut::Twist(p) => p.publish(twist),
            CommandOut::Ackermann(p, wheelbase, seq) => {
                let n = seq.fetch_add(1, Ordering::Relaxed);
                p.publish(&AckermannDriveStamped::from_twist(n, twist, *wheelbase));
            }
        }
    }
}

struct Ctx {
    cfg: RosConfig,
    wheelbase: f64,
    shared: Mutex<Shared>,
    cmd: CommandOut,
}

impl Ctx {
    fn zero(&self) {
        self.cmd.publish(&Twist::default());
    }

    /// The ego's rear axle `(x, y, yaw)` and speed in the trained world.
    fn ego_world(&self, t: &Track) -> Option<((f64, f64, f64), f64)> {
        let (x, y, yaw) = t.pose()?;
        let s = self.cfg.scale;
        let half = self.wheelbase * 0.5;
        Some((
            (x * s - yaw.cos() * half, y * s - yaw.sin() * half, yaw),
            t.speed() * s,
        ))
    }

    /// The ego's pose callback: pure pursuit on the current path, published now.
    fn on_ego_pose(&self, at: Instant) {
        if self.cfg.drive.controller != Controller::PurePursuit {
            return;
        }
        let sh = self.shared.lock().unwrap();
        if !sh.active || sh.stopped.is_some() || sh.path.is_empty() {
            return;
        }
        let Some((pose, speed)) = self.ego_world(&sh.tracks[0]) else {
            return;
        };
        let d = &self.cfg.drive;
        let (v, w) = pursuit::command(pose, speed, &sh.path, d.lookahead_min, d.lookahead_time);
        // Published under the lock: the watchdog's zero cannot come between the check
        // above and this command.
        self.cmd.publish(&Twist {
            linear: [v / self.cfg.scale, 0.0, 0.0],
            angular: [0.0, 0.0, w],
        });
        let mut sh = sh;
        sh.latencies.push(at.elapsed().as_secs_f64());
    }

    /// Publishes `twist` unless the episode is over or a safety stop holds (checked and
    /// sent under the one lock).
    fn publish_unless_stopped(&self, twist: &Twist) {
        let sh = self.shared.lock().unwrap();
        if sh.active && sh.stopped.is_none() {
            self.cmd.publish(twist);
        }
    }

    /// The watchdog's check: stop on a stale ego or a lost body near it.
    fn watch(&self, now: Instant) {
        let mut sh = self.shared.lock().unwrap();
        if !sh.active || sh.stopped.is_some() {
            return;
        }
        let d = &self.cfg.drive;
        let since = |t: &Track| t.received.map_or(0.0, |r| (now - r).as_secs_f64());
        let mut reason = None;
        if sh.tracks[0].stale(now, d.stale_timeout) {
            reason = Some(("stale poses of the ego".to_string(), since(&sh.tracks[0])));
        } else if let Some(((ex, ey, _), _)) = self.ego_world(&sh.tracks[0]) {
            for (i, t) in sh.tracks.iter().enumerate().skip(1) {
                let Some((x, y, _)) = t.pose() else { continue };
                let s = self.cfg.scale;
                let near = (x * s - ex).hypot(y * s - ey) <= d.lost_radius;
                if near && t.stale(now, d.stale_timeout) {
                    let topic = &self.cfg.bodies.others[i - 1];
                    reason = Some((format!("lost rigid body {topic}"), since(t)));
                    break;
                }
            }
        }
        if let Some((why, after)) = reason {
            sh.stopped = Some(why.clone());
            sh.stops.push(SafetyStop {
                reason: why,
                after_last_pose: after,
            });
            // Under the lock, so no pursuit command follows it.
            self.zero();
        }
    }

    /// The world now, from the tracks: the ego and every fresh surrounding body.
    fn external_state(&self, now: Instant) -> Option<ExternalState> {
        let sh = self.shared.lock().unwrap();
        let s = self.cfg.scale;
        let state = |t: &Track| {
            t.pose().map(|(x, y, yaw)| VehicleState {
                x: x * s,
                y: y * s,
                heading: yaw,
                speed: t.speed() * s,
                accel: 0.0,
            })
        };
        let ego = state(&sh.tracks[0])?;
        let others = sh.tracks[1..]
            .iter()
            .filter(|t| !t.stale(now, self.cfg.drive.stale_timeout))
            .filter_map(state)
            .collect();
        Some(ExternalState {
            ego,
            ego_anchor: Anchor::Centre,
            others,
            ..Default::default()
        })
    }
}

/// An episode the lab announced.
struct Running {
    index: u32,
    task: Task,
    seed: u64,
    action: Action,
    steps: usize,
    verdict: Option<String>,
}

/// Runs the drive node (simulation steps of `dt` seconds) until the lab says `done` or `shutdown` is set; the vehicle is
/// commanded to zero before it returns.
pub fn drive(
    cfg: &RosConfig,
    policy: &mut Learner,
    env: &mut Env,
    decision_interval: usize,
    dt: f64,
    shutdown: &AtomicBool,
    log: &mut dyn FnMut(&str),
) -> Result<DriveReport, NodeFailure> {
    let node = Node::new("/ogr_drive", &cfg.master, &cfg.host)?;
    let wheelbase = ogr_sim::vehicle::BicycleLimits::default().wheelbase;
    let cmd = match cfg.command {
        CommandKind::Twist => node.advertise(&cfg.cmd_vel).map(CommandOut::Twist),
        CommandKind::Ackermann => node
            .advertise(&cfg.ackermann_topic)
            .map(|p| CommandOut::Ackermann(p, wheelbase / cfg.scale, AtomicU32::new(0))),
    }?;
    let ctx = Arc::new(Ctx {
        cfg: cfg.clone(),
        wheelbase,
        shared: Mutex::new(Shared {
            tracks: vec![Track::default(); 1 + cfg.bodies.others.len()],
            path: Vec::new(),
            active: false,
            stopped: None,
            inbox: Vec::new(),
            latencies: Vec::new(),
            stops: Vec::new(),
        }),
        cmd,
    });
    let topics = std::iter::once(&cfg.bodies.ego).chain(&cfg.bodies.others);
    for (i, topic) in topics.enumerate() {
        let c = ctx.clone();
        let window = cfg.drive.velocity_window;
        node.subscribe::<crate::msgs::PoseStamped, _>(topic, move |p, at| {
            let yaw = p.yaw();
            c.shared.lock().unwrap().tracks[i].push(
                p.header.stamp(),
                p.position[0],
                p.position[1],
                yaw,
                at,
                window,
            );
            if i == 0 {
                c.on_ego_pose(at);
            }
        })?;
    }
    let c = ctx.clone();
    node.subscribe::<StringMsg, _>(&cfg.episode_topic, move |m, _| {
        c.shared.lock().unwrap().inbox.push(m.0);
    })?;
    let watchdog_stop = Arc::new(AtomicBool::new(false));
    let (c, ws) = (ctx.clone(), watchdog_stop.clone());
    let watchdog = std::thread::spawn(move || {
        while !ws.load(Ordering::Relaxed) {
            c.watch(Instant::now());
            std::thread::sleep(Duration::from_millis(2));
        }
    });
    log(&format!(
        "drive: subscribed to {} bodies, publishing {}",
        1 + cfg.bodies.others.len(),
        cfg.command_topic()
    ));

    let period = Duration::from_secs_f64(dt / cfg.lab.speedup);
    let mut obs = vec![0f32; env.observation_len()];
    let mut running: Option<Running> = None;
    let mut report = DriveReport::default();
    let mut next = Instant::now();
    let result = loop {
        if shutdown.load(Ordering::Relaxed) {
            break Ok(());
        }
        let inbox = std::mem::take(&mut ctx.shared.lock().unwrap().inbox);
        let mut done = false;
        for msg in inbox {
            let words: Vec<&str> = msg.split_whitespace().collect();
            match words.as_slice() {
                ["start", i, task, seed] => {
                    let (Ok(index), Ok(task), Ok(seed)) = (i.parse(), task.parse(), seed.parse())
                    else {
                        log(&format!("drive: ignoring the announcement `{msg}`"));
                        continue;
                    };
                    let mut sh = ctx.shared.lock().unwrap();
                    sh.tracks.iter_mut().for_each(Track::clear);
                    sh.path.clear();
                    sh.active = false;
                    sh.stopped = None;
                    running = Some(Running {
                        index,
                        task,
                        seed,
                        action: Action::CRUISE,
                        steps: 0,
                        verdict: None,
                    });
                }
                ["end", i, outcome] => {
                    ctx.shared.lock().unwrap().active = false;
                    ctx.zero();
                    if let Some(r) = running.take().filter(|r| i.parse() == Ok(r.index)) {
                        let stopped = ctx.shared.lock().unwrap().stopped.clone();
                        let verdict = r.verdict.or(stopped.map(|s| format!("stopped: {s}")));
                        let e = DriveEpisode {
                            index: r.index,
                            task: r.task.to_string(),
                            seed: r.seed,
                            verdict: verdict.unwrap_or_else(|| "running".into()),
                            lab: outcome.to_string(),
                        };
                        log(&format!(
                            "drive: episode {} {} seed {}: drive {}, lab {}",
                            e.index, e.task, e.seed, e.verdict, e.lab
                        ));
                        report.episodes.push(e);
                    }
                }
                ["done"] => done = true,
                _ => log(&format!("drive: ignoring the announcement `{msg}`")),
            }
        }
        if done {
            break Ok(());
        }
        if let Some(r) = running.as_mut() {
            if let Err(e) = tick(&ctx, r, policy, env, decision_interval, &mut obs) {
                break Err(e);
            }
        }
        next += period;
        let now = Instant::now();
        if next > now {
            std::thread::sleep(next - now);
        } else {
            next = now;
        }
    };
    ctx.shared.lock().unwrap().active = false;
    ctx.zero();
    watchdog_stop.store(true, Ordering::Relaxed);
    watchdog.join().ok();
    node.shutdown();
    let mut sh = ctx.shared.lock().unwrap();
    report.latencies = std::mem::take(&mut sh.latencies);
    report.stops = std::mem::take(&mut sh.stops);
    result.map(|()| report)
}

fn env_dt(env: &Env) -> f64 {
    env.world().map_or(0.1, |w| w.dt)
}

/// One simulation step of the episode being driven: reset on its first, then
/// observe, decide, and publish the new reference.
fn tick(
    ctx: &Ctx,
    r: &mut Running,
    policy: &mut Learner,
    env: &mut Env,
    interval: usize,
    obs: &mut [f32],
) -> Result<(), NodeFailure> {
    let now = Instant::now();
    let (active, stopped) = {
        let sh = ctx.shared.lock().unwrap();
        (sh.active, sh.stopped.is_some())
    };
    if stopped || r.verdict.is_some() {
        return Ok(());
    }
    let fresh = !ctx.shared.lock().unwrap().tracks[0].stale(now, ctx.cfg.drive.stale_timeout);
    let Some(state) = ctx.external_state(now).filter(|_| fresh) else {
        return Ok(()); // waiting for the ego's first poses
    };
    let act = |policy: &mut Learner, obs: &[f32]| -> Result<Action, NodeFailure> {
        let a = policy.act(obs, ActMode::Greedy)?;
        match a[..] {
            [w, s, l] => Ok(Action::from_indices([w, s, l])?),
            _ => Err(NodeFailure::ActionHeads(a.len())),
        }
    };
    if !active {
        env.reset_with(r.seed, r.task, obs, |w| w.set_external(&state))?;
        r.action = act(policy, obs)?;
        ctx.shared.lock().unwrap().active = true;
    }
    let mut mpc_cmd = [0.0; 2];
    let step = env.step_with(r.action, obs, |w, cmd| {
        mpc_cmd = cmd;
        let u = w.limit_input(cmd[0], cmd[1]);
        w.advance_external(u, &state)
    })?;
    r.steps += 1;
    ctx.shared.lock().unwrap().path = env.reference().to_vec();
    if ctx.cfg.drive.controller == Controller::Mpc {
        let v = state.ego.speed + mpc_cmd[0] * env_dt(env);
        let w = v * mpc_cmd[1].tan() / ctx.wheelbase;
        ctx.publish_unless_stopped(&Twist {
            linear: [v.max(0.0) / ctx.cfg.scale, 0.0, 0.0],
            angular: [0.0, 0.0, w],
        });
    }
    if let Some(o) = step.outcome {
        r.verdict = Some(o.name().to_string());
        ctx.shared.lock().unwrap().path.clear();
        ctx.zero();
    } else if r.steps.is_multiple_of(interval.max(1)) {
        r.action = act(policy, obs)?;
    }
    Ok(())
}
