// Ray casts and clearances against analytic answers and brute force.
#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "dynfly/sim/world.hpp"

namespace dynfly::sim {
namespace {

Primitive Box(Eigen::Vector3d c, Eigen::Vector3d size, double yaw = 0.0) {
  Primitive p;
  p.shape.type = ShapeType::kBox;
  p.shape.size = size;
  p.shape.yaw_rad = yaw;
  p.center_W = c;
  return p;
}
Primitive Sphere(Eigen::Vector3d c, double r) {
  Primitive p;
  p.shape.type = ShapeType::kSphere;
  p.shape.radius_m = r;
  p.center_W = c;
  return p;
}
Primitive Cylinder(Eigen::Vector3d c, double r, double h) {
  Primitive p;
  p.shape.type = ShapeType::kCylinder;
  p.shape.radius_m = r;
  p.shape.height_m = h;
  p.center_W = c;
  return p;
}

TEST(Shapes, AnalyticRayDistances) {
  const Eigen::Vector3d o(0, 0, 1);
  const Eigen::Vector3d x = Eigen::Vector3d::UnitX();
  EXPECT_NEAR(*Sphere({5, 0, 1}, 1.0).Intersect(o, x, 0, 100), 4.0, 1e-12);
  EXPECT_NEAR(*Box({5, 0, 1}, {2, 2, 2}).Intersect(o, x, 0, 100), 4.0, 1e-12);
  // A box turned by 45 degrees presents its edge: distance 5 - sqrt(2).
  EXPECT_NEAR(*Box({5, 0, 1}, {2, 2, 2}, M_PI / 4).Intersect(o, x, 0, 100), 5.0 - std::sqrt(2.0), 1e-12);
  EXPECT_NEAR(*Cylinder({5, 0, 1}, 0.5, 4).Intersect(o, x, 0, 100), 4.5, 1e-12);
  // Looking down on a cylinder hits its top cap.
  EXPECT_NEAR(*Cylinder({0, 0, -3}, 0.5, 2).Intersect(o, -Eigen::Vector3d::UnitZ(), 0, 100), 3.0, 1e-12);
  // Misses, and hits beyond the window.
  EXPECT_FALSE(Sphere({5, 3, 1}, 1.0).Intersect(o, x, 0, 100));
  EXPECT_FALSE(Box({5, 0, 1}, {2, 2, 2}).Intersect(o, x, 0, 3.9));
  EXPECT_FALSE(Cylinder({5, 0, 4}, 0.5, 2).Intersect(o, x, 0, 100));
  // From inside, the exit is the first crossing.
  EXPECT_NEAR(*Sphere({0, 0, 1}, 2.0).Intersect(o, x, 0, 100), 2.0, 1e-12);
}

TEST(Shapes, SignedDistances) {
  EXPECT_NEAR(Sphere({0, 0, 0}, 1).SignedDistance({3, 0, 0}), 2.0, 1e-12);
  EXPECT_NEAR(Sphere({0, 0, 0}, 1).SignedDistance({0.5, 0, 0}), -0.5, 1e-12);
  EXPECT_NEAR(Box({0, 0, 0}, {2, 2, 2}).SignedDistance({2, 2, 0}), std::sqrt(2.0), 1e-12);
  EXPECT_NEAR(Box({0, 0, 0}, {2, 2, 2}).SignedDistance({0.5, 0, 0}), -0.5, 1e-12);
  EXPECT_NEAR(Box({0, 0, 0}, {2, 2, 2}, M_PI / 4).SignedDistance({3, 0, 0}), 3.0 - std::sqrt(2.0), 1e-12);
  EXPECT_NEAR(Cylinder({0, 0, 1}, 0.5, 2).SignedDistance({2, 0, 1}), 1.5, 1e-12);
  EXPECT_NEAR(Cylinder({0, 0, 1}, 0.5, 2).SignedDistance({0, 0, 3}), 1.0, 1e-12);
  EXPECT_NEAR(Cylinder({0, 0, 1}, 0.5, 2).SignedDistance({0.5 + 3, 0, 2 + 4}), 5.0, 1e-12);
}

// The surface distance along random rays agrees with sphere tracing on the signed distance,
// an oracle independent of the intersection code.
TEST(Shapes, IntersectionAgreesWithSphereTracing) {
  std::mt19937_64 rng(3);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  const std::vector<Primitive> prims = {Box({0, 0, 0}, {1.5, 0.7, 2.0}, 0.4), Sphere({0, 0, 0}, 0.9),
                                        Cylinder({0, 0, 0}, 0.6, 1.8)};
  for (const Primitive& p : prims) {
    int hits = 0;
    for (int i = 0; i < 500; ++i) {
      const Eigen::Vector3d o = 4.0 * Eigen::Vector3d(u(rng), u(rng), u(rng)).normalized();
      const Eigen::Vector3d d = (-o + Eigen::Vector3d(u(rng), u(rng), u(rng))).normalized();
      const auto t = p.Intersect(o, d, 0.0, 20.0);
      double s = 0.0;
      bool traced = false;
      for (int k = 0; k < 2000 && s < 20.0; ++k) {
        const double dist = p.SignedDistance(o + s * d);
        if (dist < 1e-9) {
          traced = true;
          break;
        }
        s += dist;
      }
      ASSERT_EQ(traced, t.has_value()) << ShapeName(p.shape.type) << " ray " << i;
      if (t) {
        EXPECT_NEAR(*t, s, 1e-6);
        ++hits;
      }
    }
    EXPECT_GT(hits, 100);
  }
}

WorldDescription RandomWorld(std::mt19937_64& rng, int n) {
  std::uniform_real_distribution<double> u(-10.0, 10.0);
  std::uniform_real_distribution<double> s(0.2, 1.5);
  WorldDescription w;
  for (int i = 0; i < n; ++i) {
    const Eigen::Vector3d c(u(rng), u(rng), 0.5 * u(rng) + 5);
    switch (i % 3) {
      case 0:
        w.statics.push_back(Box(c, {s(rng), s(rng), s(rng)}, u(rng)));
        break;
      case 1:
        w.statics.push_back(Sphere(c, s(rng)));
        break;
      default:
        w.statics.push_back(Cylinder(c, 0.5 * s(rng), 3 * s(rng)));
    }
  }
  MovingObject m;
  m.shape.type = ShapeType::kSphere;
  m.shape.radius_m = 0.7;
  m.motion = Linear{Eigen::Vector3d(0, 0, 5), Eigen::Vector3d(1, 0, 0), 0.0};
  w.moving.push_back(m);
  return w;
}

// Embree's answer equals the brute-force nearest hit over every primitive.
TEST(World, CastMatchesBruteForce) {
  std::mt19937_64 rng(11);
  const WorldDescription desc = RandomWorld(rng, 150);
  World world(desc);
  world.SetTime(2.0, Eigen::Vector3d::Zero());  // the moving sphere is at (2, 0, 5)
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  std::vector<Primitive> all = desc.statics;
  all.push_back(world.moving_states()[0].primitive);
  int hits = 0;
  std::vector<Eigen::Vector3f> dirs;
  std::vector<float> lo;
  std::vector<float> hi;
  std::vector<std::optional<RayHit>> singles;
  const Eigen::Vector3d o(0.0, 0.0, 5.0 + 0.3);
  for (int i = 0; i < 2000; ++i) {
    const Eigen::Vector3d d = Eigen::Vector3d(u(rng), u(rng), u(rng)).normalized();
    double best = 30.0;
    std::uint32_t best_id = 9999;
    for (std::size_t k = 0; k < all.size(); ++k) {
      const auto t = all[k].Intersect(o, d, 0.1, best);
      if (t && *t < best) {
        best = *t;
        best_id = k < desc.statics.size() ? world.StaticId(k) : world.MovingId(0);
      }
    }
    if (d.z() < 0.0 && -o.z() / d.z() < best) {
      best = -o.z() / d.z();
      best_id = kGroundId;
    }
    const auto hit = world.Cast(o, d, 0.1, 30.0);
    singles.push_back(hit);
    dirs.push_back(d.cast<float>());
    lo.push_back(0.1F);
    hi.push_back(30.0F);
    if (best_id == 9999) {
      EXPECT_FALSE(hit.has_value());
      continue;
    }
    ASSERT_TRUE(hit.has_value());
    EXPECT_NEAR(hit->range_m, best, 1e-4);
    EXPECT_EQ(hit->object_id, best_id);
    EXPECT_EQ(hit->moving, best_id == world.MovingId(0));
    ++hits;
  }
  EXPECT_GT(hits, 500);
  // The packet path gives the same answers as the single-ray path.
  for (bool coherent : {true, false}) {
    std::vector<RayHit> bundle(dirs.size());
    world.CastBundle(o, dirs.data(), lo.data(), hi.data(), dirs.size(), bundle.data(), coherent);
    for (std::size_t i = 0; i < dirs.size(); ++i) {
      ASSERT_EQ(singles[i].has_value(), bundle[i].range_m >= 0.0) << i;
      if (singles[i]) {
        EXPECT_NEAR(bundle[i].range_m, singles[i]->range_m, 1e-4);
        EXPECT_EQ(bundle[i].object_id, singles[i]->object_id);
      }
    }
  }
}

TEST(World, ClearanceMatchesBruteForce) {
  std::mt19937_64 rng(5);
  const WorldDescription desc = RandomWorld(rng, 300);
  World world(desc);
  world.SetTime(1.0, Eigen::Vector3d::Zero());
  std::uniform_real_distribution<double> u(-12.0, 12.0);
  for (int i = 0; i < 2000; ++i) {
    const Eigen::Vector3d p(u(rng), u(rng), 5.0 + 0.4 * u(rng));
    double best = std::min(World::kClearanceCapM, p.z());
    for (const Primitive& prim : desc.statics) best = std::min(best, prim.SignedDistance(p));
    const Clearance c = world.ClearanceAt(p);
    EXPECT_NEAR(c.static_m, best, 1e-12) << i;
    const double moving = std::min(World::kClearanceCapM, world.moving_states()[0].primitive.SignedDistance(p));
    EXPECT_NEAR(c.moving_m, moving, 1e-12);
  }
}

MovingObject MovingSphere(double radius_m, const MotionModel& motion) {
  MovingObject m;
  m.shape.type = ShapeType::kSphere;
  m.shape.radius_m = radius_m;
  m.motion = motion;
  return m;
}

TEST(World, MovingObjectsMoveAndAppear) {
  WorldDescription d;
  d.ground = false;
  MovingObject m =
      MovingSphere(0.5, Linear{Eigen::Vector3d(5, 0, 0), Eigen::Vector3d(0, 1, 0), 1.0});  // moves from 1 s
  m.appear_time_s = 1.0;
  d.moving.push_back(m);
  World world(d);
  const Eigen::Vector3d o = Eigen::Vector3d::Zero();
  world.SetTime(0.5, o);
  EXPECT_FALSE(world.Cast(o, {1, 0, 0}, 0, 50));  // not there yet
  world.SetTime(1.0, o);
  ASSERT_TRUE(world.Cast(o, {1, 0, 0}, 0, 50));
  world.SetTime(3.0, o);  // moved 2 m sideways
  EXPECT_FALSE(world.Cast(o, {1, 0, 0}, 0, 50));
  const auto hit = world.Cast(o, Eigen::Vector3d(5, 2, 0).normalized(), 0, 50);
  ASSERT_TRUE(hit);
  EXPECT_TRUE(hit->moving);
  EXPECT_NEAR(hit->range_m, std::sqrt(29.0) - 0.5, 1e-4);
}

TEST(World, AMovingObjectAtRestIsStaticInTheTruth) {
  // A ball thrown at 1 s that stays where it lands, and a box that stands still: the truth says
  // moving only while the object moves (SemanticKITTI-MOS: a parked car is static).
  WorldDescription d;
  d.ground = false;
  Ballistic throw_motion;
  throw_motion.release_time_s = 1.0;
  throw_motion.p0_W = Eigen::Vector3d(5, 0, 3);
  throw_motion.v0_W = Eigen::Vector3d(0, 0, 1);
  throw_motion.ground_contact_z_m = 0.3;
  d.moving.push_back(MovingSphere(0.3, throw_motion));
  MovingObject box;
  box.shape.type = ShapeType::kBox;
  box.shape.size = Eigen::Vector3d(1, 1, 1);
  box.motion = Linear{Eigen::Vector3d(-5, 0, 0), Eigen::Vector3d::Zero(), 0.0};
  d.moving.push_back(box);
  World world(d);
  const Eigen::Vector3d o(0, 0, 0);
  const auto ball_hit = [&](double t) {
    world.SetTime(t, o);
    const Eigen::Vector3d c = world.moving_states()[0].primitive.center_W;
    const auto hit = world.Cast(o, c.normalized(), 0, 50);
    EXPECT_TRUE(hit && hit->object_id == world.MovingId(0)) << "t " << t;
    return hit && hit->moving;
  };
  EXPECT_FALSE(ball_hit(0.5));  // held before the throw
  EXPECT_TRUE(ball_hit(1.05));  // rising (apex at 1.10 s)
  EXPECT_TRUE(ball_hit(1.5));   // falling
  const double landed = throw_motion.LandingTimeS();
  EXPECT_FALSE(ball_hit(landed + 0.5));  // lying where it landed
  const auto box_hit = world.Cast(o, {-1, 0, 0}, 0, 50);
  ASSERT_TRUE(box_hit);
  EXPECT_EQ(box_hit->object_id, world.MovingId(1));
  EXPECT_FALSE(box_hit->moving);
  // The coherent (16-ray) cast says the same.
  world.SetTime(1.2, o);
  const Eigen::Vector3f dirs[2] = {world.moving_states()[0].primitive.center_W.normalized().cast<float>(),
                                   Eigen::Vector3f(-1, 0, 0)};
  const float lo[2] = {0.0F, 0.0F};
  const float hi[2] = {50.0F, 50.0F};
  RayHit hits[2];
  world.CastBundle(o, dirs, lo, hi, 2, hits, true);
  EXPECT_TRUE(hits[0].moving);
  EXPECT_EQ(hits[0].object_id, world.MovingId(0));
  EXPECT_FALSE(hits[1].moving);
  EXPECT_EQ(hits[1].object_id, world.MovingId(1));
}

TEST(World, TriggeredObjectAppearsWhenVehicleComesNear) {
  WorldDescription d;
  MovingObject m;
  m.shape.type = ShapeType::kBox;
  m.shape.size = Eigen::Vector3d(1, 2, 3);
  m.motion = Linear{Eigen::Vector3d(15, 0, 1.5), Eigen::Vector3d::Zero(), 0.0};
  m.trigger_distance_m = 5.0;
  d.moving.push_back(m);
  World world(d);
  world.SetTime(1.0, Eigen::Vector3d(9.0, 0, 1.5));
  EXPECT_FALSE(world.moving_states()[0].exists);
  world.SetTime(1.1, Eigen::Vector3d(10.0, 0, 1.5));
  EXPECT_TRUE(world.moving_states()[0].exists);
  EXPECT_DOUBLE_EQ(world.moving_states()[0].clock0_s, 1.1);
  world.SetTime(2.0, Eigen::Vector3d(0, 0, 1.5));  // stays once triggered
  EXPECT_TRUE(world.moving_states()[0].exists);
}

}  // namespace
}  // namespace dynfly::sim
