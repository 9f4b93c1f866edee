scenario: corridor_following
source: scenarios/corridor_following.crowd
master_seed: 2024
runs: 150
errored_runs: []
collision_runs:
- 79
goal_missed_runs:
- 4
- 31
- 42
- 69
- 79
- 94
- 107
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
  - 79
  failing_seeds:
  - d19df1b0d8ec9a78
- id: goal_reached
  claim: P(goal reached) >= 0.9
  confidence: 0.95
  n: 150
  k: 143
  verdict: PASS
  bound_side: lower
  bound: 0.9141
  failing_runs:
  - 4
  - 31
  - 42
  - 69
  - 79
  - 94
  - 107
  failing_seeds:
  - 8a48b28020009271
  - 7d71c8ebf7d0a215
  - a80ba692f861f45d
  - 6c8929c2f82d838f
  - d19df1b0d8ec9a78
  - e6456483b592f8e6
  - e511db3f875506a2
- id: time_to_goal
  claim: q90 of time to goal <= 28 s
  confidence: 0.95
  n: 150
  k: 142
  verdict: PASS
  bound_side: lower
  bound: 0.9058
  failing_runs:
  - 4
  - 31
  - 42
  - 69
  - 79
  - 94
  - 107
  - 122
  failing_seeds:
  - 8a48b28020009271
  - 7d71c8ebf7d0a215
  - a80ba692f861f45d
  - 6c8929c2f82d838f
  - d19df1b0d8ec9a78
  - e6456483b592f8e6
  - e511db3f875506a2
  - 373bca7ffdf7137e
  quantile_bound_s: 15.6001
metrics:
  goal_rate: 0.953
  collision_rate: 0.007
  success_rate: 0.94
  path_length_m_mean: 10.371
  time_to_goal_s_mean: 9.396
  min_distance_m_mean: 0.971
  min_distance_m_min: -0.338
  time_below_safety_s_mean: 0.011
  time_intimate_s_mean: 0.141
  time_personal_s_mean: 1.32
  fallbacks: 1
  unsolved_steps: 1213
  control_steps: 3824
  acceptance_rate: 1.0
