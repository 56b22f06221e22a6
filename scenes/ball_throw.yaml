# Thrown balls (the paper's cover experiment, simplified): three balls thrown across the
# flight line ahead of the vehicle, in free fall until they land; depth camera at 30 Hz.
# It is the scene that exercises free-fall prediction. Choices where the paper is silent:
# - balls of radius 0.2 m (a 40 cm play ball: large enough for a 160 x 120 depth image to
#   return a cluster at 6 to 8 m);
# - released at 1, 3 and 5 s, 3 m to the side of the line, 4 to 4.5 m/s across and 4 to 5 m/s up
#   (apex about 2 to 2.3 m, about 1.1 s of flight); they rest where they land.
name: ball_throw
description: "three balls thrown across the flight line (free fall); depth camera"
start: [0, 0, 1.5]
goal: [24, 0, 1.5]
goal_tolerance_m: 0.5
time_limit_s: 30
bounds_min: [-5, -10, 0]
bounds_max: [30, 10, 6]
ground: true
reference_speed_mps: 2.0
seed_policy: per_trial
sensor:
  type: depth_camera
  rate_hz: 30
moving:
  - name: ball1
    shape: {type: sphere, radius: 0.2}
    motion: {model: ballistic, release_time_s: 1.0, p0: [8, -3, 1.0], v0: [0, 4, 4.5], on_ground: stop}
  - name: ball2
    shape: {type: sphere, radius: 0.2}
    motion: {model: ballistic, release_time_s: 3.0, p0: [13, 3, 1.0], v0: [0, -4, 5], on_ground: stop}
  - name: ball3
    shape: {type: sphere, radius: 0.2}
    motion: {model: ballistic, release_time_s: 5.0, p0: [18, -3, 1.2], v0: [-1, 4.5, 4], on_ground: stop}
