//! Walls and obstacles as the planner's [`HalfPlane`]s, and distances for metrics.
//!
//! A corridor gives two fixed half-planes `|y| <= width/2 - r_robot`. A room edge and an
//! obstacle segment or polygon face give, at every control step, the half-plane through
//! the point of the segment closest to the robot, with its normal pointing from that point
//! to the robot, shifted by the robot radius: the usual local linearisation of a
//! "keep clear of this segment" constraint (exact for convex rooms whose edge projection
//! contains the robot).

use nalgebra::Vector2;

use crate::plan::HalfPlane;
use crate::scenario::{Obstacle, World, WorldShape};

/// A wall or obstacle face as a segment.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Segment {
    pub a: Vector2<f64>,
    pub b: Vector2<f64>,
}

impl Segment {
    pub fn closest_point(&self, p: &Vector2<f64>) -> Vector2<f64> {
        let d = self.b - self.a;
        let l2 = d.norm_squared();
        if l2 <= 0.0 {
            return self.a;
        }
        let t = ((p - self.a).dot(&d) / l2).clamp(0.0, 1.0);
        self.a + d * t
    }
    pub fn distance(&self, p: &Vector2<f64>) -> f64 {
        (p - self.closest_point(p)).norm()
    }
}

/// The static geometry of a world, prepared once per scenario.
#[derive(Debug, Clone, Default)]
pub struct Walls {
    /// Fixed half-planes on the robot centre (robot radius included).
    pub fixed: Vec<HalfPlane>,
    /// Fixed half-planes as given (radius not included), to measure wall contact.
    fixed_raw: Vec<HalfPlane>,
    /// Segments linearised at the robot position every step.
    pub segments: Vec<Segment>,
}

fn polygon_edges(vertices: &[[f64; 2]], out: &mut Vec<Segment>) {
    let n = vertices.len();
    if n < 2 {
        return;
    }
    for i in 0..n {
        let a = vertices[i];
        let b = vertices[(i + 1) % n];
        if n == 2 && i == 1 {
            break;
        }
        out.push(Segment {
            a: Vector2::new(a[0], a[1]),
            b: Vector2::new(b[0], b[1]),
        });
    }
}

impl Walls {
    pub fn new(world: &World, robot_radius_m: f64) -> Self {
        let mut w = Walls::default();
        match &world.shape {
            WorldShape::Corridor { width_m, .. } => {
                let h = width_m / 2.0;
                for normal in [Vector2::new(0.0, 1.0), Vector2::new(0.0, -1.0)] {
                    w.fixed_raw.push(HalfPlane { normal, offset: h });
                    w.fixed.push(HalfPlane {
                        normal,
                        offset: h - robot_radius_m,
                    });
                }
            }
            WorldShape::Room { vertices } => polygon_edges(vertices, &mut w.segments),
            WorldShape::Open => {}
        }
        for o in &world.obstacles {
            match o {
                Obstacle::Segment { a, b } => w.segments.push(Segment {
                    a: Vector2::new(a[0], a[1]),
                    b: Vector2::new(b[0], b[1]),
                }),
                Obstacle::Polygon { vertices } => polygon_edges(vertices, &mut w.segments),
            }
        }
        w
    }

    /// Half-planes for a control step with the robot centre at `p`.
    pub fn half_planes(&self, p: &Vector2<f64>, robot_radius_m: f64, out: &mut Vec<HalfPlane>) {
        out.clear();
        out.extend_from_slice(&self.fixed);
        for s in &self.segments {
            let c = s.closest_point(p);
            let d = p - c;
            let n = d.norm();
            if n < 1e-9 {
                continue;
            }
            // Robot side: (p - c)/|p - c| . x >= that . c + r, i.e. normal = -(p - c)/|.|.
            let normal = -d / n;
            out.push(HalfPlane {
                normal,
                offset: normal.dot(&c) - robot_radius_m,
            });
        }
    }

    /// Smallest clearance between the robot's surface and any wall (negative = overlap).
    pub fn clearance(&self, p: &Vector2<f64>, robot_radius_m: f64) -> Option<f64> {
        let fixed = self
            .fixed_raw
            .iter()
            .map(|h| h.offset - h.normal.dot(p) - robot_radius_m);
        let segs = self.segments.iter().map(|s| s.distance(p) - robot_radius_m);
        fixed.chain(segs).reduce(f64::min)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn corridor_half_planes_include_radius() {
        let world = World {
            shape: WorldShape::Corridor {
                length_m: 10.0,
                width_m: 3.0,
            },
            obstacles: vec![],
            dt_s: 0.4,
            time_limit_s: 30.0,
        };
        let w = Walls::new(&world, 0.3);
        let mut hp = Vec::new();
        w.half_planes(&Vector2::new(1.0, 0.0), 0.3, &mut hp);
        assert_eq!(hp.len(), 2);
        // y <= 1.2 and -y <= 1.2
        assert!((hp[0].offset - 1.2).abs() < 1e-12);
        assert!((w.clearance(&Vector2::new(1.0, 1.0), 0.3).unwrap() - 0.2).abs() < 1e-12);
    }

    #[test]
    fn segment_plane_separates_robot_from_segment() {
        let world = World {
            shape: WorldShape::Open,
            obstacles: vec![Obstacle::Segment {
                a: [0.0, 1.0],
                b: [2.0, 1.0],
            }],
            dt_s: 0.4,
            time_limit_s: 30.0,
        };
        let w = Walls::new(&world, 0.3);
        let mut hp = Vec::new();
        let p = Vector2::new(1.0, 0.0);
        w.half_planes(&p, 0.3, &mut hp);
        assert_eq!(hp.len(), 1);
        // The robot centre satisfies n.p <= offset, with slack 1 - 0.3.
        assert!((hp[0].offset - hp[0].normal.dot(&p) - 0.7).abs() < 1e-12);
        // A point on the segment violates it.
        assert!(hp[0].normal.dot(&Vector2::new(1.0, 1.0)) > hp[0].offset);
    }
}
