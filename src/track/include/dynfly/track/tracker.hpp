// Multi-object tracking and prediction of the dynamic points (spec 20 section 2).
//
// Per frame: the dynamic points (world frame) are thinned to one representative (the mean)
// per voxel of voxel_m, so that a near object's thousands of returns cost no more than its
// shape needs -> DBSCAN over the representatives -> one axis-aligned cuboid per
// cluster (over all its points: center = mean; half size per axis = farthest distance from
// the center along that axis) -> optimal assignment to the tracks' predicted cuboids with the
// Hungarian method (cost = |center error| + size_weight * |size error|, gated) -> track life
// (birth from an unmatched cluster, confirmed after confirm_detections detections, coasting,
// removal after max_coast_s without detection) -> per-axis polynomial fit of the recent
// centers (a window of at most fit_window_s, weighted towards recent samples):
//   fit a quadratic per axis; if the vertical quadratic coefficient is within
//   free_fall_tolerance_mps2 / 2 of -g/2, the track is in free fall and its vertical motion
//   is refit with the coefficient fixed at exactly -g/2 (the horizontal axes linear);
//   otherwise it moves at constant velocity and every axis is refit linearly.
//   On a history shorter than min_free_fall_span_s (too short for the quadratic test: right
//   after a release or a restart) the vertical speed decides instead: a track rising or
//   falling at free_fall_prior_vz_mps or faster is taken as in free fall (people, cars and
//   reciprocating objects move level; a thrown ball rises at several m/s), if every step
//   between consecutive samples rises or falls the same way at free_fall_prior_step_fraction
//   of that speed or more (one displaced center is not a fall).
//   A constant-velocity fit is pulled to level motion by a ridge term level_prior_s2 on its
//   vertical speed. For samples weighted alike on every axis the speed is shrunk by
//   S / (S + level_prior_s2), S = sum of w_k (tau_k - mean tau)^2 over its samples (at 30 Hz
//   about 0.0005 s^2 for two samples, 0.07-0.09 s^2 for 0.3 s and 2.6 s^2 for 2 s of
//   history: at 0.3 a vertical speed counts after about a second; longer for cut samples,
//   whose weights are smaller, and a cut sample's tilted weight matrix couples the ridge into
//   the other axes too). Right after a birth or a restart, two partly seen centers 1/30 s
//   apart would otherwise give an object moving level a vertical speed of several m/s. The
//   cost: an object climbing or sinking at constant speed is predicted too level for its
//   first second (the free-fall decision uses the fit without the ridge, and its steps).
// Depth completion (when the caller gives the sensor origin): a sensor sees only the near side
// of an object, so the mean of its points sits in front of its center (by r/2 for a sphere).
// With view direction d from the origin to the cluster, the center is placed at the nearest
// depth plus the cluster's lateral half width (capped by max_depth_completion_m) along d,
// at the mean lateral position; half sizes are then measured from that center. For a sphere
// this recovers the true center.
// Cut clusters (given the sensor's view): a cluster cut by the border of the view, or beside
// which a static point of the frame lies nearer (an object coming out from behind a box), is
// completed along the cut axes of its own view frame from the visible edge opposite the cut
// and the track's size, placed again at every fit from the size then (so a growing size leaves
// the velocity to the edge's motion); every detection's extent raises the track's size to it.
// A measurement farther than maneuver_threshold_m from the prediction (a reversal, a bounce)
// restarts the fit from it (and maneuver_keep older centers), so a turn is forgotten in a
// few frames; a track with a single sample has no velocity yet and is never restarted. The
// distance is sqrt(e^T W e) with W the sample's weight matrix: a cut cluster (weight
// truncated_weight on the axes it cannot tell, on all three when it was not completed)
// needs a jump of maneuver_threshold_m / sqrt(truncated_weight) along those axes.
// Cost per frame: O(n log n) clustering for n points, O(s x D) occlusion tests for s static
// points, O((T + D)^3) assignment for T tracks and D detections, O(window) fitting per track.
#pragma once

#include <cstdint>
#include <deque>
#include <vector>

#include "dynfly/core/field_of_view.hpp"
#include "dynfly/core/geometry.hpp"
#include "dynfly/core/obstacle.hpp"
#include "dynfly/core/options.hpp"
#include "dynfly/track/dbscan.hpp"
#include "dynfly/track/hungarian.hpp"

