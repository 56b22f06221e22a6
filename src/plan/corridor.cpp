#include "dynfly/plan/corridor.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

#include "dynfly/core/time.hpp"

namespace dynfly::plan {
namespace {

// A unit vector perpendicular to the unit vector e.
Eigen::Vector3d AnyPerpendicular(const Eigen::Vector3d& e) {
  const Eigen::Vector3d t = std::abs(e.x()) < 0.9 ? Eigen::Vector3d::UnitX() : Eigen::Vector3d::UnitY();
  return e.cross(t).normalized();
}

}  // namespace

const char* ToString(PolytopeStatus s) {
  switch (s) {
    case PolytopeStatus::kOk: return "ok";
    case PolytopeStatus::kRobotRelaxed: return "robot_relaxed";
    case PolytopeStatus::kSeedRelaxed: return "seed_relaxed";
    case PolytopeStatus::kInvalidInput: return "invalid_input";
  }
  return "unknown";
}

double Polytope::MaxViolation(const Eigen::Vector3d& x) const {
  double worst = -std::numeric_limits<double>::infinity();
  for (const HalfSpace& h : planes) worst = std::max(worst, h.SignedDistance(x));
  return worst;
}

Status CorridorOptions::Validate() const {
  Status s = check::First({check::InRange("inflation_m", inflation_m, 0.0, 10.0), check::InRange("box_margin_m", box_margin_m, 0.01, 100.0),
                           check::Finite("bounds_min_m", bounds_min_m), check::Finite("bounds_max_m", bounds_max_m),
                           check::InRange("horizon_length_m", horizon_length_m, 0.0, 1000.0),
                           check::InRange("min_axis_m", min_axis_m, 1e-6, 1.0)});
  if (!s.ok()) return s;
  if (!(bounds_max_m.array() > bounds_min_m.array()).all()) {
    return Status::Invalid("bounds_max_m " + FormatFieldValue(bounds_max_m) + " must be > bounds_min_m " +
                           FormatFieldValue(bounds_min_m) + " on every axis");
  }
  return Status::Ok();
}

CorridorBuilder::CorridorBuilder(const CorridorOptions& options) : options_(options) {
  options_.Validate().ThrowIfError("CorridorOptions");
}

PolytopeStatus CorridorBuilder::Build(const Eigen::Vector3d& a, const Eigen::Vector3d& b,
                                      const std::vector<Eigen::Vector3d>& points, const Eigen::Vector3d* keep_inside,
                                      Polytope& out) {
  out.planes.clear();
  out.obstacle_planes = 0;
  if (!a.allFinite() || !b.allFinite() || (keep_inside && !keep_inside->allFinite())) return PolytopeStatus::kInvalidInput;

  // Bounding box around the seed, clipped to the flying box but never cutting the seed.
  Eigen::Vector3d lo = a.cwiseMin(b).array() - options_.box_margin_m;
  Eigen::Vector3d hi = a.cwiseMax(b).array() + options_.box_margin_m;
  lo = lo.cwiseMax(options_.bounds_min_m).cwiseMin(a.cwiseMin(b) - Eigen::Vector3d::Constant(options_.min_axis_m));
  hi = hi.cwiseMin(options_.bounds_max_m).cwiseMax(a.cwiseMax(b) + Eigen::Vector3d::Constant(options_.min_axis_m));
  const double r_max = (hi - lo).norm();

  // 1. The seed ellipsoid: frame R = [e1 e2 e3], semi-axes (a1, r2, r3).
  const Eigen::Vector3d c = 0.5 * (a + b);
  const double len = (b - a).norm();
  const double floor_axis = options_.min_axis_m;
  Eigen::Matrix3d R;
  Eigen::Vector3d axes;
  // Points within d_rad of the box count too: a point just outside it would otherwise be
  // closer than d_rad to the corridor.
  const Eigen::Vector3d lo_near = lo.array() - options_.inflation_m, hi_near = hi.array() + options_.inflation_m;
  const auto near_box = [&](const Eigen::Vector3d& p) {
    return (p.array() >= lo_near.array()).all() && (p.array() <= hi_near.array()).all();
  };
  if (len < floor_axis) {
    // A point seed: the ball to the nearest point.
    double r2 = r_max * r_max;
    for (const Eigen::Vector3d& p : points) {
      if (near_box(p)) r2 = std::min(r2, (p - c).squaredNorm());
    }
    R.setIdentity();
    axes.setConstant(std::max(std::sqrt(r2), floor_axis));
  } else {
    const Eigen::Vector3d e1 = (b - a) / len;
    const double a1 = 0.5 * len;
    const double inv_a1_sq = 1.0 / (a1 * a1);
    // First minor axis: the widest circular ellipsoid with no point inside.
    double r2_sq = r_max * r_max;
    Eigen::Vector3d nearest_radial = Eigen::Vector3d::Zero();
    for (const Eigen::Vector3d& p : points) {
      if (!near_box(p)) continue;
      const Eigen::Vector3d d = p - c;
      const double x = e1.dot(d);
      const double k = 1.0 - x * x * inv_a1_sq;
      if (k <= 0.0) continue;
      const Eigen::Vector3d radial = d - x * e1;
      const double cand = radial.squaredNorm() / k;
      if (cand < r2_sq) {
        r2_sq = cand;
        nearest_radial = radial;
      }
    }
    const Eigen::Vector3d e2 = nearest_radial.norm() > 1e-12 ? Eigen::Vector3d(nearest_radial.normalized()) : AnyPerpendicular(e1);
    const Eigen::Vector3d e3 = e1.cross(e2);
    const double r2 = std::max(std::sqrt(r2_sq), floor_axis);
    const double inv_r2_sq = 1.0 / (r2 * r2);
    // Second minor axis: grown along e3 until a point touches.
    double r3_sq = r_max * r_max;
    for (const Eigen::Vector3d& p : points) {
      if (!near_box(p)) continue;
      const Eigen::Vector3d d = p - c;
      const double x = e1.dot(d), y = e2.dot(d), z = e3.dot(d);
      const double k = 1.0 - x * x * inv_a1_sq - y * y * inv_r2_sq;
      if (k <= 0.0) continue;
      r3_sq = std::min(r3_sq, z * z / k);
    }
    R.col(0) = e1;
    R.col(1) = e2;
    R.col(2) = e3;
    axes = Eigen::Vector3d(a1, r2, std::max(std::sqrt(r3_sq), r2));
  }

  // 2. Normalized coordinates of the points near the box, then the greedy planes.
  qx_.clear();
  qy_.clear();
  qz_.clear();
  qn_.clear();
  const Eigen::Matrix3d M = axes.cwiseInverse().asDiagonal() * R.transpose();  // x -> D^-1 R^T x
  const Eigen::Matrix3d M_inv = R * axes.asDiagonal();                          // q -> R D q
  for (const Eigen::Vector3d& p : points) {
    if (!near_box(p)) continue;
    const Eigen::Vector3d q = M * (p - c);
    qx_.push_back(static_cast<float>(q.x()));
    qy_.push_back(static_cast<float>(q.y()));
    qz_.push_back(static_cast<float>(q.z()));
    qn_.push_back(static_cast<float>(q.squaredNorm()));
  }
  std::size_t active = qx_.size();
  std::size_t best = 0;
  for (std::size_t i = 1; i < active; ++i)
    if (qn_[i] < qn_[best]) best = i;
  const double infl = options_.inflation_m;
  PolytopeStatus status = PolytopeStatus::kOk;
  while (active > 0) {
    const Eigen::Vector3d q_star(qx_[best], qy_[best], qz_[best]);
    const Eigen::Vector3d p = c + M_inv * q_star;
    // The tangent plane at q* of the ball of radius |q*|, in the world: n . x <= n . p.
    HalfSpace h;
    h.n = (M.transpose() * q_star).normalized();
    h.d = h.n.dot(p) - infl;
    if (std::max(h.n.dot(a), h.n.dot(b)) > h.d) {
      // Shrunk, it would cut the seed: take the plane facing p from its nearest seed point s,
      // which keeps the whole segment inside whenever |p - s| >= d_rad.
      const Eigen::Vector3d ab = b - a;
      const double t = len > 0.0 ? std::clamp((p - a).dot(ab) / (len * len), 0.0, 1.0) : 0.0;
      const Eigen::Vector3d away = p - (a + t * ab);
      if (away.norm() >= infl && away.norm() > 1e-9) {
        h.n = away.normalized();
        h.d = h.n.dot(p) - infl;
      } else {
        h.d = std::max(h.n.dot(a), h.n.dot(b));  // closer than d_rad to the seed: through the seed
        status = PolytopeStatus::kSeedRelaxed;
      }
    }
    out.planes.push_back(h);
    // Drop the points on or beyond the unshrunk plane n . x >= n . p (so each ends at least
    // d_rad outside the shrunk one), in normalized coordinates: (D R^T n) . q >= n . p - n . c.
    const Eigen::Vector3d u = M_inv.transpose() * h.n;
    const float ux = static_cast<float>(u.x()), uy = static_cast<float>(u.y()), uz = static_cast<float>(u.z());
    const float offset = static_cast<float>(h.n.dot(p) - h.n.dot(c) - 1e-7 * (1.0 + u.norm()));
    std::size_t w = 0;
    std::size_t next = 0;
    float next_n = std::numeric_limits<float>::infinity();
    for (std::size_t i = 0; i < active; ++i) {
      if (i == best || ux * qx_[i] + uy * qy_[i] + uz * qz_[i] >= offset) continue;
      qx_[w] = qx_[i];
      qy_[w] = qy_[i];
      qz_[w] = qz_[i];
      qn_[w] = qn_[i];
      if (qn_[w] < next_n) {
        next_n = qn_[w];
        next = w;
      }
      ++w;
    }
    active = w;
    best = next;
  }
  out.obstacle_planes = static_cast<int>(out.planes.size());

  // 3. The box.
  for (int k = 0; k < 3; ++k) {
    HalfSpace up, down;
    up.n = Eigen::Vector3d::Unit(k);
    up.d = hi[k];
    down.n = -Eigen::Vector3d::Unit(k);
    down.d = -lo[k];
    out.planes.push_back(up);
    out.planes.push_back(down);
  }

  // 4. Keep the robot inside (it is, when it is on the seed and d_rad clear of every point).
  if (keep_inside) {
    for (HalfSpace& h : out.planes) {
      const double excess = h.SignedDistance(*keep_inside);
      if (excess > 0.0) {
        h.d += excess;
        status = PolytopeStatus::kRobotRelaxed;
      }
    }
  }
  return status;
}

void CorridorBuilder::BuildAlongPath(const map::OccupancyMap& map, const Path& path, const Eigen::Vector3d& p_W, Corridor& out) {
  SteadyTimer timer;
  out.count = 0;
  out.contains_robot = false;
  out.obstacle_points = 0;
  out.status[0] = out.status[1] = PolytopeStatus::kInvalidInput;
  if (!p_W.allFinite()) {
    out.time_ms = timer.ElapsedMs();
    return;
  }
  // Seeds: robot -> nearest path point, then that point -> farthest visible point within the horizon.
  const PathProjection proj = ProjectOntoPath(path, p_W);
  const Eigen::Vector3d near = path.empty() ? p_W : proj.p_W;
  Eigen::Vector3d far = near;
  if (path.size() >= 2) {
    const double res = map.options().resolution_m;
    const map::UnknownIs unknown = options_.unknown_is_free ? map::UnknownIs::kFree : map::UnknownIs::kOccupied;
    for (double s = proj.s_m + options_.horizon_length_m; s > proj.s_m + res; s -= res) {
      const Eigen::Vector3d q = PointAtArc(path, s);
      if (map.StaticLineOfSight(near, q, unknown)) {
        far = q;
        break;
      }
    }
  }
  out.seed_a[0] = p_W;
  out.seed_b[0] = near;
  out.seed_a[1] = near;
  out.seed_b[1] = far;
  const int count = (far - near).norm() > map.options().resolution_m ? 2 : 1;

  // The static points of the union of the boxes, gathered once.
  Eigen::Vector3d lo = p_W.cwiseMin(near).cwiseMin(far).array() - options_.box_margin_m;
  Eigen::Vector3d hi = p_W.cwiseMax(near).cwiseMax(far).array() + options_.box_margin_m;
  map.StaticOccupiedPoints(lo, hi, points_);
  out.obstacle_points = static_cast<int>(points_.size());
  out.status[0] = Build(p_W, near, points_, &p_W, out.polytopes[0]);
  if (count == 2) out.status[1] = Build(near, far, points_, nullptr, out.polytopes[1]);
  out.count = count;
  out.contains_robot = out.polytopes[0].Contains(p_W, 1e-9);
  out.time_ms = timer.ElapsedMs();
}

void Corridor::AssignSteps(const Path& refs, std::vector<int>& index) const {
  index.assign(refs.size(), 0);
  bool second = false;
  for (std::size_t i = 0; i < refs.size(); ++i) {
    if (count == 2 && !second && !polytopes[0].Contains(refs[i], 1e-9)) second = true;
    index[i] = second ? 1 : 0;
  }
}

}  // namespace dynfly::plan
