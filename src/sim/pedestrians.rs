//! The pedestrians of one episode, step by step: scripted and replayed ones are where
//! their ground truth says; reactive ones ([`super::sample::Reactive`]) are moved by their
//! crowd model ([`super::crowd`]) toward their next waypoint or along their recording,
//! seeing the robot only as it is at the current step.

use nalgebra::Vector2;

use super::crowd::{self, Agent, RecordedPath, RobotDisc, tracking_velocity, waypoint_velocity};
use super::geometry::Segment;
use super::sample::{Driver, PedTruth, SampledScene};

/// A reactive pedestrian has reached a waypoint when its centre is this close to it.
pub const WAYPOINT_ARRIVAL_M: f64 = 0.25;

/// Progress of a waypoint-driven pedestrian: the waypoint it walks to (or waits at).
#[derive(Debug, Clone, Copy, Default)]
struct Progress {
    next: usize,
    waited_s: f64,
}

/// Where every pedestrian of a scene is at the current step.
pub struct Crowd<'s> {
    scene: &'s SampledScene,
    step: usize,
    /// Position per pedestrian (scene order); `None` while absent.
    positions: Vec<Option<Vector2<f64>>>,
    velocities: Vec<Vector2<f64>>,
    progress: Vec<Progress>,
    /// Reactive pedestrians that have left the scene (their driver finished).
    gone: Vec<bool>,
    /// Whether any pedestrian of the scene is reactive (fixed for the episode).
    reactive: bool,
    /// Scratch: the next step's positions (kept to reuse its allocation), and for the crowd
    /// models the present pedestrians and their scene indices.
    next_positions: Vec<Option<Vector2<f64>>>,
    agents: Vec<Agent>,
    index: Vec<usize>,
    /// The crowd models' buffers, reused from step to step.
    buffers: crowd::StepBuffers,
}

impl<'s> Crowd<'s> {
    /// The crowd at step 0.
    pub fn new(scene: &'s SampledScene, dt_s: f64) -> Self {
        let n = scene.pedestrians.len();
        let mut c = Crowd {
            scene,
            step: 0,
            positions: vec![None; n],
            velocities: vec![Vector2::zeros(); n],
            progress: vec![Progress::default(); n],
            gone: vec![false; n],
            reactive: scene.pedestrians.iter().any(|p| p.reactive.is_some()),
            next_positions: Vec::with_capacity(n),
            agents: Vec::new(),
            index: Vec::new(),
            buffers: crowd::StepBuffers::default(),
        };
        for (i, p) in scene.pedestrians.iter().enumerate() {
            c.positions[i] = p.at(0);
            c.velocities[i] = entry_velocity(p, 0, dt_s);
        }
        c
    }