namespace dynfly::track {

struct TrackerOptions {
  double voxel_m = 0.2;                   // thinning voxel before clustering; our choice (measured: 0.15 costs 1.15x, same scores)
  double cluster_eps_m = 0.35;            // DBSCAN radius; our choice: 2-3x a depth pixel's footprint at 5 m
  int cluster_min_points = 3;             // DBSCAN core count in voxels (itself included); our choice
  int min_cluster_points = 8;             // smaller clusters are not detections; our choice
  double gate_m = 1.5;                    // assignment gate on the cost; 6 m/s objects move 0.6 m in 0.1 s
  double reacquire_gate_m = 1.5;          // a lost confirmed track takes a new cluster this near its last measurement (0: off); our choice
  double reacquire_speed_mps = 3.0;       // ... plus this times the time it has been unseen; our choice
  double size_weight = 0.5;               // weight of the size error in the cost; our choice
  int confirm_detections = 3;             // spec 20: predicts only after 3 detections
  double max_coast_s = 1.0;               // spec 20: removed after 1.0 s without detection
  double fit_window_s = 2.0;              // spec 20: at most the last 2 s
  double fit_time_constant_s = 0.5;       // recency weight exp(-age / this) in the fit; 0: equal; our choice
  double free_fall_tolerance_mps2 = 3.0;  // |2 c2_z + g| below this: free fall; our choice
  double min_free_fall_span_s = 0.2;      // the quadratic test needs this much history; our choice
  double free_fall_prior_vz_mps = 2.0;    // shorter history: |v_z| at least this is free fall (0: off); our choice
  int free_fall_prior_samples = 3;        // samples the vertical-speed prior needs; our choice
  double free_fall_prior_step_fraction = 0.5;  // ... and every step this share of that speed; our choice
  double level_prior_s2 = 0.3;            // ridge pulling a constant-velocity vz to 0; ours (docs/track.md)
  double maneuver_threshold_m = 0.35;     // innovation that restarts the fit; our choice
  int maneuver_keep = 0;                  // older centers kept when the fit restarts (0: only the new one)
  double size_smoothing = 0.3;            // weight of a new size in the running size; our choice
  bool complete_depth = true;             // depth completion when the sensor origin is given
  double max_depth_completion_m = 0.5;    // cap of the assumed hidden depth; our choice (a person, a ball)
  double truncation_margin_deg = 1.0;     // a cluster this close to the view's border is cut by it; our choice (2 depth pixels)
  double truncated_weight = 0.05;         // fit weight of a cut cluster's center; our choice
  int min_full_views = 0;                 // uncut views before cut ones are completed; ours, measured (docs/track.md)
  double occlusion_margin_deg =
      1.0;  // a nearer static point this close beside a cluster cuts it; 0: off; ours (docs/track.md)
  double occlusion_depth_m = 0.2;  // ... lying this much nearer than the cluster; ours (docs/track.md)

