//! Bird's-eye-view rendering: frames as indexed-colour images (PNG), clips as GIF.
//!
//! The ego is red, surrounding vehicles green (a parked obstacle dark green), lanes
//! grey with white markings, the route a thin blue line, the five candidate waypoints
//! cyan and the selected one yellow. A label line shows scenario, task, time, speed and
//! the action. Frames are 512 px wide; the drawing is plain rasterisation, no image crate.

use crate::env::{lane_keeping_driver, Env, EnvConfig};
use crate::error::SimError;
use crate::geometry::{heading_vec, Vec2};
use crate::observation::OBS_LEN;
use crate::road::LaneKind;
use crate::scenario::{Scenario, ScenarioSpec, Task};
use crate::vehicle::{CAR_LENGTH, CAR_WIDTH};
use crate::world::{Outcome, World, EGO_LENGTH, EGO_WIDTH};
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// Frame width (px).
pub const WIDTH: usize = 512;
/// Frame height (px).
pub const HEIGHT: usize = 384;

/// Palette (RGB) used by every frame; indices are the `C_*` constants.
pub const PALETTE: [[u8; 3]; 16] = [
    [62, 92, 58],    // 0 grass
    [72, 72, 76],    // 1 asphalt
    [235, 235, 235], // 2 marking
    [220, 190, 60],  // 3 stop line / edge accent
    [220, 30, 30],   // 4 ego
    [40, 190, 60],   // 5 surrounding vehicle
    [10, 10, 10],    // 6 outline
    [60, 200, 230],  // 7 candidate waypoint
    [255, 230, 0],   // 8 selected waypoint
    [70, 110, 200],  // 9 route
    [20, 110, 40],   // 10 parked obstacle
    [255, 255, 255], // 11 text
    [30, 30, 34],    // 12 label bar
    [150, 200, 255], // 13 windshield
    [255, 140, 0],   // 14 MPC reference
    [90, 90, 96],    // 15 junction
];
const C_GRASS: u8 = 0;
const C_ASPHALT: u8 = 1;
const C_MARK: u8 = 2;
const C_STOP: u8 = 3;
const C_EGO: u8 = 4;
const C_SV: u8 = 5;
const C_OUTLINE: u8 = 6;
const C_WP: u8 = 7;
const C_WP_SEL: u8 = 8;
const C_ROUTE: u8 = 9;
const C_PARKED: u8 = 10;
const C_TEXT: u8 = 11;
const C_BAR: u8 = 12;
const C_GLASS: u8 = 13;
const C_REF: u8 = 14;
const C_JUNCTION: u8 = 15;

/// One rendered frame: palette indices, row-major, top row first.
#[derive(Debug, Clone, PartialEq)]
pub struct Frame {
    /// Width (px).
    pub width: usize,
    /// Height (px).
    pub height: usize,
    /// Palette index per pixel.
    pub pixels: Vec<u8>,
}

impl Frame {
    fn new(width: usize, height: usize, fill: u8) -> Frame {
        Frame {
            width,
            height,
            pixels: vec![fill; width * height],
        }
    }

    /// The frame as packed RGB bytes.
    pub fn rgb(&self) -> Vec<u8> {
        self.pixels
            .iter()
            .flat_map(|&i| PALETTE[i as usize & 15])
            .collect()
    }

    /// The frame encoded as an indexed-colour PNG.
    pub fn png_bytes(&self) -> Result<Vec<u8>, SimError> {
        let mut out = Vec::new();
        self.write_png(&mut out, "<memory>")?;
        Ok(out)
    }

    fn write_png<W: std::io::Write>(&self, w: W, name: &str) -> Result<(), SimError> {
        let err = |e: png::EncodingError| SimError::Render {
            path: name.to_string(),
            message: e.to_string(),
        };
        let mut enc = png::Encoder::new(w, self.width as u32, self.height as u32);
        enc.set_color(png::ColorType::Indexed);
        enc.set_depth(png::BitDepth::Eight);
        enc.set_palette(PALETTE.iter().flatten().copied().collect::<Vec<u8>>());
        let mut wr = enc.write_header().map_err(err)?;
        wr.write_image_data(&self.pixels).map_err(err)?;
        wr.finish().map_err(err)
    }

