# Scene 1 of the paper (Fig. 4a): open space, three obstacles reciprocating across the
# flight line at 6 m/s, sensed by a depth camera at 30 Hz.
# Choices where the paper is silent (spec 10 leaves them to us, kept fixed from here on):
# - obstacles are spheres of radius 0.4 m (0.8 m across, inside the spec's 0.6 to 1 m);
# - they cross at x = 8, 15 and 22 m, over y in [-4, 4] m, at the flight altitude z = 2 m;
# - their phases are drawn per trial from the seed, so every trial meets them differently;
# - the reference speed is 4 m/s (3 m/s until 2026-12-24): the paper's DynIPC flew this scene
#   at up to 4.87 m/s, the MPC's velocity limit is 4 m/s per axis, and at 3 m/s no flight could
#   beat the benchmark's 10 s. What it costs each planner: docs/benchmark.md, "Reference speed".
name: paper_scene1
description: "paper Fig. 4a: open space, 3 spheres reciprocating across the line at 6 m/s"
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
  width_px: 160
  height_px: 120
moving:
  - name: sphere_x8
    shape: {type: sphere, radius: 0.4}
    motion: {model: reciprocating, a: [8, -4, 2], b: [8, 4, 2], speed_mps: 6, phase: random}
  - name: sphere_x15
    shape: {type: sphere, radius: 0.4}
    motion: {model: reciprocating, a: [15, -4, 2], b: [15, 4, 2], speed_mps: 6, phase: random}
  - name: sphere_x22
    shape: {type: sphere, radius: 0.4}
    motion: {model: reciprocating, a: [22, -4, 2], b: [22, 4, 2], speed_mps: 6, phase: random}
