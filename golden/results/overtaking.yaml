scenario: overtaking
source: scenarios/overtaking.crowd
master_seed: 2024
runs: 150
errored_runs: []
collision_runs: []
goal_missed_runs:
- 115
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
  k: 149
  verdict: PASS
  bound_side: lower
  bound: 0.9687
  failing_runs:
  - 115
  failing_seeds:
  - 507f07cfa8fb95f2
- id: time_to_goal
  claim: q90 of time to goal <= 25 s
  confidence: 0.95
  n: 150
  k: 149
  verdict: PASS
  bound_side: lower
  bound: 0.9687
  failing_runs:
  - 115
  failing_seeds:
  - 507f07cfa8fb95f2
  quantile_bound_s: 12.0
metrics:
  goal_rate: 0.993
  collision_rate: 0.0
  success_rate: 0.96
  path_length_m_mean: 9.924
  time_to_goal_s_mean: 8.883
  min_distance_m_mean: 0.554
  min_distance_m_min: 0.015
  time_below_safety_s_mean: 0.035
  time_intimate_s_mean: 0.288
  time_personal_s_mean: 4.733
  fallbacks: 0
  unsolved_steps: 524
  control_steps: 3384
  acceptance_rate: 1.0
