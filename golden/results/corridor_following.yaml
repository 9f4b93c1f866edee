scenario: corridor_following
source: scenarios/corridor_following.crowd
master_seed: 2024
runs: 150
errored_runs: []
collision_runs:
- 79
- 118
goal_missed_runs:
- 19
- 31
- 44
- 62
- 66
- 69
- 79
- 107
- 118
- 122
- 139
expectations:
- id: collision
  claim: P(collision) < 0.05
  confidence: 0.95
  n: 150
  k: 2
  verdict: PASS
  bound_side: upper
  bound: 0.0414
  failing_runs:
  - 79
  - 118
  failing_seeds:
  - d19df1b0d8ec9a78
  - a713d6e5e6a116be
- id: goal_reached
  claim: P(goal reached) >= 0.9
  confidence: 0.95
  n: 150
  k: 139
  verdict: INCONCLUSIVE
  bound_side: lower
  bound: 0.8815
  failing_runs:
  - 19
  - 31
  - 44
  - 62
  - 66
  - 69
  - 79
  - 107
  - 118
  - 122
  - 139
  failing_seeds:
  - 16957f43fa88ab9d
  - 7d71c8ebf7d0a215
  - edc5f86fe3ffc433
  - 4df4b153fb31390e
  - ddcea1734c21051b
  - 6c8929c2f82d838f
  - d19df1b0d8ec9a78
  - e511db3f875506a2
  - a713d6e5e6a116be
  - 373bca7ffdf7137e
  - 1a2c3483e4395aa3
- id: time_to_goal
  claim: q90 of time to goal <= 28 s
  confidence: 0.95
  n: 150
  k: 139
  verdict: INCONCLUSIVE
  bound_side: lower
  bound: 0.8815
  failing_runs:
  - 19
  - 31
  - 44
  - 62
  - 66
  - 69
  - 79
  - 107
  - 118
  - 122
  - 139
  failing_seeds:
  - 16957f43fa88ab9d
  - 7d71c8ebf7d0a215
  - edc5f86fe3ffc433
  - 4df4b153fb31390e
  - ddcea1734c21051b
  - 6c8929c2f82d838f
  - d19df1b0d8ec9a78
  - e511db3f875506a2
  - a713d6e5e6a116be
  - 373bca7ffdf7137e
  - 1a2c3483e4395aa3
metrics:
  goal_rate: 0.927
  collision_rate: 0.013
  success_rate: 0.907
  path_length_m_mean: 10.036
  time_to_goal_s_mean: 9.209
  min_distance_m_mean: 0.979
  min_distance_m_min: -0.069
  time_below_safety_s_mean: 0.019
  time_intimate_s_mean: 0.12
  time_personal_s_mean: 1.296
  fallbacks: 8
  unsolved_steps: 1247
  control_steps: 3908
  acceptance_rate: 1.0
