//! `ros.toml`: topics, the rigid-body-to-role mapping, the lab-to-world scale, the
//! safety timeouts and the lab node's motion-capture model. Every field has a default;
//! an unknown field is an error naming it.

use crate::error::ConfigError;
use serde::Deserialize;
use std::path::Path;

/// The whole file.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RosConfig {
    /// The master's URI (`ROS_MASTER_URI` overrides it when set).
    pub master: String,
    /// The address the nodes listen on.
    pub host: String,
    /// Trained-world metres per lab metre: a lab pose `(x, y)` is `(x, y) · scale` in
    /// the world the policy was trained in; speeds likewise.
    pub scale: f64,
    /// The topic velocity commands go to (`command = "twist"`).
    pub cmd_vel: String,
    /// What the drive node publishes: `twist` (`geometry_msgs/Twist` on `cmd_vel`) or
    /// `ackermann` (`ackermann_msgs/AckermannDriveStamped` on `ackermann_topic`, the
    /// steering angle of the same yaw rate for the trained vehicle's wheelbase scaled
    /// to the lab).
    pub command: CommandKind,
    /// The topic Ackermann commands go to (`command = "ackermann"`).
    pub ackermann_topic: String,
    /// The topic the lab announces episodes on (`start I TASK SEED`, `end I OUTCOME`,
    /// `done`).
    pub episode_topic: String,
    /// Rigid bodies.
    pub bodies: Bodies,
    /// The drive node.
    pub drive: DriveConfig,
    /// The lab node.
    pub lab: LabConfig,
}

/// The message type of the velocity command.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CommandKind {
    /// `geometry_msgs/Twist`: speed and yaw rate.
    Twist,
    /// `ackermann_msgs/AckermannDriveStamped`: speed and steering angle.
    Ackermann,
}

/// Which rigid body (pose topic) plays which role.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Bodies {
    /// The ego's `geometry_msgs/PoseStamped` topic.
    pub ego: String,
    /// The surrounding vehicles' topics.
    pub others: Vec<String>,
}

/// The low-level controller that follows the policy's decision.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Controller {
    /// Pure pursuit of the decision's reference path (the paper's hardware choice).
    PurePursuit,
    /// The simulator's MPC command (acceleration, steering) as a velocity command.
    Mpc,
}

/// The drive node.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DriveConfig {
    /// Zero command when the ego's pose is older than this (s, wall clock).
    pub stale_timeout: f64,
    /// A surrounding body silent for `stale_timeout` within this distance of the ego
    /// (m, trained world) is a lost rigid body: zero command. Farther, it has left.
    pub lost_radius: f64,
    /// The low-level controller.
    pub controller: Controller,
    /// Pure pursuit's shortest look-ahead (m, trained world).
    pub lookahead_min: f64,
    /// Pure pursuit's look-ahead time (s): look-ahead = max(min, speed · time).
    pub lookahead_time: f64,
    /// Window of the velocity estimate (s of pose stamps).
    pub velocity_window: f64,
}

/// The lab node's motion-capture model.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LabConfig {
    /// Poses published per second per body.
    pub rate_hz: f64,
    /// Standard deviation of the position noise (m, lab).
    pub noise_position: f64,
    /// Standard deviation of the yaw noise (rad).
    pub noise_yaw: f64,
    /// Share of poses dropped (0..1).
    pub dropout: f64,
    /// Simulated seconds per wall-clock second (1: real time).
    pub speedup: f64,
    /// Seed of the noise and dropouts.
    pub seed: u64,
}

impl Default for RosConfig {
    fn default() -> Self {
        RosConfig {
            master: "http://127.0.0.1:11311/".into(),
            host: "127.0.0.1".into(),
            scale: 1.0,
            cmd_vel: "/cmd_vel".into(),
            command: CommandKind::Twist,
            ackermann_topic: "/ackermann_cmd".into(),
            episode_topic: "/ogr/episode".into(),
            bodies: Bodies::default(),
            drive: DriveConfig::default(),
            lab: LabConfig::default(),
        }
    }
}

impl Default for Bodies {
    fn default() -> Self {
        Bodies {
            ego: "/mocap/ego/pose".into(),
            others: (0..12).map(|i| format!("/mocap/car{i}/pose")).collect(),
        }
    }
}