  template <class Self, class V>
  static void VisitFields(Self& s, V& v) {
    v("voxel_m", s.voxel_m, "m", "points are thinned to one per voxel of this size before clustering");
    v("cluster_eps_m", s.cluster_eps_m, "m", "DBSCAN neighbourhood radius");
    v("cluster_min_points", s.cluster_min_points, "-", "DBSCAN core count in voxels, the voxel itself included");
    v("min_cluster_points", s.min_cluster_points, "-", "clusters with fewer points are dropped");
    v("gate_m", s.gate_m, "m", "association gate on the cost");
    v("reacquire_gate_m", s.reacquire_gate_m, "m",
      "an unmatched confirmed track takes an unmatched cluster this near its last measurement, restarting its fit; 0 disables");
    v("reacquire_speed_mps", s.reacquire_speed_mps, "m/s", "growth of the reacquisition gate with the time the track has been unseen");
    v("size_weight", s.size_weight, "-", "weight of the size error in the association cost");
    v("confirm_detections", s.confirm_detections, "-", "detections before a track is confirmed and predicts");
    v("max_coast_s", s.max_coast_s, "s", "a track without detection for longer is removed");
    v("fit_window_s", s.fit_window_s, "s", "history used by the polynomial fit");
    v("fit_time_constant_s", s.fit_time_constant_s, "s", "recency weight exp(-age / this) of the fit; 0 weighs all equally");
    v("free_fall_tolerance_mps2", s.free_fall_tolerance_mps2, "m/s^2", "free fall when |2 c2_z + g| is below this");
    v("min_free_fall_span_s", s.min_free_fall_span_s, "s", "history span needed for the free-fall test");
    v("free_fall_prior_vz_mps", s.free_fall_prior_vz_mps, "m/s",
      "on a shorter history, a track rising or falling at least this fast is in free fall; 0 disables");
    v("free_fall_prior_samples", s.free_fall_prior_samples, "-", "samples the vertical-speed prior needs");
    v("free_fall_prior_step_fraction", s.free_fall_prior_step_fraction, "-",
      "the prior also needs every step between consecutive samples to rise or fall, the fit's way, at least this "
      "share of free_fall_prior_vz_mps (one displaced center does not make a fall); 0: the fit's speed alone");
    v("level_prior_s2", s.level_prior_s2, "s^2",
      "ridge weight of level motion in a constant-velocity fit: its vertical speed is shrunk by S / (S + this), S the "
      "fit's weighted spread of sample times sum w (tau - mean tau)^2; 0 disables");
    v("maneuver_threshold_m", s.maneuver_threshold_m, "m", "innovation that restarts the fit");
    v("maneuver_keep", s.maneuver_keep, "-", "older centers kept when the fit restarts");
    v("size_smoothing", s.size_smoothing, "-", "weight of a new measurement in the running size");
    v("complete_depth", s.complete_depth, "-", "place centers behind the visible surface when the sensor origin is known");
    v("max_depth_completion_m", s.max_depth_completion_m, "m", "cap of the hidden depth assumed by depth completion");
    v("truncation_margin_deg", s.truncation_margin_deg, "deg",
      "with the sensor's view given, a cluster with a point this close to its border is cut by it");
    v("truncated_weight", s.truncated_weight, "-",
      "fit weight of a cut cluster's center along the axes it cannot tell (1: as any other)");
    v("min_full_views", s.min_full_views, "-",
      "uncut detections of a track before the center of a cut one is completed from the track's size");
    v("occlusion_margin_deg", s.occlusion_margin_deg, "deg",
      "with the frame's static points given, a nearer static point this close beside a cluster cuts it on that side; 0 "
      "disables");
    v("occlusion_depth_m", s.occlusion_depth_m, "m",
      "such a static point lies at least this much nearer than the cluster's nearest point");
  }
  Status Validate() const;
};

// One cluster of the current frame.
struct Detection {
  Cuboid box;
  int points = 0;
  unsigned borders = 0;  // the sides it is cut on, in its view frame V (ViewBorderTest bits +-Y, +-Z, kBehind)
  // Its view frame V (with a view): x along the ray from the sensor to its center, z the
  // sensor's up made square to x; and the extent of its points in V.
  Eigen::Matrix3d R_WV = Eigen::Matrix3d::Identity();
  Eigen::Vector3d lo_V = Eigen::Vector3d::Zero(), hi_V = Eigen::Vector3d::Zero();
  Eigen::Vector3d lo_W = Eigen::Vector3d::Zero(), hi_W = Eigen::Vector3d::Zero();  // extent of its points in W
  // Cut (by the border of the view or a nearer static surface): its center and size are
  // biased towards the visible part.
  bool truncated() const { return borders != 0; }
};

// Where the sensor looked in a frame (optional input of Update).
struct SensorView {
  Pose T_WS;
  FieldOfView fov;
  // The frame's static points in W (optional): a nearer static surface beside a cluster cuts it
  // as the view's border does (an object coming out from behind a box).
  const std::vector<Eigen::Vector3f>* static_points_W = nullptr;
};

struct TrackerStats {
  std::size_t points = 0;
  std::size_t clusters = 0;
  std::size_t detections = 0;
  std::size_t matched = 0;
  std::size_t reacquired = 0;  // lost tracks matched again near their last measurement
  std::size_t born = 0;
  std::size_t removed = 0;
};

class Tracker {
 public:
  explicit Tracker(const TrackerOptions& options = {});

  // One frame of dynamic points in W at time t_s. Bad input (time going backwards, a
  // non-finite point or origin, a point beyond 1e9 voxels of the origin, a frame wider than
  // 2^21 clustering cells) is refused with a Status naming
  // it, and the state is left as it was. Tracks unseen for more than max_coast_s are removed
  // first, then the frame is associated.
  // sensor_origin_W, if given, enables depth completion. view, if given, tells clusters cut by
  // the border of the sensor's view (an object half out of the image) or, with its static
  // points, by a nearer static surface beside them: their centers are completed from the
  // track's size along the cut axes and weighted down along the others, and they leave the
  // track's smoothed size as it was.
  Status Update(double t_s, const std::vector<Eigen::Vector3f>& dynamic_points_W,
                const Eigen::Vector3d* sensor_origin_W = nullptr, const SensorView* view = nullptr);

  // Every live track, confirmed or not.
  const std::vector<TrackedObstacle>& tracks() const { return tracks_; }
  // Confirmed tracks only: what the map and the MPC use.
  std::vector<TrackedObstacle> ConfirmedTracks() const;
  bool IsConfirmed(const TrackedObstacle& t) const { return t.detections >= options_.confirm_detections; }
  const std::vector<Detection>& detections() const { return detections_; }
  const TrackerStats& stats() const { return stats_; }
  const TrackerOptions& options() const { return options_; }

