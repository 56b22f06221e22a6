// A synthetic flight for the MPC's tests and benchmarks: the vehicle follows a wavy path at
// 3 m/s through a random cloud of obstacle points; every tick, as IPC's back end does, two
// polytopes are grown from the points near the path (nearest-point separating planes moved in
// by d_rad = 0.3 m, then a bounding box) and every MPC step gets the polytope its reference point
// falls in; a ball crosses the path (the dynamic-obstacle term). The vehicle tracks the commands
// perfectly (the next state is the command's), so consecutive QPs are alike as in flight.
// Header-only, for tests/control and bench/control_benchmarks.cpp.
#pragma once

#include <algorithm>
#include <cmath>
#include <random>
#include <vector>

#include "dynfly/control/mpc.hpp"

namespace dynfly::control::testing {

inline Eigen::Vector3d PathPoint(double s) {
  return Eigen::Vector3d(s, 1.5 * std::sin(0.25 * s), 1.5 + 0.3 * std::sin(0.4 * s));
}

inline Eigen::Vector3d ClosestOnSegment(const Eigen::Vector3d& a, const Eigen::Vector3d& b, const Eigen::Vector3d& p) {
  const Eigen::Vector3d ab = b - a;
  const double len2 = ab.squaredNorm();
  const double t = len2 > 0 ? std::clamp((p - a).dot(ab) / len2, 0.0, 1.0) : 0.0;
  return a + t * ab;
}

struct FlightOptions {
  unsigned seed = 11;
  double density = 6.0;    // obstacle points per m^2 of the 14 m x 5 m band along the path, divided by 5: ~300 corridor rows
  int max_planes = 20;     // separating planes per polytope (6 box planes come on top)
  double speed_mps = 3.0;  // reference speed
  double tick_s = 0.01;    // 100 Hz
  bool ball = true;        // a ball crossing the path ahead
};

class SyntheticFlight {
 public:
  explicit SyntheticFlight(const FlightOptions& options = {}, int horizon_steps = 15, double step_s = 0.1)
      : options_(options), N_(horizon_steps), dt_(step_s) {
    std::mt19937_64 rng(options.seed);
    std::uniform_real_distribution<double> x(-5, 300), y(-7, 7), z(-1.0, 4.0);
    const int count = static_cast<int>(options.density * 305 * 14 * 5);
    for (int k = 0; k < count; ++k) {
      const Eigen::Vector3d p(x(rng), y(rng), z(rng));
      if ((p - PathPoint(p.x())).norm() >= 1.2) points_.push_back(p);
    }
    input_.reference_W.resize(N_);
    input_.corridor.resize(N_);
    input_.obstacles_W.resize(N_);
    input_.p_W = PathPoint(0.0);
  }

  // The input of tick k (time k * tick_s) from the current state.
  const MpcInput& Next(int k) {
    const double t = k * options_.tick_s;
    input_.t_s = t;
    constexpr double first_len = 1.5;  // the first polytope covers the path's first 1.5 m, the second the next 3 m
    for (int n = 1; n <= N_; ++n) input_.reference_W[n - 1] = PathPoint(s_ + options_.speed_mps * n * dt_);
    Polytope(input_.p_W, PathPoint(s_ + first_len), polytopes_[0]);
    Polytope(PathPoint(s_ + first_len), PathPoint(s_ + 3.0 * first_len), polytopes_[1]);
    for (int n = 1; n <= N_; ++n) {
      input_.corridor[n - 1] = options_.speed_mps * n * dt_ <= first_len ? polytopes_[0] : polytopes_[1];
      input_.obstacles_W[n - 1].clear();
      if (options_.ball) {
        const double tn = t + n * dt_;
        const Eigen::Vector3d crossing = PathPoint(6.0 * std::floor(s_ / 6.0) + 3.0);
        input_.obstacles_W[n - 1].push_back(crossing + Eigen::Vector3d(0.0, -3.0 + 2.0 * std::fmod(tn, 3.0), 0.2));
      }
    }
    return input_;
  }
  // Perfect tracking: the next state is the command's.
  void Advance(const MpcCommand& c) {
    input_.p_W = c.p_W;
    input_.v_W = c.v_W;
    input_.a_W = c.a_W;
    s_ += options_.speed_mps * options_.tick_s;
  }
  MpcInput& input() { return input_; }

 private:
  // Separating planes from the nearest points of the box around the seed a-b, then the box.
  void Polytope(const Eigen::Vector3d& a, const Eigen::Vector3d& b, std::vector<HalfSpace>& out) {
    out.clear();
    const Eigen::Vector3d lo = a.cwiseMin(b) - Eigen::Vector3d(1.5, 1.5, 1.0);
    const Eigen::Vector3d hi = a.cwiseMax(b) + Eigen::Vector3d(1.5, 1.5, 1.0);
    work_.clear();
    for (const Eigen::Vector3d& p : points_) {
      if ((p.array() >= lo.array()).all() && (p.array() <= hi.array()).all()) work_.push_back(p);
    }
    constexpr double kInflation = 0.3;
    while (!work_.empty() && static_cast<int>(out.size()) < options_.max_planes) {
      std::size_t best = 0;
      double best_d = 1e300;
      for (std::size_t k = 0; k < work_.size(); ++k) {
        const double d = (work_[k] - ClosestOnSegment(a, b, work_[k])).squaredNorm();
        if (d < best_d) {
          best_d = d;
          best = k;
        }
      }
      const Eigen::Vector3d o = work_[best];
      const Eigen::Vector3d n = (o - ClosestOnSegment(a, b, o)).normalized();
      out.push_back({n, n.dot(o) - kInflation});
      std::size_t keep = 0;
      for (std::size_t k = 0; k < work_.size(); ++k) {
        if (n.dot(work_[k]) < n.dot(o) - 1e-9) work_[keep++] = work_[k];
      }
      work_.resize(keep);
    }
    for (int i = 0; i < 3; ++i) {
      out.push_back({Eigen::Vector3d::Unit(i), hi[i]});
      out.push_back({-Eigen::Vector3d::Unit(i), -lo[i]});
    }
  }

  FlightOptions options_;
  int N_;
  double dt_;
  double s_ = 0.0;
  std::vector<Eigen::Vector3d> points_, work_;
  std::vector<HalfSpace> polytopes_[2];
  MpcInput input_;
};

}  // namespace dynfly::control::testing
