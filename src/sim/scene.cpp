#include "dynfly/sim/scene.hpp"

#include <yaml-cpp/yaml.h>

#include "builtin_scenes.hpp"

#include <charconv>
#include <cmath>
#include <filesystem>
#include <map>
#include <fstream>
#include <numbers>
#include <random>
#include <set>
#include <sstream>

namespace dynfly::sim {

namespace {

constexpr double kDegToRad = std::numbers::pi / 180.0;

// Walks one YAML mapping, converting values with errors that name file, line and key path,
// and remembering which keys were used so that unknown keys are reported.
class MapReader {
 public:
  // `line` (0-based) overrides the node's own mark: yaml-cpp marks an empty value at the next
  // token, so a child reader is told the line of its key.
  MapReader(const YAML::Node& node, std::string path, const std::string& file, int line = -1)
      : node_(node), path_(std::move(path)), file_(file), line_(line >= 0 ? line : node.Mark().line) {
    if (!node_.IsMap()) Fail("must be a mapping of key: value, got " + Describe(node_));
    for (const auto& kv : node_) {
      if (!kv.first.IsScalar()) FailAt(kv.first.Mark().line, path_.empty() ? "(top level)" : path_,
                                       "keys must be plain words, got " + Describe(kv.first));
      const std::string key = kv.first.Scalar();
      const auto [it, fresh] = key_lines_.emplace(key, kv.first.Mark().line);
      if (!fresh) FailAt(kv.first.Mark().line, Sub(key), "duplicate key (first given on line " + std::to_string(it->second + 1) + ")");
    }
  }

  [[noreturn]] void FailAt(int line, const std::string& path, const std::string& message) const {
    std::ostringstream s;
    s << file_;
    if (line >= 0) s << ":" << line + 1;
    s << ": " << path << ": " << message;
    throw Error(s.str());
  }
  [[noreturn]] void Fail(const std::string& message) const {
    FailAt(line_, path_.empty() ? "(top level)" : path_, message);
  }
  [[noreturn]] void FailKey(const std::string& key, const std::string& message) const {
    const auto it = key_lines_.find(key);
    FailAt(it != key_lines_.end() ? it->second : line_, Sub(key), message);
  }
  [[noreturn]] void FailMissing(const std::string& key) const { Fail("missing required key '" + key + "'"); }
  // At the value's own line where it has one (an element of a block list), else at the key.
  [[noreturn]] void FailValue(const YAML::Node& value, const std::string& key, const std::string& message) const {
    if (value.IsDefined() && !value.IsNull() && value.Mark().line >= 0) FailAt(value.Mark().line, Sub(key), message);
    FailKey(key, message);
  }

  std::string Sub(const std::string& key) const { return path_.empty() ? key : path_ + "." + key; }
  bool Has(const std::string& key) const { return key_lines_.count(key) > 0; }
  YAML::Node Node(const std::string& key) {
    used_.insert(key);
    return node_[key];
  }
  // A reader of the mapping under `key` (which must be present).
  MapReader Child(const std::string& key) { return MapReader(Node(key), Sub(key), file_, key_lines_.at(key)); }

  // Reads key into value if present; leaves the default otherwise.
  template <class T>
  bool Read(const std::string& key, T& value) {
    if (!Has(key)) return false;
    value = Convert<T>(Node(key), key);
    return true;
  }
  template <class T>
  void Require(const std::string& key, T& value) {
    if (!Read(key, value)) FailMissing(key);
  }

  template <class T>
  T Convert(const YAML::Node& n, const std::string& key) const {
    if constexpr (std::is_same_v<T, Eigen::Vector3d>) {
      if (!n.IsSequence() || n.size() != 3) FailKey(key, "must be a list of 3 numbers, got " + Describe(n));
      Eigen::Vector3d v;
      for (int i = 0; i < 3; ++i) v[i] = Scalar<double>(n[i], key, "a number");
      return v;
    } else if constexpr (std::is_same_v<T, double>) {
      return Scalar<double>(n, key, "a number");
    } else if constexpr (std::is_same_v<T, int>) {
      return Scalar<int>(n, key, "an integer");
    } else if constexpr (std::is_same_v<T, bool>) {
      return Scalar<bool>(n, key, "true or false");
    } else {
      static_assert(std::is_same_v<T, std::string>);
      if (!n.IsScalar()) FailKey(key, "must be a string, got " + Describe(n));
      return n.Scalar();
    }
  }

