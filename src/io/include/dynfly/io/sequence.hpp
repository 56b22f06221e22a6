// The SemanticKITTI-style sequence format (docs/recording.md): reading and writing.
//
// Written by `dynfly record`, read by the evaluation tools; real data in the same layout
// (velodyne/*.bin, labels/*.label, poses.txt, times.txt) reads the same way. Every reader
// error names the file and, for text files, the line.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "dynfly/core/geometry.hpp"
#include "dynfly/core/point_cloud.hpp"

namespace dynfly::io {

// One row of objects.csv: the true state of one moving object at one frame stamp.
struct ObjectRecord {
  std::uint64_t frame = 0;
  double t_s = 0.0;
  std::uint32_t id = 0;
  std::string name;
  std::string shape;
  bool exists = false;
  Eigen::Vector3d p_W = Eigen::Vector3d::Zero();
  Eigen::Vector3d v_W = Eigen::Vector3d::Zero();
  Eigen::Vector3d half_size = Eigen::Vector3d::Zero();
};

struct SequenceFrame {
  std::uint64_t index = 0;
  double stamp_s = 0.0;
  Pose T_WS;                          // from poses.txt
  std::vector<Point> points;          // sensor frame at the stamp
  std::vector<std::uint32_t> labels;  // label words (empty if the sequence has no labels)
};

class SequenceReader {
 public:
  // Reads poses.txt, times.txt and (if present) objects.csv, and lists the frames.
  explicit SequenceReader(const std::string& dir);

  std::size_t size() const { return stamps_.size(); }
  bool has_labels() const { return has_labels_; }
  const std::string& dir() const { return dir_; }
  double stamp_s(std::size_t i) const { return stamps_[i]; }
  const Pose& pose(std::size_t i) const { return poses_[i]; }
  // Reads frame i's points (and labels). Throws naming the file if sizes disagree.
  SequenceFrame Read(std::size_t i) const;
  // objects.csv rows, in file order (empty if there is none).
  const std::vector<ObjectRecord>& objects() const { return objects_; }

 private:
  std::string dir_;
  std::vector<double> stamps_;
  std::vector<Pose> poses_;
  std::vector<ObjectRecord> objects_;
  bool has_labels_ = false;
};

// Writers of the same format.
std::string FrameFileName(std::uint64_t index, const char* extension);  // "000042.bin"
void WritePoints(const std::string& path, const std::vector<Point>& points);
void WriteLabels(const std::string& path, const std::vector<std::uint32_t>& labels);
std::string PoseLine(const Pose& T);  // 12 numbers and a newline

// Semantic class of a label word (low 16 bits) and its instance (high 16 bits).
inline std::uint32_t LabelClass(std::uint32_t word) { return word & 0xFFFFu; }
inline std::uint32_t LabelInstance(std::uint32_t word) { return word >> 16; }
// SemanticKITTI-MOS: 251 and the other moving classes (252..259) are moving.
inline bool IsMovingLabel(std::uint32_t word) {
  const std::uint32_t c = LabelClass(word);
  return c >= 251 && c <= 259;
}

}  // namespace dynfly::io
