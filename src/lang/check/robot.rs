//! The robot: start, goal, radius and model limits.

use super::*;

impl<'a> Checker<'a> {
    pub(super) fn robot(&mut self, e: &Entry, b: &Block) -> Option<Robot> {
        let f = self.fields(&b.entries, ROBOT, "`robot`");
        let start = match f.one("start") {
            Some(x) => self.single(x).and_then(|v| self.point(v, "`start`")),
            None => {
                self.missing(e.key.span, "start", "`robot`", "(0 m, 0 m)");
                None
            }
        };
        let goal = match f.one("goal") {
            Some(x) => self.single(x).and_then(|v| self.point(v, "`goal`")),
            None => {
                self.missing(e.key.span, "goal", "`robot`", "(10 m, 0 m)");
                None
            }
        };
        let heading = self.get(&f, "heading", Dist::fixed(0.0), |c, v| {
            c.dist(v, units::ANGLE, Range::Any, "`heading`")
        });
        let tol = self.get(&f, "goal_tolerance", 0.6, |c, v| {
            c.scalar(v, units::LENGTH, Range::Positive, "`goal_tolerance`")
        });
        let radius = self.get(&f, "radius", 0.3, |c, v| {
            c.scalar(v, units::LENGTH, Range::Positive, "`radius`")
        });
        let limits = match f.one("limits") {
            Some(x) => self.block(x).and_then(|lb| self.limits(lb)),
            None => Some(RobotLimits::default()),
        };
        let (sx, sy) = start?;
        let (gx, gy) = goal?;
        Some(Robot {
            start_x_m: sx,
            start_y_m: sy,
            start_heading_rad: heading?,
            goal_x_m: gx,
            goal_y_m: gy,
            goal_tolerance_m: tol?,
            radius_m: radius?,
            limits: limits?,
        })
    }

    pub(super) fn limits(&mut self, b: &Block) -> Option<RobotLimits> {
        let f = self.fields(&b.entries, LIMITS, "`limits`");
        let d = RobotLimits::default();
        let mut ok = true;
        let mut rd = |c: &mut Self, key: &str, dim: Dim, range: Range, def: f64| -> f64 {
            match c.get(&f, key, def, |c, v| {
                c.scalar(v, dim, range, &format!("`{key}`"))
            }) {
                Some(x) => x,
                None => {
                    ok = false;
                    def
                }
            }
        };
        let l = RobotLimits {
            max_force_n: rd(
                self,
                "max_force",
                units::FORCE,
                Range::Positive,
                d.max_force_n,
            ),
            max_steer_rate_rad_s: rd(
                self,
                "max_steer_rate",
                units::ANGULAR_RATE,
                Range::Positive,
                d.max_steer_rate_rad_s,
            ),
            max_steer_rad: rd(
                self,
                "max_steer",
                units::ANGLE,
                Range::Positive,
                d.max_steer_rad,
            ),
            max_speed_m_s: rd(
                self,
                "max_speed",
                units::SPEED,
                Range::Positive,
                d.max_speed_m_s,
            ),
            max_reverse_speed_m_s: rd(
                self,
                "max_reverse_speed",
                units::SPEED,
                Range::NonNeg,
                d.max_reverse_speed_m_s,
            ),
            mass_kg: rd(self, "mass", units::MASS, Range::Positive, d.mass_kg),
            l_rear_m: rd(self, "l_rear", units::LENGTH, Range::Positive, d.l_rear_m),
            l_front_m: rd(self, "l_front", units::LENGTH, Range::Positive, d.l_front_m),
        };
        ok.then_some(l)
    }
}