  // The visitor interface of the options convention: reads every listed field present.
  template <class T>
  void operator()(const char* key, T& value, const char* /*unit*/, const char* /*doc*/) {
    Read(key, value);
  }

  // Reports keys that no reader asked for.
  void Finish() const {
    for (const auto& [key, line] : key_lines_) {
      if (used_.count(key) == 0) FailAt(line, Sub(key), "unknown key");
    }
  }

  // Turns a Validate() message ("key must be ...") into an error at that key.
  void Check(const Status& status) const {
    if (status.ok()) return;
    const std::string& m = status.message();
    const std::string first = m.substr(0, m.find(' '));
    if (Has(first)) FailKey(first, m.substr(first.size() + 1));
    Fail(m);
  }

  static std::string Describe(const YAML::Node& n) {
    if (n.IsScalar()) return "'" + n.Scalar() + "'";
    if (n.IsSequence()) return "a list of " + std::to_string(n.size());
    if (n.IsMap()) return "a mapping";
    return "nothing";
  }

 private:
  template <class T>
  T Scalar(const YAML::Node& n, const std::string& key, const char* what) const {
    T out{};
    if constexpr (std::is_same_v<T, int>) {
      // Decimal only: yaml-cpp's own decoding reads a leading zero as octal (010 -> 8).
      const std::string& text = n.IsScalar() ? n.Scalar() : std::string();
      const char* first = text.data() + (text.size() > 1 && text[0] == '+' ? 1 : 0);
      const auto [end, ec] = std::from_chars(first, text.data() + text.size(), out, 10);
      if (!n.IsScalar() || text.empty() || ec != std::errc() || end != text.data() + text.size()) {
        FailValue(n, key, std::string("must be ") + what + ", got " + Describe(n));
      }
      return out;
    }
    if (!n.IsScalar() || !YAML::convert<T>::decode(n, out)) FailValue(n, key, std::string("must be ") + what + ", got " + Describe(n));
    if constexpr (std::is_same_v<T, double>) {
      if (!std::isfinite(out)) FailValue(n, key, "must be finite, got " + Describe(n));
    }
    return out;
  }

