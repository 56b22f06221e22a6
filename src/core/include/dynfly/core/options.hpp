// The options convention (style.md items 3 and 4).
//
// Every options struct has in-class defaults and one static field list:
//
//   struct FooOptions {
//     double range_m = 10.0;  // max range [m]; spec 10
//     template <class Self, class Visitor> static void VisitFields(Self& self, Visitor& v) {
//       v("range_m", self.range_m, "m", "maximum range; spec 10 default");
//     }
//     Status Validate() const;
//   };
//
// The same list is walked by the YAML loader, the CLI, the documentation dump and (later) the
// ROS and Python adapters, so no default is ever copied by hand. `Self` is the struct or a
// const reference to it, so one list serves reading and writing.
#pragma once

#include <Eigen/Core>
#include <cmath>
#include <sstream>
#include <string>
#include <vector>

#include "dynfly/core/status.hpp"

namespace dynfly {

// One row of an options struct's documentation.
struct FieldDoc {
  std::string key;
  std::string unit;
  std::string description;
  std::string default_value;
};

// Formats a field value the way the YAML files and the docs spell it.
inline std::string FormatFieldValue(double v) {
  std::ostringstream s;
  s << v;
  return s.str();
}
inline std::string FormatFieldValue(int v) { return std::to_string(v); }
inline std::string FormatFieldValue(bool v) { return v ? "true" : "false"; }
inline std::string FormatFieldValue(const std::string& v) { return v; }
inline std::string FormatFieldValue(const Eigen::Vector3d& v) {
  std::ostringstream s;
  s << "[" << v.x() << ", " << v.y() << ", " << v.z() << "]";
  return s.str();
}

// A visitor that collects the documentation rows of an options struct.
struct FieldDocCollector {
  std::vector<FieldDoc> rows;
  template <class T>
  void operator()(const char* key, const T& value, const char* unit, const char* description) {
    rows.push_back({key, unit, description, FormatFieldValue(value)});
  }
};

template <class Options>
std::vector<FieldDoc> DocumentFields(const Options& defaults = Options{}) {
  FieldDocCollector c;
  Options::VisitFields(defaults, c);
  return c.rows;
}

// Sets one field from "key=value" text (the CLI's --set); throws dynfly::Error naming the key
// if it is unknown or the value does not parse as the field's type.
struct FieldSetter {
  std::string key;
  std::string value;
  bool found = false;

  template <class T>
  void operator()(const char* k, T& field, const char*, const char*) {
    if (key != k) return;
    found = true;
    Parse(field);
  }

 private:
  void Fail(const char* type) const {
    throw Error("--set " + key + "=" + value + ": the value is not " + type);
  }
  void Parse(double& f) const {
    std::size_t used = 0;
    try {
      f = std::stod(value, &used);
    } catch (const std::exception&) {
      Fail("a number");
    }
    if (used != value.size() || !std::isfinite(f)) Fail("a finite number");
  }
  void Parse(int& f) const {
    std::size_t used = 0;
    try {
      f = std::stoi(value, &used);
    } catch (const std::exception&) {
      Fail("an integer");
    }
    if (used != value.size()) Fail("an integer");
  }
  void Parse(bool& f) const {
    if (value == "true" || value == "1") {
      f = true;
    } else if (value == "false" || value == "0") {
      f = false;
    } else {
      Fail("true or false");
    }
  }
  void Parse(std::string& f) const { f = value; }
  void Parse(Eigen::Vector3d&) const { Fail("settable here (a vector)"); }
};

template <class Options>
void SetField(Options& options, const std::string& assignment) {
  const std::size_t eq = assignment.find('=');
  if (eq == std::string::npos || eq == 0) throw Error("--set " + assignment + ": expected KEY=VALUE");
  FieldSetter setter{assignment.substr(0, eq), assignment.substr(eq + 1)};
  Options::VisitFields(options, setter);
  if (!setter.found) throw Error("--set " + assignment + ": unknown key '" + setter.key + "'");
}

// Small checks for Validate() implementations: each returns a message naming key and value.
namespace check {
inline Status Finite(const char* key, double v) {
  if (std::isfinite(v)) return Status::Ok();
  return Status::Invalid(std::string(key) + " must be finite, got " + FormatFieldValue(v));
}
inline Status Positive(const char* key, double v) {
  if (std::isfinite(v) && v > 0.0) return Status::Ok();
  return Status::Invalid(std::string(key) + " must be > 0, got " + FormatFieldValue(v));
}
inline Status NonNegative(const char* key, double v) {
  if (std::isfinite(v) && v >= 0.0) return Status::Ok();
  return Status::Invalid(std::string(key) + " must be >= 0, got " + FormatFieldValue(v));
}
inline Status InRange(const char* key, double v, double lo, double hi) {
  if (std::isfinite(v) && v >= lo && v <= hi) return Status::Ok();
  return Status::Invalid(std::string(key) + " must be in [" + FormatFieldValue(lo) + ", " +
                         FormatFieldValue(hi) + "], got " + FormatFieldValue(v));
}
inline Status Finite(const char* key, const Eigen::Vector3d& v) {
  if (v.allFinite()) return Status::Ok();
  return Status::Invalid(std::string(key) + " must be finite, got " + FormatFieldValue(v));
}
// Returns the first failing status of a list, or ok.
inline Status First(std::initializer_list<Status> statuses) {
  for (const Status& s : statuses) {
    if (!s.ok()) return s;
  }
  return Status::Ok();
}
}  // namespace check

}  // namespace dynfly
