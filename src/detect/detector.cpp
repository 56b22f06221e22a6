#include "dynfly/detect/detector.hpp"

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>
#include <deque>
#include <limits>
#include <numbers>
#include <numeric>
#include <utility>

#include "dynfly/core/fast_math.hpp"
#include "frame_out.hpp"

namespace dynfly::detect {
namespace {

constexpr float kInf = std::numeric_limits<float>::infinity();
constexpr double kDeg = std::numbers::pi / 180.0;
constexpr double kMaxAbsCoordinateM = 1e5;  // beyond this a pose or point is not a local navigation frame

// atan2 to about 1e-5 rad (a pixel is 1e-2 rad): a minimax polynomial for atan on [0, 1] and
// the octant symmetries. std::atan2 costs about three times as much and dominates the tests.
// Branch-free (selects only), so that loops over points vectorize.
inline float FastAtan2(float y, float x) {
  const float ax = std::fabs(x);
  const float ay = std::fabs(y);
  const float hi = std::max(ax, ay);
  const float a = std::min(ax, ay) / std::max(hi, std::numeric_limits<float>::min());  // 0 when x = y = 0
  const float s = a * a;
  float r = ((-0.0464964749F * s + 0.15931422F) * s - 0.327622764F) * s * a + a;
  r = ay > ax ? 1.57079637F - r : r;
  r = x < 0.0F ? 3.14159274F - r : r;
  return y < 0.0F ? -r : r;
}

constexpr std::uint16_t kAlwaysSeenMs = 65535;
// StoredPoint::state: held out of the static map without being dynamic (a suspect), static,
// or dynamic of generation state - kDynamic (test 4: 0 where tests 1-3 fired).
constexpr std::uint8_t kHeld = 0;
constexpr std::uint8_t kStatic = 1;
constexpr std::uint8_t kDynamic = 2;

// One point stored in a depth image.
struct StoredPoint {
  float range_m = 0.0F;    // from the image's viewpoint
  float t_rel_s = 0.0F;    // capture time minus the image's opening stamp
  float rate2_mps = 0.0F;  // test 2 chain: receding range rate of the last link
  float rate3_mps = 0.0F;  // test 3 chain: approaching range rate of the last link
  std::int32_t next = -1;  // next point of the same pixel
  std::int32_t pixel = 0;
  std::uint16_t frame = 0;               // serial of the frame it came from, modulo 2^16 (an image holds far fewer)
  std::uint16_t age_ms = kAlwaysSeenMs;  // how long its surface had been seen at capture (kAlwaysSeenMs: always)
  std::uint8_t state = kStatic;          // kHeld, kStatic or kDynamic + generation
  std::uint8_t chain2 = 0;
  std::uint8_t chain3 = 0;
  std::uint8_t persistent = 1;  // age_ms reached static_persist_s (see the options)

  float SinceRel() const { return t_rel_s - 1e-3F * static_cast<float>(age_ms); }  // first seen, image time
};
static_assert(sizeof(StoredPoint) == 32);

struct Pixel {
  int col = 0;
  int row = 0;
  float range_m = 0.0F;
  bool ok = false;
};

// A processed point waiting for the buffer delay.
struct PendingPoint {
  Eigen::Vector3f p_W;
  float dt_s = 0.0F;
  float rate2_mps = 0.0F;
  float rate3_mps = 0.0F;
  std::uint8_t state = kStatic;  // as StoredPoint::state
  std::uint8_t chain2 = 0;
  std::uint8_t chain3 = 0;
  std::uint8_t suspect = 0;  // occluded some image's static background without being labelled dynamic
  float since_s = 0.0F;      // first-seen time of its surface minus its capture time (<= 0; -inf: always)
};

struct PendingFrame {
  double stamp_s = 0.0;
  std::uint32_t serial = 0;
  Pose T_WS;
  std::vector<PendingPoint> points;
};

// The spherical projection of the depth images (plain values: a vectorized loop keeps a copy
// in registers).
struct Projection {
  int width = 0;
  int height = 0;
  bool wrap = false;
  float az_min = 0.0F;
  float el_min = 0.0F;
  float inv_hres = 0.0F;
  float inv_vres = 0.0F;

  // The pixel index of p_I = (x, y, z) in the image frame (-1: outside the image) and its range.
  // Branch-free, for ProjectBatch's vectorized loop.
  std::int32_t PixelOf(float x, float y, float z, float& range) const {
    const float rho2 = x * x + y * y;
    range = std::sqrt(rho2 + z * z);
    int col = FloorToInt((FastAtan2(y, x) - az_min) * inv_hres);
    const int row = FloorToInt((FastAtan2(z, std::sqrt(rho2)) - el_min) * inv_vres);
    const int wrapped = col >= width ? col - width : (col < 0 ? col + width : col);
    col = wrap ? wrapped : col;
    // & rather than &&: no branches.
    const bool ok = (range > 1e-6F) & (row >= 0) & (row < height) & (col >= 0) & (col < width);
    return ok ? row * width + col : -1;
  }
  // Where within pixel `pixel` (PixelOf's for p_A) the point p_A lies: the fractions of a
  // column and of a row, in [0, 1), for p_I = R_IA p_A + t_IA computed as ProjectPoints does (so
  // the fractions belong to that pixel; they are clamped to it should rounding differ).
  void SubPixelOf(const Eigen::Matrix3f& R, const Eigen::Vector3f& t, float ax, float ay, float az, std::int32_t pixel,
                  float& frac_col, float& frac_row) const {
    const float x = R(0, 0) * ax + R(0, 1) * ay + R(0, 2) * az + t.x();
    const float y = R(1, 0) * ax + R(1, 1) * ay + R(1, 2) * az + t.y();
    const float z = R(2, 0) * ax + R(2, 1) * ay + R(2, 2) * az + t.z();
    const float col_f = (FastAtan2(y, x) - az_min) * inv_hres;
    const float row_f = (FastAtan2(z, std::sqrt(x * x + y * y)) - el_min) * inv_vres;
    constexpr float kBelowOne = 1.0F - 1.0F / 1024.0F;
    frac_col = std::clamp(col_f - static_cast<float>(pixel % width), 0.0F, kBelowOne);
    frac_row = std::clamp(row_f - static_cast<float>(pixel / width), 0.0F, kBelowOne);
  }
};

// A fraction of a pixel in [0, 1) in 1/256 steps, and back (the step's middle).
std::uint16_t QuantizeFraction(float f) {
  return static_cast<std::uint16_t>(std::clamp(FloorToInt(f * 256.0F), 0, 255));
}
float FractionOf(unsigned q) { return (static_cast<float>(q) + 0.5F) / 256.0F; }

// ImageGeometry::ProjectBatch's loop; rt: the rows of [R | t]. On CPUs with AVX-512 a clone of
// it runs 16 points to a vector where the baseline runs 4. This file is built without
// floating-point contraction (see CMakeLists.txt), so both compute every point the same way,
// bit for bit: the labels do not depend on the CPU. (-ffast-math would void that, and more.)
#ifdef __FAST_MATH__
#error "detector.cpp must not be built with -ffast-math: its labels would depend on the CPU and the compiler"
#endif
#if defined(__x86_64__) && defined(__GNUC__) && !defined(__clang__)
__attribute__((target_clones("avx512f", "default")))
#endif
void ProjectPoints(const Projection& proj_in, const float* rt, const float* x, const float* y, const float* z,
                   std::size_t n, std::int32_t* pixel, float* range) {
  const Projection proj = proj_in;
  const float r00 = rt[0], r01 = rt[1], r02 = rt[2], t0 = rt[3];
  const float r10 = rt[4], r11 = rt[5], r12 = rt[6], t1 = rt[7];
  const float r20 = rt[8], r21 = rt[9], r22 = rt[10], t2 = rt[11];
  for (std::size_t j = 0; j < n; ++j) {
    const float px = r00 * x[j] + r01 * y[j] + r02 * z[j] + t0;
    const float py = r10 * x[j] + r11 * y[j] + r12 * z[j] + t1;
    const float pz = r20 * x[j] + r21 * y[j] + r22 * z[j] + t2;
    pixel[j] = proj.PixelOf(px, py, pz, range[j]);
  }
}

// The geometry of every depth image (shared: fixed by the options).
struct ImageGeometry : Projection {
  float hres = 0.0F;
  float vres = 0.0F;
  int max_window = 1;
  std::vector<std::uint8_t> in_view;  // pixel lies inside the sensor's field of view (free space)
  float free_range = 0.0F;           // 0: no free-space evidence
  // The sensor's blind zone: a point nearer than this to an image's viewpoint could not have
  // been seen from there (nearly: an image's later frames were taken from up to an image's
  // duration of motion away). min_range_m in range, or with free_space_pinhole (a pinhole,
  // whose minimum is a depth) per pixel: min_range_m over the smallest depth-to-range ratio of
  // the pixel's corners, at most over that of the view's corner ray.
  float blind_range = 0.0F;
  std::vector<float> blind_range_px;  // pinhole only, per pixel
  bool InBlindZone(const Pixel& px) const { return InBlindZone(px.row * width + px.col, px.range_m); }
  bool InBlindZone(std::int32_t pixel, float range) const {
    return range < (blind_range_px.empty() ? blind_range : blind_range_px[static_cast<std::size_t>(pixel)]);
  }

