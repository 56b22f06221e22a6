# The paper's real-world trial as a simulation: a forest over 30 m crossed by a road, with a
# thrown ball, a pendulum, a pedestrian and a car, sensed by the Livox Mid-360 model.
# Choices where the paper is silent:
# - 150 trees (trunks of radius 0.1 to 0.25 m, 5 to 9 m tall) in two stands, x [2, 22] m and
#   x [28, 34] m over y [-10, 10] m, leaving a 6 m road at x [22, 28] m;
# - a ball (r 0.15 m) thrown across the line at x = 12 m at t = 2 s, 5 m/s sideways, 6 m/s up;
# - a pendulum (r 0.3 m, string 2.5 m, 50 degrees) swinging across the line at x = 17 m;
# - a pedestrian (cylinder r 0.3 m, 1.7 m) walking the road at 1.4 m/s;
# - a car (box 4.2 x 1.8 x 1.5 m) driving the road at 6 m/s, once, starting out of view.
# The trees are drawn per trial; the moving objects start at the same phases every trial.
name: forest_dynamic
description: "forest with a road: thrown ball, pendulum, pedestrian and car; Mid-360"
start: [0, 0, 1.5]
goal: [32, 0, 1.5]
goal_tolerance_m: 0.5
time_limit_s: 40
bounds_min: [-5, -12, 0]
bounds_max: [38, 12, 6]
ground: true
reference_speed_mps: 3.0
seed_policy: per_trial
sensor:
  type: mid360
  rate_hz: 10
  max_range_m: 40
clutter:
  - {type: tree, count: 110, region_min: [2, -10, 0], region_max: [22, 10, 0],
     radius_min_m: 0.1, radius_max_m: 0.25, height_min_m: 5, height_max_m: 9, clear_margin_m: 1.5}
  - {type: tree, count: 40, region_min: [28, -10, 0], region_max: [34, 10, 0],
     radius_min_m: 0.1, radius_max_m: 0.25, height_min_m: 5, height_max_m: 9, clear_margin_m: 1.5}
moving:
  - name: ball
    shape: {type: sphere, radius: 0.15}
    motion: {model: ballistic, release_time_s: 2.0, p0: [12, -3, 1.2], v0: [0, 5, 6], on_ground: stop}
  - name: pendulum
    shape: {type: sphere, radius: 0.3}
    motion: {model: pendulum, pivot: [17, 0, 4.5], length_m: 2.5, amplitude_deg: 50, plane_yaw_deg: 90}
  - name: pedestrian
    shape: {type: cylinder, radius: 0.3, height: 1.7}
    motion: {model: waypoints, points: [[23.5, -8, 0.85], [23.5, 8, 0.85]], speed_mps: 1.4, loop: true}
  - name: car
    shape: {type: box, size: [1.8, 4.2, 1.5]}
    motion: {model: linear, start: [26.2, -30, 0.75], velocity: [0, 6, 0], start_time_s: 0}
