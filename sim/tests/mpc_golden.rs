//! The MPC's arithmetic is pinned: closed loops of the controller on the bicycle model
//! (a lane change, a stop, a curve, a saturating swerve, a slalom from rest) hash every
//! command bit for bit, for both QP methods at 5, 10 and 20 control moves. A change that
//! alters any bit of any command fails here; one that only moves code or buffers does
//! not. A deliberate change of the arithmetic records new hashes here and says so.
//!
//! The hashes include libm's sin, cos and tan, so they hold where they were recorded
//! (x86-64 Linux, glibc); elsewhere the file compiles to nothing and only the
//! in-process determinism tests apply.
//!
//! History: `main` before the MPC was split into steps hashed (clarabel, its only method)
//! 5 moves 0xb98b_d736_4eb9_2a54, 10 moves 0x7099_56fd_9a83_71d4, 20 moves
//! 0xdaf8_0b1e_39a7_0ad4; the split kept those bits (commit "sim: MPC solve in numbered
//! steps"). The O(N m) condensing recursions that followed changed the rounding of H
//! and q (agreement to 1e-12, `condense::tests`), hence the hashes below.

#![cfg(all(target_arch = "x86_64", target_os = "linux"))]

use ogr_sim::mpc::{Mpc, MpcConfig, QpMethod};
use ogr_sim::vehicle::BicycleState;

#[path = "common/fnv.rs"]
mod fnv;
use fnv::Fnv;

/// A reference generator: (state, stage k in 1..=N, dt) -> (x, y, ψ, v).
type RefFn = fn(&BicycleState, usize, f64) -> [f64; 4];

fn lane_change(x: &BicycleState, k: usize, dt: f64) -> [f64; 4] {
    let v = (x.v + 2.0 * dt * k as f64).min(15.0);
    [x.x + v * dt * k as f64, 3.5, 0.0, v]
}

fn stop(x: &BicycleState, _k: usize, _dt: f64) -> [f64; 4] {
    [x.x, 0.0, 0.0, 0.0]
}

fn curve(x: &BicycleState, k: usize, dt: f64) -> [f64; 4] {
    // A circle of radius 40 m about (0, 40), driven counter-clockwise at 10 m/s.
    let ang = (x.y - 40.0).atan2(x.x) + 10.0 * dt * k as f64 / 40.0;
    [
        40.0 * ang.cos(),
        40.0 + 40.0 * ang.sin(),
        ang + std::f64::consts::FRAC_PI_2,
        10.0,
    ]
}

fn swerve(x: &BicycleState, k: usize, dt: f64) -> [f64; 4] {
    [x.x + 20.0 * dt * k as f64, 7.0, 0.0, 20.0]
}

fn slalom(x: &BicycleState, k: usize, dt: f64) -> [f64; 4] {
    let s = x.x + 12.0 * dt * k as f64;
    [
        s,
        2.0 * (s / 25.0).sin(),
        (2.0 / 25.0 * (s / 25.0).cos()).atan(),
        12.0,
    ]
}

/// Runs `steps` closed-loop steps from `x0` and hashes every command and iteration count.
fn closed_loop(cfg: &MpcConfig, x0: BicycleState, reference: RefFn, steps: usize) -> u64 {
    let mut mpc = Mpc::new(cfg.clone()).expect("mpc");
    let lim = cfg.limits;
    let mut x = x0;
    let mut u = [0.0, 0.0];
    let mut h = Fnv::new();
    let mut r = vec![[0.0; 4]; cfg.horizon];
    for _ in 0..steps {
        for (k, o) in r.iter_mut().enumerate() {
            *o = reference(&x, k + 1, cfg.dt);
        }
        let c = mpc.solve(&x, u, &r);
        h.word(c.accel.to_bits());
        h.word(c.steer.to_bits());
        h.word(c.ok as u64);
        x = x.step(c.accel, c.steer, cfg.dt, &lim);
        u = [c.accel, c.steer];
    }
    for v in [x.x, x.y, x.psi, x.v] {
        h.word(v.to_bits());
    }
    h.0
}

/// The five closed loops at one setting, hashed together.
fn fingerprint(cfg: &MpcConfig) -> u64 {
    let at = |v: f64| BicycleState {
        x: 0.0,
        y: 0.0,
        psi: 0.0,
        v,
    };
    let cases: [(BicycleState, RefFn, usize); 5] = [
        (at(8.0), lane_change, 120),
        (at(15.0), stop, 80),
        (
            BicycleState {
                x: 0.0,
                y: 0.5,
                psi: 0.05,
                v: 9.0,
            },
            curve,
            150,
        ),
        (at(20.0), swerve, 80),
        (at(0.0), slalom, 200),
    ];
    let mut h = Fnv::new();
    for (x0, f, n) in cases {
        h.word(closed_loop(cfg, x0, f, n));
    }
    h.0
}

/// (method, control moves, hash) of the current arithmetic.
const PINNED: [(QpMethod, usize, u64); 6] = [
    (QpMethod::ActiveSet, 5, 0x4d3c_a23c_a880_bdaf),
    (QpMethod::ActiveSet, 10, 0x9aa5_ccc7_7d96_3e8a),
    (QpMethod::ActiveSet, 20, 0x6f14_ff97_9e9e_d211),
    (QpMethod::Clarabel, 5, 0x96a3_77ae_a1c4_2d3e),
    (QpMethod::Clarabel, 10, 0xe3c9_d38b_dd06_7e32),
    (QpMethod::Clarabel, 20, 0x004d_c7f1_fade_18c0),
];

#[test]
fn commands_are_bit_identical_to_the_pinned_arithmetic() {
    let mut failed = Vec::new();
    for (qp, moves, want) in PINNED {
        let cfg = MpcConfig {
            control_moves: moves,
            qp,
            ..MpcConfig::default()
        };
        let got = fingerprint(&cfg);
        if got != want {
            failed.push(format!("({qp:?}, {moves}, {got:#018x}) != {want:#018x}"));
        }
    }
    assert!(failed.is_empty(), "{}", failed.join("\n"));
}
