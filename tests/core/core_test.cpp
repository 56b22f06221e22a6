#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <random>
#include <vector>

#include "dynfly/core/field_of_view.hpp"
#include "dynfly/core/geometry.hpp"
#include "dynfly/core/obstacle.hpp"
#include "dynfly/core/options.hpp"
#include "dynfly/core/point_cloud.hpp"
#include "dynfly/core/state.hpp"
#include "dynfly/core/stats.hpp"

namespace dynfly {
namespace {

Pose RandomPose(std::mt19937_64& rng) {
  std::uniform_real_distribution<double> u(-3.0, 3.0);
  return Pose::FromXyzRpy({u(rng), u(rng), u(rng)}, u(rng), u(rng) / 3.0, u(rng));
}

TEST(Pose, ComposeAndInverseAreConsistent) {
  std::mt19937_64 rng(7);
  for (int i = 0; i < 100; ++i) {
    const Pose a = RandomPose(rng);
    const Pose b = RandomPose(rng);
    const Eigen::Vector3d x(0.3, -1.2, 2.0);
    EXPECT_LT(((a * b) * x - a * (b * x)).norm(), 1e-12);
    EXPECT_LT((a.Inverse() * (a * x) - x).norm(), 1e-12);
    const Eigen::Matrix<double, 3, 4> m = a.Matrix3x4();
    EXPECT_LT((m.leftCols<3>() * x + m.col(3) - a * x).norm(), 1e-12);
  }
}

TEST(Pose, YawAndEulerConvention) {
  const Pose p = Pose::FromXyzRpy(Eigen::Vector3d::Zero(), 0.0, 0.0, M_PI / 2);
  EXPECT_NEAR(p.Yaw(), M_PI / 2, 1e-12);
  // Yaw +90 degrees turns body x (forward) into world y (left).
  EXPECT_LT((p * Eigen::Vector3d::UnitX() - Eigen::Vector3d::UnitY()).norm(), 1e-12);
  // Pitch positive about y turns body x downwards in a z-up frame.
  const Pose pitch = Pose::FromXyzRpy(Eigen::Vector3d::Zero(), 0.0, 0.3, 0.0);
  EXPECT_LT((pitch * Eigen::Vector3d::UnitX()).z(), 0.0);
}

TEST(Pose, InterpolateEndsAndMidpoint) {
  const Pose a = Pose::FromXyzRpy({0, 0, 0}, 0, 0, 0);
  const Pose b = Pose::FromXyzRpy({2, 4, 6}, 0, 0, 1.0);
  EXPECT_LT((Interpolate(a, b, 0.0).p - a.p).norm(), 1e-12);
  EXPECT_LT((Interpolate(a, b, 1.0).p - b.p).norm(), 1e-12);
  EXPECT_NEAR(Interpolate(a, b, 0.5).Yaw(), 0.5, 1e-12);
}

TEST(PointCloud, CheckNamesTheBadPoint) {
  PointCloud c;
  c.points = {Point{1, 2, 3, 0}, Point{std::numeric_limits<float>::quiet_NaN(), 0, 0, 0}};
  const Status s = c.Check();
  ASSERT_FALSE(s.ok());
  EXPECT_NE(s.message().find("point 1"), std::string::npos);
  c.points[1] = Point{0, 0, 0, -0.1F};
  EXPECT_FALSE(c.Check().ok());
  c.points[1] = Point{0, 0, 0, 0.1F};
  EXPECT_TRUE(c.Check().ok());
  c.labels = {PointLabel::kStatic};
  EXPECT_FALSE(c.Check().ok());
}

TEST(PointCloud, KittiLabelWord) {
  EXPECT_EQ(KittiLabelWord(PointTruth{0, false}), 9u);
  EXPECT_EQ(KittiLabelWord(PointTruth{3, true}), (3u << 16) | 251u);
}

TEST(Trajectory, PolynomialDerivatives) {
  PolynomialTrajectory p;
  p.t0_s = 1.0;
  p.coeffs = {Eigen::Vector3d(1, 2, 3), Eigen::Vector3d(0.5, 0, -1), Eigen::Vector3d(0, 0, -4.905)};
  const double t = 2.5;
  const double h = 1e-5;
  const Eigen::Vector3d numeric = (p.Position(t + h) - p.Position(t - h)) / (2 * h);
  EXPECT_LT((numeric - p.Velocity(t)).norm(), 1e-6);
  EXPECT_NEAR(p.Acceleration(t).z(), -9.81, 1e-12);
}

TEST(Obstacle, CuboidContains) {
  Cuboid c{Eigen::Vector3d(1, 1, 1), Eigen::Vector3d(0.5, 0.5, 0.5)};
  EXPECT_TRUE(c.Contains({1.4, 0.6, 1.5}));
  EXPECT_FALSE(c.Contains({1.6, 1, 1}));
}

struct DemoOptions {
  double range_m = 10.0;
  int count = 3;
  bool enabled = true;
  template <class Self, class V>
  static void VisitFields(Self& s, V& v) {
    v("range_m", s.range_m, "m", "a range");
    v("count", s.count, "-", "a count");
    v("enabled", s.enabled, "-", "a switch");
  }
};

TEST(Options, DocumentFieldsListsKeysUnitsAndDefaults) {
  const auto rows = DocumentFields<DemoOptions>();
  ASSERT_EQ(rows.size(), 3u);
  EXPECT_EQ(rows[0].key, "range_m");
  EXPECT_EQ(rows[0].unit, "m");
  EXPECT_EQ(rows[0].default_value, "10");
  EXPECT_EQ(rows[1].default_value, "3");
  EXPECT_EQ(rows[2].default_value, "true");
}

TEST(Options, ChecksNameKeyAndValue) {
  EXPECT_TRUE(check::Positive("x", 1.0).ok());
  const Status s = check::Positive("mass_kg", -2.0);
  ASSERT_FALSE(s.ok());
  EXPECT_NE(s.message().find("mass_kg"), std::string::npos);
  EXPECT_NE(s.message().find("-2"), std::string::npos);
  EXPECT_FALSE(check::Positive("x", std::nan("")).ok());
  EXPECT_FALSE(check::InRange("p", 1.5, 0.0, 1.0).ok());
  EXPECT_FALSE(check::First({Status::Ok(), check::NonNegative("y", -1.0)}).ok());
  EXPECT_THROW(check::Finite("v", Eigen::Vector3d(0, INFINITY, 0)).ThrowIfError(), Error);
}

TEST(State, NonFiniteIsDetected) {
  VehicleState s;
  EXPECT_TRUE(s.AllFinite());
  s.v_WB_W.x() = std::numeric_limits<double>::infinity();
  EXPECT_FALSE(s.AllFinite());
  RateThrustCommand c;
  c.thrust_n = std::nan("");
  EXPECT_FALSE(c.AllFinite());
}


// A direction at azimuth az (about z, from +x) and elevation el.
Eigen::Vector3d Direction(double az_deg, double el_deg) {
  const double az = az_deg * M_PI / 180.0;
  const double el = el_deg * M_PI / 180.0;
  return {std::cos(el) * std::cos(az), std::cos(el) * std::sin(az), std::sin(el)};
}

TEST(FieldOfView, PinholeBordersByDirection) {
  // 80 x 60 degrees, 1 degree margin. For a pinhole the sides are planes through the optical
  // axis: a direction at azimuth a with zero elevation is at the side when a >= 39 degrees.
  const ViewBorderTest t(FieldOfView::Pinhole(80.0 * M_PI / 180.0, 60.0 * M_PI / 180.0), M_PI / 180.0);
  EXPECT_EQ(t.Borders(Direction(0.0, 0.0)), 0u);
  EXPECT_EQ(t.Borders(Direction(38.5, 0.0)), 0u);
  EXPECT_EQ(t.Borders(Direction(39.5, 0.0)), unsigned{ViewBorderTest::kPlusY});
  EXPECT_EQ(t.Borders(Direction(-60.0, 0.0)), unsigned{ViewBorderTest::kMinusY});  // outside counts as at the border
  EXPECT_EQ(t.Borders(Direction(0.0, 29.5)), unsigned{ViewBorderTest::kPlusZ});
  EXPECT_EQ(t.Borders(Direction(0.0, -28.5)), 0u);
  EXPECT_EQ(t.Borders(Direction(0.0, -29.5)), unsigned{ViewBorderTest::kMinusZ});
  EXPECT_EQ(t.Borders(Eigen::Vector3d(1.0, 1.0, -1.0)), unsigned{ViewBorderTest::kPlusY | ViewBorderTest::kMinusZ});
  EXPECT_EQ(t.Borders(Direction(120.0, 0.0)), unsigned{ViewBorderTest::kBehind});
  EXPECT_EQ(t.Borders(Eigen::Vector3d::Zero()), unsigned{ViewBorderTest::kBehind});
  EXPECT_TRUE(t.NearBorder(Direction(39.5, 0.0)));
  EXPECT_FALSE(t.NearBorder(Direction(10.0, 10.0)));
  // Scale does not matter, only the direction.
  EXPECT_EQ(t.Borders(7.0 * Direction(39.5, 0.0)), t.Borders(Direction(39.5, 0.0)));
  // The margin moves the border inwards.
  const ViewBorderTest wide_margin(FieldOfView::Pinhole(80.0 * M_PI / 180.0, 60.0 * M_PI / 180.0), 10.0 * M_PI / 180.0);
  EXPECT_EQ(wide_margin.Borders(Direction(31.0, 0.0)), unsigned{ViewBorderTest::kPlusY});
  EXPECT_EQ(wide_margin.Borders(Direction(29.0, 0.0)), 0u);
}

TEST(FieldOfView, SphericalHasElevationBordersOnly) {
  const ViewBorderTest t(FieldOfView::Spherical(-7.0 * M_PI / 180.0, 52.0 * M_PI / 180.0), M_PI / 180.0);
  for (const double az : {0.0, 90.0, 179.0, -135.0}) {
    EXPECT_EQ(t.Borders(Direction(az, 0.0)), 0u) << az;
    EXPECT_EQ(t.Borders(Direction(az, 50.0)), 0u) << az;
    EXPECT_EQ(t.Borders(Direction(az, 51.5)), unsigned{ViewBorderTest::kAbove}) << az;
    EXPECT_EQ(t.Borders(Direction(az, -5.0)), 0u) << az;
    EXPECT_EQ(t.Borders(Direction(az, -6.5)), unsigned{ViewBorderTest::kBelow}) << az;
    EXPECT_EQ(t.Borders(Direction(az, -40.0)), unsigned{ViewBorderTest::kBelow}) << az;
  }
  // Limits at the poles are no borders.
  const ViewBorderTest full(FieldOfView::Spherical(-M_PI / 2, M_PI / 2), M_PI / 180.0);
  EXPECT_EQ(full.Borders(Eigen::Vector3d(0.0, 0.0, 1.0)), 0u);
  EXPECT_EQ(full.Borders(Eigen::Vector3d(0.0, 0.0, -1.0)), 0u);
}

TEST(FieldOfView, ValidateNamesWhatIsWrong) {
  EXPECT_TRUE(FieldOfView{}.Validate().ok());
  EXPECT_TRUE(FieldOfView::Pinhole(1.5, 1.0).Validate().ok());
  EXPECT_TRUE(FieldOfView::Spherical(-M_PI / 2, M_PI / 2).Validate().ok());
  EXPECT_NE(FieldOfView::Pinhole(std::nan(""), 1.0).Validate().message().find("not finite"), std::string::npos);
  EXPECT_NE(FieldOfView::Pinhole(0.0, 1.0).Validate().message().find("(0, pi)"), std::string::npos);
  EXPECT_NE(FieldOfView::Pinhole(1.0, M_PI).Validate().message().find("(0, pi)"), std::string::npos);
  EXPECT_NE(FieldOfView::Spherical(0.3, 0.3).Validate().message().find("el_min < el_max"), std::string::npos);
  EXPECT_NE(FieldOfView::Spherical(-2.0, 0.3).Validate().message().find("el_min < el_max"), std::string::npos);
}

TEST(FieldOfView, UnboundedHasNoBorder) {
  const ViewBorderTest t(FieldOfView{}, 0.1);
  EXPECT_EQ(t.Borders(Direction(170.0, -80.0)), 0u);
  EXPECT_EQ(t.Borders(Eigen::Vector3d::Zero()), 0u);
}

}  // namespace
}  // namespace dynfly