    /// Writes the frame as a PNG file.
    pub fn save_png(&self, path: &Path) -> Result<(), SimError> {
        let f = File::create(path).map_err(|e| SimError::Render {
            path: path.display().to_string(),
            message: e.to_string(),
        })?;
        self.write_png(BufWriter::new(f), &path.display().to_string())
    }

    #[inline]
    fn put(&mut self, x: i64, y: i64, c: u8) {
        if x >= 0 && y >= 0 && (x as usize) < self.width && (y as usize) < self.height {
            self.pixels[y as usize * self.width + x as usize] = c;
        }
    }

    fn fill_rect(&mut self, x0: i64, y0: i64, x1: i64, y1: i64, c: u8) {
        for y in y0.max(0)..y1.min(self.height as i64) {
            for x in x0.max(0)..x1.min(self.width as i64) {
                self.pixels[y as usize * self.width + x as usize] = c;
            }
        }
    }

    /// Fills a convex polygon given in pixel coordinates.
    fn fill_convex(&mut self, pts: &[(f64, f64)], c: u8) {
        let (mut x0, mut y0, mut x1, mut y1) = (f64::MAX, f64::MAX, f64::MIN, f64::MIN);
        for &(x, y) in pts {
            x0 = x0.min(x);
            y0 = y0.min(y);
            x1 = x1.max(x);
            y1 = y1.max(y);
        }
        let xa = (x0.floor() as i64).max(0);
        let xb = (x1.ceil() as i64).min(self.width as i64 - 1);
        let ya = (y0.floor() as i64).max(0);
        let yb = (y1.ceil() as i64).min(self.height as i64 - 1);
        if xa > xb || ya > yb {
            return;
        }
        let n = pts.len();
        // Orientation-independent inside test.
        let area: f64 = (0..n)
            .map(|i| {
                let (a, b) = (pts[i], pts[(i + 1) % n]);
                a.0 * b.1 - b.0 * a.1
            })
            .sum();
        let sign = if area >= 0.0 { 1.0 } else { -1.0 };
        for y in ya..=yb {
            let py = y as f64 + 0.5;
            for x in xa..=xb {
                let px = x as f64 + 0.5;
                let inside = (0..n).all(|i| {
                    let (a, b) = (pts[i], pts[(i + 1) % n]);
                    sign * ((b.0 - a.0) * (py - a.1) - (b.1 - a.1) * (px - a.0)) >= 0.0
                });
                if inside {
                    self.pixels[y as usize * self.width + x as usize] = c;
                }
            }
        }
    }

    fn disk(&mut self, cx: f64, cy: f64, r: f64, c: u8) {
        let ri = r.ceil() as i64 + 1;
        let (xi, yi) = (cx.round() as i64, cy.round() as i64);
        if xi + ri < 0
            || yi + ri < 0
            || xi - ri >= self.width as i64
            || yi - ri >= self.height as i64
        {
            return;
        }
        for dy in -ri..=ri {
            for dx in -ri..=ri {
                let (x, y) = (xi + dx, yi + dy);
                let (fx, fy) = (x as f64 + 0.5 - cx, y as f64 + 0.5 - cy);
                if fx * fx + fy * fy <= r * r {
                    self.put(x, y, c);
                }
            }
        }
    }

    /// A line of thickness `t` px.
    fn line(&mut self, a: (f64, f64), b: (f64, f64), t: f64, c: u8) {
        let d = ((b.0 - a.0).powi(2) + (b.1 - a.1).powi(2)).sqrt();
        if d < 1e-9 {
            return;
        }
        let (nx, ny) = (-(b.1 - a.1) / d * t * 0.5, (b.0 - a.0) / d * t * 0.5);
        self.fill_convex(
            &[
                (a.0 + nx, a.1 + ny),
                (b.0 + nx, b.1 + ny),
                (b.0 - nx, b.1 - ny),
                (a.0 - nx, a.1 - ny),
            ],
            c,
        );
    }

    /// Draws `text` with the 3×5 font scaled by `scale`, top-left at (x, y).
    fn text(&mut self, x: i64, y: i64, text: &str, scale: i64, c: u8) {
        let mut cx = x;
        for ch in text.chars() {
            let g = crate::font::glyph(ch);
            for (r, bits) in g.iter().enumerate() {
                for col in 0..3 {
                    if bits & (4 >> col) != 0 {
                        let px = cx + col * scale;
                        let py = y + r as i64 * scale;
                        self.fill_rect(px, py, px + scale, py + scale, c);
                    }
                }
            }
            cx += 4 * scale;
        }
    }
}

