// Scenario files (spec 10; every key in docs/scenes.md): the world, moving objects, start,
// goal, limits, sensor, vehicle and odometry of one experiment, with the seed policy.
//
// A Scene is what the file says; Instantiate() turns it, with a trial seed, into the concrete
// world of one trial (random clutter and random phases drawn from the seed).
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "dynfly/sim/odometry.hpp"
#include "dynfly/sim/quadrotor.hpp"
#include "dynfly/sim/sensors.hpp"
#include "dynfly/sim/world.hpp"

namespace dynfly::sim {

// N boxes or trees drawn uniformly in an xy region, kept clear of start and goal.
struct ClutterSpec {
  std::string type = "box";  // box | tree
  int count = 0;
  Eigen::Vector3d region_min_W = Eigen::Vector3d(0, -5, 0);  // z unused for objects on the ground
  Eigen::Vector3d region_max_W = Eigen::Vector3d(10, 5, 0);
  Eigen::Vector3d size_min = Eigen::Vector3d(0.5, 0.5, 1.0);  // box full extents [m]
  Eigen::Vector3d size_max = Eigen::Vector3d(1.5, 1.5, 4.0);
  double radius_min_m = 0.1;  // tree trunk
  double radius_max_m = 0.3;
  double height_min_m = 4.0;
  double height_max_m = 8.0;
  double clear_margin_m = 1.5;  // surface-to-start/goal distance kept free [m]
  bool random_yaw = true;       // boxes: yaw uniform in [0, pi)

  template <class Self, class V>
  static void VisitFields(Self& s, V& v) {
    v("type", s.type, "-", "box or tree (a vertical cylinder standing on the ground)");
    v("count", s.count, "-", "number of objects");
    v("region_min", s.region_min_W, "m", "lower corner of the xy region (z ignored)");
    v("region_max", s.region_max_W, "m", "upper corner of the xy region (z ignored)");
    v("size_min", s.size_min, "m", "box: smallest full extents");
    v("size_max", s.size_max, "m", "box: largest full extents");
    v("radius_min_m", s.radius_min_m, "m", "tree: smallest trunk radius");
    v("radius_max_m", s.radius_max_m, "m", "tree: largest trunk radius");
    v("height_min_m", s.height_min_m, "m", "tree: smallest height");
    v("height_max_m", s.height_max_m, "m", "tree: largest height");
    v("clear_margin_m", s.clear_margin_m, "m", "free distance kept around start and goal");
    v("random_yaw", s.random_yaw, "-", "box: yaw drawn uniformly in [0, 180) degrees");
  }
  Status Validate() const;
};

struct MovingSpec {
  MovingObject object;
  bool random_phase = false;  // `phase: random`: drawn per trial from the seed
};

struct Scene {
  std::string name;
  std::string source;  // file path, or builtin:NAME
  std::string description;
  Eigen::Vector3d start_W = Eigen::Vector3d(0, 0, 2);
  Eigen::Vector3d goal_W = Eigen::Vector3d(30, 0, 2);
  double goal_tolerance_m = 0.5;
  double time_limit_s = 60.0;
  Eigen::Vector3d bounds_min_W = Eigen::Vector3d(-10, -20, -1);
  Eigen::Vector3d bounds_max_W = Eigen::Vector3d(40, 20, 10);
  bool ground = true;
  double reference_speed_mps = 3.0;
  std::string seed_policy = "per_trial";  // per_trial | fixed
  int fixed_seed = 0;

  SensorOptions sensor;
  VehicleOptions vehicle;
  OdometryOptions odometry;
  std::vector<Primitive> statics;
  std::vector<ClutterSpec> clutter;
  std::vector<MovingSpec> moving;

  template <class Self, class V>
  static void VisitFields(Self& s, V& v) {
    v("description", s.description, "-", "free text");
    v("start", s.start_W, "m", "start position in W; the vehicle starts at rest facing the goal");
    v("goal", s.goal_W, "m", "goal position in W");
    v("goal_tolerance_m", s.goal_tolerance_m, "m", "success radius around the goal");
    v("time_limit_s", s.time_limit_s, "s", "a trial not at the goal by then fails (timeout)");
    v("bounds_min", s.bounds_min_W, "m", "lower corner of the flying bounds");
    v("bounds_max", s.bounds_max_W, "m", "upper corner of the flying bounds");
    v("ground", s.ground, "-", "ground plane at z = 0");
    v("reference_speed_mps", s.reference_speed_mps, "m/s", "speed of recordings and of the planner's reference");
    v("seed_policy", s.seed_policy, "-", "per_trial: world drawn from the trial seed; fixed: from fixed_seed");
    v("fixed_seed", s.fixed_seed, "-", "world seed when seed_policy is fixed");
  }

  // Checks everything that does not need a seed; messages name the key and the value.
  Status Validate() const;
  // The concrete world of one trial. Throws dynfly::Error if the clutter cannot be placed.
  WorldDescription Instantiate(std::uint64_t trial_seed) const;
  // Seeds of the trial's random streams (world, sensor noise, odometry noise).
  std::uint64_t WorldSeed(std::uint64_t trial_seed) const;
  static std::uint64_t StreamSeed(std::uint64_t trial_seed, std::uint64_t stream);
};

// Parses YAML text. `source` names the file in error messages. Throws dynfly::Error naming
// the file, the line, the key and the value for anything malformed, unknown or invalid.
Scene ParseScene(const std::string& yaml_text, const std::string& source);
// Loads a scene file, or a built-in scene by name (see BuiltinSceneNames()).
Scene LoadScene(const std::string& name_or_path);
std::vector<std::string> BuiltinSceneNames();
// The YAML text of a built-in scene; empty if there is none of that name.
std::string BuiltinSceneText(const std::string& name);

}  // namespace dynfly::sim
