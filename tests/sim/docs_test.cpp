// Keeps docs/scenes.md true: every key of every options field list is documented there.
#include <gtest/gtest.h>

#include <fstream>
#include <sstream>

#include "dynfly/sim/scene.hpp"

namespace dynfly::sim {
namespace {

std::string ReadDoc() {
  std::ifstream in(std::string(DYNFLY_SOURCE_DIR) + "/docs/scenes.md");
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

template <class Options>
void ExpectDocumented(const std::string& doc, const char* section) {
  for (const FieldDoc& f : DocumentFields<Options>()) {
    EXPECT_NE(doc.find("`" + f.key + "`"), std::string::npos) << section << "." << f.key << " is not in docs/scenes.md";
  }
}

TEST(Docs, EveryScenesKeyIsDocumented) {
  const std::string doc = ReadDoc();
  ASSERT_FALSE(doc.empty()) << "docs/scenes.md is missing";
  ExpectDocumented<Scene>(doc, "scene");
  ExpectDocumented<SensorOptions>(doc, "sensor");
  ExpectDocumented<VehicleOptions>(doc, "vehicle");
  ExpectDocumented<OdometryOptions>(doc, "odometry");
  ExpectDocumented<ClutterSpec>(doc, "clutter");
  for (const char* key : {"static", "clutter", "moving", "shape", "motion", "appear_time_s", "trigger_distance_m",
                          "reciprocating", "pendulum", "ballistic", "waypoints", "linear", "phase", "base", "center"}) {
    EXPECT_NE(doc.find(key), std::string::npos) << key;
  }
}

}  // namespace
}  // namespace dynfly::sim