/// Where the camera looks.
#[derive(Debug, Clone, Copy)]
struct View {
    centre: Vec2,
    px_per_m: f64,
    w: f64,
    h: f64,
}

impl View {
    #[inline]
    fn px(&self, p: Vec2) -> (f64, f64) {
        (
            self.w * 0.5 + (p.x - self.centre.x) * self.px_per_m,
            self.h * 0.5 - (p.y - self.centre.y) * self.px_per_m,
        )
    }
}

fn view_for(scenario: Scenario, world: &World) -> View {
    let ego = world.ego_pose().pos;
    let (w, h) = (WIDTH as f64, HEIGHT as f64);
    match scenario {
        Scenario::Overtaking => View {
            centre: Vec2::new(ego.x + 25.0, -3.5),
            px_per_m: w / 90.0,
            w,
            h,
        },
        Scenario::Merging => View {
            centre: Vec2::new(ego.x.max(60.0) + 25.0, -14.0),
            px_per_m: w / 120.0,
            w,
            h,
        },
        Scenario::Intersection => View {
            centre: Vec2::new(0.0, -16.0),
            px_per_m: h / 104.0,
            w,
            h,
        },
    }
}

fn draw_box(f: &mut Frame, v: &View, centre: Vec2, psi: f64, len: f64, wid: f64, c: u8) {
    let hdir = heading_vec(psi);
    let n = Vec2::new(-hdir.y, hdir.x);
    let corners = [
        centre + hdir * (len * 0.5) + n * (wid * 0.5),
        centre + hdir * (len * 0.5) - n * (wid * 0.5),
        centre - hdir * (len * 0.5) - n * (wid * 0.5),
        centre - hdir * (len * 0.5) + n * (wid * 0.5),
    ];
    let px: Vec<(f64, f64)> = corners.iter().map(|&p| v.px(p)).collect();
    // Outline: a slightly larger dark box, then the body.
    let grow = 1.0 / v.px_per_m;
    let outer: Vec<(f64, f64)> = [
        centre + hdir * (len * 0.5 + grow) + n * (wid * 0.5 + grow),
        centre + hdir * (len * 0.5 + grow) - n * (wid * 0.5 + grow),
        centre - hdir * (len * 0.5 + grow) - n * (wid * 0.5 + grow),
        centre - hdir * (len * 0.5 + grow) + n * (wid * 0.5 + grow),
    ]
    .iter()
    .map(|&p| v.px(p))
    .collect();
    f.fill_convex(&outer, C_OUTLINE);
    f.fill_convex(&px, c);
    // Windshield marks the front.
    let g = [
        centre + hdir * (len * 0.30) + n * (wid * 0.38),
        centre + hdir * (len * 0.30) - n * (wid * 0.38),
        centre + hdir * (len * 0.12) - n * (wid * 0.38),
        centre + hdir * (len * 0.12) + n * (wid * 0.38),
    ];
    let gp: Vec<(f64, f64)> = g.iter().map(|&p| v.px(p)).collect();
    f.fill_convex(&gp, C_GLASS);
}