  // Fits a prediction to (time, center) samples as the tracker does; exposed for tests.
  // `support`, if given, holds each sample's point count: samples are also weighted by
  // sqrt(count / max count), so a partly seen object (entering the view) counts less.
  // `axis_weights`, if given, holds each sample's 3 x 3 weight (information) matrix in W (the
  // identity for a whole view; less along the directions the view's border kept from being
  // measured: see truncated_weight).
  static void Fit(const std::deque<std::pair<double, Eigen::Vector3d>>& history, const TrackerOptions& options,
                  PolynomialTrajectory& prediction, MotionClass& motion, const std::deque<int>* support = nullptr,
                  const std::deque<Eigen::Matrix3d>* axis_weights = nullptr);

 private:
  void Cluster(const std::vector<Eigen::Vector3f>& points, const Eigen::Vector3d* sensor_origin_W, const SensorView* view);
  struct ClusterView;  // a cluster as the view saw it (tracker.cpp)
  void ViewClusters(const std::vector<Eigen::Vector3f>& points, const std::vector<Eigen::Vector3d>& center,
                    const std::vector<int>& count, const SensorView& view, std::vector<ClusterView>& cv);
  template <class Pred>
  void RemoveTracks(Pred&& remove);
  // A detection's fit weight before completion: the identity, times truncated_weight if cut.
  Eigen::Matrix3d BaseWeight(const Detection& d) const;

  TrackerOptions options_;
  std::vector<TrackedObstacle> tracks_;
  std::vector<int> full_views_;                                            // uncut detections of each track
  std::vector<int> still_samples_;  // detections left that a reacquired track is published without a velocity
  // Where a cut sample's center comes from: its visible edges in its view frame V and the
  // track's size at fit time.
  struct Anchor {
    Eigen::Matrix3d R_WV = Eigen::Matrix3d::Identity();
    Eigen::Vector3d o_W = Eigen::Vector3d::Zero();
    Eigen::Vector3d c_V = Eigen::Vector3d::Zero();  // the detection's own center
    Eigen::Vector3d lo_V = Eigen::Vector3d::Zero(), hi_V = Eigen::Vector3d::Zero();
    unsigned borders = 0;  // the cut sides; 0: not a completed sample
    bool active() const { return borders != 0; }
  };
  // A detection as a sample of a track's history.
  struct Sample {
    Eigen::Vector3d center = Eigen::Vector3d::Zero();
    Eigen::Matrix3d weight = Eigen::Matrix3d::Identity();
    Anchor anchor;
  };
  static Eigen::Vector3d AnchoredCenter(const Anchor& a, const Eigen::Vector3d& half_size_W);
  // `complete`: a cut detection is placed from half_size_W (else only weighted down).
  Sample TakeSample(const Detection& d, const SensorView* view, const Eigen::Vector3d& half_size_W,
                    bool complete) const;
  // A track's samples, oldest first, one entry per sample in each deque (kept in step).
  struct History {
    std::deque<std::pair<double, Eigen::Vector3d>> centers;
    std::deque<int> support;              // point counts
    std::deque<Eigen::Matrix3d> weights;  // fit weight matrices
    std::deque<Anchor> anchors;
    std::size_t size() const { return centers.size(); }
    void Push(double t_s, const Sample& s, int points);
    void KeepLast(std::size_t n);                     // n <= size(); 0 clears
    void DropOlderThan(double t_s, double window_s);  // samples more than window_s before t_s
  };
  std::vector<History> histories_;  // parallel to tracks_
  struct OcclusionScratch {         // the static points relative to the sensor, per frame
    std::vector<float> dx, dy, dz, r2;
    std::vector<std::uint8_t> mask;
  } occ_;
  std::vector<Detection> detections_;
  std::uint32_t next_id_ = 1;
  double last_t_s_ = -1e300;
  Dbscan dbscan_;
  HungarianSolver hungarian_;
  std::vector<int> labels_;                 // cluster of each voxel representative
  std::vector<int> voxel_of_;               // voxel index of each point
  std::vector<int> point_label_;            // cluster of each point, -1: noise
  std::vector<Eigen::Vector3f> voxel_mean_;  // voxel representatives
  std::vector<CellIndex> voxel_cell_;       // voxel index of each representative
  std::vector<int> slot_voxel_;             // open-addressing table: voxel in each slot, -1 empty
  std::vector<std::size_t> voxel_slot_;     // the slots in use
  Eigen::MatrixXd cost_;
  TrackerStats stats_;
};

}  // namespace dynfly::track
