//! ogr-ros: a trained OGR policy on ROS 1.
//!
//! * a minimal ROS 1 client in Rust ([`node`]: XML-RPC with the master, the slave API,
//!   TCPROS; [`msgs`]: the messages, hand-serialised with their MD5 sums) — no C++, no
//!   message generation at build time;
//! * the drive node ([`drive`]): motion-capture poses in, the simulator's own
//!   observation of them, the policy's decision, pure pursuit, `cmd_vel` out;
//!   stops on stale poses, a lost rigid body and shutdown;
//! * the lab node ([`lab`]): the simulator's scenario as a motion-capture system would
//!   report it, the ego integrated from `cmd_vel`.
//!
//! See docs/DEPLOYMENT.md.

#![warn(missing_docs)]

pub mod config;
pub mod drive;
pub mod error;
pub mod lab;
pub mod msgs;
pub mod node;
pub mod pursuit;
pub mod tcpros;
pub mod tracks;
pub mod xmlrpc;
