// The JSON form of a QP: what `dynfly qp FILE` reads and what the MPC dumps (docs/control.md).
//
//   {
//     "n": 2, "m": 3,
//     "P": [[4, 1], [1, 2]],          n rows of n numbers, or n*n numbers row-major; symmetric
//     "q": [1, 1],
//     "A": [[1, 1], [1, 0], [0, 1]],  m rows of n numbers, or m*n numbers row-major
//     "l": [1, 0, 0],                 null = -infinity
//     "u": [1, 0.7, 0.7],             null = +infinity
//     "settings": {"eps_abs": 1e-6}   optional: QpSettings fields by key
//   }
// A bound of magnitude >= 1e20 is infinite as well. With m = 0, "A", "l" and "u" may be left
// out. Writing puts infinite bounds as null and every number with round-trip precision.
#pragma once

#include <string>

#include "dynfly/control/qp_solver.hpp"

namespace dynfly::control {

// Parses `text`; on error the message names the key (and row or entry). `settings`, if given,
// receives the "settings" object over its current values.
Status ParseQpJson(const std::string& text, QpProblem& problem, QpSettings* settings = nullptr);
// The same from a file; messages start with the path.
Status ReadQpJson(const std::string& path, QpProblem& problem, QpSettings* settings = nullptr);

std::string QpToJson(const QpProblem& problem, const QpSettings* settings = nullptr);
Status WriteQpJson(const std::string& path, const QpProblem& problem, const QpSettings* settings = nullptr);

}  // namespace dynfly::control
