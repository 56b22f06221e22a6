// The QP solver against an independent solver (spec 40 section 4; style.md item 9): Debian's
// python3-cvxopt (an interior-point method), on 210 random feasible QPs of three kinds and on
// QPs recorded from the MPC in a synthetic flight. Every problem is written in the `dynfly qp`
// JSON format, tests/control/cvxopt_reference.py solves them with cvxopt.solvers.qp (solvers.lp
// for the LPs) at 1e-9 tolerances, and our solution at eps 1e-7 with polishing must match:
// objective within 1e-4 relative, constraint violation below 1e-4. Skipped, saying why, where /usr/bin/python3 cannot
// import cvxopt (scripts/setup.sh installs python3-cvxopt).
#include <gtest/gtest.h>
#include <unistd.h>

#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <map>
#include <nlohmann/json.hpp>
#include <random>
#include <sstream>

#include "dynfly/control/mpc.hpp"
#include "dynfly/control/qp_json.hpp"
#include "random_qp.hpp"
#include "synthetic_flight.hpp"

namespace dynfly::control {
namespace {

namespace fs = std::filesystem;

bool CvxoptAvailable() { return std::system("/usr/bin/python3 -c 'import cvxopt' > /dev/null 2>&1") == 0; }

// The MPC's QPs along a flight with obstacles, a corridor and the paper's weights.
std::vector<QpProblem> RecordMpcQps(int count) {
  MpcOptions options;
  options.qp.time_limit_s = 0.0;
  Mpc mpc(options);
  testing::SyntheticFlight flight;
  std::vector<QpProblem> out;
  for (int k = 0; out.size() < static_cast<std::size_t>(count); ++k) {
    const MpcResult r = mpc.Solve(flight.Next(k));
    if (k % 7 == 0) out.push_back(mpc.CurrentQp());
    flight.Advance(r.command);
  }
  return out;
}

TEST(QpReference, MatchesCvxoptOnRandomAndMpcProblems) {
  if (!CvxoptAvailable()) {
    GTEST_SKIP() << "/usr/bin/python3 cannot import cvxopt: install python3-cvxopt (scripts/setup.sh does)";
  }
  const fs::path dir = fs::temp_directory_path() / ("dynfly_qp_reference_" + std::to_string(::getpid()));
  fs::remove_all(dir);
  fs::create_directories(dir);
  std::map<std::string, QpProblem> problems;
  std::mt19937_64 rng(42);
  std::uniform_int_distribution<int> dn(2, 30), dm(0, 60);
  for (int i = 0; i < 210; ++i) {
    char name[32];
    std::snprintf(name, sizeof(name), "random_%03d.json", i);
    problems[name] = testing::RandomFeasibleQp(rng, dn(rng), dm(rng), static_cast<testing::QpKind>(i % 3));
  }
  const std::vector<QpProblem> mpc = RecordMpcQps(12);
  for (std::size_t i = 0; i < mpc.size(); ++i) {
    char name[32];
    std::snprintf(name, sizeof(name), "mpc_%03zu.json", i);
    problems[name] = mpc[i];
  }
  for (const auto& [name, p] : problems) ASSERT_TRUE(WriteQpJson((dir / name).string(), p).ok()) << name;

  const fs::path out = dir / "cvxopt.out";
  const std::string command = std::string("/usr/bin/python3 ") + DYNFLY_SOURCE_DIR + "/tests/control/cvxopt_reference.py " +
                              dir.string() + " " + out.string();
  ASSERT_EQ(std::system(command.c_str()), 0) << command;
  std::ifstream in(out);
  const nlohmann::json reference = nlohmann::json::parse(in);

  QpSettings s;
  s.eps_abs = s.eps_rel = 1e-7;
  s.polish = true;
  s.max_iterations = 200000;
  int compared = 0, polished = 0;
  for (const auto& [name, p] : problems) {
    ASSERT_TRUE(reference.contains(name)) << name;
    const nlohmann::json& ref = reference.at(name);
    // cvxopt says "optimal", or stopped ("unknown") at a point as good as we need.
    const std::string status = ref.at("status").get<std::string>();
    const auto num = [&](const char* key) { return ref.at(key).is_number() ? ref.at(key).get<double>() : 1e300; };
    const bool accurate = num("gap") <= 1e-6 * (1.0 + std::abs(num("objective"))) && num("primal_infeasibility") <= 1e-7 &&
                          num("dual_infeasibility") <= 1e-7;
    ASSERT_TRUE(status == "optimal" || (status == "unknown" && accurate)) << name << ": cvxopt did not solve it: " << status;
    QpSolver solver;
    ASSERT_TRUE(solver.Setup(p, s).ok()) << name;
    ASSERT_EQ(solver.Solve(), QpStatus::kSolved) << name;
    polished += solver.summary().polished;
    const double f_ref = ref.at("objective").get<double>();
    const double f = solver.summary().objective;
    EXPECT_LE(std::abs(f - f_ref), 1e-4 * std::max(1.0, std::abs(f_ref))) << name << ": ours " << f << ", cvxopt " << f_ref;
    EXPECT_LT(testing::Violation(p, solver.x()), 1e-4) << name;
    // Cross-check the reference's own point too (the file round trip included).
    Eigen::VectorXd x_ref(p.n());
    for (int j = 0; j < p.n(); ++j) x_ref[j] = ref.at("x").at(j).get<double>();
    EXPECT_LT(testing::Violation(p, x_ref), 1e-6) << name;
    ++compared;
  }
  EXPECT_EQ(compared, 222);
  EXPECT_GT(polished, 150);
  fs::remove_all(dir);
}

}  // namespace
}  // namespace dynfly::control
