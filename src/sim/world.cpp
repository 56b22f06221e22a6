#include "dynfly/sim/world.hpp"

#include <embree3/rtcore.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>

#include "dynfly/core/status.hpp"

namespace dynfly::sim {
namespace {

// What Embree's user-geometry callbacks read: the primitives and (for moving ones) existence.
struct GeometryData {
  const std::vector<Primitive>* prims = nullptr;
  const std::vector<std::uint8_t>* exists = nullptr;  // null: all exist
  std::vector<Eigen::Vector2d> cos_sin_yaw;           // per primitive, precomputed

  void PrepareYaw() {
    cos_sin_yaw.resize(prims->size());
    for (std::size_t i = 0; i < prims->size(); ++i) {
      const double yaw = (*prims)[i].shape.yaw_rad;
      cos_sin_yaw[i] = {std::cos(yaw), std::sin(yaw)};
    }
  }
};

void BoundsCallback(const RTCBoundsFunctionArguments* args) {
  const auto* data = static_cast<const GeometryData*>(args->geometryUserPtr);
  RTCBounds* b = args->bounds_o;
  if (data->exists != nullptr && (*data->exists)[args->primID] == 0) {
    // Lower above upper: Embree leaves the primitive out of the BVH.
    b->lower_x = b->lower_y = b->lower_z = 1.0F;
    b->upper_x = b->upper_y = b->upper_z = -1.0F;
    return;
  }
  const Primitive& p = (*data->prims)[args->primID];
  const Eigen::Vector3d lo = p.AabbMin();
  const Eigen::Vector3d hi = p.AabbMax();
  // Pad by a float ulp-scale margin so that double-precision hits are never culled.
  const float pad = 1e-4F;
  b->lower_x = static_cast<float>(lo.x()) - pad;
  b->lower_y = static_cast<float>(lo.y()) - pad;
  b->lower_z = static_cast<float>(lo.z()) - pad;
  b->upper_x = static_cast<float>(hi.x()) + pad;
  b->upper_y = static_cast<float>(hi.y()) + pad;
  b->upper_z = static_cast<float>(hi.z()) + pad;
}

void IntersectCallback(const RTCIntersectFunctionNArguments* args) {
  const auto* data = static_cast<const GeometryData*>(args->geometryUserPtr);
  if (data->exists != nullptr && (*data->exists)[args->primID] == 0) return;
  const Primitive& prim = (*data->prims)[args->primID];
  RTCRayN* ray = RTCRayHitN_RayN(args->rayhit, args->N);
  RTCHitN* hit = RTCRayHitN_HitN(args->rayhit, args->N);
  for (unsigned i = 0; i < args->N; ++i) {
    if (args->valid[i] == 0) continue;
    const Eigen::Vector3d o(RTCRayN_org_x(ray, args->N, i), RTCRayN_org_y(ray, args->N, i),
                            RTCRayN_org_z(ray, args->N, i));
    const Eigen::Vector3d d(RTCRayN_dir_x(ray, args->N, i), RTCRayN_dir_y(ray, args->N, i),
                            RTCRayN_dir_z(ray, args->N, i));
    const Eigen::Vector2d& cs = data->cos_sin_yaw[args->primID];
    const auto t = prim.Intersect(o, d, RTCRayN_tnear(ray, args->N, i), RTCRayN_tfar(ray, args->N, i), cs.x(), cs.y());
    if (!t) continue;
    RTCRayN_tfar(ray, args->N, i) = static_cast<float>(*t);
    RTCHitN_Ng_x(hit, args->N, i) = 0.0F;
    RTCHitN_Ng_y(hit, args->N, i) = 0.0F;
    RTCHitN_Ng_z(hit, args->N, i) = 1.0F;
    RTCHitN_u(hit, args->N, i) = 0.0F;
    RTCHitN_v(hit, args->N, i) = 0.0F;
    RTCHitN_primID(hit, args->N, i) = args->primID;
    RTCHitN_geomID(hit, args->N, i) = args->geomID;
    RTCHitN_instID(hit, args->N, i, 0) = args->context->instID[0];
  }
}

void OccludedCallback(const RTCOccludedFunctionNArguments* args) {
  const auto* data = static_cast<const GeometryData*>(args->geometryUserPtr);
  if (data->exists != nullptr && (*data->exists)[args->primID] == 0) return;
  const Primitive& prim = (*data->prims)[args->primID];
  for (unsigned i = 0; i < args->N; ++i) {
    if (args->valid[i] == 0) continue;
    const Eigen::Vector3d o(RTCRayN_org_x(args->ray, args->N, i), RTCRayN_org_y(args->ray, args->N, i),
                            RTCRayN_org_z(args->ray, args->N, i));
    const Eigen::Vector3d d(RTCRayN_dir_x(args->ray, args->N, i), RTCRayN_dir_y(args->ray, args->N, i),
                            RTCRayN_dir_z(args->ray, args->N, i));
    if (prim.Intersect(o, d, RTCRayN_tnear(args->ray, args->N, i), RTCRayN_tfar(args->ray, args->N, i))) {
      RTCRayN_tfar(args->ray, args->N, i) = -std::numeric_limits<float>::infinity();
    }
  }
}

}  // namespace

struct World::Embree {
  RTCDevice device = nullptr;
  RTCScene static_scene = nullptr;
  RTCScene moving_scene = nullptr;
  RTCGeometry moving_geometry = nullptr;
  GeometryData static_data;
  GeometryData moving_data;