    /// The scene these pedestrians come from.
    pub fn scene(&self) -> &'s SampledScene {
        self.scene
    }

    /// Position of pedestrian `i` now, if present.
    pub fn at(&self, i: usize) -> Option<Vector2<f64>> {
        self.positions[i]
    }

    /// The pedestrians present now: `(scene index, truth, position)`.
    pub fn present(&self) -> impl Iterator<Item = (usize, &'s PedTruth, Vector2<f64>)> + '_ {
        self.scene
            .pedestrians
            .iter()
            .enumerate()
            .filter_map(|(i, p)| self.positions[i].map(|q| (i, p, q)))
    }

    /// The ground-truth future of pedestrian `i` over `horizon` steps, for the oracle: a
    /// scripted or replayed pedestrian's own future; a reactive one's script or recording
    /// shifted by how far it is from it now (its reactions to come are not known).
    pub fn future(&self, i: usize, horizon: usize) -> Vec<Vector2<f64>> {
        let p = &self.scene.pedestrians[i];
        let last = p.positions[p.positions.len() - 1];
        let nominal = |k: usize| p.at(k).unwrap_or(last);
        let shift = match (p.reactive.is_some(), self.positions[i]) {
            (true, Some(q)) => q - nominal(self.step),
            _ => Vector2::zeros(),
        };
        (1..=horizon)
            .map(|k| nominal(self.step + k) + shift)
            .collect()
    }

    /// Move every pedestrian to the next step. `robot` is what the pedestrians see of the
    /// robot now; `walls` are the world's walls as segments.
    pub fn advance(&mut self, robot: &RobotDisc, walls: &[Segment], dt_s: f64) {
        let next = self.step + 1;
        let mut new_pos = std::mem::take(&mut self.next_positions);
        new_pos.clone_from(&self.positions);
        if self.reactive {
            self.step_models(robot, walls, dt_s, &mut new_pos);
        }
        let scene = self.scene;
        for (i, p) in scene.pedestrians.iter().enumerate() {
            match &p.reactive {
                None => new_pos[i] = p.at(next),
                // A reactive pedestrian enters where its script or recording starts.
                Some(_) if self.positions[i].is_none() && !self.gone[i] => {
                    new_pos[i] = (next == p.first_step).then(|| p.positions[0]);
                }
                Some(_) => {}
            }
        }
        for (i, p) in scene.pedestrians.iter().enumerate() {
            self.velocities[i] = match (self.positions[i], new_pos[i]) {
                (Some(a), Some(b)) => (b - a) / dt_s,
                // It enters walking as its script or recording does.
                (None, Some(_)) => entry_velocity(p, next, dt_s),
                _ => Vector2::zeros(),
            };
        }
        self.next_positions = std::mem::replace(&mut self.positions, new_pos);
        self.step = next;
    }

    /// One crowd-model step for the reactive pedestrians present now, the others (and the
    /// robot) being obstacles that do not react.
    fn step_models(
        &mut self,
        robot: &RobotDisc,
        walls: &[Segment],
        dt_s: f64,
        new_pos: &mut [Option<Vector2<f64>>],
    ) {
        self.agents.clear();
        self.index.clear();
        let scene = self.scene;
        for (i, p) in scene.pedestrians.iter().enumerate() {
            let Some(q) = self.positions[i] else { continue };
            let (preferred, behavior, max_speed, sees, avoids) = match &p.reactive {
                None => {
                    // Moves as scripted: its velocity over the coming step.
                    let v = p
                        .at(self.step + 1)
                        .map_or(Vector2::zeros(), |b| (b - q) / dt_s);
                    (v, None, v.norm(), false, false)
                }
                Some(r) => {
                    let Some(v) = self.preferred(i, p, q, dt_s) else {
                        // Its driver is done: it leaves the scene.
                        self.gone[i] = true;
                        new_pos[i] = None;
                        continue;
                    };
                    let b = Some(r.behavior);
                    (v, b, r.max_speed_m_s, r.sees_robot, r.avoids_pedestrians)
                }
            };
            // A reactive replay's recording over the step: its wall force is measured
            // from there (see `crowd::social_force`).
            let recorded = match p.reactive.as_ref().map(|r| &r.driver) {
                Some(Driver::Recording) => p
                    .at(self.step)
                    .zip(p.at(self.step + 1))
                    .map(|(now, next)| RecordedPath::between(now, next, dt_s)),
                _ => None,
            };
            self.agents.push(Agent {
                position: q,
                velocity: self.velocities[i],
                radius_m: p.radius_m,
                preferred_velocity: preferred,
                max_speed_m_s: max_speed,
                behavior,
                sees_robot: sees,
                avoids_pedestrians: avoids,
                recorded,
            });
            self.index.push(i);
        }
        let opts = crowd::StepOptions::default();
        let (agents, bufs) = (&mut self.agents, &mut self.buffers);
        crowd::step_in(bufs, agents, Some(robot), walls, dt_s, &opts);
        for (a, &i) in self.agents.iter().zip(&self.index) {
            if a.behavior.is_some() {
                new_pos[i] = Some(a.position);
            }
        }
    }

    /// Preferred velocity of reactive pedestrian `i` at `q`; `None` once it has finished
    /// its waypoints or its recording.
    fn preferred(
        &mut self,
        i: usize,
        p: &PedTruth,
        q: Vector2<f64>,
        dt_s: f64,
    ) -> Option<Vector2<f64>> {
        let r = p.reactive.as_ref()?;
        match &r.driver {
            Driver::Recording => {
                let now = p.at(self.step)?;
                let next = p.at(self.step + 1)?;
                Some(tracking_velocity(q, now, next, dt_s))
            }
            Driver::Waypoints { path, speed_m_s } => {
                let pr = &mut self.progress[i];
                loop {
                    let (target, wait) = *path.get(pr.next)?;
                    if (target - q).norm() > WAYPOINT_ARRIVAL_M {
                        return Some(waypoint_velocity(q, target, *speed_m_s, dt_s));
                    }
                    if pr.waited_s + 1e-9 < wait {
                        pr.waited_s += dt_s;
                        return Some(Vector2::zeros());
                    }
                    pr.next += 1;
                    pr.waited_s = 0.0;
                }
            }
        }
    }
}

/// The velocity of a pedestrian's script or recording at `step` (zero where it has no next
/// position): how a reactive pedestrian is moving when it enters.
fn entry_velocity(p: &PedTruth, step: usize, dt_s: f64) -> Vector2<f64> {
    match (p.at(step), p.at(step + 1)) {
        (Some(a), Some(b)) => (b - a) / dt_s,
        _ => Vector2::zeros(),
    }
}
