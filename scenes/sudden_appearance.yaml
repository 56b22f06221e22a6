# The IPC benchmark's sudden appearance: a 1 x 2 x 3 m box appears on the flight line when the
# vehicle, flying at the reference speed, comes within the trigger distance of it.
# The two parameters of the test are trigger_distance_m (here 5 m) and reference_speed_mps
# (here 4 m/s): at 4 m/s the vehicle has 1.25 s to react. Depth camera at 30 Hz.
name: sudden_appearance
description: "a box appears 5 m ahead of the vehicle flying at 4 m/s"
start: [0, 0, 2]
goal: [30, 0, 2]
goal_tolerance_m: 0.5
time_limit_s: 30
bounds_min: [-5, -10, 0]
bounds_max: [35, 10, 6]
ground: true
reference_speed_mps: 4.0
seed_policy: per_trial
sensor:
  type: depth_camera
  rate_hz: 30
moving:
  - name: sudden_box
    shape: {type: box, size: [1.0, 2.0, 3.0]}
    motion: {model: linear, start: [15, 0, 1.5], velocity: [0, 0, 0]}
    trigger_distance_m: 5.0
