//! `crowdspec bench lang`: compile time and peak memory of generated scenario files
//! that grow in the number of pedestrians, up to a file of [`TARGET_LARGE_BYTES`]. The
//! targets (issue 16) live here, next to the code that measures them.

use std::time::Instant;

use serde::Serialize;

use super::{CompileOptions, compile_str};

/// 8k pedestrians compile in at most this many seconds.
pub const TARGET_8K_S: f64 = 0.2;
/// Size of the large generated file.
pub const TARGET_LARGE_BYTES: usize = 10_000_000;
/// The large file compiles in at most this many seconds ...
pub const TARGET_LARGE_S: f64 = 5.0;
/// ... with a peak resident memory of at most this many MB (Linux only).
pub const TARGET_LARGE_PEAK_MB: f64 = 200.0;

#[derive(Debug, Clone)]
pub struct BenchLangSettings {
    /// Pedestrian counts of the scaling series.
    pub pedestrians: Vec<usize>,
    /// Compiles per size; the median is reported.
    pub repeats: usize,
    /// Also compile the large file.
    pub large: bool,
}

impl Default for BenchLangSettings {
    fn default() -> Self {
        BenchLangSettings {
            pedestrians: vec![1000, 2000, 4000, 8000],
            repeats: 3,
            large: true,
        }
    }
}

impl BenchLangSettings {
    pub fn validate(&self) -> Result<(), String> {
        if self.repeats == 0 || self.pedestrians.contains(&0) {
            return Err("--repeats and every --pedestrians count must be at least 1".into());
        }
        Ok(())
    }
}

/// One compiled size.
#[derive(Debug, Clone, Serialize)]
pub struct LangFigure {
    pub pedestrians: usize,
    pub bytes: usize,
    /// Median wall time of one compile.
    pub compile_s: f64,
    /// Microseconds per pedestrian (flat when growth is linear).
    pub us_per_pedestrian: f64,
    /// Peak resident memory of the process during the compiles (MB), where measurable.
    pub peak_mb: Option<f64>,
}

#[derive(Debug, Clone, Serialize)]
pub struct BenchLangReport {
    pub series: Vec<LangFigure>,
    pub large: Option<LangFigure>,
    /// Each target and whether it was met.
    pub targets: Vec<(String, bool)>,
}

/// A valid scenario with `n` scripted pedestrians (about 160 bytes each).
pub fn generated(n: usize) -> String {
    let mut s = String::with_capacity(400 + n * 200);
    s.push_str("crowdspec 1\nscenario crowd {\n  world {\n    corridor {\n      length 100 m\n      width 20 m\n    }\n  }\n  robot {\n    start (1 m, 0 m)\n    goal (99 m, 0 m)\n  }\n  noise sensing {\n    sensing 0.05 m\n  }\n");
    for i in 0..n {
        let x = 2 + (i % 96);
        let y = -9 + (i % 19) as i64;
        s.push_str(&format!(
            "  pedestrian p{i} {{\n    waypoints [({x} m, {y} m), (uniform(1 m, 99 m), 0 m)]\n    speed truncated_normal(1.3 m/s, 0.2 m/s, 0.8 m/s, 1.8 m/s)\n    noise [sensing]\n  }}\n"
        ));
    }
    s.push_str("  runs 100\n  expect collision below 5 percent\n}\n");
    s
}

/// Peak resident memory (MB) since the last [`reset_peak`] (Linux: `VmHWM`).
fn peak_mb() -> Option<f64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kb: f64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb / 1024.0)
}

/// Reset the peak to the current resident memory (Linux: `clear_refs` 5).
fn reset_peak() {
    let _ = std::fs::write("/proc/self/clear_refs", "5");
}

fn measure(n: usize, text: &str, repeats: usize) -> Result<LangFigure, String> {
    let opts = CompileOptions::default();
    let mut times = Vec::with_capacity(repeats);
    reset_peak();
    for _ in 0..repeats {
        let t = Instant::now();
        let compiled = compile_str("bench.crowd", text, &opts)
            .map_err(|d| format!("the generated file does not compile:\n{}", d.render(false)))?;
        times.push(t.elapsed().as_secs_f64());
        if compiled.scenarios.first().map(|s| s.pedestrians.len()) != Some(n) {
            return Err(format!("the generated file does not hold {n} pedestrians"));
        }
    }
    times.sort_by(f64::total_cmp);
    let compile_s = times[times.len() / 2];
    Ok(LangFigure {
        pedestrians: n,
        bytes: text.len(),
        compile_s,
        us_per_pedestrian: compile_s * 1e6 / n as f64,
        peak_mb: peak_mb(),
    })
}

pub fn bench_lang(s: &BenchLangSettings) -> Result<BenchLangReport, String> {
    s.validate()?;
    let mut series = Vec::new();
    for &n in &s.pedestrians {
        series.push(measure(n, &generated(n), s.repeats)?);
    }
    let mut targets = Vec::new();
    if let Some(f) = series.iter().find(|f| f.pedestrians == 8000) {
        targets.push((
            format!("8000 pedestrians in <= {TARGET_8K_S} s"),
            f.compile_s <= TARGET_8K_S,
        ));
    }
    let large = if s.large {
        let n =
            TARGET_LARGE_BYTES / generated(1).len().saturating_sub(generated(0).len()).max(1) + 1;
        let f = measure(n, &generated(n), 1)?;
        targets.push((
            format!("a {} MB file in <= {TARGET_LARGE_S} s", f.bytes / 1_000_000),
            f.compile_s <= TARGET_LARGE_S,
        ));
        if let Some(p) = f.peak_mb {
            targets.push((
                format!(
                    "a {} MB file in <= {TARGET_LARGE_PEAK_MB} MB",
                    f.bytes / 1_000_000
                ),
                p <= TARGET_LARGE_PEAK_MB,
            ));
        }
        Some(f)
    } else {
        None
    };
    Ok(BenchLangReport {
        series,
        large,
        targets,
    })
}

impl BenchLangReport {
    pub fn text(&self) -> String {
        let mut out = String::from("pedestrians      bytes  compile_s  us/pedestrian  peak_MB\n");
        for f in self.series.iter().chain(self.large.iter()) {
            let peak = f
                .peak_mb
                .map(|p| format!("{p:.0}"))
                .unwrap_or_else(|| "-".into());
            out.push_str(&format!(
                "{:>11} {:>10} {:>10.3} {:>14.1} {:>8}\n",
                f.pedestrians, f.bytes, f.compile_s, f.us_per_pedestrian, peak
            ));
        }
        for (t, ok) in &self.targets {
            out.push_str(&format!(
                "target {t}: {}\n",
                if *ok { "met" } else { "MISSED" }
            ));
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_generated_file_holds_what_it_says() {
        let c = compile_str("g.crowd", &generated(3), &CompileOptions::default()).unwrap();
        assert_eq!(c.scenarios.len(), 1);
        assert_eq!(c.scenarios[0].pedestrians.len(), 3);
        assert_eq!(generated(40).matches("  pedestrian p").count(), 40);
    }

    #[test]
    fn settings_are_validated() {
        assert!(BenchLangSettings::default().validate().is_ok());
        let zero = BenchLangSettings {
            repeats: 0,
            ..Default::default()
        };
        assert!(zero.validate().is_err());
    }
}
