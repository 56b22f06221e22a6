// `dynfly qp FILE`: solves a QP stored in the JSON format of docs/control.md with dynfly's
// solver, so that any solver can be compared on the same (e.g. the MPC's dumped) problems.
#include <cstdio>
#include <fstream>
#include <iostream>
#include <memory>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "commands.hpp"
#include "dynfly/control/qp_json.hpp"

namespace dynfly::apps {
namespace {

struct QpArgs {
  std::string file;
  std::string json_path;
  std::vector<std::string> overrides;
};

nlohmann::ordered_json ToJson(const std::string& file, const control::QpSolver& solver) {
  const control::QpSummary& s = solver.summary();
  nlohmann::ordered_json j;
  j["file"] = file;
  j["n"] = solver.n();
  j["m"] = solver.m();
  j["status"] = control::ToString(s.status);
  j["objective"] = s.objective;  // null when infinite or NaN (infeasible, non-convex)
  j["iterations"] = s.iterations;
  j["solve_time_us"] = s.solve_time_us;
  j["primal_residual"] = s.primal_residual;
  j["dual_residual"] = s.dual_residual;
  j["polished"] = s.polished;
  j["rho"] = s.rho;
  j["x"] = std::vector<double>(solver.x().data(), solver.x().data() + solver.x().size());
  j["y"] = std::vector<double>(solver.y().data(), solver.y().data() + solver.y().size());
  return j;
}

void PrintVector(const char* name, const Eigen::VectorXd& v) {
  std::printf("  %-15s [", name);
  for (Eigen::Index i = 0; i < v.size(); ++i) std::printf("%s%.9g", i > 0 ? ", " : "", v[i]);
  std::printf("]\n");
}

void RunQp(const QpArgs& args) {
  control::QpProblem problem;
  control::QpSettings settings;
  ReadQpJson(args.file, problem, &settings).ThrowIfError();
  for (const std::string& kv : args.overrides) SetField(settings, kv);
  control::QpSolver solver;
  solver.Setup(problem, settings).ThrowIfError(args.file);
  solver.Solve();
  if (args.json_path != "-") {
    const control::QpSummary& s = solver.summary();
    std::printf("qp %s: n %d, m %d\n", args.file.c_str(), solver.n(), solver.m());
    std::printf("  %-15s %s\n", "status", control::ToString(s.status));
    std::printf("  %-15s %.10g\n", "objective", s.objective);
    std::printf("  %-15s %d\n", "iterations", s.iterations);
    std::printf("  %-15s %.1f\n", "solve_time_us", s.solve_time_us);
    std::printf("  %-15s %.3g (primal), %.3g (dual)\n", "residuals", s.primal_residual, s.dual_residual);
    std::printf("  %-15s %s, rho %.3g\n", "polished", s.polished ? "yes" : "no", s.rho);
    PrintVector("x", solver.x());
  }
  if (args.json_path.empty()) return;
  const std::string text = ToJson(args.file, solver).dump(2) + "\n";
  if (args.json_path == "-") {
    std::cout << text;
    return;
  }
  std::ofstream out(args.json_path);
  if (!out) throw Error("cannot write " + args.json_path);
  out << text;
}

}  // namespace

void AddControlCommands(CLI::App& app) {
  auto args = std::make_shared<QpArgs>();
  CLI::App* cmd = app.add_subcommand("qp", "Solve a QP stored as JSON (docs/control.md) and print the outcome");
  cmd->add_option("file", args->file, "QP file: n, m, P, q, A, l, u and optional settings")->required();
  cmd->add_option("--json", args->json_path, "Also write the result as JSON to this file ('-': to stdout, instead of the text)");
  cmd->add_option("--set", args->overrides,
                  "KEY=VALUE: change one solver setting (docs/control.md lists them) over the file's; repeatable");
  cmd->callback([args] { RunQp(*args); });
}

}  // namespace dynfly::apps