  const YAML::Node node_;  // const: operator[] must never insert keys
  std::string path_;
  const std::string& file_;
  int line_;
  std::map<std::string, int> key_lines_;  // 0-based line of each key
  std::set<std::string> used_;
};

template <class Options>
void ReadOptions(MapReader& r, Options& o) {
  Options::VisitFields(o, r);
  r.Finish();
  r.Check(o.Validate());
}

Shape ReadShape(MapReader& r) {
  Shape s;
  std::string type;
  r.Require("type", type);
  if (type == "box") {
    s.type = ShapeType::kBox;
    r.Require("size", s.size);
    double yaw_deg = 0.0;
    r.Read("yaw_deg", yaw_deg);
    s.yaw_rad = yaw_deg * kDegToRad;
    if (!(s.size.array() > 0.0).all()) r.FailKey("size", "every extent must be > 0, got " + FormatFieldValue(s.size));
  } else if (type == "sphere") {
    s.type = ShapeType::kSphere;
    r.Require("radius", s.radius_m);
    if (!(s.radius_m > 0.0)) r.FailKey("radius", "must be > 0, got " + FormatFieldValue(s.radius_m));
  } else if (type == "cylinder") {
    s.type = ShapeType::kCylinder;
    r.Require("radius", s.radius_m);
    r.Require("height", s.height_m);
    if (!(s.radius_m > 0.0)) r.FailKey("radius", "must be > 0, got " + FormatFieldValue(s.radius_m));
    if (!(s.height_m > 0.0)) r.FailKey("height", "must be > 0, got " + FormatFieldValue(s.height_m));
  } else {
    r.FailKey("type", "must be box, sphere or cylinder, got '" + type + "'");
  }
  return s;
}

Primitive ReadStatic(const YAML::Node& n, const std::string& path, const std::string& file) {
  MapReader r(n, path, file);
  Primitive p;
  p.shape = ReadShape(r);
  if (p.shape.type == ShapeType::kCylinder) {
    // Trees and poles are placed by the center of their base.
    Eigen::Vector3d base;
    r.Require("base", base);
    p.center_W = base + Eigen::Vector3d(0, 0, 0.5 * p.shape.height_m);
  } else {
    r.Require("center", p.center_W);
  }
  r.Finish();
  return p;
}

// A phase is a number in [0, 1) or the word random.
double ReadPhase(MapReader& r, bool& random) {
  random = false;
  if (!r.Has("phase")) return 0.0;
  const YAML::Node n = r.Node("phase");
  if (n.IsScalar() && n.Scalar() == "random") {
    random = true;
    return 0.0;
  }
  const double v = r.Convert<double>(n, "phase");
  if (v < 0.0 || v >= 1.0) r.FailKey("phase", "must be in [0, 1) or 'random', got " + FormatFieldValue(v));
  return v;
}

void RequirePositive(MapReader& r, const std::string& key, double v) {
  if (!(v > 0.0)) r.FailKey(key, "must be > 0, got " + FormatFieldValue(v));
}

MotionModel ReadMotion(MapReader& r, const Shape& shape, bool ground, bool& random_phase) {
  std::string model;
  r.Require("model", model);
  random_phase = false;
  if (model == "reciprocating") {
    Reciprocating m;
    r.Require("a", m.a_W);
    r.Require("b", m.b_W);
    r.Require("speed_mps", m.speed_mps);
    RequirePositive(r, "speed_mps", m.speed_mps);
    if ((m.b_W - m.a_W).norm() < 1e-6) r.FailKey("b", "must differ from a, both are " + FormatFieldValue(m.a_W));
    m.phase = ReadPhase(r, random_phase);
    return m;
  }
  if (model == "pendulum") {
    Pendulum m;
    double amplitude_deg = 0.0;
    double plane_yaw_deg = 0.0;
    r.Require("pivot", m.pivot_W);
    r.Require("length_m", m.length_m);
    r.Require("amplitude_deg", amplitude_deg);
    r.Read("plane_yaw_deg", plane_yaw_deg);
    RequirePositive(r, "length_m", m.length_m);
    if (!(amplitude_deg > 0.0 && amplitude_deg < 179.0)) {
      r.FailKey("amplitude_deg", "must be in (0, 179), got " + FormatFieldValue(amplitude_deg));
    }
    m.amplitude_rad = amplitude_deg * kDegToRad;
    m.plane_yaw_rad = plane_yaw_deg * kDegToRad;
    m.phase = ReadPhase(r, random_phase);
    return m;
  }
  if (model == "ballistic") {
    Ballistic m;
    r.Require("p0", m.p0_W);
    r.Require("v0", m.v0_W);
    r.Read("release_time_s", m.release_time_s);
    std::string on_ground = "stop";
    r.Read("on_ground", on_ground);
    if (on_ground != "stop" && on_ground != "remove") r.FailKey("on_ground", "must be stop or remove, got '" + on_ground + "'");
    m.remove_on_ground = on_ground == "remove";
    m.ground_contact_z_m = ground ? shape.HalfExtent().z() : -1e6;
    if (ground && m.p0_W.z() < m.ground_contact_z_m) r.FailKey("p0", "puts the ball's center below its radius above the ground, got " + FormatFieldValue(m.p0_W));
    return m;
  }
  if (model == "waypoints") {
    Waypoints m;
    if (!r.Has("points")) r.FailMissing("points");
    const YAML::Node pts = r.Node("points");
    if (!pts.IsSequence() || pts.size() < 2) r.FailKey("points", "must be a list of at least 2 points, got " + MapReader::Describe(pts));
    for (std::size_t i = 0; i < pts.size(); ++i) m.points_W.push_back(r.Convert<Eigen::Vector3d>(pts[i], "points"));
    double length = 0.0;
    for (std::size_t i = 1; i < m.points_W.size(); ++i) length += (m.points_W[i] - m.points_W[i - 1]).norm();
    if (length < 1e-6) r.FailKey("points", "must not all be the same point, got " + FormatFieldValue(m.points_W.front()));
    r.Require("speed_mps", m.speed_mps);
    RequirePositive(r, "speed_mps", m.speed_mps);
    r.Read("loop", m.loop);
    m.phase = ReadPhase(r, random_phase);
    return m;
  }
  if (model == "linear") {
    Linear m;
    r.Require("start", m.start_W);
    r.Require("velocity", m.velocity_W);
    r.Read("start_time_s", m.start_time_s);
    return m;
  }
  r.FailKey("model", "must be reciprocating, pendulum, ballistic, waypoints or linear, got '" + model + "'");
}

MovingSpec ReadMoving(const YAML::Node& n, const std::string& path, const std::string& file, bool ground, std::size_t index) {
  MapReader r(n, path, file);
  MovingSpec spec;
  spec.object.name = "object" + std::to_string(index + 1);
  r.Read("name", spec.object.name);
  if (!r.Has("shape")) r.FailMissing("shape");
  {
    MapReader sr = r.Child("shape");
    spec.object.shape = ReadShape(sr);
    sr.Finish();
  }
  if (!r.Has("motion")) r.FailMissing("motion");
  {
    MapReader mr = r.Child("motion");
    spec.object.motion = ReadMotion(mr, spec.object.shape, ground, spec.random_phase);
    mr.Finish();
  }
  r.Read("appear_time_s", spec.object.appear_time_s);
  r.Read("trigger_distance_m", spec.object.trigger_distance_m);
  if (spec.object.trigger_distance_m < 0.0) r.FailKey("trigger_distance_m", "must be >= 0, got " + FormatFieldValue(spec.object.trigger_distance_m));
  r.Finish();
  return spec;
}

std::uint64_t SplitMix64(std::uint64_t x) {
  x += 0x9E3779B97F4A7C15ull;
  x = (x ^ (x >> 30)) * 0xBF58476D1CE4E5B9ull;
  x = (x ^ (x >> 27)) * 0x94D049BB133111EBull;
  return x ^ (x >> 31);
}

}  // namespace

Status ClutterSpec::Validate() const {
  if (type != "box" && type != "tree") return Status::Invalid("type must be box or tree, got '" + type + "'");
  if (count < 0 || count > 1'000'000) return Status::Invalid("count must be in [0, 1000000], got " + std::to_string(count));
  if (!(region_min_W.head<2>().array() < region_max_W.head<2>().array()).all()) {
    return Status::Invalid("region_min must be below region_max in x and y, got " + FormatFieldValue(region_min_W) + " and " +
                           FormatFieldValue(region_max_W));
  }
  if (!(size_min.array() > 0.0).all() || !(size_min.array() <= size_max.array()).all()) {
    return Status::Invalid("size_min must be > 0 and <= size_max, got " + FormatFieldValue(size_min) + " and " +
                           FormatFieldValue(size_max));
  }
  return check::First({check::Positive("radius_min_m", radius_min_m), check::InRange("radius_max_m", radius_max_m, radius_min_m, 1e3),
                       check::Positive("height_min_m", height_min_m), check::InRange("height_max_m", height_max_m, height_min_m, 1e3),
                       check::NonNegative("clear_margin_m", clear_margin_m)});
}

Status Scene::Validate() const {
  Status s = check::First({check::Positive("goal_tolerance_m", goal_tolerance_m), check::Positive("time_limit_s", time_limit_s),
                           check::Positive("reference_speed_mps", reference_speed_mps), check::Finite("start", start_W),
                           check::Finite("goal", goal_W)});
  if (!s.ok()) return s;
  if (!(bounds_min_W.array() < bounds_max_W.array()).all()) {
    return Status::Invalid("bounds_min must be below bounds_max on every axis, got " + FormatFieldValue(bounds_min_W) + " and " +
                           FormatFieldValue(bounds_max_W));
  }
  if (seed_policy != "per_trial" && seed_policy != "fixed") {
    return Status::Invalid("seed_policy must be per_trial or fixed, got '" + seed_policy + "'");
  }
  const auto outside = [&](const Eigen::Vector3d& p) {
    return (p.array() < bounds_min_W.array()).any() || (p.array() > bounds_max_W.array()).any();
  };
  if (outside(start_W)) return Status::Invalid("start " + FormatFieldValue(start_W) + " is outside the flying bounds");
  if (outside(goal_W)) return Status::Invalid("goal " + FormatFieldValue(goal_W) + " is outside the flying bounds");
  const double r = vehicle.collision_radius_m;
  for (const auto& [key, p] : {std::pair{"start", start_W}, std::pair{"goal", goal_W}}) {
    if (ground && p.z() < r) {
      return Status::Invalid(std::string(key) + " " + FormatFieldValue(p) + " is within the collision radius of the ground");
    }
    for (std::size_t i = 0; i < statics.size(); ++i) {
      if (statics[i].SignedDistance(p) < r) {
        return Status::Invalid(std::string(key) + " " + FormatFieldValue(p) + " is inside static object " + std::to_string(i) +
                               " (a " + ShapeName(statics[i].shape.type) + "), or within the collision radius of it");
      }
    }
  }
  return Status::Ok();
}

std::uint64_t Scene::StreamSeed(std::uint64_t trial_seed, std::uint64_t stream) {
  return SplitMix64(SplitMix64(trial_seed) ^ (stream * 0xD1B54A32D192ED03ull));
}

std::uint64_t Scene::WorldSeed(std::uint64_t trial_seed) const {
  return StreamSeed(seed_policy == "fixed" ? static_cast<std::uint64_t>(fixed_seed) : trial_seed, 0);
}

WorldDescription Scene::Instantiate(std::uint64_t trial_seed) const {
  WorldDescription w;
  w.ground = ground;
  w.statics = statics;
  std::mt19937_64 rng(WorldSeed(trial_seed));
  std::uniform_real_distribution<double> u01(0.0, 1.0);
  const auto uniform = [&](double lo, double hi) { return lo + (hi - lo) * u01(rng); };
  for (std::size_t ci = 0; ci < clutter.size(); ++ci) {
    const ClutterSpec& c = clutter[ci];
    int placed = 0;
    for (int attempt = 0; placed < c.count && attempt < 100 * c.count + 100; ++attempt) {
      Primitive p;
      const double x = uniform(c.region_min_W.x(), c.region_max_W.x());
      const double y = uniform(c.region_min_W.y(), c.region_max_W.y());
      if (c.type == "tree") {
        p.shape.type = ShapeType::kCylinder;
        p.shape.radius_m = uniform(c.radius_min_m, c.radius_max_m);
        p.shape.height_m = uniform(c.height_min_m, c.height_max_m);
        p.center_W = Eigen::Vector3d(x, y, 0.5 * p.shape.height_m);
      } else {
        p.shape.type = ShapeType::kBox;
        for (int k = 0; k < 3; ++k) p.shape.size[k] = uniform(c.size_min[k], c.size_max[k]);
        p.shape.yaw_rad = c.random_yaw ? uniform(0.0, std::numbers::pi) : 0.0;
        p.center_W = Eigen::Vector3d(x, y, 0.5 * p.shape.size.z());
      }
      // Keep the vertical column through start and goal free, so that a start hovering above
      // a box is not blocked either.
      const auto clear = [&](const Eigen::Vector3d& q) {
        const Eigen::Vector3d probe(q.x(), q.y(), p.center_W.z());
        return p.SignedDistance(probe) > c.clear_margin_m + vehicle.collision_radius_m;
      };
      if (!clear(start_W) || !clear(goal_W)) continue;
      w.statics.push_back(p);
      ++placed;
    }
    if (placed < c.count) {
      throw Error(source + ": clutter[" + std::to_string(ci) + "]: only " + std::to_string(placed) + " of " +
                  std::to_string(c.count) + " objects fit in the region clear of start and goal");
    }
  }
  for (const MovingSpec& m : moving) {
    MovingObject obj = m.object;
    if (m.random_phase) {
      const double phase = u01(rng);
      std::visit(
          [phase](auto& model) {
            if constexpr (requires { model.phase; }) model.phase = phase;
          },
          obj.motion);
    }
    w.moving.push_back(std::move(obj));
  }
  return w;
}

Scene ParseScene(const std::string& yaml_text, const std::string& source) {
  std::vector<YAML::Node> documents;
  try {
    documents = YAML::LoadAll(yaml_text);
  } catch (const YAML::Exception& e) {
    throw Error(source + ":" + std::to_string(e.mark.line + 1) + ": not valid YAML: " + e.msg);
  }
  if (documents.size() != 1) {
    throw Error(source + ": a scene file holds exactly one YAML document, this one holds " +
                std::to_string(documents.size()));
  }
  const YAML::Node root = documents.front();
  Scene scene;
  scene.source = source;
  MapReader r(root, "", source);
  r.Require("name", scene.name);
  if (scene.name.empty()) r.FailKey("name", "must not be empty");
  Scene::VisitFields(scene, r);

  if (r.Has("vehicle")) {
    MapReader vr = r.Child("vehicle");
    ReadOptions(vr, scene.vehicle);
  }
  if (r.Has("odometry")) {
    MapReader orr = r.Child("odometry");
    ReadOptions(orr, scene.odometry);
  }
  if (r.Has("sensor")) {
    MapReader sr = r.Child("sensor");
    std::string type = "depth_camera";
    sr.Read("type", type);
    scene.sensor = SensorOptions::Preset(type);
    ReadOptions(sr, scene.sensor);
  }
  const auto read_list = [&](const char* key, auto&& read_one) {
    if (!r.Has(key)) return;
    const YAML::Node list = r.Node(key);
    if (!list.IsSequence()) r.FailKey(key, "must be a list, got " + MapReader::Describe(list));
    for (std::size_t i = 0; i < list.size(); ++i) read_one(list[i], std::string(key) + "[" + std::to_string(i) + "]", i);
  };
  read_list("static", [&](const YAML::Node& n, const std::string& path, std::size_t) {
    scene.statics.push_back(ReadStatic(n, path, source));
  });
  read_list("clutter", [&](const YAML::Node& n, const std::string& path, std::size_t) {
    MapReader cr(n, path, source);
    ClutterSpec c;
    ReadOptions(cr, c);
    scene.clutter.push_back(c);
  });
  read_list("moving", [&](const YAML::Node& n, const std::string& path, std::size_t i) {
    scene.moving.push_back(ReadMoving(n, path, source, scene.ground, i));
  });
  r.Finish();
  r.Check(scene.Validate());
  return scene;
}

std::vector<std::string> BuiltinSceneNames() {
  std::vector<std::string> names;
  for (std::size_t i = 0; i < kBuiltinSceneCount; ++i) names.emplace_back(kBuiltinScenes[i].name);
  return names;
}

std::string BuiltinSceneText(const std::string& name) {
  for (std::size_t i = 0; i < kBuiltinSceneCount; ++i) {
    if (name == kBuiltinScenes[i].name) return kBuiltinScenes[i].text;
  }
  return {};
}

Scene LoadScene(const std::string& name_or_path) {
  // A regular file first; a directory of the same name never hides a built-in scene.
  std::error_code ec;
  std::ifstream in;
  if (std::filesystem::is_regular_file(name_or_path, ec)) in.open(name_or_path);
  if (in.is_open()) {
    std::stringstream ss;
    ss << in.rdbuf();
    return ParseScene(ss.str(), name_or_path);
  }
  const std::string text = BuiltinSceneText(name_or_path);
  if (!text.empty()) return ParseScene(text, "builtin:" + name_or_path);
  std::string names;
  for (const std::string& n : BuiltinSceneNames()) names += (names.empty() ? "" : ", ") + n;
  throw Error("scene '" + name_or_path + "': no such file and no built-in scene of that name (built-in: " + names + ")");
}

}  // namespace dynfly::sim
