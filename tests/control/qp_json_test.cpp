// The `dynfly qp` JSON format (qp_json.hpp): round trips, both matrix layouts, infinities, and a
// refusal naming the key for every kind of malformed file.
#include "dynfly/control/qp_json.hpp"

#include <gtest/gtest.h>

#include <limits>
#include <random>

#include "random_qp.hpp"

namespace dynfly::control {
namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();

TEST(QpJson, RoundTripsExactly) {
  std::mt19937_64 rng(3);
  for (int k = 0; k < 5; ++k) {
    const QpProblem p = testing::RandomFeasibleQp(rng, 7, 9, static_cast<testing::QpKind>(k % 3));
    QpSettings s;
    s.eps_abs = 1.25e-7;
    s.polish = true;
    s.max_iterations = 77;
    QpProblem back;
    QpSettings s_back;
    ASSERT_TRUE(ParseQpJson(QpToJson(p, &s), back, &s_back).ok());
    EXPECT_EQ(back.P, p.P);
    EXPECT_EQ(back.q, p.q);
    EXPECT_EQ(back.A, p.A);
    EXPECT_EQ(back.l, p.l);  // infinite bounds included
    EXPECT_EQ(back.u, p.u);
    EXPECT_EQ(s_back.eps_abs, 1.25e-7);
    EXPECT_TRUE(s_back.polish);
    EXPECT_EQ(s_back.max_iterations, 77);
  }
}

TEST(QpJson, ReadsFlatMatricesNullAndHugeBounds) {
  QpProblem p;
  QpSettings s;
  const Status st = ParseQpJson(R"({"n": 2, "m": 2, "P": [4, 1, 1, 2], "q": [1, 1], "A": [1, 1, 1, 0],
                                    "l": [null, -1e30], "u": [1, null], "settings": {"rho": 0.5}})",
                                p, &s);
  ASSERT_TRUE(st.ok()) << st.message();
  EXPECT_EQ(p.P(0, 1), 1.0);
  EXPECT_EQ(p.A(1, 0), 1.0);
  EXPECT_EQ(p.A(1, 1), 0.0);
  EXPECT_EQ(p.l[0], -kInf);
  EXPECT_EQ(p.l[1], -1e30);  // infinite for the solver (|v| >= 1e20)
  EXPECT_EQ(p.u[1], kInf);
  EXPECT_EQ(s.rho, 0.5);
  // m = 0 without A, l, u.
  ASSERT_TRUE(ParseQpJson(R"({"n": 1, "m": 0, "P": [[2]], "q": [-2]})", p, nullptr).ok());
  EXPECT_EQ(p.m(), 0);
  QpSolver solver;
  ASSERT_TRUE(solver.Setup(p).ok());
  ASSERT_EQ(solver.Solve(), QpStatus::kSolved);
  EXPECT_NEAR(solver.x()[0], 1.0, 1e-3);
  // Huge bounds are written as null too.
  p.A = Eigen::MatrixXd::Ones(1, 1);
  p.l = Eigen::VectorXd::Constant(1, -1e25);
  p.u = Eigen::VectorXd::Constant(1, kInf);
  EXPECT_NE(QpToJson(p).find(R"("l":[null],"u":[null])"), std::string::npos);
}

TEST(QpJson, RefusesMalformedFilesNamingTheKey) {
  const auto error = [](const std::string& text) {
    QpProblem p;
    QpSettings s;
    const Status st = ParseQpJson(text, p, &s);
    EXPECT_FALSE(st.ok()) << text;
    return st.message();
  };
  const std::string ok_tail = R"("P": [[1]], "q": [1], "A": [[1]], "l": [0], "u": [1])";
  EXPECT_NE(error("{").find("not valid JSON"), std::string::npos);
  EXPECT_NE(error("[1, 2]").find("must be a JSON object"), std::string::npos);
  EXPECT_NE(error(R"({"m": 1, )" + ok_tail + "}").find("missing key 'n'"), std::string::npos);
  EXPECT_NE(error(R"({"n": -1, "m": 1, )" + ok_tail + "}").find("'n' must be a non-negative integer"), std::string::npos);
  EXPECT_NE(error(R"({"n": 1.5, "m": 1, )" + ok_tail + "}").find("'n' must be a non-negative integer"), std::string::npos);
  EXPECT_NE(error(R"({"n": 2, "m": 1, )" + ok_tail + "}").find("'P' must have 2 rows, got 1"), std::string::npos);
  EXPECT_NE(error(R"({"n": 1, "m": 1, "P": [[null]], "q": [1], "A": [[1]], "l": [0], "u": [1]})").find("P[0][0] must be a number"),
            std::string::npos);
  EXPECT_NE(error(R"({"n": 1, "m": 1, "P": [[1]], "q": [1, 2], "A": [[1]], "l": [0], "u": [1]})").find("'q' must be an array of 1"),
            std::string::npos);
  EXPECT_NE(error(R"({"n": 1, "m": 1, "P": [[1]], "q": ["x"], "A": [[1]], "l": [0], "u": [1]})").find("q[0] must be a number"),
            std::string::npos);
  EXPECT_NE(error(R"({"n": 1, "m": 2, "P": [[1]], "q": [1], "A": [1], "l": [0], "u": [1]})").find("'A' must be 2 rows of 1"),
            std::string::npos);
  EXPECT_NE(error(R"({"n": 1, "m": 1, "P": [[1]], "q": [1], "A": [[1]], "l": ["a"], "u": [1]})").find("l[0] must be a number or null"),
            std::string::npos);
  EXPECT_NE(error(R"({"n": 1, "m": 1, "P": [[1]], "q": [1], "A": [[1]], "u": [1]})").find("missing key 'l'"), std::string::npos);
  EXPECT_NE(error(R"({"n": 1, "m": 1, )" + ok_tail + R"(, "settings": {"rhoo": 1}})").find("settings: unknown key 'rhoo'"),
            std::string::npos);
  EXPECT_NE(error(R"({"n": 1, "m": 1, )" + ok_tail + R"(, "settings": {"polish": 1}})").find("settings.polish must be true or false"),
            std::string::npos);
  EXPECT_NE(error(R"({"n": 1, "m": 1, )" + ok_tail + R"(, "settings": {"alpha": 3}})").find("settings: alpha must be in"),
            std::string::npos);
  QpProblem p;
  EXPECT_NE(ReadQpJson("/nonexistent/qp.json", p).message().find("/nonexistent/qp.json: cannot read"), std::string::npos);
  EXPECT_FALSE(WriteQpJson("/nonexistent/dir/qp.json", p).ok());
}

}  // namespace
}  // namespace dynfly::control
