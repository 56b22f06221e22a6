#include "dynfly/control/qp_json.hpp"

#include <cmath>
#include <fstream>
#include <limits>
#include <sstream>

#include <nlohmann/json.hpp>

namespace dynfly::control {
namespace {

using Json = nlohmann::ordered_json;
constexpr double kInf = std::numeric_limits<double>::infinity();

// Parse failures inside this file; turned into a Status at the API.
struct ParseError {
  std::string message;
};

const Json& Get(const Json& j, const char* key) {
  if (!j.contains(key)) throw ParseError{std::string("missing key '") + key + "'"};
  return j.at(key);
}

int Size(const Json& j, const char* key) {
  const Json& v = Get(j, key);
  if (!v.is_number_integer() || v.get<long long>() < 0 || v.get<long long>() > 1000000) {
    throw ParseError{std::string("'") + key + "' must be a non-negative integer, got " + v.dump()};
  }
  return static_cast<int>(v.get<long long>());
}

// A number; null means `null_value` when allowed (bounds), otherwise an error.
double Number(const Json& v, const std::string& where, double null_value, bool null_ok) {
  if (v.is_null() && null_ok) return null_value;
  if (!v.is_number()) throw ParseError{where + " must be a number" + (null_ok ? " or null" : "") + ", got " + v.dump()};
  return v.get<double>();
}

Eigen::VectorXd Vector(const Json& j, const char* key, int size, bool bound, double null_value) {
  const Json& v = Get(j, key);
  if (!v.is_array() || static_cast<int>(v.size()) != size) {
    throw ParseError{std::string("'") + key + "' must be an array of " + std::to_string(size) + " numbers"};
  }
  Eigen::VectorXd out(size);
  for (int i = 0; i < size; ++i) {
    out[i] = Number(v[i], std::string(key) + "[" + std::to_string(i) + "]", null_value, bound);
  }
  return out;
}

// rows x cols from a list of rows or a flat row-major list.
Eigen::MatrixXd Matrix(const Json& j, const char* key, int rows, int cols) {
  const Json& v = Get(j, key);
  Eigen::MatrixXd out(rows, cols);
  const std::string k(key);
  if (!v.is_array()) throw ParseError{"'" + k + "' must be an array"};
  const bool nested = !v.empty() && v[0].is_array();
  if (nested) {
    if (static_cast<int>(v.size()) != rows) {
      throw ParseError{"'" + k + "' must have " + std::to_string(rows) + " rows, got " + std::to_string(v.size())};
    }
    for (int r = 0; r < rows; ++r) {
      if (!v[r].is_array() || static_cast<int>(v[r].size()) != cols) {
        throw ParseError{"'" + k + "' row " + std::to_string(r) + " must be an array of " + std::to_string(cols) +
                         " numbers"};
      }
      for (int c = 0; c < cols; ++c) {
        out(r, c) = Number(v[r][c], k + "[" + std::to_string(r) + "][" + std::to_string(c) + "]", 0.0, false);
      }
    }
    return out;
  }
  if (static_cast<long long>(v.size()) != static_cast<long long>(rows) * cols) {
    throw ParseError{"'" + k + "' must be " + std::to_string(rows) + " rows of " + std::to_string(cols) +
                     " numbers, or " + std::to_string(static_cast<long long>(rows) * cols) + " numbers row-major"};
  }
  for (int r = 0; r < rows; ++r) {
    for (int c = 0; c < cols; ++c) {
      out(r, c) = Number(v[static_cast<std::size_t>(r) * cols + c],
                         k + "[" + std::to_string(r) + "][" + std::to_string(c) + "]", 0.0, false);
    }
  }
  return out;
}

// Sets QpSettings fields from a JSON object.
struct JsonSettingsReader {
  const Json* object;
  int found = 0;
  template <class T>
  void operator()(const char* key, T& field, const char*, const char*) {
    if (!object->contains(key)) return;
    const Json& v = object->at(key);
    ++found;
    if constexpr (std::is_same_v<T, bool>) {
      if (!v.is_boolean()) throw ParseError{std::string("settings.") + key + " must be true or false, got " + v.dump()};
      field = v.get<bool>();
    } else if constexpr (std::is_same_v<T, int>) {
      if (!v.is_number_integer()) throw ParseError{std::string("settings.") + key + " must be an integer, got " + v.dump()};
      field = v.get<int>();
    } else {
      if (!v.is_number()) throw ParseError{std::string("settings.") + key + " must be a number, got " + v.dump()};
      field = v.get<double>();
    }
  }
};

struct JsonSettingsWriter {
  Json* object;
  template <class T>
  void operator()(const char* key, const T& field, const char*, const char*) {
    (*object)[key] = field;
  }
};

Json Bound(double v) { return std::isfinite(v) && std::abs(v) < kQpInfinity ? Json(v) : Json(nullptr); }

}  // namespace

Status ParseQpJson(const std::string& text, QpProblem& problem, QpSettings* settings) {
  try {
    const Json j = Json::parse(text);
    if (!j.is_object()) return Status::Invalid("the QP must be a JSON object");
    const int n = Size(j, "n");
    const int m = Size(j, "m");
    if (n < 1) return Status::Invalid("'n' must be >= 1");
    QpProblem p;
    p.P = Matrix(j, "P", n, n);
    p.q = Vector(j, "q", n, false, 0.0);
    if (m > 0 || j.contains("A")) {
      p.A = Matrix(j, "A", m, n);
      p.l = Vector(j, "l", m, true, -kInf);
      p.u = Vector(j, "u", m, true, kInf);
    } else {
      p.A.resize(0, n);
      p.l.resize(0);
      p.u.resize(0);
    }
    if (settings != nullptr && j.contains("settings")) {
      const Json& s = j.at("settings");
      if (!s.is_object()) return Status::Invalid("'settings' must be an object");
      JsonSettingsReader reader{&s};
      QpSettings::VisitFields(*settings, reader);
      if (reader.found != static_cast<int>(s.size())) {
        for (const auto& [key, value] : s.items()) {
          bool known = false;
          for (const FieldDoc& f : DocumentFields<QpSettings>()) known = known || f.key == key;
          if (!known) return Status::Invalid("settings: unknown key '" + key + "'");
        }
      }
      const Status v = settings->Validate();
      if (!v.ok()) return Status::Invalid("settings: " + v.message());
    }
    problem = std::move(p);
    return Status::Ok();
  } catch (const ParseError& e) {
    return Status::Invalid(e.message);
  } catch (const nlohmann::json::exception& e) {
    return Status::Invalid(std::string("not valid JSON: ") + e.what());
  }
}

Status ReadQpJson(const std::string& path, QpProblem& problem, QpSettings* settings) {
  std::ifstream in(path);
  if (!in) return Status::Invalid(path + ": cannot read the file");
  std::stringstream ss;
  ss << in.rdbuf();
  const Status s = ParseQpJson(ss.str(), problem, settings);
  return s.ok() ? s : Status::Invalid(path + ": " + s.message());
}

std::string QpToJson(const QpProblem& p, const QpSettings* settings) {
  Json j;
  j["n"] = p.n();
  j["m"] = p.m();
  const auto rows = [](const Eigen::MatrixXd& M) {
    Json out = Json::array();
    for (Eigen::Index r = 0; r < M.rows(); ++r) {
      Json row = Json::array();
      for (Eigen::Index c = 0; c < M.cols(); ++c) row.push_back(M(r, c));
      out.push_back(std::move(row));
    }
    return out;
  };
  j["P"] = rows(p.P);
  j["q"] = Json::array();
  for (Eigen::Index i = 0; i < p.q.size(); ++i) j["q"].push_back(p.q[i]);
  j["A"] = rows(p.A);
  j["l"] = Json::array();
  j["u"] = Json::array();
  for (Eigen::Index i = 0; i < p.l.size(); ++i) {
    j["l"].push_back(Bound(p.l[i]));
    j["u"].push_back(Bound(p.u[i]));
  }
  if (settings != nullptr) {
    Json s = Json::object();
    JsonSettingsWriter writer{&s};
    QpSettings::VisitFields(*settings, writer);
    j["settings"] = s;
  }
  return j.dump() + "\n";
}

Status WriteQpJson(const std::string& path, const QpProblem& problem, const QpSettings* settings) {
  std::ofstream out(path);
  if (!out) return Status::Invalid(path + ": cannot write the file");
  out << QpToJson(problem, settings);
  out.close();
  if (!out) return Status::Invalid(path + ": write failed");
  return Status::Ok();
}

}  // namespace dynfly::control
