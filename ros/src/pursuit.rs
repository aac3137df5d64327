//! Pure pursuit: the steering that brings the rear axle onto a look-ahead point of the
//! reference path, as a velocity command (speed, yaw rate).

/// The command for a rear axle at `(x, y)` heading `psi` moving at `speed`, following
/// `path` (`[x, y, psi, v]` states, nearest first) with look-ahead
/// `max(min, speed · time)`: `(v, yaw rate)`; `(0, 0)` without a path.
pub fn command(
    (x, y, psi): (f64, f64, f64),
    speed: f64,
    path: &[[f64; 4]],
    lookahead_min: f64,
    lookahead_time: f64,
) -> (f64, f64) {
    let Some(last) = path.last() else {
        return (0.0, 0.0);
    };
    let ld = lookahead_min.max(speed.abs() * lookahead_time);
    let (c, s) = (psi.cos(), psi.sin());
    let local = |p: &[f64; 4]| {
        let (dx, dy) = (p[0] - x, p[1] - y);
        (c * dx + s * dy, -s * dx + c * dy)
    };
    let goal = path
        .iter()
        .find(|p| {
            let (lx, ly) = local(p);
            lx > 0.0 && lx.hypot(ly) >= ld
        })
        .unwrap_or(last);
    let (lx, ly) = local(goal);
    let d2 = (lx * lx + ly * ly).max(1e-6);
    let curvature = 2.0 * ly / d2;
    // The reference's next speed: what the decision asks for now.
    let v = path.get(1).unwrap_or(last)[3].max(0.0);
    let v = if lx <= 0.0 && goal == last { 0.0 } else { v };
    (v, v * curvature)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn steers_towards_the_path() {
        let straight: Vec<[f64; 4]> = (0..20).map(|i| [i as f64, 1.0, 0.0, 5.0]).collect();
        let (v, w) = command((0.0, 0.0, 0.0), 5.0, &straight, 3.0, 0.6);
        assert_eq!(v, 5.0);
        assert!(w > 0.0, "a path to the left turns left: {w}");
        let on: Vec<[f64; 4]> = (0..20).map(|i| [i as f64, 0.0, 0.0, 5.0]).collect();
        assert!(command((0.0, 0.0, 0.0), 5.0, &on, 3.0, 0.6).1.abs() < 1e-12);
        assert_eq!(command((0.0, 0.0, 0.0), 5.0, &[], 3.0, 0.6), (0.0, 0.0));
        // A path behind the vehicle: stop.
        let behind: Vec<[f64; 4]> = (0..5).map(|i| [-10.0 - i as f64, 0.0, 0.0, 5.0]).collect();
        assert_eq!(command((0.0, 0.0, 0.0), 5.0, &behind, 3.0, 0.6).0, 0.0);
    }
}