// ---------------------------------------------------------------------------------------------
// Sample quantiles (stats.hpp): type 7, against values worked out by hand.

TEST(Quantile, InterpolatesBetweenOrderStatistics) {
  EXPECT_EQ(dynfly::Quantile({}, 0.5), 0.0);
  EXPECT_EQ(dynfly::Quantile({7.0}, 0.99), 7.0);
  EXPECT_EQ(dynfly::Quantile({4.0, 1.0, 3.0, 2.0}, 0.5), 2.5);  // the mean of the middle two
  EXPECT_EQ(dynfly::Quantile({4.0, 1.0, 3.0, 2.0}, 0.0), 1.0);
  EXPECT_EQ(dynfly::Quantile({4.0, 1.0, 3.0, 2.0}, 1.0), 4.0);
  EXPECT_DOUBLE_EQ(dynfly::Quantile({4.0, 1.0, 3.0, 2.0}, 0.25), 1.75);  // h = 0.75
  std::vector<double> hundred;
  for (int i = 100; i >= 1; --i) hundred.push_back(i);
  EXPECT_NEAR(dynfly::Quantile(hundred, 0.99), 99.01, 1e-12);  // h = 98.01
  std::sort(hundred.begin(), hundred.end());
  EXPECT_NEAR(dynfly::QuantileOfSorted(hundred, 0.99), 99.01, 1e-12);
  EXPECT_EQ(dynfly::QuantileOfSorted(hundred, 0.5), 50.5);
  // q outside [0, 1] is clamped; NaN is the median.
  EXPECT_EQ(dynfly::Quantile({1.0, 2.0}, 2.0), 2.0);
  EXPECT_EQ(dynfly::Quantile({1.0, 2.0}, -1.0), 1.0);
  EXPECT_EQ(dynfly::Quantile({1.0, 2.0, 3.0}, std::numeric_limits<double>::quiet_NaN()), 2.0);
}
