//! Centre-line polylines with arc-length parametrisation.

use crate::geometry::Vec2;

/// A polyline with cumulative arc length, used for lane centre lines and routes.
#[derive(Debug, Clone)]
pub struct Polyline {
    pts: Vec<Vec2>,
    cum: Vec<f64>,
    headings: Vec<f64>,
}

/// The projection of a point onto a polyline.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Projection {
    /// Arc length of the foot point (m), clamped to [0, length].
    pub s: f64,
    /// Signed lateral offset, positive to the left of the direction of travel (m).
    pub lateral: f64,
    /// Heading of the polyline at the foot point (rad).
    pub heading: f64,
    /// Index of the segment that holds the foot point.
    pub segment: usize,
}

impl Polyline {
    /// Builds a polyline from points; consecutive duplicates are dropped. At least two
    /// distinct points are required, otherwise a degenerate 1 mm segment is made.
    pub fn new(points: &[Vec2]) -> Self {
        let mut pts: Vec<Vec2> = Vec::with_capacity(points.len());
        for p in points {
            if pts.last().is_none_or(|q: &Vec2| (p - q).norm() > 1e-6) {
                pts.push(*p);
            }
        }
        if pts.is_empty() {
            pts.push(Vec2::zeros());
        }
        if pts.len() == 1 {
            let p = pts[0];
            pts.push(p + Vec2::new(1e-3, 0.0));
        }
        let mut cum = Vec::with_capacity(pts.len());
        let mut headings = Vec::with_capacity(pts.len() - 1);
        cum.push(0.0);
        for w in pts.windows(2) {
            let d = w[1] - w[0];
            cum.push(cum.last().copied().unwrap_or(0.0) + d.norm());
            headings.push(d.y.atan2(d.x));
        }
        Polyline { pts, cum, headings }
    }

    /// The vertices.
    pub fn points(&self) -> &[Vec2] {
        &self.pts
    }

    /// Total arc length (m).
    pub fn length(&self) -> f64 {
        self.cum[self.cum.len() - 1]
    }

    fn segment_at(&self, s: f64) -> usize {
        // Index i with cum[i] <= s < cum[i+1], clamped to valid segments.
        let n = self.headings.len();
        match self.cum.binary_search_by(|c| c.total_cmp(&s)) {
            Ok(i) => i.min(n - 1),
            Err(i) => i.saturating_sub(1).min(n - 1),
        }
    }

    /// Position and heading at arc length `s` (clamped to the polyline).
    pub fn pose_at(&self, s: f64) -> (Vec2, f64) {
        let s = s.clamp(0.0, self.length());
        let i = self.segment_at(s);
        let seg_len = self.cum[i + 1] - self.cum[i];
        let t = if seg_len > 0.0 {
            (s - self.cum[i]) / seg_len
        } else {
            0.0
        };
        (
            self.pts[i] + (self.pts[i + 1] - self.pts[i]) * t,
            self.headings[i],
        )
    }

    /// Position at arc length `s`, extrapolated linearly beyond both ends.
    pub fn point_extrapolated(&self, s: f64) -> (Vec2, f64) {
        let len = self.length();
        if s > len {
            let (p, h) = self.pose_at(len);
            (p + crate::geometry::heading_vec(h) * (s - len), h)
        } else if s < 0.0 {
            let (p, h) = self.pose_at(0.0);
            (p + crate::geometry::heading_vec(h) * s, h)
        } else {
            self.pose_at(s)
        }
    }

    fn project_segment(&self, i: usize, p: Vec2) -> (f64, Projection) {
        let a = self.pts[i];
        let d = self.pts[i + 1] - a;
        let len2 = d.norm_squared();
        let t = if len2 > 0.0 {
            ((p - a).dot(&d) / len2).clamp(0.0, 1.0)
        } else {
            0.0
        };
        let foot = a + d * t;
        let r = p - foot;
        let cross = d.x * r.y - d.y * r.x;
        let dist = r.norm();
        let lateral = if cross >= 0.0 { dist } else { -dist };
        (
            r.norm_squared(),
            Projection {
                s: self.cum[i] + t * len2.sqrt(),
                lateral,
                heading: self.headings[i],
                segment: i,
            },
        )
    }

    /// Projects `p` onto the nearest point of the polyline.
    pub fn project(&self, p: Vec2) -> Projection {
        self.project_window(p, 0, usize::MAX)
    }

    /// Projects `p`, searching only segments `hint - window ..= hint + window`.
    pub fn project_window(&self, p: Vec2, hint: usize, window: usize) -> Projection {
        let n = self.headings.len();
        let lo = hint.saturating_sub(window).min(n - 1);
        let hi = hint.saturating_add(window).min(n - 1);
        let mut best = self.project_segment(lo, p);
        for i in lo + 1..=hi {
            let c = self.project_segment(i, p);
            if c.0 < best.0 {
                best = c;
            }
        }
        // Beyond the ends, report the signed longitudinal overshoot in s.
        let mut proj = best.1;
        if proj.segment == n - 1 && proj.s >= self.length() - 1e-9 {
            let (end, h) = self.pose_at(self.length());
            let over = (p - end).dot(&crate::geometry::heading_vec(h));
            if over > 0.0 {
                proj.s = self.length() + over;
                let lat = crate::geometry::to_local(p - end, h).y;
                proj.lateral = lat;
            }
        } else if proj.segment == 0 && proj.s <= 1e-9 {
            let (start, h) = self.pose_at(0.0);
            let over = (p - start).dot(&crate::geometry::heading_vec(h));
            if over < 0.0 {
                proj.s = over;
                proj.lateral = crate::geometry::to_local(p - start, h).y;
            }
        }
        proj
    }

    /// Samples points every `spacing` metres from `s0` to `s1` (both included).
    pub fn sample(&self, s0: f64, s1: f64, spacing: f64) -> Vec<Vec2> {
        let mut out = Vec::new();
        if s1 <= s0 || spacing <= 0.0 {
            out.push(self.pose_at(s0).0);
            return out;
        }
        let n = ((s1 - s0) / spacing).ceil().max(1.0) as usize;
        for k in 0..=n {
            let s = s0 + (s1 - s0) * k as f64 / n as f64;
            out.push(self.pose_at(s).0);
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn straight_projection() {
        let pl = Polyline::new(&[Vec2::new(0.0, 0.0), Vec2::new(100.0, 0.0)]);
        let p = pl.project(Vec2::new(30.0, 2.0));
        assert!((p.s - 30.0).abs() < 1e-9 && (p.lateral - 2.0).abs() < 1e-9);
        let p = pl.project(Vec2::new(110.0, -1.0));
        assert!((p.s - 110.0).abs() < 1e-9 && (p.lateral + 1.0).abs() < 1e-9);
        let (q, h) = pl.pose_at(50.0);
        assert!((q.x - 50.0).abs() < 1e-9 && h.abs() < 1e-12);
    }

    #[test]
    fn corner_pose() {
        let pl = Polyline::new(&[
            Vec2::new(0.0, 0.0),
            Vec2::new(10.0, 0.0),
            Vec2::new(10.0, 10.0),
        ]);
        assert!((pl.length() - 20.0).abs() < 1e-12);
        let (q, h) = pl.pose_at(15.0);
        assert!((q - Vec2::new(10.0, 5.0)).norm() < 1e-9);
        assert!((h - std::f64::consts::FRAC_PI_2).abs() < 1e-12);
    }
}