  ~Embree() {
    if (static_scene != nullptr) rtcReleaseScene(static_scene);
    if (moving_scene != nullptr) rtcReleaseScene(moving_scene);
    if (device != nullptr) rtcReleaseDevice(device);
  }

  static RTCGeometry AddUserGeometry(RTCDevice device, RTCScene scene, std::size_t count, GeometryData* data) {
    RTCGeometry g = rtcNewGeometry(device, RTC_GEOMETRY_TYPE_USER);
    rtcSetGeometryUserPrimitiveCount(g, static_cast<unsigned>(count));
    rtcSetGeometryUserData(g, data);
    rtcSetGeometryBoundsFunction(g, BoundsCallback, data);
    rtcSetGeometryIntersectFunction(g, IntersectCallback);
    rtcSetGeometryOccludedFunction(g, OccludedCallback);
    rtcCommitGeometry(g);
    rtcAttachGeometry(scene, g);
    return g;  // the scene holds a reference too; the caller releases or keeps this one
  }
};

World::World(WorldDescription description)
    : description_(std::move(description)), embree_(std::make_unique<Embree>()) {
  // One build thread: the simulator's speed is measured on one core and stays deterministic.
  embree_->device = rtcNewDevice("threads=1,verbose=0");
  if (embree_->device == nullptr) throw Error("Embree: cannot create a device");

  embree_->static_scene = rtcNewScene(embree_->device);
  rtcSetSceneBuildQuality(embree_->static_scene, RTC_BUILD_QUALITY_HIGH);
  embree_->static_data.prims = &description_.statics;
  embree_->static_data.PrepareYaw();
  if (!description_.statics.empty()) {
    rtcReleaseGeometry(Embree::AddUserGeometry(embree_->device, embree_->static_scene,
                                               description_.statics.size(), &embree_->static_data));
  }
  rtcCommitScene(embree_->static_scene);

  const std::size_t m = description_.moving.size();
  moving_states_.resize(m);
  moving_prims_.resize(m);
  moving_exists_.assign(m, 0);
  in_motion_.assign(m, 0);
  for (std::size_t i = 0; i < m; ++i) moving_prims_[i].shape = description_.moving[i].shape;
  embree_->moving_scene = rtcNewScene(embree_->device);
  rtcSetSceneFlags(embree_->moving_scene, RTC_SCENE_FLAG_DYNAMIC);
  rtcSetSceneBuildQuality(embree_->moving_scene, RTC_BUILD_QUALITY_LOW);
  embree_->moving_data.prims = &moving_prims_;
  embree_->moving_data.exists = &moving_exists_;
  embree_->moving_data.PrepareYaw();
  if (m > 0) {
    embree_->moving_geometry =
        Embree::AddUserGeometry(embree_->device, embree_->moving_scene, m, &embree_->moving_data);
    rtcReleaseGeometry(embree_->moving_geometry);  // the scene keeps it alive
  }
  BuildStaticGrid();
  SetTime(0.0, Eigen::Vector3d::Constant(std::numeric_limits<double>::infinity()));
}

World::~World() = default;

void World::SetTime(double t_s, const Eigen::Vector3d& vehicle_p_W) {
  time_s_ = t_s;
  for (std::size_t i = 0; i < description_.moving.size(); ++i) {
    const MovingObject& obj = description_.moving[i];
    MovingObjectState& st = moving_states_[i];
    if (obj.trigger_distance_m > 0.0 && !st.triggered) {
      const Eigen::Vector3d p0 = Evaluate(obj.motion, 0.0).p_W;
      if (t_s >= obj.appear_time_s && (vehicle_p_W - p0).norm() <= obj.trigger_distance_m) {
        st.triggered = true;
        st.clock0_s = t_s;
      }
    }
    st = MovingStateAt(i, t_s);
    moving_prims_[i].center_W = st.primitive.center_W;
    moving_exists_[i] = st.exists ? 1 : 0;
    in_motion_[i] = st.exists && st.v_W.norm() > kInMotionMps ? 1 : 0;
  }
  // The BVH is refit lazily, at the first cast after a move: the simulator moves the world
  // at every physics step but casts only at sensor batches.
  moving_bvh_stale_ = !description_.moving.empty();
}

MovingObjectState World::MovingStateAt(std::size_t i, double t_s) const {
  const MovingObject& obj = description_.moving[i];
  MovingObjectState st = moving_states_[i];  // keeps the trigger fields
  const bool armed = obj.trigger_distance_m <= 0.0 || (st.triggered && t_s >= st.clock0_s);
  const MotionState ms = Evaluate(obj.motion, t_s - st.clock0_s);
  st.exists = armed && t_s >= obj.appear_time_s && ms.exists;
  st.primitive.shape = obj.shape;
  st.primitive.center_W = ms.p_W;
  st.v_W = st.exists ? ms.v_W : Eigen::Vector3d::Zero();
  return st;
}

std::optional<RayHit> World::Cast(const Eigen::Vector3d& o_W, const Eigen::Vector3d& d_W, double min_range_m,
                                  double max_range_m) const {
  RTCIntersectContext context;
  rtcInitIntersectContext(&context);
  RTCRayHit rh{};
  rh.ray.org_x = static_cast<float>(o_W.x());
  rh.ray.org_y = static_cast<float>(o_W.y());
  rh.ray.org_z = static_cast<float>(o_W.z());
  rh.ray.dir_x = static_cast<float>(d_W.x());
  rh.ray.dir_y = static_cast<float>(d_W.y());
  rh.ray.dir_z = static_cast<float>(d_W.z());
  rh.ray.tnear = static_cast<float>(min_range_m);
  rh.ray.tfar = static_cast<float>(max_range_m);
  rh.ray.mask = 0xFFFFFFFFu;
  rh.hit.geomID = RTC_INVALID_GEOMETRY_ID;
  rh.hit.instID[0] = RTC_INVALID_GEOMETRY_ID;

  if (moving_bvh_stale_) {
    rtcCommitGeometry(embree_->moving_geometry);
    rtcCommitScene(embree_->moving_scene);
    moving_bvh_stale_ = false;
  }
  std::optional<RayHit> best;
  if (!description_.statics.empty()) {
    rtcIntersect1(embree_->static_scene, &context, &rh);
    if (rh.hit.geomID != RTC_INVALID_GEOMETRY_ID) {
      best = RayHit{rh.ray.tfar, StaticId(rh.hit.primID), false};
    }
  }
  if (!description_.moving.empty()) {
    rh.hit.geomID = RTC_INVALID_GEOMETRY_ID;
    rtcIntersect1(embree_->moving_scene, &context, &rh);  // tfar already shortened by a static hit
    if (rh.hit.geomID != RTC_INVALID_GEOMETRY_ID) {
      best = RayHit{rh.ray.tfar, MovingId(rh.hit.primID), in_motion_[rh.hit.primID] != 0};
    }
  }
  if (description_.ground && d_W.z() < 0.0 && o_W.z() > 0.0) {
    const double t = -o_W.z() / d_W.z();
    const double t_max = best ? best->range_m : max_range_m;
    if (t >= min_range_m && t <= t_max) best = RayHit{t, kGroundId, false};
  }
  return best;
}

void World::CastBundle(const Eigen::Vector3d& o_W, const Eigen::Vector3f* d_W, const float* min_range_m,
                       const float* max_range_m, std::size_t n, RayHit* hits, bool coherent) const {
  if (!coherent) {
    for (std::size_t i = 0; i < n; ++i) {
      const auto h = Cast(o_W, d_W[i].cast<double>(), min_range_m[i], max_range_m[i]);
      hits[i] = h ? *h : RayHit{-1.0, kGroundId, false};
    }
    return;
  }
  if (moving_bvh_stale_) {
    rtcCommitGeometry(embree_->moving_geometry);
    rtcCommitScene(embree_->moving_scene);
    moving_bvh_stale_ = false;
  }
  RTCIntersectContext context;
  rtcInitIntersectContext(&context);
  context.flags = RTC_INTERSECT_CONTEXT_FLAG_COHERENT;
  const bool statics = !description_.statics.empty();
  const bool moving = !description_.moving.empty();
  const float ox = static_cast<float>(o_W.x());
  const float oy = static_cast<float>(o_W.y());
  const float oz = static_cast<float>(o_W.z());
  for (std::size_t base = 0; base < n; base += 16) {
    const std::size_t count = std::min<std::size_t>(16, n - base);
    alignas(64) int valid[16];
    alignas(64) RTCRayHit16 rh;
    for (std::size_t k = 0; k < 16; ++k) {
      const std::size_t i = base + std::min(k, count - 1);
      valid[k] = k < count ? -1 : 0;
      rh.ray.org_x[k] = ox;
      rh.ray.org_y[k] = oy;
      rh.ray.org_z[k] = oz;
      rh.ray.dir_x[k] = d_W[i].x();
      rh.ray.dir_y[k] = d_W[i].y();
      rh.ray.dir_z[k] = d_W[i].z();
      rh.ray.tnear[k] = min_range_m[i];
      rh.ray.tfar[k] = max_range_m[i];
      rh.ray.time[k] = 0.0F;
      rh.ray.mask[k] = 0xFFFFFFFFu;
      rh.ray.id[k] = 0;
      rh.ray.flags[k] = 0;
      rh.hit.geomID[k] = RTC_INVALID_GEOMETRY_ID;
      rh.hit.instID[0][k] = RTC_INVALID_GEOMETRY_ID;
    }
    alignas(64) std::uint32_t static_prim[16];
    alignas(64) bool static_hit[16] = {};
    if (statics) {
      rtcIntersect16(valid, embree_->static_scene, &context, &rh);
      for (std::size_t k = 0; k < count; ++k) {
        static_hit[k] = rh.hit.geomID[k] != RTC_INVALID_GEOMETRY_ID;
        static_prim[k] = rh.hit.primID[k];
        rh.hit.geomID[k] = RTC_INVALID_GEOMETRY_ID;
      }
    }
    if (moving) rtcIntersect16(valid, embree_->moving_scene, &context, &rh);
    for (std::size_t k = 0; k < count; ++k) {
      RayHit& h = hits[base + k];
      h.range_m = -1.0;
      if (moving && rh.hit.geomID[k] != RTC_INVALID_GEOMETRY_ID) {
        h = RayHit{rh.ray.tfar[k], MovingId(rh.hit.primID[k]), in_motion_[rh.hit.primID[k]] != 0};
      } else if (static_hit[k]) {
        h = RayHit{rh.ray.tfar[k], StaticId(static_prim[k]), false};
      }
      const float dz = d_W[base + k].z();
      if (description_.ground && dz < 0.0F && o_W.z() > 0.0) {
        const double t = -o_W.z() / dz;
        const double t_max = h.range_m >= 0.0 ? h.range_m : max_range_m[base + k];
        if (t >= min_range_m[base + k] && t <= t_max) h = RayHit{t, kGroundId, false};
      }
    }
  }
}

void World::BuildStaticGrid() {
  const auto& statics = description_.statics;
  if (statics.empty()) return;
  Eigen::Vector2d lo = Eigen::Vector2d::Constant(std::numeric_limits<double>::infinity());
  Eigen::Vector2d hi = -lo;
  for (const Primitive& p : statics) {
    lo = lo.cwiseMin(p.AabbMin().head<2>());
    hi = hi.cwiseMax(p.AabbMax().head<2>());
    max_static_half_extent_m_ = std::max(max_static_half_extent_m_, p.shape.HalfExtent().head<2>().maxCoeff());
  }
  // Cells of 2 m, coarser if the region is so large that the grid would pass a million cells.
  const Eigen::Vector2d extent = (hi - lo).cwiseMax(1e-6);
  grid_cell_m_ = std::max(2.0, std::sqrt(extent.x() * extent.y() / 1e6));
  grid_min_ = lo;
  grid_nx_ = static_cast<int>(std::floor(extent.x() / grid_cell_m_)) + 1;
  grid_ny_ = static_cast<int>(std::floor(extent.y() / grid_cell_m_)) + 1;
  const auto cell_range = [&](const Primitive& p, int& x0, int& x1, int& y0, int& y1) {
    x0 = static_cast<int>(std::floor((p.AabbMin().x() - lo.x()) / grid_cell_m_));
    x1 = static_cast<int>(std::floor((p.AabbMax().x() - lo.x()) / grid_cell_m_));
    y0 = static_cast<int>(std::floor((p.AabbMin().y() - lo.y()) / grid_cell_m_));
    y1 = static_cast<int>(std::floor((p.AabbMax().y() - lo.y()) / grid_cell_m_));
    x0 = std::clamp(x0, 0, grid_nx_ - 1);
    x1 = std::clamp(x1, 0, grid_nx_ - 1);
    y0 = std::clamp(y0, 0, grid_ny_ - 1);
    y1 = std::clamp(y1, 0, grid_ny_ - 1);
  };
  grid_start_.assign(static_cast<std::size_t>(grid_nx_) * grid_ny_ + 1, 0);
  for (const Primitive& p : statics) {
    int x0 = 0, x1 = 0, y0 = 0, y1 = 0;
    cell_range(p, x0, x1, y0, y1);
    for (int y = y0; y <= y1; ++y)
      for (int x = x0; x <= x1; ++x) ++grid_start_[static_cast<std::size_t>(y) * grid_nx_ + x + 1];
  }
  for (std::size_t c = 1; c < grid_start_.size(); ++c) grid_start_[c] += grid_start_[c - 1];
  grid_items_.resize(grid_start_.back());
  std::vector<std::uint32_t> fill(grid_start_.begin(), grid_start_.end() - 1);
  for (std::size_t i = 0; i < statics.size(); ++i) {
    int x0 = 0, x1 = 0, y0 = 0, y1 = 0;
    cell_range(statics[i], x0, x1, y0, y1);
    for (int y = y0; y <= y1; ++y)
      for (int x = x0; x <= x1; ++x)
        grid_items_[fill[static_cast<std::size_t>(y) * grid_nx_ + x]++] = static_cast<std::uint32_t>(i);
  }
}

double World::StaticDistance(const Eigen::Vector3d& p_W, std::uint32_t& id) const {
  double best = kClearanceCapM;
  if (description_.ground && p_W.z() < best) {
    best = p_W.z();
    id = kGroundId;
  }
  if (grid_nx_ == 0) return best;
  // Every primitive whose surface is within `best` of p has an AABB within `best` of p in xy.
  const double r = std::max(best, 0.0);
  const int x0 = std::max(0, static_cast<int>(std::floor((p_W.x() - r - grid_min_.x()) / grid_cell_m_)));
  const int x1 = std::min(grid_nx_ - 1, static_cast<int>(std::floor((p_W.x() + r - grid_min_.x()) / grid_cell_m_)));
  const int y0 = std::max(0, static_cast<int>(std::floor((p_W.y() - r - grid_min_.y()) / grid_cell_m_)));
  const int y1 = std::min(grid_ny_ - 1, static_cast<int>(std::floor((p_W.y() + r - grid_min_.y()) / grid_cell_m_)));
  for (int y = y0; y <= y1; ++y) {
    for (int x = x0; x <= x1; ++x) {
      const std::size_t c = static_cast<std::size_t>(y) * grid_nx_ + x;
      for (std::uint32_t k = grid_start_[c]; k < grid_start_[c + 1]; ++k) {
        const std::uint32_t i = grid_items_[k];
        const double d = description_.statics[i].SignedDistance(p_W);
        if (d < best) {
          best = d;
          id = StaticId(i);
        }
      }
    }
  }
  return best;
}

Clearance World::ClearanceAt(const Eigen::Vector3d& p_W) const {
  Clearance c;
  c.static_m = StaticDistance(p_W, c.static_id);
  c.moving_m = kClearanceCapM;
  for (std::size_t i = 0; i < moving_states_.size(); ++i) {
    if (!moving_states_[i].exists) continue;
    const double d = moving_states_[i].primitive.SignedDistance(p_W);
    if (d < c.moving_m) {
      c.moving_m = d;
      c.moving_id = MovingId(i);
    }
  }
  return c;
}

bool World::InStatic(const Eigen::Vector3d& p_W, double margin_m) const {
  std::uint32_t id = 0;
  return StaticDistance(p_W, id) < margin_m;
}

}  // namespace dynfly::sim