fn draw_roads(f: &mut Frame, v: &View, world: &World) {
    let net = &world.net;
    if let Some(j) = net.junction {
        let a = v.px(j.centre + Vec2::new(-j.half, j.half));
        let b = v.px(j.centre + Vec2::new(j.half, -j.half));
        f.fill_rect(
            a.0 as i64,
            a.1 as i64,
            b.0.ceil() as i64,
            b.1.ceil() as i64,
            C_JUNCTION,
        );
    }
    for l in &net.lanes {
        let pts = l.centre.points();
        let hw = l.width * 0.5 * v.px_per_m;
        for s in pts.windows(2) {
            let (a, b) = (v.px(s[0]), v.px(s[1]));
            f.line(
                a,
                b,
                hw * 2.0,
                if l.kind == LaneKind::Connector {
                    C_JUNCTION
                } else {
                    C_ASPHALT
                },
            );
        }
        if pts.len() > 2 {
            for p in &pts[1..pts.len() - 1] {
                let q = v.px(*p);
                f.disk(
                    q.0,
                    q.1,
                    hw,
                    if l.kind == LaneKind::Connector {
                        C_JUNCTION
                    } else {
                        C_ASPHALT
                    },
                );
            }
        }
    }
    // Markings: solid outer edges, dashed lines between same-direction neighbours.
    for l in &net.lanes {
        if l.kind == LaneKind::Connector {
            continue;
        }
        let len = l.length();
        let step = 1.0;
        let mut s = 0.0;
        while s < len {
            let s1 = (s + step).min(len);
            let (p0, h0) = l.centre.pose_at(s);
            let (p1, _) = l.centre.pose_at(s1);
            let n = heading_vec(h0 + std::f64::consts::FRAC_PI_2) * (l.width * 0.5);
            let dash_on = (s % 6.0) < 3.0;
            let station = l.station0 + s;
            let covers = |n: Option<usize>| {
                n.is_some_and(|id| {
                    let o = &net.lanes[id];
                    station >= o.station0 && station <= o.station0 + o.length()
                })
            };
            // Left edge: dashed beside a same-direction neighbour, solid otherwise.
            if !covers(l.left) || dash_on {
                f.line(v.px(p0 + n), v.px(p1 + n), 1.6, C_MARK);
            }
            // Right edge only where no neighbour draws it as its left edge.
            if !covers(l.right) {
                f.line(v.px(p0 - n), v.px(p1 - n), 1.6, C_MARK);
            }
            s = s1;
        }
        // Stop line where the lane enters the intersection.
        if l.successors
            .iter()
            .any(|&s| net.lanes[s].kind == LaneKind::Connector)
        {
            let (p, h) = l.centre.pose_at(len);
            let n = heading_vec(h + std::f64::consts::FRAC_PI_2) * (l.width * 0.5);
            f.line(v.px(p + n), v.px(p - n), 3.0, C_STOP);
        }
    }
}

/// Renders the current state of `env` (None before the first reset).
pub fn render(env: &Env) -> Option<Frame> {
    let world = env.world()?;
    let mut f = Frame::new(WIDTH, HEIGHT, C_GRASS);
    let v = view_for(env.scenario(), world);
    draw_roads(&mut f, &v, world);
    // Route from the ego on.
    let path = &world.route.path;
    let mut s = world.progress.max(0.0);
    let end = world.route.goal_s;
    while s < end {
        let s1 = (s + 2.0).min(end);
        f.line(
            v.px(path.pose_at(s).0),
            v.px(path.pose_at(s1).0),
            2.0,
            C_ROUTE,
        );
        s = s1;
    }
    // MPC reference as dots.
    for r in env.reference().iter().step_by(2) {
        let q = v.px(Vec2::new(r[0], r[1]));
        f.disk(q.0, q.1, 1.5, C_REF);
    }
    // Vehicles.
    for (sv, p) in world
        .traffic
        .vehicles
        .iter()
        .zip(world.traffic.poses.iter())
    {
        if sv.active {
            draw_box(
                &mut f,
                &v,
                p.pos,
                p.psi,
                CAR_LENGTH,
                CAR_WIDTH,
                if sv.parked { C_PARKED } else { C_SV },
            );
        }
    }
    if world.ego_present {
        let e = world.ego_pose();
        draw_box(&mut f, &v, e.pos, e.psi, EGO_LENGTH, EGO_WIDTH, C_EGO);
    }
    // Waypoints: five candidates and the selected target.
    let target = env.target();
    for (p, _, _) in env.waypoints().iter() {
        let q = v.px(*p + (target.pos - env.waypoints()[env.last_action().waypoint].0));
        f.fill_rect(
            q.0 as i64 - 2,
            q.1 as i64 - 2,
            q.0 as i64 + 3,
            q.1 as i64 + 3,
            C_WP,
        );
    }
    let q = v.px(target.pos);
    f.fill_rect(
        q.0 as i64 - 5,
        q.1 as i64 - 5,
        q.0 as i64 + 6,
        q.1 as i64 + 6,
        C_OUTLINE,
    );
    f.fill_rect(
        q.0 as i64 - 4,
        q.1 as i64 - 4,
        q.0 as i64 + 5,
        q.1 as i64 + 5,
        C_WP_SEL,
    );
    // Label bar.
    f.fill_rect(0, 0, WIDTH as i64, 16, C_BAR);
    let sig = env.signals();
    use crate::signals::Signal;
    let a = env.last_action();
    let outcome = env
        .stats()
        .outcome
        .map(|o| o.name().to_ascii_uppercase())
        .unwrap_or_default();
    let label = format!(
        "{} {} T={:.1}S V={:.1}M/S A=({},{},{}) {}",
        env.scenario().name(),
        env.task().map(|t| t.to_string()).unwrap_or_default(),
        sig.get(Signal::Time),
        sig.get(Signal::EgoSpeed),
        a.waypoint,
        a.speed,
        a.lane_change_dir(),
        outcome
    );
    f.text(4, 3, &label, 2, C_TEXT);
    Some(f)
}