impl Default for DriveConfig {
    fn default() -> Self {
        DriveConfig {
            stale_timeout: 0.1,
            lost_radius: 25.0,
            controller: Controller::PurePursuit,
            lookahead_min: 3.0,
            lookahead_time: 0.6,
            velocity_window: 0.05,
        }
    }
}

impl Default for LabConfig {
    fn default() -> Self {
        LabConfig {
            rate_hz: 200.0,
            noise_position: 0.0,
            noise_yaw: 0.0,
            dropout: 0.0,
            speedup: 1.0,
            seed: 1,
        }
    }
}

impl RosConfig {
    /// The topic velocity commands go to: `cmd_vel` or `ackermann_topic`.
    pub fn command_topic(&self) -> &str {
        match self.command {
            CommandKind::Twist => &self.cmd_vel,
            CommandKind::Ackermann => &self.ackermann_topic,
        }
    }

    /// Reads `path` (TOML); `ROS_MASTER_URI` overrides `master`.
    pub fn load(path: &Path) -> Result<RosConfig, ConfigError> {
        let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Read {
            path: path.to_path_buf(),
            source,
        })?;
        let mut cfg = Self::parse_from(&text, &path.display().to_string())?;
        if let Ok(uri) = std::env::var("ROS_MASTER_URI") {
            cfg.master = uri;
        }
        Ok(cfg)
    }

    /// Parses and checks a configuration text.
    pub fn parse(text: &str) -> Result<RosConfig, ConfigError> {
        Self::parse_from(text, "the configuration")
    }

    /// Parses and checks the text of `origin` (named in errors).
    fn parse_from(text: &str, origin: &str) -> Result<RosConfig, ConfigError> {
        let cfg: RosConfig = toml::from_str(text).map_err(|source| ConfigError::Parse {
            origin: origin.to_string(),
            source,
        })?;
        let invalid = |message: String| ConfigError::Invalid {
            origin: origin.to_string(),
            message,
        };
        let positive = [
            ("scale", cfg.scale),
            ("drive.stale_timeout", cfg.drive.stale_timeout),
            ("drive.lookahead_min", cfg.drive.lookahead_min),
            ("drive.velocity_window", cfg.drive.velocity_window),
            ("lab.rate_hz", cfg.lab.rate_hz),
            ("lab.speedup", cfg.lab.speedup),
        ];
        for (name, v) in positive {
            if !(v.is_finite() && v > 0.0) {
                return Err(invalid(format!(
                    "`{name}` is {v}: it must be a positive number"
                )));
            }
        }
        if !(0.0..1.0).contains(&cfg.lab.dropout) {
            return Err(invalid(format!(
                "`lab.dropout` is {}: it must be in [0, 1)",
                cfg.lab.dropout
            )));
        }
        if cfg.bodies.others.iter().any(|t| t == &cfg.bodies.ego) {
            return Err(invalid(format!(
                "`bodies.others` repeats the ego's topic {}",
                cfg.bodies.ego
            )));
        }
        Ok(cfg)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bad_fields_are_named() {
        assert!(RosConfig::parse("scale = 0.0")
            .unwrap_err()
            .to_string()
            .contains("`scale` is 0"));
        assert!(RosConfig::parse("[drive]\nstale = 1")
            .unwrap_err()
            .to_string()
            .contains("stale"));
        assert!(RosConfig::parse("[lab]\ndropout = 1.5")
            .unwrap_err()
            .to_string()
            .contains("lab.dropout"));
        assert!(RosConfig::parse("command = \"bicycle\"")
            .unwrap_err()
            .to_string()
            .contains("bicycle"));
        let a = RosConfig::parse("command = \"ackermann\"").unwrap();
        assert_eq!(
            (a.command, a.ackermann_topic.as_str()),
            (CommandKind::Ackermann, "/ackermann_cmd")
        );
        let c = RosConfig::parse("scale = 10.0\n[drive]\ncontroller = \"mpc\"").unwrap();
        assert_eq!(c.drive.controller, Controller::Mpc);
        assert_eq!(c.bodies.others.len(), 12);
    }
}
