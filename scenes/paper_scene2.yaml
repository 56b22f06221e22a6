# Scene 2 of the paper (Fig. 4b): the start and goal of scene 1 among numerous static boxes,
# with three obstacles reciprocating across the flight line at 2 m/s; depth camera at 30 Hz.
# Choices where the paper is silent:
# - 45 boxes drawn per trial in x [4, 26] m, y [-8, 8] m, 0.6 to 1.5 m wide, 1 to 5 m tall
#   (so some are lower than the flight altitude and can be overflown), random yaw, kept
#   1.5 m clear of start and goal;
# - moving obstacles: spheres of radius 0.4 m crossing y in [-4, 4] at x = 8, 15, 22 m, z = 2 m,
#   phases per trial. They pass through boxes they meet (the paper's simulation does the same).
name: paper_scene2
description: "paper Fig. 4b: 45 random boxes, 3 spheres reciprocating at 2 m/s"
start: [0, 0, 2]
goal: [30, 0, 2]
goal_tolerance_m: 0.5
time_limit_s: 30
bounds_min: [-5, -10, 0]
bounds_max: [35, 10, 6]
ground: true
reference_speed_mps: 3.0
seed_policy: per_trial
sensor:
  type: depth_camera
  rate_hz: 30
  width_px: 160
  height_px: 120
clutter:
  - type: box
    count: 45
    region_min: [4, -8, 0]
    region_max: [26, 8, 0]
    size_min: [0.6, 0.6, 1.0]
    size_max: [1.5, 1.5, 5.0]
    clear_margin_m: 1.5
moving:
  - name: sphere_x8
    shape: {type: sphere, radius: 0.4}
    motion: {model: reciprocating, a: [8, -4, 2], b: [8, 4, 2], speed_mps: 2, phase: random}
  - name: sphere_x15
    shape: {type: sphere, radius: 0.4}
    motion: {model: reciprocating, a: [15, -4, 2], b: [15, 4, 2], speed_mps: 2, phase: random}
  - name: sphere_x22
    shape: {type: sphere, radius: 0.4}
    motion: {model: reciprocating, a: [22, -4, 2], b: [22, 4, 2], speed_mps: 2, phase: random}