/// The steps (0 the reset) a clip of an episode of `steps` steps holds when it is
/// recorded every `stride`-th step: 0, stride, 2·stride, …, and the episode's last step
/// when the stride does not land on it — a clip always ends on the step that ended the
/// episode, so a collision clip shows the collision.
pub fn clip_steps(steps: usize, stride: usize) -> Vec<usize> {
    let stride = stride.max(1);
    let mut out: Vec<usize> = (0..=steps).step_by(stride).collect();
    if out.last() != Some(&steps) {
        out.push(steps);
    }
    out
}

/// Which of `m` frames `n` key frames are (indices into the frames): spread evenly,
/// the first and the last frame among them; the last frame alone when `n` is 1.
pub fn key_frame_picks(m: usize, n: usize) -> Vec<usize> {
    if m == 0 || n == 0 {
        return Vec::new();
    }
    let k = n.min(m);
    (0..k)
        .map(|i| if k == 1 { m - 1 } else { i * (m - 1) / (k - 1) })
        .collect()
}

/// Collects frames of an episode and writes them as a GIF.
///
/// Call [`record`](ClipRecorder::record) after the reset and after every step, then
/// [`finish`](ClipRecorder::finish) once the episode has ended: the frames are those of
/// [`clip_steps`], so the clip ends on the episode's last step for every stride.
#[derive(Debug, Clone, Default)]
pub struct ClipRecorder {
    /// Recorded frames.
    pub frames: Vec<Frame>,
    /// Record every `every`-th call (≥ 1).
    pub every: usize,
    /// The call (0 the first, the reset's) each frame was rendered at.
    pub steps: Vec<usize>,
    calls: usize,
}

impl ClipRecorder {
    /// A recorder keeping every `every`-th frame.
    pub fn new(every: usize) -> ClipRecorder {
        ClipRecorder {
            frames: Vec::new(),
            every: every.max(1),
            steps: Vec::new(),
            calls: 0,
        }
    }

    /// Renders `env` now (if due) and keeps the frame.
    pub fn record(&mut self, env: &Env) {
        if self.calls.is_multiple_of(self.every) {
            self.keep(env, self.calls);
        }
        self.calls += 1;
    }

    /// Ends the clip on `env`'s current state (the episode's last step): renders it
    /// unless the last [`record`](ClipRecorder::record) call already kept it.
    pub fn finish(&mut self, env: &Env) {
        let Some(last) = self.calls.checked_sub(1) else {
            return;
        };
        if self.steps.last() != Some(&last) {
            self.keep(env, last);
        }
    }

    fn keep(&mut self, env: &Env, call: usize) {
        if let Some(f) = render(env) {
            self.frames.push(f);
            self.steps.push(call);
        }
    }

    /// `n` frames spread evenly over the clip (for the scoring agent's key frames),
    /// the first and the last among them ([`key_frame_picks`]).
    pub fn key_frames(&self, n: usize) -> Vec<&Frame> {
        key_frame_picks(self.frames.len(), n)
            .into_iter()
            .map(|i| &self.frames[i])
            .collect()
    }

    /// The calls (steps, 0 the reset) the [`key_frames`](ClipRecorder::key_frames) of
    /// `n` show.
    pub fn key_frame_steps(&self, n: usize) -> Vec<usize> {
        key_frame_picks(self.steps.len(), n)
            .into_iter()
            .map(|i| self.steps[i])
            .collect()
    }

