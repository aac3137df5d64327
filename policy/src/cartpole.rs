//! CartPole, the reference control problem used to prove the learners.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::env::{Env, StepOutcome};
use crate::error::EnvError;

/// Gymnasium's `CartPole-v1`: balance a pole on a cart by pushing it left or right.
///
/// The constants, the Euler integration, the termination rule and the 500-step time limit
/// follow Gymnasium's `gymnasium/envs/classic_control/cartpole.py` (class `CartPoleEnv`,
/// registered as `CartPole-v1` with `max_episode_steps=500`), which in turn follows
/// Barto, Sutton and Anderson (1983):
///
/// | constant | value |
/// | --- | --- |
/// | gravity | 9.8 m/s² |
/// | cart mass | 1.0 kg |
/// | pole mass | 0.1 kg |
/// | pole half-length (`length`) | 0.5 m |
/// | push force (`force_mag`) | 10.0 N |
/// | time step (`tau`) | 0.02 s, explicit Euler |
/// | pole angle limit | ±12° (`12 * 2π / 360` rad) |
/// | cart position limit | ±2.4 m |
/// | time limit | 500 steps (truncation) |
/// | reset | each of the four state values uniform in [-0.05, 0.05] |
///
/// Observation: `[x, x_dot, theta, theta_dot]` as `f32` (the state is kept in `f64`, as
/// Gymnasium does). Action: one head with two choices, 0 pushes left, 1 pushes right.
/// Reward: 1.0 for every step, the terminating one included.
#[derive(Debug, Clone)]
pub struct CartPole {
    state: [f64; 4],
    steps: u32,
    rng: ChaCha8Rng,
}

impl CartPole {
    /// Gravitational acceleration (m/s²).
    pub const GRAVITY: f64 = 9.8;
    /// Mass of the cart (kg).
    pub const MASS_CART: f64 = 1.0;
    /// Mass of the pole (kg).
    pub const MASS_POLE: f64 = 0.1;
    /// Half the pole's length (m).
    pub const LENGTH: f64 = 0.5;
    /// Magnitude of the push (N).
    pub const FORCE_MAG: f64 = 10.0;
    /// Integration time step (s).
    pub const TAU: f64 = 0.02;
    /// Pole angle beyond which the episode terminates (rad), 12 degrees.
    pub const THETA_THRESHOLD: f64 = 12.0 * 2.0 * std::f64::consts::PI / 360.0;
    /// Cart position beyond which the episode terminates (m).
    pub const X_THRESHOLD: f64 = 2.4;
    /// Episode length at which the episode is truncated.
    pub const MAX_STEPS: u32 = 500;

    /// Creates an environment; call [`Env::reset`] before stepping.
    pub fn new() -> Self {
        CartPole {
            state: [0.0; 4],
            steps: 0,
            rng: ChaCha8Rng::seed_from_u64(0),
        }
    }

    /// The internal state `[x, x_dot, theta, theta_dot]`.
    pub fn state(&self) -> [f64; 4] {
        self.state
    }

    fn write_obs(&self, obs: &mut [f32]) {
        for (o, s) in obs.iter_mut().zip(self.state) {
            *o = s as f32;
        }
    }
}

impl Default for CartPole {
    fn default() -> Self {
        Self::new()
    }
}

fn check_obs_len(obs: &[f32]) -> Result<(), EnvError> {
    if obs.len() != 4 {
        return Err(EnvError::msg(format!(
            "CartPole observation buffer has length {}, expected 4",
            obs.len()
        )));
    }
    Ok(())
}

impl Env for CartPole {
    fn observation_len(&self) -> usize {
        4
    }

    fn action_dims(&self) -> &[usize] {
        &[2]
    }

    fn reset(&mut self, seed: u64, obs: &mut [f32]) -> Result<(), EnvError> {
        check_obs_len(obs)?;
        self.rng = ChaCha8Rng::seed_from_u64(seed);
        for s in &mut self.state {
            *s = self.rng.random_range(-0.05..0.05);
        }
        self.steps = 0;
        self.write_obs(obs);
        Ok(())
    }

