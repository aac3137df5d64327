//! A world given from outside: another simulator (through the bridge), recorded or live
//! poses (motion capture) supply the states of the ego and the surrounding vehicles, and
//! the [`World`] built from a scenario's road network is overwritten with them. The
//! policy's observation ([`crate::observation::write`]), the signals and the outcome
//! checks then read that world exactly as they read the in-process one: there is one
//! code path, and [`crate::env::Env::reset_with`] / [`crate::env::Env::step_with`] run
//! the decoding and the MPC around it.
//!
//! States are SI units in the simulator's frame: x along the road, y to its left,
//! headings counter-clockwise from +x (a simulator with another convention converts in
//! its adapter). A surrounding vehicle is its body centre; the ego is its body centre or
//! its rear axle ([`Anchor`]).

use super::World;
use crate::error::SimError;
use crate::geometry::{heading_vec, Pose, Vec2};
use crate::traffic::Sv;
use crate::vehicle::idm::IdmParams;
use crate::vehicle::{BicycleState, DrivingStyle, StyleParams};

/// One vehicle's state as an outside source gives it.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct VehicleState {
    /// Position x (m).
    pub x: f64,
    /// Position y (m).
    pub y: f64,
    /// Heading (rad, counter-clockwise from +x).
    pub heading: f64,
    /// Speed (m/s, along the heading).
    pub speed: f64,
    /// Longitudinal acceleration (m/s²; 0 when the source does not know it).
    pub accel: f64,
}

impl VehicleState {
    fn check(&self, what: &str) -> Result<(), String> {
        let fields = [
            ("x", self.x),
            ("y", self.y),
            ("heading", self.heading),
            ("speed", self.speed),
            ("accel", self.accel),
        ];
        match fields.iter().find(|(_, v)| !v.is_finite()) {
            Some((name, v)) => Err(format!("{what}: `{name}` is {v}, not a finite number")),
            None => Ok(()),
        }
    }
}

/// Which point of the ego [`ExternalState::ego`] places.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Anchor {
    /// The body centre (what highway-env, CARLA and motion capture report).
    #[default]
    Centre,
    /// The rear axle (the reference point of the simulator's bicycle model).
    RearAxle,
}

/// The states of one instant of a world given from outside.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct ExternalState {
    /// The ego.
    pub ego: VehicleState,
    /// The point of the ego `ego` places.
    pub ego_anchor: Anchor,
    /// The surrounding vehicles present now, in a stable order.
    pub others: Vec<VehicleState>,
    /// The source's own collision verdict; None: the simulator's box check decides.
    pub collision: Option<bool>,
    /// The source's own off-road verdict; None: the simulator's road network decides.
    pub off_road: Option<bool>,
    /// The source's own reward of the step that led here (the `sim_reward` signal; 0
    /// when None).
    pub reward: Option<f64>,
}

impl ExternalState {
    /// The states of `world` now (its ego at the rear axle, its active vehicles in
    /// index order, no verdicts of its own): what an outside copy of it would report.
    pub fn of_world(world: &World) -> ExternalState {
        let e = world.ego;
        ExternalState {
            ego: VehicleState {
                x: e.x,
                y: e.y,
                heading: e.psi,
                speed: e.v,
                accel: world.ego_input[0],
            },
            ego_anchor: Anchor::RearAxle,
            others: world
                .traffic
                .vehicles
                .iter()
                .zip(world.traffic.poses.iter())
                .filter(|(v, _)| v.active)
                .map(|(v, p)| VehicleState {
                    x: p.pos.x,
                    y: p.pos.y,
                    heading: p.psi,
                    speed: v.v,
                    accel: v.accel,
                })
                .collect(),
            collision: None,
            off_road: None,
            reward: None,
        }
    }

    /// Every value finite; the error names the vehicle and the field.
    pub fn check(&self) -> Result<(), SimError> {
        let bad = |message| SimError::External {
            simulator: "external state".into(),
            message,
        };
        self.ego.check("ego").map_err(bad)?;
        if let Some(r) = self.reward.filter(|r| !r.is_finite()) {
            return Err(bad(format!("reward is {r}, not a finite number")));
        }
        for (i, v) in self.others.iter().enumerate() {
            v.check(&format!("vehicle {i}")).map_err(bad)?;
        }
        Ok(())
    }
}

/// Style parameters of a vehicle the world does not drive (never read: no traffic step
/// runs on an external world).
fn external_params(speed: f64) -> StyleParams {
    StyleParams {
        style: DrivingStyle::Normal,
        idm: IdmParams {
            v0: speed.max(1.0),
            time_headway: 1.5,
            min_gap: 2.0,
            a_max: 1.5,
            b_comf: 3.0,
        },
        politeness: 0.0,
        lane_change_threshold: 0.0,
        yield_distance: 0.0,
    }
}

impl World {
    /// Overwrites the world with `state` at the start of an episode (step 0, no input
    /// applied yet): the ego, its route projection searched in full, the surrounding
    /// vehicles, the collision and off-road checks.
    pub fn set_external(&mut self, state: &ExternalState) -> Result<(), SimError> {
        self.apply_external(state, true)
    }

    /// One step of a world given from outside: `input` (acceleration, steering) is what
    /// the ego applied (see [`World::limit_input`]), `state` where everything is after
    /// it. Counts the step like [`World::step`].
    pub fn advance_external(
        &mut self,
        input: [f64; 2],
        state: &ExternalState,
    ) -> Result<(), SimError> {
        self.ego_input = input;
        self.steps += 1;
        self.apply_external(state, false)
    }

    fn apply_external(&mut self, state: &ExternalState, full: bool) -> Result<(), SimError> {
        state.check()?;
        let e = state.ego;
        let rear = match state.ego_anchor {
            Anchor::RearAxle => Vec2::new(e.x, e.y),
            Anchor::Centre => {
                Vec2::new(e.x, e.y) - heading_vec(e.heading) * (self.limits.wheelbase * 0.5)
            }
        };
        self.ego = BicycleState {
            x: rear.x,
            y: rear.y,
            psi: e.heading,
            v: e.speed,
        };
        let t = &mut self.traffic;
        t.vehicles.clear();
        t.poses.clear();
        for (i, v) in state.others.iter().enumerate() {
            let pos = Vec2::new(v.x, v.y);
            let (lane, s, lat) = match self.net.locate(pos, &[]) {
                Some((l, pr)) => (l, pr.s, pr.lateral),
                None => (0, 0.0, 0.0),
            };
            let mut sv = Sv::new(i, lane, s, v.speed, external_params(v.speed));
            sv.lat = lat;
            sv.accel = v.accel;
            t.vehicles.push(sv);
            t.poses.push(Pose {
                pos,
                psi: v.heading,
            });
        }
        if self.ego_present {
            self.update_projection(full);
        }
        self.update_collisions();
        if let Some(c) = state.collision {
            self.ego_collision = self.ego_present && c;
        }
        if let Some(off) = state.off_road {
            self.ego_on_road = !off;
        }
        self.external_reward = state.reward.unwrap_or(0.0);
        Ok(())
    }
}
