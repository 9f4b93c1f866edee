//! Small test doubles for the episode and Monte Carlo machinery, independent of the real
//! predictor and planner: a constant-velocity predictor, a steer-to-goal planner that
//! brakes for forecast pedestrians ahead (its `caution_m` is the knob a planted
//! regression turns down), and unicycle dynamics. Not used outside tests.

use std::sync::Arc;

use crowdspec::plan::{Input, PlanRequest, Planner, SolveStatus, State, StepOutcome};
use crowdspec::predict::{Forecast, Observation, PredictError, Predictor};
use crowdspec::scenario::*;
use crowdspec::sim::Stack;
use crowdspec::verify::Prepared;
use nalgebra::{Matrix2, Vector2};

pub struct Cv;

impl Predictor for Cv {
    fn name(&self) -> &str {
        "cv-double"
    }
    fn predict(
        &self,
        observations: &[Observation],
        steps: usize,
        dt_s: f64,
    ) -> Result<Forecast, PredictError> {
        let mut mean = Vec::new();
        let mut cov = Vec::new();
        for o in observations {
            let last = *o
                .positions
                .last()
                .ok_or(PredictError::EmptyHistory { id: o.id })?;
            let v = if o.positions.len() >= 2 {
                (last - o.positions[o.positions.len() - 2]) / dt_s
            } else {
                Vector2::zeros()
            };
            for k in 1..=steps {
                mean.push(last + v * dt_s * k as f64);
                cov.push(Matrix2::identity() * 0.01 * k as f64);
            }
        }
        Ok(Forecast::new(
            dt_s,
            steps,
            observations.iter().map(|o| o.id).collect(),
            mean,
            cov,
        ))
    }
}

/// `input = [acceleration, turn rate]` for [`unicycle`].
pub struct SteerToGoal {
    pub caution_m: f64,
}

impl Planner for SteerToGoal {
    fn step(&mut self, r: &PlanRequest<'_>) -> StepOutcome {
        let p = Vector2::new(r.x0[0], r.x0[1]);
        let heading = r.x0[2];
        let to_goal = r.goal - p;
        let want = to_goal.y.atan2(to_goal.x);
        let mut err = want - heading;
        while err > std::f64::consts::PI {
            err -= 2.0 * std::f64::consts::PI;
        }
        while err < -std::f64::consts::PI {
            err += 2.0 * std::f64::consts::PI;
        }
        let mut v_des: f64 = 1.0f64.min(to_goal.norm());
        let mut turn = 1.5 * err;
        let dir = Vector2::new(heading.cos(), heading.sin());
        for i in 0..r.forecast.num_pedestrians() {
            for k in 0..r.forecast.steps.min(3) {
                let q = r.forecast.mean_at(i, k) - p;
                let ahead = q.dot(&dir);
                if ahead > 0.0 && q.norm() < self.caution_m + r.pedestrian_radius_m[i] + 0.3 {
                    v_des = v_des.min(0.1);
                    // Sidestep away from the pedestrian.
                    let side = dir.x * q.y - dir.y * q.x;
                    turn += if side > 0.0 { -0.8 } else { 0.8 };
                }
            }
        }
        let acc = (v_des - r.x0[3]) / 0.4;
        StepOutcome {
            input: Input::new(acc.clamp(-2.0, 2.0), turn.clamp(-1.5, 1.5)),
            status: SolveStatus::Solved,
            sqp_iterations: 1,
            solve_time_s: 1e-5,
            feedback_time_s: 1e-5,
            qp_time_s: 0.0,
            plan: vec![r.x0],
            violations: vec![],
            wall_violation_m: 0.0,
            unsolved: None,
        }
    }
}

pub fn unicycle(x: &State, u: &Input, dt: f64) -> State {
    let mut n = *x;
    n[2] += u[1] * dt;
    n[3] = (x[3] + u[0] * dt).clamp(0.0, 1.2);
    n[0] += n[3] * dt * n[2].cos();
    n[1] += n[3] * dt * n[2].sin();
    n
}

pub fn stack(caution_m: f64) -> Stack {
    Stack {
        predictor: Arc::new(Cv),
        planner: Arc::new(move || Ok(Box::new(SteerToGoal { caution_m }) as Box<dyn Planner>)),
        dynamics: Arc::new(unicycle),
    }
}