  // Projects n points given in frame A (coordinates x, y, z) into the image, whose frame I is
  // reached by p_I = R_IA p_A + t_IA: pixel index (-1: outside) and range per point.
  void ProjectBatch(const Eigen::Matrix3f& R_IA, const Eigen::Vector3f& t_IA, const float* x, const float* y,
                    const float* z, std::size_t n, std::int32_t* pixel, float* range) const {
    const float rt[12] = {R_IA(0, 0), R_IA(0, 1), R_IA(0, 2), t_IA.x(),   R_IA(1, 0), R_IA(1, 1),
                          R_IA(1, 2), t_IA.y(),   R_IA(2, 0), R_IA(2, 1), R_IA(2, 2), t_IA.z()};
    ProjectPoints(*this, rt, x, y, z, n, pixel, range);
  }
  Pixel PixelAt(std::int32_t index, float range) const {
    Pixel px;
    if (index < 0) return px;
    px.col = index % width;
    px.row = index / width;
    px.range_m = range;
    px.ok = true;
    return px;
  }
  int HalfWindow(float rad, float res) const {
    // ceil(rad / res - 1e-4) without a libm call (rad / res capped to stay an int).
    const int n = -FloorToInt(1e-4F - std::min(rad / res, 1e6F));
    return std::clamp(n, 0, max_window);
  }
  // Calls f(first, last) over the window of half widths (hw, vw) around (col, row) as runs of
  // consecutive pixel indices first..last, each within one row (a row wrapping at the seam makes
  // two); stops when f returns true and then returns true.
  template <class F>
  bool ForWindowRuns(int col, int row, int hw, int vw, F&& f) const {
    const int r0 = std::max(0, row - vw);
    const int r1 = std::min(height - 1, row + vw);
    const bool full = wrap && 2 * hw + 1 >= width;  // every column, once (a window wider than the circle)
    for (int r = r0; r <= r1; ++r) {
      const int base = r * width;
      if (wrap && !full) {
        // Columns col - hw .. col + hw modulo the width, in that order: at most two runs.
        const int lo = col - hw;
        const int hi = col + hw;
        const int first_lo = lo < 0 ? lo + width : lo;
        const int first_hi = lo < 0 ? width - 1 : std::min(hi, width - 1);
        if (f(base + first_lo, base + first_hi)) return true;
        const int second_hi = lo < 0 ? hi : hi - width;  // < 0: no second run
        if (second_hi >= 0 && f(base, base + second_hi)) return true;
      } else {
        const int c0 = full ? 0 : std::max(0, col - hw);
        const int c1 = full ? width - 1 : std::min(width - 1, col + hw);  // clipped at the image's sides
        if (f(base + c0, base + c1)) return true;
      }
    }
    return false;
  }
  // Calls f(pixel index) over the same window, pixel by pixel in the same order.
  template <class F>
  bool ForWindow(int col, int row, int hw, int vw, F&& f) const {
    return ForWindowRuns(col, row, hw, vw, [&](int first, int last) {
      for (int i = first; i <= last; ++i) {
        if (f(i)) return true;
      }
      return false;
    });
  }
};

// What a depth image keeps per pixel, together: the tests read several of these at once.
struct PixelCell {
  float static_min = kInf;  // static points' range span
  float static_max = -kInf;
  float all_min = kInf;  // every point's range span
  float all_max = -kInf;
  std::int32_t head = -1;  // newest stored point (a list through StoredPoint::next)
  std::uint8_t count = 0;  // points stored
  std::uint8_t min_generation = kNoGeneration;  // of its dynamic points (test 4)
};
static_assert(sizeof(PixelCell) == 24);

// Test 1's background of a pixel: a range span (lo = kInf: none), and whether a static surface
// is part of it (else it is free space only).
struct Background {
  float lo = kInf;
  float hi = -kInf;
  std::uint8_t surface = 0;
};
static_assert(sizeof(Background) == 12);

struct DepthImage {
  bool in_use = false;
  double open_s = 0.0;
  float newest_rel_s = 0.0F;  // latest capture time stored, relative to open_s
  Eigen::Matrix3f R_IW = Eigen::Matrix3f::Identity();
  Eigen::Vector3f t_IW = Eigen::Vector3f::Zero();
  std::vector<PixelCell> cells;
  std::vector<StoredPoint> points;
  // Once the image is closed (no point enters it any more): its static points' ranges packed in
  // pixel order, pixel i's at [static_start[i], static_start[i + 1]), and its persistent static
  // points' likewise (with persistence only; without it every static point is persistent). The
  // tests' "a static point near this range in these pixels" then reads one run of floats per
  // window row, where the lists cost a jump per point.
  bool packed = false;
  bool packed_persistent = false;
  std::vector<std::int32_t> static_start, persistent_start;
  std::vector<float> static_range, persistent_range;
  // Closed: every pixel's background for test 1 (PackImage), with free space or without.
  std::vector<Background> background;
  bool background_free = false;
  // Per pixel: some pixel of the 3x3 around it holds a dynamic point that test 4 may continue
  // (generation below carry_generations), set as points enter. Test 4 looks no further where
  // it is 0, as for nearly every point.
  std::vector<std::uint8_t> carry_near;
  // With test 1's depth interpolation (interp_half_px1 > 0) only: per stored point, its place
  // within its pixel (the column's fraction in the high byte, the row's in the low, 1/256 steps).
  std::vector<std::uint16_t> subpixel;

  void Allocate(std::size_t pixels, std::size_t capacity, bool with_subpixel) {
    cells.assign(pixels, PixelCell{});
    carry_near.assign(pixels, 0);
    points.reserve(capacity);
    if (with_subpixel) subpixel.reserve(capacity);
  }
  void Open(double stamp_s, const Pose& T_WS) {
    std::fill(cells.begin(), cells.end(), PixelCell{});
    std::fill(carry_near.begin(), carry_near.end(), 0);
    points.clear();
    subpixel.clear();
    packed = false;
    in_use = true;
    open_s = stamp_s;
    newest_rel_s = 0.0F;
    const Pose T_IW = T_WS.Inverse();
    R_IW = T_IW.R().cast<float>();
    t_IW = T_IW.p.cast<float>();
  }
  std::size_t Bytes() const {
    return cells.capacity() * sizeof(PixelCell) + carry_near.capacity() + points.capacity() * sizeof(StoredPoint) +
           subpixel.capacity() * sizeof(std::uint16_t) +
           (static_start.capacity() + persistent_start.capacity()) * sizeof(std::int32_t) +
           (static_range.capacity() + persistent_range.capacity()) * sizeof(float) +
           background.capacity() * sizeof(Background);
  }
  // Packs the static ranges (O(points + pixels); the buffers keep their capacity from image to
  // image). Part of PackImage, which sets `packed` once the backgrounds are packed too.
  void PackRanges(bool persistence) {
    PackRangesOf(false, static_start, static_range);
    packed_persistent = persistence;
    if (persistence) PackRangesOf(true, persistent_start, persistent_range);
  }

 private:
  void PackRangesOf(bool persistent_only, std::vector<std::int32_t>& start, std::vector<float>& range) const {
    start.assign(cells.size() + 1, 0);
    const auto counts = [&](const StoredPoint& q) { return q.state == kStatic && (!persistent_only || q.persistent); };
    for (const StoredPoint& q : points) start[static_cast<std::size_t>(q.pixel) + 1] += counts(q) ? 1 : 0;
    std::partial_sum(start.begin(), start.end(), start.begin());
    range.resize(static_cast<std::size_t>(start.back()));
    std::vector<std::int32_t>& fill = start;  // start[i] advances to i's end, then shifts back
    for (const StoredPoint& q : points) {
      if (counts(q)) range[static_cast<std::size_t>(fill[static_cast<std::size_t>(q.pixel)]++)] = q.range_m;
    }
    for (std::size_t i = cells.size(); i > 0; --i) start[i] = start[i - 1];
    start[0] = 0;
  }
};

// Which of tests 2 and 3 (they mirror each other).
enum class Chain { kAway, kTowards };

// Test 1's margins, from the options (set once at construction).
struct OcclusionParams {
  bool has_free_margin;
  float free_margin;
  double enter_max, k_depth;
  float enter_min;
};

struct ChainParams {
  float v_min, acc, occ_depth, occ_rad, cons_depth, cons_rad, cons_dis, edge_depth, edge_rad;
  int times;
};

}  // namespace

struct MovingPointDetector::Impl {
  ImageGeometry geo;
  std::vector<DepthImage> images;
  int newest = -1;  // ring index of the newest image
  std::deque<PendingFrame> pending;
  std::vector<PendingFrame> spare;  // recycled pending frames (their buffers kept)
  std::uint32_t serial = 0;
  double last_stamp_s = -std::numeric_limits<double>::infinity();
  ChainParams away{}, towards{};
  OcclusionParams occlusion_params{};
  FrameOut frame_out;
  // Per-frame scratch.
  std::vector<Eigen::Vector3f> p_W;
  std::vector<std::uint8_t> valid;
  std::vector<std::int32_t> newest_pixel;  // per point: its pixel in the newest depth image (-1: none)
  std::vector<float> newest_range;         // and its range there
  // Per valid point j (compacted; in input order, then in the tests' visiting order from step
  // 2c on): its input index and sensor-frame coordinates (step 1 reuses sx..proj_range and
  // order for the points entering an image); per image k and point j, at k * n_valid + j:
  // pixel (-1: none) and range.
  std::vector<std::int32_t> input_index;
  std::vector<float> sx, sy, sz, sdt;  // sdt: time offset (>= 0)
  std::vector<std::int32_t> proj_pixel;
  std::vector<float> proj_range;
  std::vector<std::int32_t> order;        // step 1: the points in pixel order; 2c: where each point goes
  std::vector<std::int32_t> slot;         // per point in visiting order: its index in the frame's record
  std::vector<std::int32_t> block_start;  // counting sort of the points by pixel block
  std::vector<std::int32_t> pixel_start;  // counting sort of a frame's points by pixel (step 1)
  std::vector<std::uint8_t> occlusion;    // per image k > 0 and point j, at k * n_valid + j: OcclusionPass
  std::vector<std::uint8_t> free_px;      // PackImage's scratch
  std::vector<std::int32_t> tmp_i32;      // permutation scratch
  std::vector<float> tmp_f32;
  std::vector<std::uint8_t> event_generation;  // per input point: test 4 generation of an event (kNoGeneration: none)
  std::vector<std::uint8_t> label_generation;  // per input point: generation of a frame-out dynamic label

  // Grows the scratch for n points projected into `images` images (capacity only grows).
  void GrowScratch(std::size_t n, int images) {
    if (input_index.size() < n) input_index.resize(n);
    for (auto* v : {&sx, &sy, &sz, &sdt, &tmp_f32}) {
      if (v->size() < n) v->resize(n);
    }
    if (tmp_i32.size() < n) tmp_i32.resize(n);
    const std::size_t np = n * static_cast<std::size_t>(images);
    if (proj_pixel.size() < np) proj_pixel.resize(np);
    if (proj_range.size() < np) proj_range.resize(np);
  }

