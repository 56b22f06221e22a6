// The detector's evaluation (dynfly eval-detect) on a real recording, the option setter of
// --set, and docs/detect.md kept complete.
#include <gtest/gtest.h>

#include <unistd.h>
#include <filesystem>
#include <fstream>
#include <map>
#include <sstream>

#include "dynfly/bench/detect_eval.hpp"
#include "dynfly/bench/track_eval.hpp"
#include "dynfly/bench/trial.hpp"
#include "dynfly/io/sequence.hpp"
#include "dynfly/sim/recording.hpp"
#include "dynfly/sim/scene.hpp"

namespace dynfly::bench {
namespace {

namespace fs = std::filesystem;

// A 3 s recording of paper_scene1 (depth camera), made once per test process and removed at exit.
struct TempRecording {
  std::string dir;
  TempRecording() {
    dir = (fs::temp_directory_path() / ("dynfly_detect_eval_" + std::to_string(::getpid()))).string();
    sim::RecordOptions o;
    o.out_dir = dir;
    o.duration_s = 3.0;
    sim::Record(sim::LoadScene("paper_scene1"), o);
  }
  ~TempRecording() {
    std::error_code ec;
    fs::remove_all(dir, ec);
  }
};

const std::string& Recording() {
  static const TempRecording recording;
  return recording.dir;
}

TEST(ScoreTest, IouPrecisionRecallFromCounts) {
  const MovingScore s = Score(6, 2, 4);
  EXPECT_DOUBLE_EQ(s.iou, 6.0 / 12.0);
  EXPECT_DOUBLE_EQ(s.precision, 6.0 / 8.0);
  EXPECT_DOUBLE_EQ(s.recall, 6.0 / 10.0);
  const MovingScore z = Score(0, 0, 0);
  EXPECT_EQ(z.iou, 0.0);
  EXPECT_EQ(z.precision, 0.0);
}

TEST(DetectEvalTest, FindsTheSpheresOfPaperScene1) {
  DetectEvalOptions o;
  o.out_dir = Recording() + "/predicted";
  const DetectEvalResult r = EvaluateDetection(Recording(), o);
  EXPECT_EQ(r.preset, "depth_camera");  // auto: from sequence.json
  EXPECT_EQ(r.frames, 90u);
  EXPECT_GT(r.moving_points, 1000u);
  // Open space: the spheres are found once the detector has 0.3 s of history.
  EXPECT_GT(r.frame_out.iou, 0.8);
  EXPECT_GT(r.frame_out.precision, 0.98);
  EXPECT_LT(r.false_positive_rate, 1e-3);
  EXPECT_EQ(r.score.tp, r.frame_out.tp);
  EXPECT_EQ(r.frame_out.tp + r.frame_out.fn, r.moving_points);
  EXPECT_GE(r.objects_detected, 1u);
  EXPECT_LE(r.objects_detected, r.objects);
  EXPECT_GT(r.us_per_point, 0.0);
  EXPECT_GT(r.memory_mb, 1.0);
  EXPECT_LT(r.memory_mb, 200.0);
  // The written labels: one word per point, only 9 and 251, and as many moving as TP + FP.
  const io::SequenceReader seq(Recording());
  std::uint64_t moving = 0;
  for (std::size_t f = 0; f < seq.size(); ++f) {
    const io::SequenceFrame frame = seq.Read(f);
    const fs::path p = fs::path(o.out_dir) / io::FrameFileName(f, ".label");
    ASSERT_EQ(fs::file_size(p), frame.points.size() * 4) << p;
    std::ifstream in(p, std::ios::binary);
    std::vector<std::uint32_t> words(frame.points.size());
    in.read(reinterpret_cast<char*>(words.data()), static_cast<std::streamsize>(words.size() * 4));
    for (std::uint32_t w : words) {
      ASSERT_TRUE(w == kKittiMoving || w == kKittiStatic) << w;
      moving += w == kKittiMoving ? 1 : 0;
    }
  }
  EXPECT_EQ(moving, r.frame_out.tp + r.frame_out.fp);
}

// The first 2 s of paper_scene2's seed-4 flight pass a box 0.5 m off the flight line, its side
// seen at a grazing angle while sphere_x8 crosses ahead. With every point that occluded some
// image's background held out of the static map (not only those with a vote of test 1), the
// face's points made each other occlude the boxes behind: 1,000-2,000 false positives per frame
// by 1.5 s, frame-out precision 0.25 and 2.5 % of the static points labelled moving.
TEST(DetectEvalTest, ABoxPassedAtAGrazingAngleStaysStatic) {
  const std::string dir = (fs::temp_directory_path() / ("dynfly_grazing_" + std::to_string(::getpid()))).string();
  // The first 2.2 s of the oracle's flight (as `dynfly record --path flown` flies it).
  sim::Scene scene = sim::LoadScene("paper_scene2");
  scene.time_limit_s = 2.2;
  TrialOptions trial;
  trial.planner = system::Planner::kDynIpcOracle;
  trial.seed = 4;
  sim::RecordOptions ro;
  ro.out_dir = dir;
  ro.seed = 4;
  ro.duration_s = 2.0;
  ro.flown = FlownPath(RunTrial(scene, trial));
  ro.flown_by = "dynipc-oracle";
  sim::Record(scene, ro);
  const DetectEvalResult r = EvaluateDetection(dir, DetectEvalOptions{});
  std::error_code ec;
  fs::remove_all(dir, ec);
  std::printf("[ summary  ] precision %.3f, recall %.3f, false positives %.4f %% of static points\n",
              r.frame_out.precision, r.frame_out.recall, 100.0 * r.false_positive_rate);
  EXPECT_GT(r.moving_points, 5000u);
  EXPECT_GT(r.frame_out.precision, 0.95);
  EXPECT_LT(r.false_positive_rate, 2e-3);
}

TEST(DetectEvalTest, PointModeAndOverrides) {
  DetectEvalOptions o;
  o.mode = "point";
  o.overrides = {"frame_out=false"};
  const DetectEvalResult r = EvaluateDetection(Recording(), o);
  EXPECT_EQ(r.score.tp, r.point_out.tp);
  // Without frame-out the frame-out labels are the point-out labels.
  EXPECT_EQ(r.frame_out.tp, r.point_out.tp);
  EXPECT_EQ(r.frame_out.fp, r.point_out.fp);
}

TEST(DetectEvalTest, BadArgumentsAreRefused) {
  DetectEvalOptions o;
  o.mode = "pixel";
  EXPECT_THROW(EvaluateDetection(Recording(), o), Error);
  o = {};
  o.preset = "radar";
  EXPECT_THROW(EvaluateDetection(Recording(), o), Error);
  o = {};
  o.overrides = {"no_such_key=1"};
  EXPECT_THROW(EvaluateDetection(Recording(), o), Error);
  EXPECT_THROW(EvaluateDetection("/nonexistent/sequence", DetectEvalOptions{}), Error);
}

TEST(DetectEvalTest, TrackerRunsOnDetectorLabels) {
  TrackEvalOptions o;
  o.labels = "detector";
  const TrackEvalResult r = EvaluateTracking(Recording(), o);
  EXPECT_EQ(r.frames, 90u);
  EXPECT_GE(r.tracks_confirmed, 1u);
  EXPECT_GT(r.matched_fraction, 0.3);
}

// Free-fall prediction on a thrown ball (issue target: 0.5 s ahead, below 0.2 m): the first
// throw of ball_throw (released at 1.0 s, about 1.1 s in the air). The 0.3 s after the release
// are "recovering", like the 0.3 s after a reversal: the track has to see the ball move first.
TEST(TrackEvalTest, AThrownBallIsPredictedInFreeFall) {
  const std::string dir = (fs::temp_directory_path() / ("dynfly_ball_throw_" + std::to_string(::getpid()))).string();
  sim::RecordOptions ro;
  ro.out_dir = dir;
  ro.duration_s = 2.4;
  sim::Record(sim::LoadScene("ball_throw"), ro);
  const TrackEvalResult r = EvaluateTracking(dir, TrackEvalOptions{});
  std::error_code ec;
  fs::remove_all(dir, ec);
  EXPECT_EQ(r.id_switches, 0u);
  ASSERT_TRUE(r.prediction_error.count("free_fall"));
  const ErrorStats& fall = r.prediction_error.at("free_fall").at("0.5");
  EXPECT_GE(fall.count, 5u);
  EXPECT_LT(fall.mean_m, 0.2);
  EXPECT_LT(fall.max_m, 0.4);
  ASSERT_TRUE(r.prediction_error.count("recovering"));
  EXPECT_GE(r.prediction_error.at("recovering").at("0.5").count, 5u);
}

// Every field of a detector preset as text, by key.
std::map<std::string, std::string> Fields(const detect::DetectorOptions& o) {
  std::map<std::string, std::string> m;
  for (const FieldDoc& f : DocumentFields(o)) m[f.key] = f.default_value;
  return m;
}

TEST(DetectorOptionsForTest, TheSimulatedSensorsDefaultsGiveThePresetsAsTheyAre) {
  for (const std::string& type : detect::DetectorOptions::PresetNames()) {
    SCOPED_TRACE(type);
    EXPECT_EQ(Fields(DetectorOptionsFor(sim::SensorOptions::Preset(type))),
              Fields(detect::DetectorOptions::Preset(type)));
  }
}

TEST(DetectorOptionsForTest, TheViewAndRangesFollowTheSensor) {
  sim::SensorOptions lidar = sim::SensorOptions::Preset("mid360");
  lidar.max_range_m = 20.0;
  lidar.min_range_m = 0.5;
  lidar.elevation_min_deg = -15.0;
  lidar.elevation_max_deg = 89.0;
  const detect::DetectorOptions l = DetectorOptionsFor(lidar);
  EXPECT_EQ(l.free_space_range_m, 20.0);  // an empty pixel is free space only out to 20 m
  EXPECT_EQ(l.max_range_m, 60.0);         // the preset's limit is wider: kept
  EXPECT_EQ(l.min_range_m, 0.5);          // the sensor's blind zone is larger: taken
  EXPECT_EQ(l.free_el_min_deg, -15.0);
  EXPECT_EQ(l.free_el_max_deg, 89.0);
  EXPECT_EQ(l.el_min_deg, -17.0);
  EXPECT_EQ(l.el_max_deg, 90.0);  // 89 + 2, clamped
  EXPECT_TRUE(l.Validate().ok());

  sim::SensorOptions camera = sim::SensorOptions::Preset("depth_camera");
  camera.max_range_m = 16.0;
  camera.hfov_deg = 100.0;
  camera.vfov_deg = 70.0;
  const detect::DetectorOptions c = DetectorOptionsFor(camera);
  EXPECT_EQ(c.free_space_range_m, 16.0);
  EXPECT_EQ(c.max_range_m, 16.0);
  EXPECT_EQ(c.free_hfov_deg, 100.0);
  EXPECT_EQ(c.free_vfov_deg, 70.0);
  EXPECT_EQ(c.az_max_deg, 62.0);
  EXPECT_EQ(c.az_min_deg, -62.0);
  EXPECT_EQ(c.el_max_deg, 47.0);
  EXPECT_TRUE(c.Validate().ok());

  sim::SensorOptions spinning = sim::SensorOptions::Preset("spinning_lidar");
  spinning.max_range_m = 100.0;
  const detect::DetectorOptions s = DetectorOptionsFor(spinning);
  EXPECT_EQ(s.free_space_range_m, 0.0);  // the preset uses no free space: it stays off
  EXPECT_EQ(s.max_range_m, 100.0);
}

TEST(DetectorOptionsForTest, ASequenceGivesItsSensorsRangeAndView) {
  const fs::path dir = fs::temp_directory_path() / ("dynfly_sensor_json_" + std::to_string(::getpid()));
  fs::create_directories(dir);
  const auto write = [&](const std::string& text) { std::ofstream(dir / "sequence.json") << text; };
  // Recorded with a 20 m Mid-360 (the recording writes these keys).
  write(R"({"sensor": "mid360", "sensor_range_m": [0.1, 20.0], "sensor_elevation_deg": [-7, 52]})");
  EXPECT_EQ(DetectorOptionsOfSequence(dir.string(), "auto").free_space_range_m, 20.0);
  EXPECT_EQ(DetectorOptionsOfSequence(dir.string(), "mid360").free_space_range_m, 40.0);  // a named preset as it is
  // Without the keys (older recordings): the type's defaults, i.e. the preset.
  write(R"({"sensor": "depth_camera"})");
  EXPECT_EQ(Fields(DetectorOptionsOfSequence(dir.string(), "auto")),
            Fields(detect::DetectorOptions::Preset("depth_camera")));
  write(R"({"sensor": "depth_camera", "sensor_fov_deg": [100]})");
  EXPECT_THROW(
      {
        try {
          DetectorOptionsOfSequence(dir.string(), "auto");
        } catch (const Error& e) {
          EXPECT_NE(std::string(e.what()).find("sensor_fov_deg"), std::string::npos) << e.what();
          throw;
        }
      },
      Error);
  write(R"({"sensor": "mid360", "sensor_range_m": [5.0, 1.0]})");  // min above max
  EXPECT_THROW(DetectorOptionsOfSequence(dir.string(), "auto"), Error);
  std::error_code ec;
  fs::remove_all(dir, ec);
}

TEST(DetectEvalTest, ARecordingGivesTheDetectorItsSensorsRangeAndView) {
  // The forest's Mid-360 with another range and elevation band, recorded for 0.3 s: eval-detect's
  // auto preset must fit them (sequence.json's sensor_range_m and sensor_elevation_deg).
  const std::string dir = (fs::temp_directory_path() / ("dynfly_sensor_rec_" + std::to_string(::getpid()))).string();
  sim::Scene scene = sim::LoadScene("forest_dynamic");
  scene.sensor.max_range_m = 20.0;
  scene.sensor.min_range_m = 0.5;
  scene.sensor.elevation_min_deg = -10.0;
  scene.sensor.elevation_max_deg = 50.0;
  sim::RecordOptions ro;
  ro.out_dir = dir;
  ro.duration_s = 0.3;
  sim::Record(scene, ro);
  const detect::DetectorOptions o = DetectorOptionsOfSequence(dir, "auto");
  EXPECT_EQ(Fields(o), Fields(DetectorOptionsFor(scene.sensor)));
  EXPECT_EQ(o.free_space_range_m, 20.0);
  EXPECT_EQ(o.min_range_m, 0.5);
  EXPECT_EQ(o.free_el_min_deg, -10.0);
  EXPECT_EQ(o.free_el_max_deg, 50.0);
  std::error_code ec;
  fs::remove_all(dir, ec);
  // The camera's recording of paper_scene1: its range and field of view are the defaults.
  std::ifstream in(Recording() + "/sequence.json");
  std::stringstream text;
  text << in.rdbuf();
  EXPECT_NE(text.str().find("\"sensor_range_m\""), std::string::npos);
  EXPECT_NE(text.str().find("\"sensor_fov_deg\""), std::string::npos);
  EXPECT_EQ(text.str().find("\"sensor_elevation_deg\""), std::string::npos);
  EXPECT_EQ(Fields(DetectorOptionsOfSequence(Recording(), "auto")),
            Fields(detect::DetectorOptions::Preset("depth_camera")));
}

TEST(SetFieldTest, SetsEachTypeAndNamesBadInput) {
  detect::DetectorOptions o;
  SetField(o, "voxel_m=0.25");
  SetField(o, "max_depth_images=7");
  SetField(o, "frame_out=false");
  EXPECT_DOUBLE_EQ(o.voxel_m, 0.25);
  EXPECT_EQ(o.max_depth_images, 7);
  EXPECT_FALSE(o.frame_out);
  const auto message = [&](const std::string& a) {
    try {
      SetField(o, a);
    } catch (const Error& e) {
      return std::string(e.what());
    }
    return std::string();
  };
  EXPECT_NE(message("voxel=1").find("unknown key 'voxel'"), std::string::npos);
  EXPECT_NE(message("voxel_m=abc").find("voxel_m=abc"), std::string::npos);
  EXPECT_NE(message("voxel_m=1x").find("not"), std::string::npos);
  EXPECT_NE(message("max_depth_images=2.5").find("integer"), std::string::npos);
  EXPECT_NE(message("frame_out=maybe").find("true or false"), std::string::npos);
  EXPECT_NE(message("=3").find("KEY=VALUE"), std::string::npos);
  EXPECT_NE(message("voxel_m=nan").find("finite"), std::string::npos);
}

TEST(DocsTest, EveryDetectorOptionIsDocumented) {
  std::ifstream in(std::string(DYNFLY_SOURCE_DIR) + "/docs/detect.md");
  std::stringstream ss;
  ss << in.rdbuf();
  const std::string doc = ss.str();
  ASSERT_FALSE(doc.empty()) << "docs/detect.md is missing";
  for (const FieldDoc& f : DocumentFields<detect::DetectorOptions>()) {
    EXPECT_NE(doc.find("`" + f.key + "`"), std::string::npos) << f.key << " is not in docs/detect.md";
  }
}

}  // namespace
}  // namespace dynfly::bench
