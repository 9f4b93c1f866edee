//! Units and dimensions. A dimension is the exponent vector over
//! (length, time, mass, angle); `percent` and plain numbers are dimensionless.

use super::ast::Unit;

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Dim(pub [i32; 4]);

pub const NONE: Dim = Dim([0, 0, 0, 0]);
pub const LENGTH: Dim = Dim([1, 0, 0, 0]);
pub const TIME: Dim = Dim([0, 1, 0, 0]);
pub const SPEED: Dim = Dim([1, -1, 0, 0]);
pub const ACCEL: Dim = Dim([1, -2, 0, 0]);
pub const MASS: Dim = Dim([0, 0, 1, 0]);
pub const FORCE: Dim = Dim([1, -2, 1, 0]);
pub const ANGLE: Dim = Dim([0, 0, 0, 1]);
pub const ANGULAR_RATE: Dim = Dim([0, -1, 0, 1]);

impl Dim {
    /// "a length (m)", used in messages.
    pub fn describe(&self) -> String {
        let known = [
            (NONE, "dimensionless (a plain number or percent)"),
            (LENGTH, "a length (m)"),
            (TIME, "a time (s)"),
            (SPEED, "a speed (m/s)"),
            (ACCEL, "an acceleration (m/s^2)"),
            (MASS, "a mass (kg)"),
            (FORCE, "a force (N)"),
            (ANGLE, "an angle (rad or deg)"),
            (ANGULAR_RATE, "an angular rate (rad/s or deg/s)"),
        ];
        for (d, s) in known {
            if d == *self {
                return s.to_string();
            }
        }
        let names = ["m", "s", "kg", "rad"];
        let parts: Vec<String> = self
            .0
            .iter()
            .zip(names)
            .filter(|(p, _)| **p != 0)
            .map(|(p, n)| {
                if *p == 1 {
                    n.to_string()
                } else {
                    format!("{n}^{p}")
                }
            })
            .collect();
        format!("a quantity in {}", parts.join("*"))
    }
    /// The unit to suggest for this dimension.
    pub fn example_unit(&self) -> &'static str {
        match *self {
            LENGTH => "m",
            TIME => "s",
            SPEED => "m/s",
            ACCEL => "m/s^2",
            MASS => "kg",
            FORCE => "N",
            ANGLE => "deg",
            ANGULAR_RATE => "deg/s",
            _ => "",
        }
    }
}

/// SI factor and dimension of a unit expression; Err(name) for an unknown atom.
pub fn resolve(unit: &Unit) -> Result<(f64, Dim), String> {
    let mut factor = 1.0;
    let mut dim = [0i32; 4];
    for a in unit.atoms.iter() {
        let (f, d): (f64, [i32; 4]) = match a.name.as_str() {
            "m" => (1.0, LENGTH.0),
            "s" => (1.0, TIME.0),
            "kg" => (1.0, MASS.0),
            "N" => (1.0, FORCE.0),
            "rad" => (1.0, ANGLE.0),
            "deg" => (std::f64::consts::PI / 180.0, ANGLE.0),
            "percent" => (0.01, NONE.0),
            other => return Err(other.to_string()),
        };
        let p = if a.divide { -a.power } else { a.power };
        factor *= f.powi(p);
        for i in 0..4 {
            dim[i] += d[i] * p;
        }
    }
    Ok((factor, Dim(dim)))
}

/// Names suggested when an unknown word follows a number.
pub const UNIT_HINTS: &[&str] = &[
    "m", "s", "deg", "rad", "N", "kg", "percent", "m/s", "m/s^2", "deg/s", "rad/s",
];

/// A hint converting a common unit the language does not have into one it has.
pub fn conversion_hint(word: &str) -> Option<&'static str> {
    Some(match word {
        "cm" => "write lengths in `m` (5 cm = 0.05 m)",
        "mm" => "write lengths in `m` (50 mm = 0.05 m)",
        "km" => "write lengths in `m`",
        "ms" => "write times in `s` (200 ms = 0.2 s)",
        "min" | "h" => "write times in `s`",
        "mps" => "write speeds in `m/s`",
        "kph" | "kmh" | "km/h" => "write speeds in `m/s` (3.6 km/h = 1 m/s)",
        "km/s" | "cm/s" | "mm/s" | "m/min" | "m/h" => "write speeds in `m/s`",
        "degrees" | "degree" => "write angles in `deg` or `rad`",
        "radians" | "radian" => "write angles in `rad` or `deg`",
        "meters" | "metres" | "meter" | "metre" => "write lengths in `m`",
        "seconds" | "second" | "sec" => "write times in `s`",
        "%" | "pct" => "write percentages as `5 percent`",
        _ => return None,
    })
}
