scenario: corridor_following
source: scenarios/corridor_following.crowd
master_seed: 2024
runs: 150
errored_runs: []
collision_runs:
- 79
- 96
- 118
goal_missed_runs:
- 19
- 31
- 42
- 43
- 48
- 62
- 70
- 79
- 96
- 103
- 104
- 114
- 118
- 121
- 122
expectations:
- id: collision
  claim: P(collision) < 0.05
  confidence: 0.95
  n: 150
  k: 3
  verdict: INCONCLUSIVE
  bound_side: upper
  bound: 0.0509
  failing_runs:
  - 79
  - 96
  - 118
  failing_seeds:
  - d19df1b0d8ec9a78
  - 0c2160b419795e12
  - a713d6e5e6a116be
- id: goal_reached
  claim: P(goal reached) >= 0.9
  confidence: 0.95
  n: 150
  k: 135
  verdict: INCONCLUSIVE
  bound_side: lower
  bound: 0.8501
  failing_runs:
  - 19
  - 31
  - 42
  - 43
  - 48
  - 62
  - 70
  - 79
  - 96
  - 103
  - 104
  - 114
  - 118
  - 121
  - 122
  failing_seeds:
  - 16957f43fa88ab9d
  - 7d71c8ebf7d0a215
  - a80ba692f861f45d
  - 341563cf9755ec78
  - 17acbcbd221e5c1c
  - 4df4b153fb31390e
  - 6f025c82963f130c
  - d19df1b0d8ec9a78
  - 0c2160b419795e12
  - 85a617d7329ec627
  - 7e60dc9cb9ba8881
  - d33afd1cbbee78f2
  - a713d6e5e6a116be
  - d6ba790015a8498b
  - 373bca7ffdf7137e
- id: time_to_goal
  claim: q90 of time to goal <= 28 s
  confidence: 0.95
  n: 150
  k: 135
  verdict: INCONCLUSIVE
  bound_side: lower
  bound: 0.8501
  failing_runs:
  - 19
  - 31
  - 42
  - 43
  - 48
  - 62
  - 70
  - 79
  - 96
  - 103
  - 104
  - 114
  - 118
  - 121
  - 122
  failing_seeds:
  - 16957f43fa88ab9d
  - 7d71c8ebf7d0a215
  - a80ba692f861f45d
  - 341563cf9755ec78
  - 17acbcbd221e5c1c
  - 4df4b153fb31390e
  - 6f025c82963f130c
  - d19df1b0d8ec9a78
  - 0c2160b419795e12
  - 85a617d7329ec627
  - 7e60dc9cb9ba8881
  - d33afd1cbbee78f2
  - a713d6e5e6a116be
  - d6ba790015a8498b
  - 373bca7ffdf7137e
metrics:
  goal_rate: 0.9
  collision_rate: 0.02
  success_rate: 0.887
  path_length_m_mean: 10.14
  time_to_goal_s_mean: 9.487
  min_distance_m_mean: 0.924
  min_distance_m_min: -0.08
  time_below_safety_s_mean: 0.027
  time_intimate_s_mean: 0.179
  time_personal_s_mean: 1.496
  fallbacks: 6
  unsolved_steps: 1487
  control_steps: 4152
  acceptance_rate: 1.0
