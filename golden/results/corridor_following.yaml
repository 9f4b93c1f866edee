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
- 62
- 66
- 69
- 79
- 107
- 118
- 122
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
  k: 141
  verdict: INCONCLUSIVE
  bound_side: lower
  bound: 0.8976
  failing_runs:
  - 19
  - 31
  - 62
  - 66
  - 69
  - 79
  - 107
  - 118
  - 122
  failing_seeds:
  - 16957f43fa88ab9d
  - 7d71c8ebf7d0a215
  - 4df4b153fb31390e
  - ddcea1734c21051b
  - 6c8929c2f82d838f
  - d19df1b0d8ec9a78
  - e511db3f875506a2
  - a713d6e5e6a116be
  - 373bca7ffdf7137e
- id: time_to_goal
  claim: q90 of time to goal <= 28 s
  confidence: 0.95
  n: 150
  k: 141
  verdict: INCONCLUSIVE
  bound_side: lower
  bound: 0.8976
  failing_runs:
  - 19
  - 31
  - 62
  - 66
  - 69
  - 79
  - 107
  - 118
  - 122
  failing_seeds:
  - 16957f43fa88ab9d
  - 7d71c8ebf7d0a215
  - 4df4b153fb31390e
  - ddcea1734c21051b
  - 6c8929c2f82d838f
  - d19df1b0d8ec9a78
  - e511db3f875506a2
  - a713d6e5e6a116be
  - 373bca7ffdf7137e
metrics:
  goal_rate: 0.94
  collision_rate: 0.013
  success_rate: 0.907
  path_length_m_mean: 10.105
  time_to_goal_s_mean: 9.243
  min_distance_m_mean: 0.972
  min_distance_m_min: -0.069
  time_below_safety_s_mean: 0.024
  time_intimate_s_mean: 0.131
  time_personal_s_mean: 1.293
  fallbacks: 8
  unsolved_steps: 1269
  control_steps: 3816
  acceptance_rate: 1.0
