scenario: corridor_following
source: scenarios/corridor_following.crowd
master_seed: 2024
runs: 150
errored_runs: []
collision_runs: []
goal_missed_runs:
- 4
- 107
- 121
- 143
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
  k: 146
  verdict: PASS
  bound_side: lower
  bound: 0.94
  failing_runs:
  - 4
  - 107
  - 121
  - 143
  failing_seeds:
  - 8a48b28020009271
  - e511db3f875506a2
  - d6ba790015a8498b
  - 72adb01128eaa290
- id: time_to_goal
  claim: q90 of time to goal <= 28 s
  confidence: 0.95
  n: 150
  k: 146
  verdict: PASS
  bound_side: lower
  bound: 0.94
  failing_runs:
  - 4
  - 107
  - 121
  - 143
  failing_seeds:
  - 8a48b28020009271
  - e511db3f875506a2
  - d6ba790015a8498b
  - 72adb01128eaa290
  quantile_bound_s: 13.2001
metrics:
  goal_rate: 0.973
  collision_rate: 0.0
  success_rate: 0.947
  path_length_m_mean: 10.368
  time_to_goal_s_mean: 9.164
  min_distance_m_mean: 1.001
  min_distance_m_min: 0.019
  time_below_safety_s_mean: 0.019
  time_intimate_s_mean: 0.101
  time_personal_s_mean: 1.173
  fallbacks: 0
  unsolved_steps: 1047
  control_steps: 3645
  acceptance_rate: 1.0
