scenario: overtaking
source: scenarios/overtaking.crowd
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
  quantile_bound_s: 13.2001
metrics:
  goal_rate: 1.0
  collision_rate: 0.0
  success_rate: 0.973
  path_length_m_mean: 10.017
  time_to_goal_s_mean: 9.115
  min_distance_m_mean: 0.556
  min_distance_m_min: 0.025
  time_below_safety_s_mean: 0.021
  time_intimate_s_mean: 0.291
  time_personal_s_mean: 4.736
  fallbacks: 0
  unsolved_steps: 394
  control_steps: 3418
  acceptance_rate: 1.0
