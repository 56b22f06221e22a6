// Sensor models (spec 10): a pinhole depth camera, the Livox Mid-360 and a spinning
// multi-line LiDAR, ray-cast against the World.
//
// A sensor emits rays in batches; every batch is cast from the vehicle's true pose at the
// batch time with the world moved to that time (so fast motion skews a LiDAR frame as on a
// real sensor). A frame is returned in the sensor frame S at the frame stamp (the time of its
// first batch), de-skewed with the true motion as a perfect LIO would do, each point carrying
// its capture time offset. Cost: O(rays * log(primitives)) per frame.
//
// Frames: S is FLU with x along the camera's optical axis / the LiDAR's forward direction.
#pragma once

#include <cstdint>
#include <memory>
#include <random>
#include <string>
#include <vector>

#include "dynfly/core/options.hpp"
#include "dynfly/core/point_cloud.hpp"
#include "dynfly/sim/world.hpp"

namespace dynfly::sim {

enum class SensorType : std::uint8_t { kDepthCamera = 0, kMid360 = 1, kSpinningLidar = 2 };

struct SensorOptions {
  std::string type = "depth_camera";  // depth_camera | mid360 | spinning_lidar
  double rate_hz = 30.0;              // frame rate; spec 10 (camera 30 Hz, LiDARs 10 Hz)
  double min_range_m = 0.3;           // returns closer than this are dropped
  double max_range_m = 10.0;          // returns farther than this are dropped (no point)
  // Depth camera (RealSense D435 class; spec 10).
  int width_px = 160;
  int height_px = 120;
  double hfov_deg = 87.0;
  double vfov_deg = 58.0;
  double depth_noise_per_m = 0.001;   // depth noise sigma = this * depth^2 [1/m]; D435 class
  // LiDARs.
  double points_per_s = 200000.0;     // Mid-360 point rate; spec 10
  double elevation_min_deg = -7.0;    // Mid-360 vertical field of view; spec 10
  double elevation_max_deg = 52.0;
  int lines = 32;                     // spinning LiDAR channels
  double azimuth_res_deg = 0.2;       // spinning LiDAR column spacing
  double range_noise_m = 0.02;        // Gaussian range sigma; Livox data sheet class
  double batch_dt_s = 0.001;          // LiDAR rays of one batch share a pose and world time
  // Extrinsic T_BS: sensor pose in the body frame (spec 10: forward, level, a few cm up).
  Eigen::Vector3d extrinsic_xyz_m = Eigen::Vector3d(0.1, 0.0, 0.05);
  Eigen::Vector3d extrinsic_rpy_deg = Eigen::Vector3d::Zero();

  // The defaults of one sensor type (the values above are the depth camera's).
  static SensorOptions Preset(const std::string& type);
  SensorType Type() const;
  int RaysPerFrame() const;

  template <class Self, class V>
  static void VisitFields(Self& s, V& v) {
    v("type", s.type, "-", "depth_camera, mid360 or spinning_lidar; selects the other defaults");
    v("rate_hz", s.rate_hz, "Hz", "frame rate");
    v("min_range_m", s.min_range_m, "m", "returns closer than this are dropped");
    v("max_range_m", s.max_range_m, "m", "returns farther than this are dropped");
    v("width_px", s.width_px, "px", "depth camera image width");
    v("height_px", s.height_px, "px", "depth camera image height");
    v("hfov_deg", s.hfov_deg, "deg", "depth camera horizontal field of view");
    v("vfov_deg", s.vfov_deg, "deg", "depth camera vertical field of view");
    v("depth_noise_per_m", s.depth_noise_per_m, "1/m", "depth camera noise sigma = k * depth^2");
    v("points_per_s", s.points_per_s, "1/s", "Mid-360 point rate");
    v("elevation_min_deg", s.elevation_min_deg, "deg", "LiDAR lowest elevation");
    v("elevation_max_deg", s.elevation_max_deg, "deg", "LiDAR highest elevation");
    v("lines", s.lines, "-", "spinning LiDAR channel count");
    v("azimuth_res_deg", s.azimuth_res_deg, "deg", "spinning LiDAR column spacing");
    v("range_noise_m", s.range_noise_m, "m", "LiDAR Gaussian range noise sigma");
    v("batch_dt_s", s.batch_dt_s, "s", "LiDAR rays of one batch share a pose and a world time");
    v("extrinsic_xyz_m", s.extrinsic_xyz_m, "m", "sensor position in the body frame");
    v("extrinsic_rpy_deg", s.extrinsic_rpy_deg, "deg", "sensor roll, pitch, yaw in the body frame");
  }
  Status Validate() const;
};

// One sensor frame: points in S at the frame stamp, the true sensor pose then, ground truth.
struct SensorFrame {
  std::uint64_t index = 0;
  PointCloud cloud;                // stamp_s = frame time; points in S
  Pose T_WS;                       // true sensor pose at the stamp
  std::vector<PointTruth> truth;   // one per point; scoring only
  std::uint64_t rays_cast = 0;
};

class Sensor {
 public:
  Sensor(const SensorOptions& options, std::uint64_t seed);
  ~Sensor();
  Sensor(Sensor&&) noexcept;
  Sensor& operator=(Sensor&&) noexcept;

  const SensorOptions& options() const { return options_; }
  const Pose& T_BS() const { return T_BS_; }
  // Simulated time of the next ray batch [s].
  double NextBatchTimeS() const;
  // Casts the next batch from body pose T_WB against `world` (already moved to the batch time).
  // Returns true when this batch completed a frame; TakeFrame() then hands it over.
  bool CastNextBatch(const Pose& T_WB, const World& world);
  SensorFrame TakeFrame();

  // Unit ray directions in S of the batch with index `batch` (deterministic in the index):
  // exposed so that the scan pattern can be tested without a world.
  void BatchDirections(std::uint64_t batch, std::vector<Eigen::Vector3d>& dirs_S) const;
  int BatchesPerFrame() const { return batches_per_frame_; }

 private:
  SensorOptions options_;
  SensorType type_;
  Pose T_BS_;
  int batches_per_frame_ = 1;
  std::uint64_t batch_ = 0;     // global index of the next batch
  std::mt19937_64 rng_;
  std::vector<Eigen::Vector3d> camera_dirs_S_;  // depth camera: one per pixel
  std::vector<Eigen::Vector3d> scratch_dirs_;
  // Per-batch buffers for World::CastBundle, sized once.
  std::vector<Eigen::Vector3f> dirs_W_;
  std::vector<float> min_range_;
  std::vector<float> max_range_;
  std::vector<RayHit> hits_;
  SensorFrame frame_;
  bool frame_ready_ = false;
};

}  // namespace dynfly::sim