  std::size_t ImageCount() const { return images.size(); }
  const DepthImage* Image(int age) const {  // age 0: newest
    if (newest < 0) return nullptr;
    const int n = static_cast<int>(images.size());
    const DepthImage& img = images[static_cast<std::size_t>(((newest - age) % n + n) % n)];
    return img.in_use ? &img : nullptr;
  }
};

// ---------------------------------------------------------------------------------------------
// Options.

FieldOfView SensorFieldOfView(const DetectorOptions& o) {
  if (o.free_space_pinhole) {
    if (o.free_hfov_deg <= 0.0 || o.free_vfov_deg <= 0.0) return FieldOfView{};
    return FieldOfView::Pinhole(o.free_hfov_deg * kDeg, o.free_vfov_deg * kDeg);
  }
  return FieldOfView::Spherical(o.free_el_min_deg * kDeg, o.free_el_max_deg * kDeg);
}

DetectorOptions DetectorOptions::Preset(const std::string& name) {
  DetectorOptions o;
  if (name == "mid360") {
    o.free_space_range_m = 40.0;  // the simulated Mid-360's range (scene forest_dynamic)
    // Its rosette leaves pixels of an image unsampled among returns (measured on the flown
    // forest_dynamic recordings, docs/detect.md).
    o.free_max_filled_neighbours = 0;
    // Measured on flown forest_dynamic recordings (docs/detect.md): with the seen-static check,
    // growth adds tree and ground points more often than missed object points.
    o.grow = false;
    // The reference's 0.5 m consistency tolerance is 25 sigma of the simulated unit's 2 cm
    // noise; at 0.2 m fewer object points pass for the surfaces beside them (measured on the
    // flown recordings, docs/detect.md; a 0.2 m occlusion margin as well labelled a turning
    // sensor's static room).
    o.map_cons_depth1_m = 0.2;
    // Measured in flight (docs/detect.md): the forest's recordings score a little higher with the
    // ground under the events, but its flights fail more.
    o.ground_under_events = false;
    return o;
  }
  if (name == "depth_camera") {
    // The simulated D435-class camera: 160 x 120 px over 87 x 58 deg (9.5 mrad per pixel), 30 Hz,
    // 0.3-10 m, noise 0.001 d^2. Pixels 2x the camera's; images of 3 frames, 6 of them (0.6 s
    // of history); the field of view plus 12 degrees for yaw within an image's life.
    o.max_depth_images = 6;
    o.depth_image_dur_s = 0.1;
    o.hor_res_rad = 0.019;
    o.ver_res_rad = 0.019;
    o.az_min_deg = -55.5;
    o.az_max_deg = 55.5;
    o.el_min_deg = -41.0;
    o.el_max_deg = 41.0;
    o.max_pixel_points = 12;
    o.max_points_per_image = 60000;
    o.min_range_m = 0.3;
    o.max_range_m = 10.0;
    o.k_depth_per_m = 0.03;
    o.hold_suspects = true;  // measured: keeps undetected objects out of the static map (LiDAR: its sparse pixels make it harmful)
    o.static_persist_s = 0.5;  // measured on flown recordings (docs/detect.md); no gain on the Mid-360
    o.free_space_range_m = 10.0;
    // Free space has no surface noise: the margin is the point's own (3 sigma at 10 m).
    o.free_margin_m = 0.3;
    o.free_space_pinhole = true;
    o.free_hfov_deg = 87.0;
    o.free_vfov_deg = 58.0;
    // Test 1's margin and consistency tolerance, small near and growing with range (tuned on
    // the flown recordings, docs/detect.md). A sphere passing through a box near the camera
    // bulges at most 0.4 m out of the face: the 0.3 m + 0.03 d margin and the fixed 0.3 m
    // tolerance before both lost it.
    o.enter_max_m = 0.1;
    o.map_cons_depth1_m = 0.05;  // + 0.02 d: 0.09 m at 2 m, 0.25 m at 10 m
    o.map_cons_depth1_per_m = 0.02;
    o.trust_ratio = 0.3;
    return o;
  }
  if (name == "spinning_lidar") {
    // The simulated 32-line unit: 0.2 deg columns (3.5 mrad), lines 1 deg apart over -16..15 deg,
    // 10 Hz. Columns 2x the azimuth step; one row per line (finer rows would be empty between
    // lines); 5 points per pixel, as the reference's 64-line config. Measured on flown
    // forest_dynamic recordings with this unit (docs/detect.md): on a flying vehicle the
    // reference's 15 images of one sweep each, with empty pixels as free space, labelled 9-11 %
    // of the static points moving. A sweep turns with the vehicle, so its de-skewed lines leave
    // strips of its nominal field of view unsampled (at the seam, at the top and bottom edges),
    // which are not free space. Hence images of 4 sweeps, no free-space evidence, and the
    // depth interpolation between lines.
    o.max_depth_images = 5;
    o.depth_image_dur_s = 0.4;
    o.hor_res_rad = 0.007;
    o.ver_res_rad = 0.0175;
    o.el_min_deg = -18.0;
    o.el_max_deg = 17.0;
    o.max_pixel_points = 5;
    o.max_points_per_image = 160000;  // 900 x 35 pixels x 5
    o.trust_ratio = 0.3;
    o.interp_half_px1 = 1;
    o.free_el_min_deg = -16.0;  // the unit's view, should free space be turned on
    o.free_el_max_deg = 15.0;
    return o;
  }
  throw Error("unknown detector preset '" + name + "' (known: mid360, depth_camera, spinning_lidar)");
}

std::vector<std::string> DetectorOptions::PresetNames() { return {"depth_camera", "mid360", "spinning_lidar"}; }

bool DetectorOptions::FullCircle() const { return az_max_deg - az_min_deg >= 360.0 - 1e-9; }

int DetectorOptions::ImageWidth() const {
  return static_cast<int>(std::ceil((az_max_deg - az_min_deg) * kDeg / hor_res_rad - 1e-9));
}

int DetectorOptions::ImageHeight() const {
  return static_cast<int>(std::ceil((el_max_deg - el_min_deg) * kDeg / ver_res_rad - 1e-9));
}

Status DetectorOptions::Validate() const {
  using namespace check;
  Status s = First({
      InRange("max_depth_images", max_depth_images, 1, 64),
      Positive("depth_image_dur_s", depth_image_dur_s),
      // A stored point keeps its frame's serial in 16 bits: at most 60 s of frames per image
      // keeps the frames of one image distinct for sensors up to 1 kHz.
      InRange("depth_image_dur_s", depth_image_dur_s, 0.0, 60.0),
      NonNegative("buffer_delay_s", buffer_delay_s),
      InRange("hor_res_rad", hor_res_rad, 1e-4, 0.5),
      InRange("ver_res_rad", ver_res_rad, 1e-4, 0.5),
      InRange("az_min_deg", az_min_deg, -180.0, 180.0),
      InRange("az_max_deg", az_max_deg, -180.0, 180.0),
      InRange("el_min_deg", el_min_deg, -90.0, 90.0),
      InRange("el_max_deg", el_max_deg, -90.0, 90.0),
      InRange("max_pixel_points", max_pixel_points, 1, 255),
      InRange("max_points_per_image", max_points_per_image, 1, 1e8),
      NonNegative("min_range_m", min_range_m),
      InRange("max_range_m", max_range_m, 1e-3, 1e3),
      NonNegative("enter_max_m", enter_max_m),
      NonNegative("enter_min_m", enter_min_m),
      NonNegative("k_depth_per_m", k_depth_per_m),
      InRange("free_space_range_m", free_space_range_m, 0.0, 1e3),
      InRange("free_margin_m", free_margin_m, -1.0, 100.0),
      InRange("free_max_filled_neighbours", free_max_filled_neighbours, 0, 8),
      InRange("free_hfov_deg", free_hfov_deg, 0.0, 179.0),
      InRange("free_vfov_deg", free_vfov_deg, 0.0, 179.0),
      InRange("free_el_min_deg", free_el_min_deg, -90.0, 90.0),
      InRange("free_el_max_deg", free_el_max_deg, -90.0, 90.0),
      InRange("static_persist_s", static_persist_s, 0.0, 60.0),
      NonNegative("persist_tol_m", persist_tol_m),
      InRange("occluded_map_thr1", occluded_map_thr1, 1, max_depth_images),
      NonNegative("map_cons_depth1_m", map_cons_depth1_m),
      InRange("map_cons_depth1_per_m", map_cons_depth1_per_m, 0.0, 1.0),
      NonNegative("map_cons_rad1", map_cons_rad1),
      NonNegative("map_cons_dis1_m", map_cons_dis1_m),
      InRange("interp_half_px1", interp_half_px1, 0, 3),
      NonNegative("interp_depth1_m", interp_depth1_m),
      InRange("interp_depth1_per_m", interp_depth1_per_m, 0.0, 1.0),
      InRange("interp_span1", interp_span1, 0.0, 10.0),
      Positive("v_min2_mps", v_min2_mps),
      NonNegative("acc2_mps2", acc2_mps2),
      Positive("occ_depth2_m", occ_depth2_m),
      NonNegative("occ_rad2", occ_rad2),
      NonNegative("map_cons_depth2_m", map_cons_depth2_m),
      NonNegative("map_cons_rad2", map_cons_rad2),
      NonNegative("map_cons_dis2_m", map_cons_dis2_m),
      Positive("depth_cons_max2_m", depth_cons_max2_m),
      NonNegative("depth_cons_rad2", depth_cons_rad2),
      InRange("occluded_times2", occluded_times2, 1, 255),
      Positive("v_min3_mps", v_min3_mps),
      NonNegative("acc3_mps2", acc3_mps2),
      Positive("occ_depth3_m", occ_depth3_m),
      NonNegative("occ_rad3", occ_rad3),
      NonNegative("map_cons_depth3_m", map_cons_depth3_m),
      NonNegative("map_cons_rad3", map_cons_rad3),
      NonNegative("map_cons_dis3_m", map_cons_dis3_m),
      Positive("depth_cons_max3_m", depth_cons_max3_m),
      NonNegative("depth_cons_rad3", depth_cons_rad3),
      InRange("occluded_times3", occluded_times3, 1, 255),
      InRange("free_votes1", free_votes1, 0, occluded_map_thr1),
      InRange("carry_generations", carry_generations, 0, 250),
      NonNegative("carry_depth_m", carry_depth_m),
      NonNegative("carry_speed_mps", carry_speed_mps),
      InRange("max_window_px", max_window_px, 1, 64),
      InRange("voxel_m", voxel_m, 0.1, 10.0),  // keeps voxel keys within 21 bits a side (points within 1e5 m)
      InRange("cluster_extend", cluster_extend, 1, 3),
      InRange("cluster_min_voxels", cluster_min_voxels, 1, 1e6),
      InRange("box_margin_m", box_margin_m, 0.0, 10.0),
      InRange("seen_static_tol_m", seen_static_tol_m, 0.0, 10.0),
      Positive("ground_dist_m", ground_dist_m),
      InRange("ground_max_tilt_deg", ground_max_tilt_deg, 0.0, 89.0),
      InRange("ground_ransac_iterations", ground_ransac_iterations, 1, 10000),
      InRange("trust_ratio", trust_ratio, 0.0, 1.0),
  });
  if (!s.ok()) return s;
  if (az_max_deg <= az_min_deg) {
    return Status::Invalid("az_max_deg (" + FormatFieldValue(az_max_deg) + ") must exceed az_min_deg (" +
                           FormatFieldValue(az_min_deg) + ")");
  }
  if (el_max_deg <= el_min_deg) {
    return Status::Invalid("el_max_deg (" + FormatFieldValue(el_max_deg) + ") must exceed el_min_deg (" +
                           FormatFieldValue(el_min_deg) + ")");
  }
  if (max_range_m <= min_range_m) {
    return Status::Invalid("max_range_m (" + FormatFieldValue(max_range_m) + ") must exceed min_range_m (" +
                           FormatFieldValue(min_range_m) + ")");
  }
  const double pixels = static_cast<double>(ImageWidth()) * ImageHeight();
  if (pixels > 2e7) {
    return Status::Invalid("depth image of " + std::to_string(ImageWidth()) + " x " + std::to_string(ImageHeight()) +
                           " pixels is too large (hor_res_rad / ver_res_rad too fine for the field of view)");
  }
  return Status::Ok();
}

// ---------------------------------------------------------------------------------------------
// Detector.

namespace {

// The newest static point of pixel i of `img` within tol of range d (a persistent one if
// asked); nullptr if none.
const StoredPoint* FirstStatic(const DepthImage& img, std::size_t i, float d, float tol, bool persistent_only = false) {
  // Written as differences, as the loop tests: rounding can then never reject a point the loop
  // would accept (static_min > d + tol could, by a float step), and the packed ranges of a
  // closed image (StaticInRun), which have no such check, answer alike.
  if (img.cells[i].static_min - d > tol || d - img.cells[i].static_max > tol) return nullptr;
  for (std::int32_t k = img.cells[i].head; k >= 0; k = img.points[static_cast<std::size_t>(k)].next) {
    const StoredPoint& q = img.points[static_cast<std::size_t>(k)];
    if (q.state == kStatic && std::fabs(q.range_m - d) <= tol && (!persistent_only || q.persistent != 0)) return &q;
  }
  return nullptr;
}

// Pixel i of `img` holds a static point within tol of range d (a persistent one if asked).
bool SeenStatic(const DepthImage& img, std::size_t i, float d, float tol, bool persistent_only = false) {
  return FirstStatic(img, i, d, tol, persistent_only) != nullptr;
}

// Some static point (a persistent one if asked) of pixels first..last, one run of a row of
// `img`, lies within tol of range d.
bool StaticInRun(const DepthImage& img, int first, int last, float d, float tol, bool persistent_only) {
  if (img.packed) {
    const bool persistent = persistent_only && img.packed_persistent;
    const std::int32_t* start = (persistent ? img.persistent_start : img.static_start).data();
    const float* range = (persistent ? img.persistent_range : img.static_range).data();
    const std::int32_t end = start[last + 1];
    for (std::int32_t k = start[first]; k < end; ++k) {
      if (std::fabs(range[k] - d) <= tol) return true;
    }
    return false;
  }
  for (int i = first; i <= last; ++i) {
    if (SeenStatic(img, static_cast<std::size_t>(i), d, tol, persistent_only)) return true;
  }
  return false;
}

// Some static point of `img` within the angular window of (col, row) lies within tol of range d.
// `persistent_beyond_3x3`: beyond the 3x3 pixels around (col, row) only persistent points count.
bool ConsistentWithStatic(const ImageGeometry& geo, const DepthImage& img, const Pixel& px, float tol, float rad,
                          float dis, bool persistent_beyond_3x3 = false) {
  const float half = std::max(dis / px.range_m, rad);
  const int hw = geo.HalfWindow(half, geo.hres);
  const int vw = geo.HalfWindow(half, geo.vres);
  const float d = px.range_m;
  const auto any_static = [&](int first, int last) { return StaticInRun(img, first, last, d, tol, false); };
  const auto any_persistent = [&](int first, int last) { return StaticInRun(img, first, last, d, tol, true); };
  // The point's own pixel first: a static point usually matches there.
  const int own = px.row * geo.width + px.col;
  if (StaticInRun(img, own, own, d, tol, false)) return true;
  if (!persistent_beyond_3x3) return geo.ForWindowRuns(px.col, px.row, hw, vw, any_static);
  // Any static point within the 3x3 pixels (as far as the window reaches), persistent ones in
  // all of it.
  return geo.ForWindowRuns(px.col, px.row, std::min(hw, 1), std::min(vw, 1), any_static) ||
         geo.ForWindowRuns(px.col, px.row, hw, vw, any_persistent);
}

// Test 1's depth interpolation: the range, from the viewpoint of `img`, of its static surface in
// the direction (col + fc, row + fr) in pixel units (fc, fr: fractions of pixel (col, row)),
// interpolated barycentrically in the triangle of static points that holds that direction. Its
// corners are chosen among the nearest static point (in angle) of each quadrant around the
// direction, within `half` pixels; of the triangles that hold it, with ranges spanning at most
// max_span, the one of least perimeter. NaN when none does. With persistent_beyond_3x3 only
// persistent points count beyond the 3x3 pixels around (col, row). O(window points).
float InterpolatedStaticRange(const ImageGeometry& geo, const DepthImage& img, int col, int row, float fc, float fr,
                              int half, float max_span, bool persistent_beyond_3x3) {
  struct Corner {
    float x = 0.0F;  // angular offsets from the direction [rad]
    float y = 0.0F;
    float dist2 = kInf;
    float range = 0.0F;
  };
  Corner corners[4];  // by quadrant: bit 0 right of the direction, bit 1 above it
  // With a full circle the last column is narrower than the others (the circle is not a whole
  // number of columns): offsets across the seam wrap by the circle's width in columns.
  const float circle = 2.0F * std::numbers::pi_v<float> * geo.inv_hres;
  geo.ForWindow(col, row, half, half, [&](int i) {
    const auto ui = static_cast<std::size_t>(i);
    if (img.cells[ui].static_min == kInf) return false;  // no static point
    const int raw_dcol = i % geo.width - col;
    // In whole pixels for the 3x3 test (pixel columns wrap by the width).
    const int dcol = !geo.wrap                   ? raw_dcol
                     : raw_dcol > geo.width / 2  ? raw_dcol - geo.width
                     : raw_dcol < -geo.width / 2 ? raw_dcol + geo.width
                                                 : raw_dcol;
    const int drow = i / geo.width - row;
    const bool near = std::abs(dcol) <= 1 && std::abs(drow) <= 1;
    for (std::int32_t k = img.cells[ui].head; k >= 0; k = img.points[static_cast<std::size_t>(k)].next) {
      const StoredPoint& q = img.points[static_cast<std::size_t>(k)];
      if (q.state != kStatic || (persistent_beyond_3x3 && !near && q.persistent == 0)) continue;
      const unsigned sub = img.subpixel[static_cast<std::size_t>(k)];
      float dx = static_cast<float>(raw_dcol) + FractionOf(sub >> 8) - fc;  // columns
      if (geo.wrap) dx = dx > 0.5F * circle ? dx - circle : (dx < -0.5F * circle ? dx + circle : dx);
      const float x = dx * geo.hres;
      const float y = (static_cast<float>(drow) + FractionOf(sub & 255U) - fr) * geo.vres;
      Corner& c = corners[(x >= 0.0F ? 1 : 0) + (y >= 0.0F ? 2 : 0)];
      const float dist2 = x * x + y * y;
      if (dist2 < c.dist2) c = {x, y, dist2, q.range_m};
    }
    return false;
  });
  float best_perimeter = kInf;
  float best_range = std::numeric_limits<float>::quiet_NaN();
  const auto side = [](const Corner& a, const Corner& b) { return std::hypot(a.x - b.x, a.y - b.y); };
  for (int i = 0; i < 4; ++i) {
    for (int j = i + 1; j < 4; ++j) {
      for (int k = j + 1; k < 4; ++k) {
        const Corner& a = corners[i];
        const Corner& b = corners[j];
        const Corner& c = corners[k];
        if (a.dist2 == kInf || b.dist2 == kInf || c.dist2 == kInf) continue;
        if (std::max({a.range, b.range, c.range}) - std::min({a.range, b.range, c.range}) > max_span) continue;
        const float perimeter = side(a, b) + side(b, c) + side(c, a);
        const float det = (b.x - a.x) * (c.y - a.y) - (c.x - a.x) * (b.y - a.y);
        // Nearly collinear corners (twice the area below 1e-3 of the perimeter squared) hold no
        // direction reliably.
        if (std::fabs(det) <= 1e-3F * perimeter * perimeter || perimeter >= best_perimeter) continue;
        // The direction is the origin of the offsets.
        const float wb = ((-a.x) * (c.y - a.y) - (c.x - a.x) * (-a.y)) / det;
        const float wc = ((b.x - a.x) * (-a.y) - (-a.x) * (b.y - a.y)) / det;
        const float wa = 1.0F - wb - wc;
        constexpr float kEdge = -1e-4F;  // on an edge counts as inside
        if (wa < kEdge || wb < kEdge || wc < kEdge) continue;
        best_perimeter = perimeter;
        best_range = wa * a.range + wb * b.range + wc * c.range;
      }
    }
  }
  return best_range;
}

// The first-seen time of the surface at range d in pixel i of `img`, relative to the image's
// opening stamp: that of the pixel's newest static point within tol of d (each passed its
// surface's time on, so the first match is enough: scanning for the oldest cost 20 % more
// detector time for no gain); NaN when there is none.
float SurfaceSinceRel(const DepthImage& img, std::size_t i, float d, float tol) {
  const StoredPoint* q = FirstStatic(img, i, d, tol);
  return q != nullptr ? q->SinceRel() : std::numeric_limits<float>::quiet_NaN();
}

// The first-seen time, minus t_p, of the surface of a point captured at t_p that lies at range d
// in pixel `px` (-1: none) of `newest`, the newest image (nullptr: none yet): inherited from
// the static points there within tol of d; 0 (new) where the image saw something else there or
// free space; -inf where it had no view (no image yet, out of its field of view), as nothing
// says such a surface is new.
float SurfaceSince(const ImageGeometry& geo, const DepthImage* newest, std::int32_t px, float d, double t_p,
                   float tol) {
  if (newest == nullptr || px < 0) return -kInf;
  const auto u = static_cast<std::size_t>(px);
  const float since = SurfaceSinceRel(*newest, u, d, tol);
  if (!std::isnan(since)) return std::min(0.0F, static_cast<float>(newest->open_s - t_p) + since);
  return newest->cells[u].count > 0 || geo.in_view[u] != 0 ? 0.0F : -kInf;
}

// q lies on a surface of its own frame, not at a depth edge: no same-frame neighbour differs in
// range by more than max_diff.
bool NotAnEdge(const ImageGeometry& geo, const DepthImage& img, const StoredPoint& q, float max_diff, float rad) {
  const int col = q.pixel % geo.width;
  const int row = q.pixel / geo.width;
  const int hw = std::max(1, geo.HalfWindow(rad, geo.hres));
  const int vw = std::max(1, geo.HalfWindow(rad, geo.vres));
  return !geo.ForWindow(col, row, hw, vw, [&](int i) {
    const auto ui = static_cast<std::size_t>(i);
    if (img.cells[ui].all_min >= q.range_m - max_diff && img.cells[ui].all_max <= q.range_m + max_diff) return false;
    for (std::int32_t k = img.cells[ui].head; k >= 0; k = img.points[static_cast<std::size_t>(k)].next) {
      const StoredPoint& r = img.points[static_cast<std::size_t>(k)];
      if (r.frame == q.frame && std::fabs(r.range_m - q.range_m) > max_diff) return true;
    }
    return false;
  });
}

// At most max_filled of the 8 neighbours of pixel i hold points (8: true without a look).
bool FreeAround(const ImageGeometry& geo, const DepthImage& img, std::size_t i, int max_filled) {
  if (max_filled >= 8) return true;
  const int col = static_cast<int>(i) % geo.width;
  const int row = static_cast<int>(i) / geo.width;
  int filled = 0;  // pixel i itself is empty
  return !geo.ForWindow(col, row, 1, 1, [&](int j) {
    filled += img.cells[static_cast<std::size_t>(j)].count > 0 ? 1 : 0;
    return filled > max_filled;
  });
}

// The background test 1 compares a point in pixel i against: the pixel's static range span;
// else free space at geo.free_range if is_free(pixel); failing both (and with
// o.neighbour_fallback), the union of the 3x3 pixels' backgrounds. lo = kInf: none.
template <class IsFree>
Background BackgroundOf(const ImageGeometry& geo, const DepthImage& img, std::size_t i, const DetectorOptions& o,
                        IsFree&& is_free) {
  Background b;
  const auto add = [&](std::size_t k) {
    const PixelCell& cell = img.cells[k];
    if (cell.static_min != kInf) {
      b.lo = std::min(b.lo, cell.static_min);
      b.hi = std::max(b.hi, cell.static_max);
      b.surface = 1;
    } else if (is_free(k)) {
      b.lo = std::min(b.lo, geo.free_range);
      b.hi = std::max(b.hi, geo.free_range);
    }
  };
  add(i);
  if (b.lo == kInf && o.neighbour_fallback) {
    const int col = static_cast<int>(i) % geo.width;
    const int row = static_cast<int>(i) / geo.width;
    geo.ForWindow(col, row, 1, 1, [&](int k) {
      add(static_cast<std::size_t>(k));
      return false;
    });
  }
  return b;
}

// Free space for test 1 in pixel k of `img` (with `free` on): empty, in the sensor's view, and at
// most o.free_max_filled_neighbours of its 8 neighbours hold points.
bool FreePixel(const ImageGeometry& geo, const DepthImage& img, std::size_t k, const DetectorOptions& o, bool free) {
  return free && img.cells[k].count == 0 && geo.in_view[k] != 0 &&
         FreeAround(geo, img, k, o.free_max_filled_neighbours);
}

// When an image closes: packs its static ranges and every pixel's background for test 1, once
// per image rather than once per point and image (O(points + pixels); a point then reads 12
// bytes where it read up to 9 cells and their neighbours). free_px: scratch (pixel k is free
// space).
void PackImage(const ImageGeometry& geo, DepthImage& img, const DetectorOptions& o, bool persistence, bool free,
               std::vector<std::uint8_t>& free_px) {
  img.PackRanges(persistence);
  const std::size_t n = img.cells.size();
  free_px.resize(n);
  for (std::size_t k = 0; k < n; ++k) free_px[k] = FreePixel(geo, img, k, o, free) ? 1 : 0;
  img.background.resize(n);
  const std::uint8_t* is_free = free_px.data();
  for (std::size_t i = 0; i < n; ++i) {
    img.background[i] = BackgroundOf(geo, img, i, o, [is_free](std::size_t k) { return is_free[k] != 0; });
  }
  img.background_free = free;
  img.packed = true;
}

// Test 1's occlusion of a point at range d against a background: 0 none, 1 it occludes a static
// surface, 3 it occludes free space only. The margin in double, then rounded to float. & and |:
// no branches, for OcclusionPass's loop.
std::uint8_t OcclusionOf(const Background& b, float d, const OcclusionParams& p) {
  const bool surface = b.surface != 0;
  const float margin =
      (!surface && p.has_free_margin) ? p.free_margin : static_cast<float>(p.enter_max + p.k_depth * d);
  const bool occludes = (b.lo != kInf) & ((d + margin < b.lo) | ((b.lo < d - p.enter_min) & (b.hi > d + margin)));
  return static_cast<std::uint8_t>(occludes ? (surface ? 1 : 3) : 0);
}

// Test 1 against one image: OcclusionOf p's background there.
// `free`: free space counts as background at geo.free_range (closed images only).
std::uint8_t OccludesStatic(const ImageGeometry& geo, const DepthImage& img, const Pixel& px, const DetectorOptions& o,
                            const OcclusionParams& p, bool free) {
  const auto own = static_cast<std::size_t>(px.row * geo.width + px.col);
  const Background b =
      img.packed && img.background_free == free
          ? img.background[own]
          : BackgroundOf(geo, img, own, o, [&](std::size_t k) { return FreePixel(geo, img, k, o, free); });
  return OcclusionOf(b, px.range_m, p);
}

// Test 1's occlusion against one closed image for n points at once, from the image's packed
// backgrounds: one pass per image (a 12-byte read and a few compares per point, without the
// per-point loop's branches around it). out[j]: OcclusionOf, 0 for a point outside the image
// or in its blind zone (where the image does not vote: the loop of the tests then reads one
// byte per image for most points).
void OcclusionPass(const ImageGeometry& geo, const Background* bg, const std::int32_t* pixel, const float* range,
                   std::size_t n, const OcclusionParams& p_in, std::uint8_t* out) {
  const OcclusionParams p = p_in;
  const float* blind_px = geo.blind_range_px.empty() ? nullptr : geo.blind_range_px.data();
  const float blind = geo.blind_range;
  for (std::size_t j = 0; j < n; ++j) {
    const std::int32_t px = pixel[j];
    const std::size_t u = static_cast<std::size_t>(px < 0 ? 0 : px);
    const std::uint8_t occ = OcclusionOf(bg[u], range[j], p);
    const bool sees = px >= 0 && !(range[j] < (blind_px != nullptr ? blind_px[u] : blind));
    out[j] = sees ? occ : 0;
  }
}

// Tests 2 and 3 against the newest image: the chain length of p (0: no link) and its rate.
int ChainLink(const ImageGeometry& geo, const DepthImage& img, const Pixel& px, double t_p_s, const ChainParams& c,
              Chain dir, float& rate_out) {
  const auto idx = static_cast<std::size_t>(px.row * geo.width + px.col);
  if (img.cells[idx].count == 0) return 0;
  const float d = px.range_m;
  const float dt_newest = static_cast<float>(t_p_s - img.open_s) - img.newest_rel_s;
  if (!(dt_newest > 0.0F)) return 0;
  const float m0 = std::min(c.occ_depth, c.v_min * dt_newest);
  if (dir == Chain::kAway ? !(d > img.cells[idx].all_max + m0) : !(d < img.cells[idx].all_min - m0)) return 0;
  if (ConsistentWithStatic(geo, img, px, c.cons_depth, c.cons_rad, c.cons_dis)) return 0;
  const int hw = geo.HalfWindow(c.occ_rad, geo.hres);
  const int vw = geo.HalfWindow(c.occ_rad, geo.vres);
  const float t_rel = static_cast<float>(t_p_s - img.open_s);
  int best = 0;
  float best_rate = 0.0F;
  geo.ForWindow(px.col, px.row, hw, vw, [&](int i) {
    for (std::int32_t k = img.cells[static_cast<std::size_t>(i)].head; k >= 0;
         k = img.points[static_cast<std::size_t>(k)].next) {
      const StoredPoint& q = img.points[static_cast<std::size_t>(k)];
      const float dt = t_rel - q.t_rel_s;
      if (!(dt > 0.0F)) continue;
      const float m = std::min(c.occ_depth, c.v_min * dt);
      const float gap = dir == Chain::kAway ? d - q.range_m : q.range_m - d;
      if (!(gap > m)) continue;
      const float rate = gap / dt;
      const int q_chain = dir == Chain::kAway ? q.chain2 : q.chain3;
      const float q_rate = dir == Chain::kAway ? q.rate2_mps : q.rate3_mps;
      if (q_chain > 0 && std::fabs(rate - q_rate) > c.acc * dt) continue;
      if (q_chain + 1 <= best) continue;
      if (!NotAnEdge(geo, img, q, c.edge_depth, c.edge_rad)) continue;
      best = q_chain + 1;
      best_rate = rate;
    }
    return false;
  });
  rate_out = best_rate;
  return std::min(best, 255);
}

// A static point (a persistent one if asked) of the 3x3 pixels around px in `img` lies within
// tol of its range.
bool StaticAround(const ImageGeometry& geo, const DepthImage& img, const Pixel& px, float tol, bool persistent_only) {
  return geo.ForWindowRuns(px.col, px.row, 1, 1, [&](int first, int last) {
    return StaticInRun(img, first, last, px.range_m, tol, persistent_only);
  });
}

// Test 4 against the newest image: the generation of the moving surface p continues (the least
// of the dynamic points within range of p in the 3x3 pixels around it), or kNoGeneration when
// none does. The caller checks the static points.
std::uint8_t CarryGeneration(const ImageGeometry& geo, const DepthImage& img, const Pixel& px, double t_p_s,
                             const DetectorOptions& o) {
  const float d = px.range_m;
  const float t_rel = static_cast<float>(t_p_s - img.open_s);
  const auto depth = static_cast<float>(o.carry_depth_m);
  const auto speed = static_cast<float>(o.carry_speed_mps);
  std::uint8_t best = kNoGeneration;
  geo.ForWindow(px.col, px.row, 1, 1, [&](int i) {
    const PixelCell& cell = img.cells[static_cast<std::size_t>(i)];
    if (cell.min_generation >= best) return false;
    for (std::int32_t k = cell.head; k >= 0; k = img.points[static_cast<std::size_t>(k)].next) {
      const StoredPoint& q = img.points[static_cast<std::size_t>(k)];
      if (q.state < kDynamic) continue;
      const auto g = static_cast<std::uint8_t>(q.state - kDynamic);
      if (g < best && std::fabs(q.range_m - d) <= depth + speed * std::max(0.0F, t_rel - q.t_rel_s)) best = g;
    }
    return false;
  });
  return best;
}

// Marks the 3x3 pixels around pixel i of `img` as near a dynamic point test 4 may continue. Out
// of line: inlined into the insertion loop, it made the whole detector slower (measured).
[[gnu::noinline]] void MarkCarryNear(const ImageGeometry& geo, DepthImage& img, std::size_t i) {
  geo.ForWindow(static_cast<int>(i) % geo.width, static_cast<int>(i) / geo.width, 1, 1, [&](int k) {
    img.carry_near[static_cast<std::size_t>(k)] = 1;
    return false;
  });
}

}  // namespace

MovingPointDetector::MovingPointDetector(const DetectorOptions& options) : options_(options) {
  options_.Validate().ThrowIfError("detector options");
  impl_ = std::make_unique<Impl>();
  ImageGeometry& g = impl_->geo;
  g.width = options_.ImageWidth();
  g.height = options_.ImageHeight();
  g.wrap = options_.FullCircle();
  g.az_min = static_cast<float>(options_.az_min_deg * kDeg);
  g.el_min = static_cast<float>(options_.el_min_deg * kDeg);
  g.hres = static_cast<float>(options_.hor_res_rad);
  g.vres = static_cast<float>(options_.ver_res_rad);
  g.inv_hres = 1.0F / g.hres;
  g.inv_vres = 1.0F / g.vres;
  g.max_window = options_.max_window_px;
  const auto pixels = static_cast<std::size_t>(g.width) * static_cast<std::size_t>(g.height);
  g.free_range = static_cast<float>(options_.free_space_range_m);
  g.in_view.assign(pixels, 0);
  // Corner k (0-3) of pixel (c, r): its azimuth and elevation.
  const auto corner = [&g](int c, int r, int k) {
    return std::pair<double, double>{g.az_min + (c + (k & 1)) * static_cast<double>(g.hres),
                                     g.el_min + (r + (k >> 1)) * static_cast<double>(g.vres)};
  };
  // The pinhole view's half-width tangents (free_hfov_deg, free_vfov_deg).
  const double th = std::tan(0.5 * options_.free_hfov_deg * kDeg);
  const double tv = std::tan(0.5 * options_.free_vfov_deg * kDeg);
  if (g.free_range > 0.0F) {
    // A pixel is in view when all four corners are (so a partly covered pixel never counts).
    const auto corner_in_view = [&](double az, double el) {
      if (!options_.free_space_pinhole) return el >= options_.free_el_min_deg * kDeg && el <= options_.free_el_max_deg * kDeg;
      const Eigen::Vector3d d(std::cos(el) * std::cos(az), std::cos(el) * std::sin(az), std::sin(el));
      return d.x() > 0.0 && std::fabs(d.y()) <= th * d.x() && std::fabs(d.z()) <= tv * d.x();
    };
    for (int r = 0; r < g.height; ++r) {
      for (int c = 0; c < g.width; ++c) {
        bool in = true;
        for (int k = 0; k < 4 && in; ++k) {
          const auto [az, el] = corner(c, r, k);
          in = corner_in_view(az, el);
        }
        g.in_view[static_cast<std::size_t>(r * g.width + c)] = in ? 1 : 0;
      }
    }
  }
  g.blind_range = static_cast<float>(options_.min_range_m);
  if (options_.free_space_pinhole && options_.min_range_m > 0.0) {
    // Every point of a pixel came from a frame whose view held it, so its depth-to-range ratio
    // was at least that of the view's corner ray: the image's margin pixels (filled by frames
    // turned against the image's own orientation) are blind to that ray's range at most.
    // An unbounded view (a field of view of 0): no floor.
    const double fov_ratio =
        options_.free_hfov_deg > 0.0 && options_.free_vfov_deg > 0.0 ? 1.0 / std::sqrt(1.0 + th * th + tv * tv) : 0.0;
    g.blind_range_px.assign(pixels, kInf);
    for (int r = 0; r < g.height; ++r) {
      for (int c = 0; c < g.width; ++c) {
        double ratio = 1.0;  // depth / range along the pixel's corner rays
        for (int k = 0; k < 4; ++k) {
          const auto [az, el] = corner(c, r, k);
          ratio = std::min(ratio, std::cos(el) * std::cos(az));
        }
        ratio = std::max(ratio, fov_ratio);
        // Behind an unbounded pinhole (ratio <= 0) nothing is ever seen: every range is blind.
        if (ratio > 0.0) {
          g.blind_range_px[static_cast<std::size_t>(r * g.width + c)] =
              static_cast<float>(options_.min_range_m / ratio);
        }
      }
    }
  }
  impl_->images.resize(static_cast<std::size_t>(options_.max_depth_images));
  for (DepthImage& img : impl_->images) {
    img.Allocate(pixels, static_cast<std::size_t>(options_.max_points_per_image), options_.interp_half_px1 > 0);
  }
  const DetectorOptions& o = options_;
  auto f = [](double v) { return static_cast<float>(v); };
  impl_->away = {f(o.v_min2_mps),      f(o.acc2_mps2),         f(o.occ_depth2_m),
                 f(o.occ_rad2),        f(o.map_cons_depth2_m), f(o.map_cons_rad2),
                 f(o.map_cons_dis2_m), f(o.depth_cons_max2_m), f(o.depth_cons_rad2),
                 o.occluded_times2};
  impl_->towards = {f(o.v_min3_mps),      f(o.acc3_mps2),         f(o.occ_depth3_m),
                    f(o.occ_rad3),        f(o.map_cons_depth3_m), f(o.map_cons_rad3),
                    f(o.map_cons_dis3_m), f(o.depth_cons_max3_m), f(o.depth_cons_rad3),
                    o.occluded_times3};
  impl_->occlusion_params = {o.free_margin_m >= 0.0, f(o.free_margin_m), o.enter_max_m, o.k_depth_per_m,
                             f(o.enter_min_m)};
  impl_->frame_out.Configure(options_);
}

MovingPointDetector::~MovingPointDetector() = default;
MovingPointDetector::MovingPointDetector(MovingPointDetector&&) noexcept = default;
MovingPointDetector& MovingPointDetector::operator=(MovingPointDetector&&) noexcept = default;

int MovingPointDetector::ImagesInUse() const {
  int n = 0;
  for (const DepthImage& img : impl_->images) n += img.in_use ? 1 : 0;
  return n;
}

std::size_t MovingPointDetector::MemoryBytes() const {
  std::size_t bytes = sizeof(*this) + sizeof(Impl);
  for (const DepthImage& img : impl_->images) bytes += img.Bytes();
  for (const PendingFrame& f : impl_->pending) bytes += f.points.capacity() * sizeof(PendingPoint);
  for (const PendingFrame& f : impl_->spare) bytes += f.points.capacity() * sizeof(PendingPoint);
  bytes += impl_->p_W.capacity() * sizeof(Eigen::Vector3f) + impl_->valid.capacity() +
           impl_->newest_pixel.capacity() * sizeof(std::int32_t) + impl_->newest_range.capacity() * sizeof(float) +
           impl_->event_generation.capacity() + impl_->label_generation.capacity() + impl_->occlusion.capacity() +
           impl_->free_px.capacity();
  bytes += (impl_->input_index.capacity() + impl_->proj_pixel.capacity() + impl_->order.capacity() +
            impl_->block_start.capacity() + impl_->pixel_start.capacity() + impl_->slot.capacity() +
            impl_->tmp_i32.capacity()) *
           sizeof(std::int32_t);
  bytes += (impl_->sx.capacity() + impl_->sy.capacity() + impl_->sz.capacity() + impl_->sdt.capacity() +
            impl_->proj_range.capacity() + impl_->tmp_f32.capacity()) *
           sizeof(float);
  bytes += impl_->frame_out.MemoryBytes() + impl_->geo.in_view.capacity() +
           impl_->geo.blind_range_px.capacity() * sizeof(float);
  return bytes;
}

Status MovingPointDetector::Detect(double stamp_s, const Pose& T_WS, const std::vector<Point>& points_S,
                                   FrameLabels& labels) {
  labels.point_out.clear();
  labels.frame_out.clear();
  labels.test.clear();
  Impl& m = *impl_;
  if (!std::isfinite(stamp_s)) return Status::Invalid("frame stamp is not finite");
  if (!(stamp_s > m.last_stamp_s)) {
    return Status::Invalid("frame stamp " + FormatFieldValue(stamp_s) + " s is not after the previous frame's " +
                           FormatFieldValue(m.last_stamp_s) + " s (time went backwards or repeated)");
  }
  if (!T_WS.AllFinite() || T_WS.p.cwiseAbs().maxCoeff() > kMaxAbsCoordinateM) {
    return Status::Invalid("sensor pose at " + FormatFieldValue(stamp_s) + " s is not finite or farther than 1e5 m");
  }
  if (Status s = CheckUnitRotation(T_WS, "sensor pose at " + FormatFieldValue(stamp_s) + " s"); !s.ok()) return s;
  m.last_stamp_s = stamp_s;
  ++stats_.frames;
  const std::uint32_t serial = m.serial++;

  // 1. Frames older than the buffer delay enter the depth images, with their final labels.
  while (!m.pending.empty() && m.pending.front().stamp_s <= stamp_s - options_.buffer_delay_s + 1e-9) {
    PendingFrame& f = m.pending.front();
    const int n_img = static_cast<int>(m.images.size());
    DepthImage* img = m.newest >= 0 ? &m.images[static_cast<std::size_t>(m.newest)] : nullptr;
    if (img == nullptr || f.stamp_s - img->open_s >= options_.depth_image_dur_s - 1e-6) {
      if (img != nullptr && options_.packed_images) {
        PackImage(m.geo, *img, options_, options_.static_persist_s > 0.0, m.geo.free_range > 0.0F, m.free_px);
      }
      m.newest = (m.newest + 1) % n_img;
      img = &m.images[static_cast<std::size_t>(m.newest)];
      img->Open(f.stamp_s, f.T_WS);
    }
    const auto max_pix = static_cast<std::uint8_t>(options_.max_pixel_points);
    const std::size_t capacity = static_cast<std::size_t>(options_.max_points_per_image);
    const float base_rel = static_cast<float>(f.stamp_s - img->open_s);
    const auto persist = static_cast<float>(options_.static_persist_s);
    const bool with_subpixel = options_.interp_half_px1 > 0;
    // Every point's pixel first, in one vectorized pass.
    const std::size_t np = f.points.size();
    m.GrowScratch(np, 1);
    for (std::size_t j = 0; j < np; ++j) {
      m.sx[j] = f.points[j].p_W.x();
      m.sy[j] = f.points[j].p_W.y();
      m.sz[j] = f.points[j].p_W.z();
    }
    m.geo.ProjectBatch(img->R_IW, img->t_IW, m.sx.data(), m.sy.data(), m.sz.data(), np, m.proj_pixel.data(),
                       m.proj_range.data());
    // They enter in pixel order (a counting sort), so that each pixel's points of one frame, and
    // those of the pixels beside it in its row, lie side by side in the image's pool: the list
    // walks of the tests read fewer cache lines than in input order (a LiDAR's scan scatters
    // them). Measured in flight only (docs/detect.md). Within a pixel by range (then position),
    // not in input order: a list's order decides which static point a point inherits its
    // surface's first-seen time from, a tie between equally long chain links, and which points
    // a full pixel drops, and the labels must not depend on the order a driver gives the points.
    m.pixel_start.assign(m.geo.in_view.size() + 1, 0);
    for (std::size_t j = 0; j < np; ++j) {
      if (m.proj_pixel[j] >= 0) ++m.pixel_start[static_cast<std::size_t>(m.proj_pixel[j]) + 1];
    }
    std::partial_sum(m.pixel_start.begin(), m.pixel_start.end(), m.pixel_start.begin());
    m.order.resize(static_cast<std::size_t>(m.pixel_start.back()));
    for (std::size_t j = 0; j < np; ++j) {
      if (m.proj_pixel[j] >= 0) {
        m.order[static_cast<std::size_t>(m.pixel_start[static_cast<std::size_t>(m.proj_pixel[j])]++)] =
            static_cast<std::int32_t>(j);
      }
    }
    // By range, then position, then index: only points at the very same place keep their input
    // order.
    const auto before = [&](std::int32_t x, std::int32_t y) {
      const float rx = m.proj_range[static_cast<std::size_t>(x)];
      const float ry = m.proj_range[static_cast<std::size_t>(y)];
      if (rx != ry) return rx < ry;
      const auto key = [&](std::int32_t j) {
        return std::make_pair(PositionBits(f.points[static_cast<std::size_t>(j)].p_W), j);
      };
      return key(x) < key(y);
    };
    // Each pixel's run (std::sort sorts a short one by insertion).
    std::int32_t* ord = m.order.data();
    for (std::size_t a = 0; a < m.order.size();) {
      const std::int32_t px = m.proj_pixel[static_cast<std::size_t>(ord[a])];
      std::size_t b = a + 1;
      while (b < m.order.size() && m.proj_pixel[static_cast<std::size_t>(ord[b])] == px) ++b;
      if (b - a > 1) std::sort(ord + a, ord + b, before);
      a = b;
    }
    for (const std::int32_t oj : m.order) {
      const auto j = static_cast<std::size_t>(oj);
      const PendingPoint& p = f.points[j];
      const auto idx = static_cast<std::size_t>(m.proj_pixel[j]);
      PixelCell& cell = img->cells[idx];
      if (cell.count >= max_pix || img->points.size() >= capacity) {
        ++stats_.dropped_points;
        continue;
      }
      StoredPoint s;
      s.range_m = m.proj_range[j];
      s.t_rel_s = base_rel + p.dt_s;
      s.rate2_mps = p.rate2_mps;
      s.rate3_mps = p.rate3_mps;
      s.next = cell.head;
      s.pixel = static_cast<std::int32_t>(idx);
      s.frame = static_cast<std::uint16_t>(f.serial);
      s.state = p.state;
      s.chain2 = p.chain2;
      s.chain3 = p.chain3;
      s.age_ms = static_cast<std::uint16_t>(std::min(-1e3F * p.since_s + 0.5F, static_cast<float>(kAlwaysSeenMs)));
      s.persistent = -p.since_s >= persist ? 1 : 0;
      cell.head = static_cast<std::int32_t>(img->points.size());
      img->points.push_back(s);
      if (with_subpixel) {
        float frac_col = 0.0F;
        float frac_row = 0.0F;
        m.geo.SubPixelOf(img->R_IW, img->t_IW, m.sx[j], m.sy[j], m.sz[j], s.pixel, frac_col, frac_row);
        img->subpixel.push_back(
            static_cast<std::uint16_t>(QuantizeFraction(frac_col) << 8 | QuantizeFraction(frac_row)));
      }
      ++cell.count;
      img->newest_rel_s = std::max(img->newest_rel_s, s.t_rel_s);
      cell.all_min = std::min(cell.all_min, s.range_m);
      cell.all_max = std::max(cell.all_max, s.range_m);
      if (s.state == kStatic) {
        cell.static_min = std::min(cell.static_min, s.range_m);
        cell.static_max = std::max(cell.static_max, s.range_m);
      } else if (s.state >= kDynamic) {
        cell.min_generation = std::min<std::uint8_t>(cell.min_generation, s.state - kDynamic);
        if (s.state - kDynamic < options_.carry_generations) MarkCarryNear(m.geo, *img, idx);
      }
    }
    m.spare.push_back(std::move(f));
    m.pending.pop_front();
  }

  const std::size_t n = points_S.size();
  stats_.points += n;
  if (n == 0) ++stats_.empty_frames;
  labels.point_out.assign(n, PointLabel::kStatic);
  m.event_generation.assign(n, kNoGeneration);
  labels.test.assign(n, 0);

  // The frame's record for the buffer.
  PendingFrame rec;
  if (!m.spare.empty()) {
    rec = std::move(m.spare.back());
    m.spare.pop_back();
  }
  rec.stamp_s = stamp_s;
  rec.serial = serial;
  rec.T_WS = T_WS;
  rec.points.clear();

  // 2. The three tests, against the images as they were before this frame.
  m.p_W.resize(n);
  m.valid.assign(n, 0);
  m.newest_pixel.assign(n, -1);
  m.newest_range.resize(n);
  const Eigen::Matrix3f R_WS = T_WS.R().cast<float>();
  const Eigen::Vector3f t_WS = T_WS.p.cast<float>();
  const int n_img = static_cast<int>(m.images.size());
  // T_IS per image in use, newest first.
  struct View {
    const DepthImage* img;
    Eigen::Matrix3f R_IS;
    Eigen::Vector3f t_IS;
  };
  View views[64];
  int n_views = 0;
  for (int age = 0; age < n_img; ++age) {
    const DepthImage* img = m.Image(age);
    if (img == nullptr) break;
    views[n_views++] = {img, img->R_IW * R_WS, img->R_IW * t_WS + img->t_IW};
  }
  const float min_r = static_cast<float>(options_.min_range_m);
  const float max_r = static_cast<float>(options_.max_range_m);
  const int thr1 = options_.occluded_map_thr1;
  const int free_thr1 = options_.free_votes1 > 0 ? options_.free_votes1 : thr1;
  const bool free_space = m.geo.free_range > 0.0F;
  const bool persistence = options_.static_persist_s > 0.0;
  const auto cons_depth1 = static_cast<float>(options_.map_cons_depth1_m);
  const auto cons_depth1_per_m = static_cast<float>(options_.map_cons_depth1_per_m);
  const int interp_half1 = options_.interp_half_px1;
  const auto interp_depth1 = static_cast<float>(options_.interp_depth1_m);
  const auto interp_depth1_per_m = static_cast<float>(options_.interp_depth1_per_m);
  const auto interp_span1 = static_cast<float>(options_.interp_span1);
  // 2a. In input order: validity and world coordinates; the valid points, compacted (index j,
  // their slot in the frame's record), in the sensor frame for the projections.
  m.GrowScratch(n, std::max(n_views, 1));
  std::size_t n_valid = 0;
  for (std::size_t i = 0; i < n; ++i) {
    const Point& pt = points_S[i];
    const Eigen::Vector3f p_S(pt.x, pt.y, pt.z);
    if (!p_S.allFinite() || !std::isfinite(pt.dt_s)) {
      ++stats_.skipped_points;
      continue;
    }
    const float r = p_S.norm();
    if (r < min_r || r > max_r) {
      ++stats_.out_of_range;
      continue;
    }
    m.valid[i] = 1;
    m.p_W[i] = R_WS * p_S + t_WS;
    m.sx[n_valid] = pt.x;
    m.sy[n_valid] = pt.y;
    m.sz[n_valid] = pt.z;
    m.sdt[n_valid] = std::max(0.0F, pt.dt_s);
    m.input_index[n_valid++] = static_cast<std::int32_t>(i);
  }
  rec.points.resize(n_valid);
  // 2b. The valid points projected into the newest image, one vectorized pass.
  const auto pixel_in = [&](int k, std::size_t j) {
    const std::size_t u = static_cast<std::size_t>(k) * n_valid + j;
    return m.geo.PixelAt(m.proj_pixel[u], m.proj_range[u]);
  };
  if (n_views > 0) {
    m.geo.ProjectBatch(views[0].R_IS, views[0].t_IS, m.sx.data(), m.sy.data(), m.sz.data(), n_valid,
                       m.proj_pixel.data(), m.proj_range.data());
  }
  // 2c. The tests visit the points in blocks of 4 x 4 pixels of the newest image (a stable
  // counting sort), so that consecutive points read the same pixels of every image: a scanning
  // LiDAR's points come in no spatial order, and the tests' cost is mostly cache misses. The
  // compacted points are permuted into that order, so that the tests read their own data in
  // sequence too; m.slot keeps each one's place in input order, where the frame's record holds
  // it (step 1 then sorts the record by pixel, and within a pixel by range).
  // Points that mostly come in that order already (a depth camera's raster) keep theirs: sorting
  // them cost more than it saved. Each point's outcome depends only on the images, so the order
  // changes no label.
  const int bw = (m.geo.width + 3) / 4;
  const auto n_blocks = static_cast<std::size_t>(bw * ((m.geo.height + 3) / 4) + 1);  // last: no pixel
  m.block_start.assign(n_blocks + 1, 0);
  const auto block_of = [&](std::size_t j) {
    const std::int32_t px = n_views > 0 ? m.proj_pixel[j] : -1;
    return px < 0 ? n_blocks - 1 : static_cast<std::size_t>((px / m.geo.width / 4) * bw + (px % m.geo.width) / 4);
  };
  std::size_t same_block = 0;  // consecutive points in the same block
  for (std::size_t j = 0, prev = n_blocks; j < n_valid; ++j) {
    const std::size_t b = block_of(j);
    ++m.block_start[b + 1];
    same_block += b == prev ? 1 : 0;
    prev = b;
  }
  m.slot.resize(n_valid);
  for (std::size_t j = 0; j < n_valid; ++j) m.slot[j] = static_cast<std::int32_t>(j);
  if (2 * same_block < n_valid) {
    for (std::size_t b = 0; b < n_blocks; ++b) m.block_start[b + 1] += m.block_start[b];
    m.order.resize(n_valid);
    for (std::size_t j = 0; j < n_valid; ++j) {
      m.order[j] = m.block_start[block_of(j)]++;  // where point j goes
    }
    const auto permute = [&](auto* a, auto& tmp) {
      for (std::size_t j = 0; j < n_valid; ++j) tmp[static_cast<std::size_t>(m.order[j])] = a[j];
      std::copy(tmp.begin(), tmp.begin() + static_cast<std::ptrdiff_t>(n_valid), a);
    };
    permute(m.input_index.data(), m.tmp_i32);
    permute(m.slot.data(), m.tmp_i32);
    permute(m.proj_pixel.data(), m.tmp_i32);
    for (float* a : {m.sx.data(), m.sy.data(), m.sz.data(), m.sdt.data(), m.proj_range.data()}) permute(a, m.tmp_f32);
  }
  // 2d. Into the older images, one vectorized pass each (test 1 would stop early for some;
  // computing all is still cheaper).
  for (int k = 1; k < n_views; ++k) {
    const std::size_t off = static_cast<std::size_t>(k) * n_valid;
    m.geo.ProjectBatch(views[k].R_IS, views[k].t_IS, m.sx.data(), m.sy.data(), m.sz.data(), n_valid,
                       m.proj_pixel.data() + off, m.proj_range.data() + off);
  }
  for (std::size_t j = 0; j < n_valid && n_views > 0; ++j) {
    const auto i = static_cast<std::size_t>(m.input_index[j]);
    m.newest_pixel[i] = m.proj_pixel[j];
    m.newest_range[i] = m.proj_range[j];
  }
  // Test 1's occlusion of point j against closed image k: 0 outside it and in its blind zone.
  const auto occlusion_at = [&](int k, std::size_t j) -> std::uint8_t {
    const DepthImage& img = *views[k].img;
    const std::size_t u = static_cast<std::size_t>(k) * n_valid + j;
    const std::int32_t pixel = m.proj_pixel[u];
    const float range = m.proj_range[u];
    if (pixel < 0 || m.geo.InBlindZone(pixel, range)) return 0;
    return OccludesStatic(m.geo, img, m.geo.PixelAt(pixel, range), options_, m.occlusion_params, free_space);
  };
  // Against every closed image but the oldest, image by image. The loop below reaches the
  // oldest only for points with a vote already (with the reference's two votes needed), so it
  // asks for that code point by point.
  m.occlusion.resize(static_cast<std::size_t>(std::max(n_views, 1)) * n_valid);
  for (int k = 1; k + 1 < n_views; ++k) {
    const DepthImage& img = *views[k].img;
    const std::size_t off = static_cast<std::size_t>(k) * n_valid;
    if (img.packed && img.background_free == free_space) {
      OcclusionPass(m.geo, img.background.data(), m.proj_pixel.data() + off, m.proj_range.data() + off, n_valid,
                    m.occlusion_params, m.occlusion.data() + off);
    } else {  // packed_images off
      for (std::size_t j = 0; j < n_valid; ++j) m.occlusion[off + j] = occlusion_at(k, j);
    }
  }
  // 2e. The three tests, against the images as they were before this frame.
  for (std::size_t j = 0; j < n_valid; ++j) {
    const auto i = static_cast<std::size_t>(m.input_index[j]);
    const double t_p = stamp_s + m.sdt[j];
    PendingPoint pp;
    pp.p_W = m.p_W[i];
    pp.dt_s = m.sdt[j];
    int fired = 0;
    bool suspect = false;
    const Pixel newest_px = n_views > 0 ? pixel_in(0, j) : Pixel{};
    if (n_views > 0) {
      // Test 1, newest image first; stop once the votes are reached or out of reach.
      int votes = 0;
      int free_votes = 0;  // votes against free space only (closed images, k > 0)
      for (int k = 0; k < n_views; ++k) {
        // Images that can still make thr1 votes; past them only free space can still fire.
        const bool surface_reach = votes + (n_views - k) >= thr1;
        if (!surface_reach && (!free_space || k == 0 || free_votes + (n_views - k) < free_thr1)) break;
        const View& v = views[k];
        // An image holds almost nothing nearer than min_range_m to its viewpoint (the sensor's
        // blind zone: no return, and no point stored; each frame's from its own pose), so where
        // p lay that near it, what the image saw beyond p's place says nothing about p. A box
        // face coming out of the blind zone as the vehicle backs away or turns beside it would
        // otherwise occlude the surfaces and the free space seen past it (docs/detect.md). The
        // closed images' codes are 0 there (and outside them), as where p occludes nothing:
        // each is no vote.
        if (k == 0 && (!newest_px.ok || m.geo.InBlindZone(newest_px))) continue;
        const std::uint8_t occ = k == 0 ? OccludesStatic(m.geo, *v.img, newest_px, options_, m.occlusion_params, false)
                                 : k + 1 == n_views ? occlusion_at(k, j)
                                                    : m.occlusion[static_cast<std::size_t>(k) * n_valid + j];
        if (occ == 0) continue;
        const Pixel px = k == 0 ? newest_px : pixel_in(k, j);
        // A vote: p occludes the image's static background and no static point of the image
        // lies near it. One vote makes p a suspect; occlusion alone does not, or a surface seen
        // at a grazing angle, whose pixels mix it with the background beyond, holds its own
        // points out of the static map and makes the next frame's points occlude even more.
        // With persistence, a vote that only young static points would have stopped fires but
        // makes no suspect: holding such points out would repeat that cascade on new surfaces.
        const auto consistent = [&](bool persistent_only) {
          if (ConsistentWithStatic(m.geo, *v.img, px, cons_depth1 + cons_depth1_per_m * px.range_m,
                                   static_cast<float>(options_.map_cons_rad1),
                                   static_cast<float>(options_.map_cons_dis1_m), persistent_only)) {
            return true;
          }
          if (interp_half1 == 0) return false;
          // The point's place within its pixel of image k.
          float frac_col = 0.0F;
          float frac_row = 0.0F;
          m.geo.SubPixelOf(v.R_IS, v.t_IS, m.sx[j], m.sy[j], m.sz[j], px.row * m.geo.width + px.col, frac_col,
                           frac_row);
          const float r = InterpolatedStaticRange(m.geo, *v.img, px.col, px.row, frac_col, frac_row, interp_half1,
                                                  interp_span1 * px.range_m, persistent_only);
          return std::fabs(r - px.range_m) <= interp_depth1 + interp_depth1_per_m * px.range_m;  // false for NaN
        };
        const bool free_only = occ == 3;
        const bool vote = !consistent(persistence);
        if (!surface_reach && !(vote && free_only)) continue;  // only a free-space vote counts here
        suspect = suspect || (vote && (!persistence || !consistent(false)));
        if (vote && (++votes >= thr1 || (free_only && ++free_votes >= free_thr1))) {
          fired = 1;
          break;
        }
      }
      // Tests 2 and 3 chain through every point, so they run even when test 1 fired.
      if (newest_px.ok) {
        float rate = 0.0F;
        const int c2 = ChainLink(m.geo, *views[0].img, newest_px, t_p, m.away, Chain::kAway, rate);
        if (c2 > 0) {
          pp.chain2 = static_cast<std::uint8_t>(c2);
          pp.rate2_mps = rate;
          if (fired == 0 && c2 >= m.away.times) fired = 2;
        } else {
          const int c3 = ChainLink(m.geo, *views[0].img, newest_px, t_p, m.towards, Chain::kTowards, rate);
          if (c3 > 0) {
            pp.chain3 = static_cast<std::uint8_t>(c3);
            pp.rate3_mps = rate;
            if (fired == 0 && c3 >= m.towards.times) fired = 3;
          }
        }
      }
    }
    std::uint8_t generation = fired != 0 ? 0 : kNoGeneration;
    if (fired == 0 && options_.carry_generations > 0 && newest_px.ok &&
        views[0].img->carry_near[static_cast<std::size_t>(m.proj_pixel[j])] != 0) {
      std::uint8_t g = CarryGeneration(m.geo, *views[0].img, newest_px, t_p, options_);
      // Not on a surface the newest image holds static, nor one an older image holds static
      // and persistent (a box the object's frame-out box took).
      for (int k = 0; k < n_views && g < options_.carry_generations; ++k) {
        const Pixel px = k == 0 ? newest_px : pixel_in(k, j);
        if (px.ok &&
            StaticAround(m.geo, *views[k].img, px, static_cast<float>(options_.carry_depth_m), k > 0 && persistence)) {
          g = kNoGeneration;
        }
      }
      if (g < options_.carry_generations) {
        fired = 4;
        generation = static_cast<std::uint8_t>(g + 1);
      }
    }
    m.event_generation[i] = generation;
    pp.suspect = (suspect && options_.hold_suspects) ? 1 : 0;
    if (persistence) {
      // A point that fired is new where it is; the others inherit.
      pp.since_s = fired != 0 ? 0.0F
                              : SurfaceSince(m.geo, n_views > 0 ? views[0].img : nullptr, m.newest_pixel[i],
                                             m.newest_range[i], t_p, static_cast<float>(options_.persist_tol_m));
    }
    if (fired != 0) {
      labels.point_out[i] = PointLabel::kDynamic;
      labels.test[i] = static_cast<std::uint8_t>(fired);
      (fired == 1 ? stats_.fired1 : fired == 2 ? stats_.fired2 : fired == 3 ? stats_.fired3 : stats_.fired4) += 1;
    }
    rec.points[static_cast<std::size_t>(m.slot[j])] = pp;
  }

  // 3. Frame-out: whole objects from the event points.
  if (options_.frame_out) {
    // Asked only for the points near a cluster; the callback holds one pointer (no
    // allocation in std::function).
    struct SeenCheck {
      const std::int32_t* pixel;
      const float* range;
      const DepthImage* newest;
      float tol;
    } check{m.newest_pixel.data(), m.newest_range.data(), n_views > 0 ? views[0].img : nullptr,
            static_cast<float>(options_.seen_static_tol_m)};
    const auto seen_static = [c = &check](std::size_t i) {
      const std::int32_t px = c->pixel[i];
      return c->tol > 0.0F && px >= 0 && SeenStatic(*c->newest, static_cast<std::size_t>(px), c->range[i], c->tol);
    };
    m.frame_out.Run(m.p_W, m.valid, seen_static, labels.point_out, m.event_generation, serial, labels.frame_out,
                    m.label_generation, stats_);
  } else {
    labels.frame_out = labels.point_out;
    m.label_generation.assign(m.event_generation.begin(), m.event_generation.end());
  }

  // 4. The frame waits for the buffer delay with its final labels.
  for (std::size_t j = 0; j < n_valid; ++j) {
    const auto i = static_cast<std::size_t>(m.input_index[j]);
    PendingPoint& pp = rec.points[static_cast<std::size_t>(m.slot[j])];
    pp.state =
        labels.frame_out[i] == PointLabel::kDynamic
            // kNoGeneration (a kept cluster without events, trust_ratio 0) is stored as 253:
            // beyond any carry_generations, so never continued.
            ? static_cast<std::uint8_t>(kDynamic + std::min<int>(m.label_generation[i], kNoGeneration - kDynamic))
            : (pp.suspect != 0 ? kHeld : kStatic);
  }
  m.pending.push_back(std::move(rec));
  return Status::Ok();
}

}  // namespace dynfly::detect
