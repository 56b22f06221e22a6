// The status/error convention shared by every stage (style.md item 5).
//
// - Bad input at an API boundary (a malformed file, a NaN point, an invalid option) is an
//   *error*: a dynfly::Error exception whose message names what is wrong, or a Status that is
//   not ok where throwing is not allowed.
// - The *outcome* of an algorithm (a solver that hit its iteration limit, a planner that found
//   no path, a trial that ended in a collision) is not an error: each stage returns its own
//   status enum plus a summary.
// - The 100 Hz control loop never throws; it reports through statuses only.
#pragma once

#include <stdexcept>
#include <string>
#include <utility>

namespace dynfly {

// Thrown for invalid input at an API boundary. The message names the field and the value.
class Error : public std::runtime_error {
 public:
  explicit Error(const std::string& message) : std::runtime_error(message) {}
};

// A non-throwing ok-or-message result, used by Validate() and by code that must not throw.
class Status {
 public:
  Status() = default;
  static Status Ok() { return Status(); }
  static Status Invalid(std::string message) { return Status(std::move(message)); }

  bool ok() const { return message_.empty(); }
  const std::string& message() const { return message_; }

  // Throws dynfly::Error with `context: message` if not ok.
  void ThrowIfError(const std::string& context = "") const {
    if (!ok()) throw Error(context.empty() ? message_ : context + ": " + message_);
  }

 private:
  explicit Status(std::string message) : message_(std::move(message)) {}
  std::string message_;
};

}  // namespace dynfly