/// A corridor with a head-on pedestrian and a random crosser, noisy sensing and
/// missed detections, four expectations.
pub fn plan(name: &str, runs: u32, seed: u64) -> ScenarioPlan {
    let noise = NoiseModel {
        name: "walk".into(),
        initial_position_m: Some(Dist::fixed(0.2)),
        speed_m_s: Some(Dist::fixed(0.1)),
        heading_rad: Some(Dist::fixed(0.05)),
        path_deviation_m: Some(Dist::fixed(0.03)),
        sensing_m: Some(Dist::fixed(0.05)),
        missed_detection: Some(0.1),
    };
    let wp = |x: f64, y: f64| Waypoint {
        x_m: Dist::fixed(x),
        y_m: Dist::fixed(y),
        wait_s: Dist::fixed(0.0),
    };
    ScenarioPlan {
        language_version: LANGUAGE_VERSION,
        name: name.into(),
        source: "tests/verify/doubles.rs".into(),
        description: None,
        sweep: vec![],
        world: World {
            shape: WorldShape::Corridor {
                length_m: 12.0,
                width_m: 3.0,
            },
            obstacles: vec![],
            dt_s: 0.4,
            time_limit_s: 30.0,
        },
        robot: Robot {
            start_x_m: Dist::fixed(0.5),
            start_y_m: Dist::Uniform {
                low: -0.3,
                high: 0.3,
            },
            start_heading_rad: Dist::fixed(0.0),
            goal_x_m: Dist::fixed(11.0),
            goal_y_m: Dist::fixed(0.0),
            goal_tolerance_m: 0.6,
            radius_m: 0.3,
            limits: RobotLimits::default(),
        },
        pedestrians: vec![
            PedestrianSpec::Scripted(ScriptedPedestrians {
                name: "oncoming".into(),
                count: 1,
                spacing_m: [0.0, 0.0],
                radius_m: Dist::fixed(0.15),
                start_time_s: Dist::Uniform {
                    low: 0.0,
                    high: 2.0,
                },
                speed_m_s: Dist::Normal {
                    mean: 1.0,
                    std: 0.1,
                },
                waypoints: vec![wp(11.5, 0.2), wp(0.0, 0.2)],
                noise: vec!["walk".into()],
                behavior: Default::default(),
            }),
            PedestrianSpec::Scripted(ScriptedPedestrians {
                name: "crossers".into(),
                count: 2,
                spacing_m: [1.0, 0.0],
                radius_m: Dist::fixed(0.15),
                start_time_s: Dist::Uniform {
                    low: 0.0,
                    high: 6.0,
                },
                speed_m_s: Dist::fixed(0.8),
                waypoints: vec![wp(5.0, -1.4), wp(5.0, 1.4)],
                noise: vec!["walk".into()],
                behavior: Default::default(),
            }),
        ],
        noise: vec![noise],
        predictor: PredictorSpec {
            kind: PredictorKind::ConstantVelocity,
            stochastic: true,
            horizon_steps: 12,
            calibrated: false,
        },
        planner: PlannerSpec {
            constraint: ConstraintSpec::Cbf { gamma: 0.5 },
            horizon_steps: 12,
            mode: SolverMode::Rti,
            max_pedestrians: 8,
            weights: Weights::default(),
        },
        runs: RunPlan {
            mode: RunMode::Fixed { count: runs },
            master_seed: seed,
            paired: None,
        },
        assumptions: vec![Assumption::MinStartClearance { distance_m: 0.5 }],
        expectations: vec![
            Expectation {
                id: "collision".into(),
                kind: ExpectationKind::CollisionProbability {
                    below: 0.3,
                    filter: Default::default(),
                },
                confidence: 0.95,
            },
            Expectation {
                id: "goal".into(),
                kind: ExpectationKind::GoalReached { at_least: 0.5 },
                confidence: 0.95,
            },
            Expectation {
                id: "clearance".into(),
                kind: ExpectationKind::MinDistance {
                    distance_m: 0.1,
                    fraction: 0.5,
                },
                confidence: 0.95,
            },
            Expectation {
                id: "time_to_goal_p90".into(),
                kind: ExpectationKind::TimeToGoalQuantile {
                    quantile: 0.9,
                    at_most_s: 29.0,
                },
                confidence: 0.95,
            },
        ],
        needs_data: false,
    }
}

pub fn prepared(name: &str, runs: u32, seed: u64, caution_m: f64) -> Prepared {
    Prepared {
        plan: plan(name, runs, seed),
        replay: Default::default(),
        stack: stack(caution_m),
    }
}

/// [`prepared`] with reactive pedestrians: the oncoming one by the social force model, the
/// crossers by ORCA (every model parameter at its default), all seeing the robot.
pub fn reactive_prepared(name: &str, runs: u32, seed: u64) -> Prepared {
    let mut p = prepared(name, runs, seed, 0.8);
    for (spec, model) in p.plan.pedestrians.iter_mut().zip(["social_force", "orca"]) {
        if let PedestrianSpec::Scripted(s) = spec {
            s.behavior = crowdspec::verify::bench::default_behavior(model).expect("a model");
        }
    }
    p
}
