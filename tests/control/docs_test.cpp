// Keeps docs/control.md true: every key of every control options field list is documented there.
#include <gtest/gtest.h>

#include <fstream>
#include <sstream>

#include "dynfly/control/flatness.hpp"
#include "dynfly/control/mpc.hpp"

namespace dynfly::control {
namespace {

template <class Options>
void ExpectDocumented(const std::string& doc, const char* section) {
  for (const FieldDoc& f : DocumentFields<Options>()) {
    EXPECT_NE(doc.find("`" + f.key + "`"), std::string::npos) << section << "." << f.key << " is not in docs/control.md";
  }
}

TEST(ControlDocs, EveryOptionIsDocumented) {
  std::ifstream in(std::string(DYNFLY_SOURCE_DIR) + "/docs/control.md");
  std::stringstream ss;
  ss << in.rdbuf();
  const std::string doc = ss.str();
  ASSERT_FALSE(doc.empty()) << "docs/control.md is missing";
  ExpectDocumented<QpSettings>(doc, "QpSettings");
  ExpectDocumented<MpcOptions>(doc, "MpcOptions");
  ExpectDocumented<FlatnessOptions>(doc, "FlatnessOptions");
  ExpectDocumented<HoverThrottleOptions>(doc, "HoverThrottleOptions");
}

}  // namespace
}  // namespace dynfly::control
