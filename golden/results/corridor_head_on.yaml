scenario: corridor_head_on
source: scenarios/corridor_head_on.crowd
master_seed: 2024
runs: 150
errored_runs: []
collision_runs: []
goal_missed_runs: []
expectations:
- id: collision
  claim: P(collision) < 0.05
  confidence: 0.95
  n: 150
  k: 0
  verdict: PASS
  bound_side: upper
  bound: 0.0198
  failing_runs: []
  failing_seeds: []
- id: goal_reached
  claim: P(goal reached) >= 0.9
  confidence: 0.95
  n: 150
  k: 150
  verdict: PASS
  bound_side: lower
  bound: 0.9802
  failing_runs: []
  failing_seeds: []
- id: time_to_goal
  claim: q90 of time to goal <= 25 s
  confidence: 0.95
  n: 150
  k: 150
  verdict: PASS
  bound_side: lower
  bound: 0.9802
  failing_runs: []
  failing_seeds: []
  quantile_bound_s: 9.2001
metrics:
  goal_rate: 1.0
  collision_rate: 0.0
  success_rate: 1.0
  path_length_m_mean: 10.349
  time_to_goal_s_mean: 8.659
  min_distance_m_mean: 1.062
  min_distance_m_min: 0.318
  time_below_safety_s_mean: 0.0
  time_intimate_s_mean: 0.003
  time_personal_s_mean: 0.608
  fallbacks: 0
  unsolved_steps: 708
  control_steps: 3247
  acceptance_rate: 1.0
