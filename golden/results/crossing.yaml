scenario: crossing
source: scenarios/crossing.crowd
master_seed: 2024
runs: 150
errored_runs: []
collision_runs:
- 17
goal_missed_runs:
- 17
expectations:
- id: collision
  claim: P(collision) < 0.05
  confidence: 0.95
  n: 150
  k: 1
  verdict: PASS
  bound_side: upper
  bound: 0.0313
  failing_runs:
  - 17
  failing_seeds:
  - 0226575471f4c6ca
- id: goal_reached
  claim: P(goal reached) >= 0.9
  confidence: 0.95
  n: 150
  k: 149
  verdict: PASS
  bound_side: lower
  bound: 0.9687
  failing_runs:
  - 17
  failing_seeds:
  - 0226575471f4c6ca
- id: time_to_goal
  claim: q90 of time to goal <= 25 s
  confidence: 0.95
  n: 150
  k: 149
  verdict: PASS
  bound_side: lower
  bound: 0.9687
  failing_runs:
  - 17
  failing_seeds:
  - 0226575471f4c6ca
  quantile_bound_s: 9.2001
metrics:
  goal_rate: 0.993
  collision_rate: 0.007
  success_rate: 0.98
  path_length_m_mean: 9.998
  time_to_goal_s_mean: 8.215
  min_distance_m_mean: 1.142
  min_distance_m_min: -0.002
  time_below_safety_s_mean: 0.008
  time_intimate_s_mean: 0.04
  time_personal_s_mean: 0.709
  fallbacks: 0
  unsolved_steps: 91
  control_steps: 3072
  acceptance_rate: 1.0
