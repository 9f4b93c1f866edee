scenario: overtaking
source: scenarios/overtaking.crowd
master_seed: 2024
runs: 150
errored_runs: []
collision_runs:
- 132
goal_missed_runs:
- 132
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
  - 132
  failing_seeds:
  - 5ce15b696653c7e0
- id: goal_reached
  claim: P(goal reached) >= 0.9
  confidence: 0.95
  n: 150
  k: 149
  verdict: PASS
  bound_side: lower
  bound: 0.9687
  failing_runs:
  - 132
  failing_seeds:
  - 5ce15b696653c7e0
- id: time_to_goal
  claim: q90 of time to goal <= 25 s
  confidence: 0.95
  n: 150
  k: 149
  verdict: PASS
  bound_side: lower
  bound: 0.9687
  failing_runs:
  - 132
  failing_seeds:
  - 5ce15b696653c7e0
  quantile_bound_s: 12.4001
metrics:
  goal_rate: 0.993
  collision_rate: 0.007
  success_rate: 0.933
  path_length_m_mean: 9.906
  time_to_goal_s_mean: 8.999
  min_distance_m_mean: 0.536
  min_distance_m_min: -0.114
  time_below_safety_s_mean: 0.067
  time_intimate_s_mean: 0.437
  time_personal_s_mean: 4.715
  fallbacks: 22
  unsolved_steps: 742
  control_steps: 3367
  acceptance_rate: 1.0