    /// Writes the clip as `ogr sim render` does: a GIF of every frame a tenth of a
    /// second apart, or, when `out` ends in `.png`, the last frame. Returns the frames
    /// written.
    pub fn save(&self, out: &Path) -> Result<usize, SimError> {
        let png = out
            .extension()
            .is_some_and(|e| e.eq_ignore_ascii_case("png"));
        if !png {
            self.save_gif(out, 10)?;
            return Ok(self.frames.len());
        }
        self.frames
            .last()
            .ok_or_else(|| SimError::Render {
                path: out.display().to_string(),
                message: "no frame".into(),
            })?
            .save_png(out)?;
        Ok(1)
    }

    /// Writes the frames as a looping GIF, `delay_cs` hundredths of a second apart.
    pub fn save_gif(&self, path: &Path, delay_cs: u16) -> Result<(), SimError> {
        let err = |m: String| SimError::Render {
            path: path.display().to_string(),
            message: m,
        };
        let first = self
            .frames
            .first()
            .ok_or_else(|| err("no frames recorded".into()))?;
        let file = File::create(path).map_err(|e| err(e.to_string()))?;
        let palette: Vec<u8> = PALETTE.iter().flatten().copied().collect();
        let mut enc = gif::Encoder::new(
            BufWriter::new(file),
            first.width as u16,
            first.height as u16,
            &palette,
        )
        .map_err(|e| err(e.to_string()))?;
        enc.set_repeat(gif::Repeat::Infinite)
            .map_err(|e| err(e.to_string()))?;
        for f in &self.frames {
            let frame = gif::Frame {
                width: f.width as u16,
                height: f.height as u16,
                buffer: std::borrow::Cow::Borrowed(&f.pixels),
                delay: delay_cs,
                ..gif::Frame::default()
            };
            enc.write_frame(&frame).map_err(|e| err(e.to_string()))?;
        }
        Ok(())
    }
}

/// What [`render_demo_clip`] produced.
#[derive(Debug, Clone, PartialEq)]
pub struct ClipSummary {
    /// The file written.
    pub path: PathBuf,
    /// Scenario (a scenario file's family).
    pub scenario: Scenario,
    /// The scenario's name (a scenario file's own).
    pub name: String,
    /// Task.
    pub task: Task,
    /// Seed.
    pub seed: u64,
    /// Frames written (GIF) or 1 (PNG).
    pub frames: usize,
    /// Steps simulated.
    pub steps: usize,
    /// How the episode ended, if it did within `steps`.
    pub outcome: Option<Outcome>,
    /// Progress along the route at the end (m).
    pub progress: f64,
}

/// Drives `scenario`/`task` from `seed` for up to `steps` steps with the built-in
/// lane-keeping driver (through the MPC) and writes a GIF clip to `out`, or, when `out`
/// ends in `.png`, a PNG of the last frame. Stops early when the episode ends.
pub fn render_demo_clip(
    scenario: Scenario,
    task: Task,
    seed: u64,
    steps: usize,
    out: &Path,
) -> Result<ClipSummary, SimError> {
    scenario.check_task(&task)?;
    let spec = Arc::new(crate::scenario::builtin::spec(scenario)?.clone());
    render_spec_clip(spec, task, seed, steps, out)
}

/// [`render_demo_clip`] for any scenario, a scenario file's `spec` included.
pub fn render_spec_clip(
    spec: Arc<ScenarioSpec>,
    task: Task,
    seed: u64,
    steps: usize,
    out: &Path,
) -> Result<ClipSummary, SimError> {
    spec.check_task(&task)?;
    let name = spec.name.clone();
    let mut env = Env::with_spec(spec, EnvConfig::default())?;
    let scenario = env.scenario();
    let mut obs = vec![0.0f32; OBS_LEN];
    let mut sig = env.reset(seed, task, &mut obs)?;
    let mut rec = ClipRecorder::new(1);
    rec.record(&env);
    let mut outcome = None;
    let mut n = 0;
    while n < steps {
        let st = env.step(lane_keeping_driver(&sig), &mut obs)?;
        sig = st.signals;
        n += 1;
        rec.record(&env);
        if st.outcome.is_some() {
            outcome = st.outcome;
            break;
        }
    }
    rec.finish(&env);
    let frames = rec.save(out)?;
    let progress = env.world().map(|w| w.progress).unwrap_or(0.0);
    Ok(ClipSummary {
        path: out.to_path_buf(),
        scenario,
        name,
        task,
        seed,
        frames,
        steps: n,
        outcome,
        progress,
    })
}