    fn step(&mut self, action: &[usize], obs: &mut [f32]) -> Result<StepOutcome, EnvError> {
        check_obs_len(obs)?;
        let force = match action {
            [0] => -Self::FORCE_MAG,
            [1] => Self::FORCE_MAG,
            other => {
                return Err(EnvError::msg(format!(
                    "CartPole takes one action in {{0, 1}}, got {other:?}"
                )))
            }
        };
        let [x, x_dot, theta, theta_dot] = self.state;
        let total_mass = Self::MASS_POLE + Self::MASS_CART;
        let polemass_length = Self::MASS_POLE * Self::LENGTH;
        let (sin, cos) = theta.sin_cos();
        let temp = (force + polemass_length * theta_dot * theta_dot * sin) / total_mass;
        let theta_acc = (Self::GRAVITY * sin - cos * temp)
            / (Self::LENGTH * (4.0 / 3.0 - Self::MASS_POLE * cos * cos / total_mass));
        let x_acc = temp - polemass_length * theta_acc * cos / total_mass;
        // Explicit Euler, in Gymnasium's order (positions use the old velocities).
        self.state = [
            x + Self::TAU * x_dot,
            x_dot + Self::TAU * x_acc,
            theta + Self::TAU * theta_dot,
            theta_dot + Self::TAU * theta_acc,
        ];
        self.steps += 1;
        let [x, _, theta, _] = self.state;
        let terminated = !(-Self::X_THRESHOLD..=Self::X_THRESHOLD).contains(&x)
            || !(-Self::THETA_THRESHOLD..=Self::THETA_THRESHOLD).contains(&theta);
        let truncated = !terminated && self.steps >= Self::MAX_STEPS;
        self.write_obs(obs);
        Ok(StepOutcome {
            reward: 1.0,
            terminated,
            truncated,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reset_is_seeded_and_within_bounds() {
        let mut a = CartPole::new();
        let mut b = CartPole::new();
        let (mut oa, mut ob) = ([0.0; 4], [0.0; 4]);
        a.reset(7, &mut oa).unwrap();
        b.reset(7, &mut ob).unwrap();
        assert_eq!(oa, ob);
        assert!(oa.iter().all(|v| v.abs() <= 0.05));
    }

    #[test]
    fn one_step_matches_hand_computation() {
        let mut env = CartPole::new();
        let mut obs = [0.0; 4];
        env.reset(0, &mut obs).unwrap();
        env.state = [0.0; 4];
        env.step(&[1], &mut obs).unwrap();
        // From rest, pushing right: temp = 10/1.1, theta_acc = -cos*temp / (0.5*(4/3 - 0.1/1.1)).
        let temp = 10.0 / 1.1;
        let theta_acc = -temp / (0.5 * (4.0 / 3.0 - 0.1 / 1.1));
        let x_acc = temp - 0.05 * theta_acc / 1.1;
        let s = env.state();
        assert_eq!(s[0], 0.0);
        assert!((s[1] - 0.02 * x_acc).abs() < 1e-12);
        assert_eq!(s[2], 0.0);
        assert!((s[3] - 0.02 * theta_acc).abs() < 1e-12);
    }

    #[test]
    fn always_pushing_one_way_terminates_and_time_limit_truncates() {
        let mut env = CartPole::new();
        let mut obs = [0.0; 4];
        env.reset(1, &mut obs).unwrap();
        let mut n = 0;
        loop {
            n += 1;
            let out = env.step(&[1], &mut obs).unwrap();
            if out.done() {
                assert!(out.terminated && !out.truncated);
                break;
            }
        }
        assert!(n < 100);
        // Hold the state at the origin so only the time limit can end the episode.
        env.reset(1, &mut obs).unwrap();
        let mut last = None;
        for _ in 0..CartPole::MAX_STEPS {
            env.state = [0.0; 4];
            last = Some(env.step(&[(env.steps % 2) as usize], &mut obs).unwrap());
        }
        let last = last.unwrap();
        assert!(last.truncated && !last.terminated);
    }

    #[test]
    fn bad_action_is_an_error() {
        let mut env = CartPole::new();
        let mut obs = [0.0; 4];
        env.reset(0, &mut obs).unwrap();
        assert!(env.step(&[2], &mut obs).is_err());
        assert!(env.step(&[0, 1], &mut obs).is_err());
    }
}
