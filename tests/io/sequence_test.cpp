// The sequence format: what the writers write, the reader reads back; bad files are named.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <functional>

#include <unistd.h>

#include "dynfly/core/status.hpp"
#include "dynfly/io/sequence.hpp"

namespace dynfly::io {
namespace {

namespace fs = std::filesystem;

class SequenceDir : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() / ("dynfly_io_test_" + std::to_string(::getpid()));
    fs::remove_all(dir_);
    fs::create_directories(dir_ / "velodyne");
    fs::create_directories(dir_ / "labels");
  }
  void TearDown() override { fs::remove_all(dir_); }
  void Write(const std::string& name, const std::string& text) { std::ofstream(dir_ / name) << text; }
  void WriteFrames(int n) {
    std::string poses, times;
    for (int i = 0; i < n; ++i) {
      const Pose T = Pose::FromXyzRpy({1.0 * i, 2.0, 3.0}, 0.1, -0.2, 0.3 * i);
      poses += PoseLine(T);
      times += std::to_string(0.1 * i) + "\n";
      std::vector<Point> pts = {Point{1.0F * i, 2, 3, 0.0F}, Point{4, 5, 6, 0.05F}};
      WritePoints((dir_ / "velodyne" / FrameFileName(i, ".bin")).string(), pts);
      WriteLabels((dir_ / "labels" / FrameFileName(i, ".label")).string(), {9u, (2u << 16) | 251u});
    }
    Write("poses.txt", poses);
    Write("times.txt", times);
  }
  fs::path dir_;
};

TEST_F(SequenceDir, RoundTrip) {
  WriteFrames(3);
  Write("objects.csv",
        "frame,t_s,id,name,shape,exists,x,y,z,vx,vy,vz,half_x,half_y,half_z\n"
        "1,0.1,2,ball,sphere,1,1,2,3,4,5,6,0.2,0.2,0.2\n");
  const SequenceReader r(dir_.string());
  ASSERT_EQ(r.size(), 3u);
  EXPECT_TRUE(r.has_labels());
  const SequenceFrame f = r.Read(2);
  EXPECT_DOUBLE_EQ(f.stamp_s, 0.2);
  const Pose T = Pose::FromXyzRpy({2.0, 2.0, 3.0}, 0.1, -0.2, 0.6);
  EXPECT_LT((f.T_WS.p - T.p).norm(), 1e-8);
  EXPECT_LT(f.T_WS.q.angularDistance(T.q), 1e-8);
  ASSERT_EQ(f.points.size(), 2u);
  EXPECT_EQ(f.points[0].x, 2.0F);
  EXPECT_EQ(f.points[1].dt_s, 0.05F);
  EXPECT_TRUE(IsMovingLabel(f.labels[1]));
  EXPECT_FALSE(IsMovingLabel(f.labels[0]));
  EXPECT_EQ(LabelInstance(f.labels[1]), 2u);
  ASSERT_EQ(r.objects().size(), 1u);
  EXPECT_EQ(r.objects()[0].name, "ball");
  EXPECT_TRUE(r.objects()[0].exists);
  EXPECT_EQ(r.objects()[0].v_W, Eigen::Vector3d(4, 5, 6));
  EXPECT_THROW(r.Read(3), Error);
}

std::string ErrorOf(const std::function<void()>& f) {
  try {
    f();
  } catch (const Error& e) {
    return e.what();
  }
  return "";
}

TEST_F(SequenceDir, BadFilesAreNamed) {
  EXPECT_NE(ErrorOf([&] { SequenceReader r((dir_ / "nope").string()); }).find("not a folder"), std::string::npos);
  WriteFrames(2);
  Write("times.txt", "0.0\n");
  EXPECT_NE(ErrorOf([&] { SequenceReader r(dir_.string()); }).find("times.txt has 1 frames but poses.txt has 2"),
            std::string::npos);
  Write("times.txt", "0.5\n0.1\n");
  EXPECT_NE(ErrorOf([&] { SequenceReader r(dir_.string()); }).find("times.txt:2: time goes backwards"), std::string::npos);
  Write("times.txt", "0.0\nabc\n");
  EXPECT_NE(ErrorOf([&] { SequenceReader r(dir_.string()); }).find("times.txt:2: time is not a finite number"),
            std::string::npos);
  Write("times.txt", "0.0\n0.1\n");
  Write("poses.txt", "1 0 0 0 0 1 0 0 0 0 1\n1 0 0 0 0 1 0 0 0 0 1 0\n");
  EXPECT_NE(ErrorOf([&] { SequenceReader r(dir_.string()); }).find("poses.txt:1: expected 12 finite numbers"),
            std::string::npos);
  Write("poses.txt", "2 0 0 0 0 1 0 0 0 0 1 0\n1 0 0 0 0 1 0 0 0 0 1 0\n");
  EXPECT_NE(ErrorOf([&] { SequenceReader r(dir_.string()); }).find("poses.txt:1: rotation is not orthonormal with determinant +1"),
            std::string::npos);
  Write("poses.txt", "-1 0 0 0 0 1 0 0 0 0 1 0\n1 0 0 0 0 1 0 0 0 0 1 0\n");  // a reflection
  EXPECT_NE(ErrorOf([&] { SequenceReader r(dir_.string()); }).find("poses.txt:1: rotation is not orthonormal"), std::string::npos);
  Write("poses.txt", "1 0 0 0 0 1 0 0 0 0 1 0 7\n1 0 0 0 0 1 0 0 0 0 1 0\n");
  EXPECT_NE(ErrorOf([&] { SequenceReader r(dir_.string()); }).find("poses.txt:1: more than 12 numbers"), std::string::npos);
  WriteFrames(2);
  const std::string header = "frame,t_s,id,name,shape,exists,x,y,z,vx,vy,vz,half_x,half_y,half_z\n";
  Write("objects.csv", header + "-1,0.1,2,ball,sphere,1,1,2,3,4,5,6,0.2,0.2,0.2\n");
  EXPECT_NE(ErrorOf([&] { SequenceReader r(dir_.string()); }).find("objects.csv:2: frame is not a non-negative integer: '-1'"),
            std::string::npos);
  Write("objects.csv", header + "1,0.1,2.5,ball,sphere,1,1,2,3,4,5,6,0.2,0.2,0.2\n");
  EXPECT_NE(ErrorOf([&] { SequenceReader r(dir_.string()); }).find("id is not a non-negative integer: '2.5'"), std::string::npos);
  Write("objects.csv", header + "1,0.1,2,ball,sphere,true,1,2,3,4,5,6,0.2,0.2,0.2\n");
  EXPECT_NE(ErrorOf([&] { SequenceReader r(dir_.string()); }).find("exists must be 0 or 1, got 'true'"), std::string::npos);
  Write("objects.csv", "header\n1,0.1,2,ball\n");
  EXPECT_NE(ErrorOf([&] { SequenceReader r(dir_.string()); }).find("objects.csv:2: expected 15 columns"), std::string::npos);
  fs::remove(dir_ / "objects.csv");
  WriteLabels((dir_ / "labels" / FrameFileName(1, ".label")).string(), {9u});
  const SequenceReader r(dir_.string());
  EXPECT_NE(ErrorOf([&] { r.Read(1); }).find("1 labels for 2 points"), std::string::npos);
  std::ofstream(dir_ / "velodyne" / FrameFileName(0, ".bin"), std::ios::binary) << "12345";
  EXPECT_NE(ErrorOf([&] { r.Read(0); }).find("not a multiple of 16 bytes"), std::string::npos);
}

}  // namespace
}  // namespace dynfly::io
