#include "dynfly/io/sequence.hpp"

#include <cerrno>
#include <charconv>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <memory>
#include <sstream>

#include "dynfly/core/status.hpp"

namespace dynfly::io {
namespace {

namespace fs = std::filesystem;

struct FileCloser {
  void operator()(std::FILE* f) const { std::fclose(f); }
};

std::vector<char> ReadBinary(const fs::path& path) {
  std::unique_ptr<std::FILE, FileCloser> f(std::fopen(path.c_str(), "rb"));
  if (!f) throw Error("cannot read " + path.string() + ": " + std::strerror(errno));
  std::vector<char> data;
  char buf[1 << 16];
  std::size_t n = 0;
  while ((n = std::fread(buf, 1, sizeof(buf), f.get())) > 0) data.insert(data.end(), buf, buf + n);
  if (std::ferror(f.get())) throw Error("error reading " + path.string());
  return data;
}

void WriteBinary(const std::string& path, const void* data, std::size_t bytes) {
  std::unique_ptr<std::FILE, FileCloser> f(std::fopen(path.c_str(), "wb"));
  if (!f) throw Error("cannot write " + path + ": " + std::strerror(errno));
  if (bytes > 0 && std::fwrite(data, 1, bytes, f.get()) != bytes) throw Error("short write to " + path);
  if (std::fclose(f.release()) != 0) throw Error("cannot close " + path);
}

[[noreturn]] void FailLine(const fs::path& path, std::size_t line, const std::string& what) {
  throw Error(path.string() + ":" + std::to_string(line) + ": " + what);
}

std::vector<std::string> SplitCsv(const std::string& line) {
  std::vector<std::string> out;
  std::string cell;
  std::istringstream ss(line);
  while (std::getline(ss, cell, ',')) out.push_back(cell);
  return out;
}

double ParseDouble(const std::string& s, const fs::path& path, std::size_t line, const char* what) {
  try {
    std::size_t used = 0;
    const double v = std::stod(s, &used);
    if (used != s.size() || !std::isfinite(v)) throw std::invalid_argument(s);
    return v;
  } catch (const std::exception&) {
    FailLine(path, line, std::string(what) + " is not a finite number: '" + s + "'");
  }
}

// A whole non-negative decimal integer that fits T.
template <class T>
T ParseUnsigned(const std::string& s, const fs::path& path, std::size_t line, const char* what) {
  T v{};
  const auto [end, ec] = std::from_chars(s.data(), s.data() + s.size(), v, 10);
  if (s.empty() || ec != std::errc() || end != s.data() + s.size()) {
    FailLine(path, line, std::string(what) + " is not a non-negative integer: '" + s + "'");
  }
  return v;
}

}  // namespace

std::string FrameFileName(std::uint64_t index, const char* extension) {
  char buf[40];
  std::snprintf(buf, sizeof(buf), "%06llu%s", static_cast<unsigned long long>(index), extension);
  return buf;
}

void WritePoints(const std::string& path, const std::vector<Point>& points) {
  WriteBinary(path, points.data(), points.size() * sizeof(Point));
}

void WriteLabels(const std::string& path, const std::vector<std::uint32_t>& labels) {
  WriteBinary(path, labels.data(), labels.size() * sizeof(std::uint32_t));
}

std::string PoseLine(const Pose& T) {
  const Eigen::Matrix<double, 3, 4> m = T.Matrix3x4();
  std::string out;
  char buf[32];
  for (int r = 0; r < 3; ++r) {
    for (int c = 0; c < 4; ++c) {
      std::snprintf(buf, sizeof(buf), (r == 2 && c == 3) ? "%.9e\n" : "%.9e ", m(r, c));
      out += buf;
    }
  }
  return out;
}

SequenceReader::SequenceReader(const std::string& dir) : dir_(dir) {
  const fs::path root(dir);
  if (!fs::is_directory(root)) throw Error("sequence " + dir + ": not a folder");
  const fs::path poses_path = root / "poses.txt";
  std::ifstream poses(poses_path);
  if (!poses) throw Error("sequence " + dir + ": cannot read poses.txt");
  std::string line;
  for (std::size_t n = 1; std::getline(poses, line); ++n) {
    if (line.empty()) continue;
    std::istringstream ls(line);
    Eigen::Matrix<double, 3, 4> m;
    for (int k = 0; k < 12; ++k) {
      if (!(ls >> m(k / 4, k % 4)) || !std::isfinite(m(k / 4, k % 4))) FailLine(poses_path, n, "expected 12 finite numbers");
    }
    std::string rest;
    if (ls >> rest) FailLine(poses_path, n, "more than 12 numbers");
    const Eigen::Matrix3d R = m.leftCols<3>();
    if ((R * R.transpose() - Eigen::Matrix3d::Identity()).norm() > 1e-4 || R.determinant() <= 0.0) {
      FailLine(poses_path, n, "rotation is not orthonormal with determinant +1");
    }
    poses_.emplace_back(Eigen::Quaterniond(R), m.col(3));
  }
  const fs::path times_path = root / "times.txt";
  std::ifstream times(times_path);
  if (!times) throw Error("sequence " + dir + ": cannot read times.txt");
  for (std::size_t n = 1; std::getline(times, line); ++n) {
    if (line.empty()) continue;
    const double t = ParseDouble(line, times_path, n, "time");
    if (!stamps_.empty() && t < stamps_.back()) FailLine(times_path, n, "time goes backwards");
    stamps_.push_back(t);
  }
  if (stamps_.size() != poses_.size()) {
    throw Error("sequence " + dir + ": times.txt has " + std::to_string(stamps_.size()) + " frames but poses.txt has " +
                std::to_string(poses_.size()));
  }
  has_labels_ = fs::is_directory(root / "labels");
  const fs::path objects_path = root / "objects.csv";
  std::ifstream objects(objects_path);
  if (objects) {
    std::getline(objects, line);  // header
    for (std::size_t n = 2; std::getline(objects, line); ++n) {
      if (line.empty()) continue;
      const auto cells = SplitCsv(line);
      if (cells.size() != 15) FailLine(objects_path, n, "expected 15 columns, got " + std::to_string(cells.size()));
      ObjectRecord r;
      r.frame = ParseUnsigned<std::uint64_t>(cells[0], objects_path, n, "frame");
      r.t_s = ParseDouble(cells[1], objects_path, n, "t_s");
      r.id = ParseUnsigned<std::uint32_t>(cells[2], objects_path, n, "id");
      r.name = cells[3];
      r.shape = cells[4];
      if (cells[5] != "0" && cells[5] != "1") FailLine(objects_path, n, "exists must be 0 or 1, got '" + cells[5] + "'");
      r.exists = cells[5] == "1";
      for (int k = 0; k < 3; ++k) {
        r.p_W[k] = ParseDouble(cells[6 + k], objects_path, n, "position");
        r.v_W[k] = ParseDouble(cells[9 + k], objects_path, n, "velocity");
        r.half_size[k] = ParseDouble(cells[12 + k], objects_path, n, "half size");
      }
      objects_.push_back(r);
    }
  }
}

SequenceFrame SequenceReader::Read(std::size_t i) const {
  if (i >= size()) throw Error("sequence " + dir_ + ": frame " + std::to_string(i) + " out of range");
  SequenceFrame f;
  f.index = i;
  f.stamp_s = stamps_[i];
  f.T_WS = poses_[i];
  const fs::path bin = fs::path(dir_) / "velodyne" / FrameFileName(i, ".bin");
  const std::vector<char> data = ReadBinary(bin);
  if (data.size() % sizeof(Point) != 0) throw Error(bin.string() + ": size is not a multiple of 16 bytes");
  f.points.resize(data.size() / sizeof(Point));
  std::memcpy(f.points.data(), data.data(), data.size());
  if (has_labels_) {
    const fs::path lab = fs::path(dir_) / "labels" / FrameFileName(i, ".label");
    const std::vector<char> ldata = ReadBinary(lab);
    if (ldata.size() != f.points.size() * sizeof(std::uint32_t)) {
      throw Error(lab.string() + ": " + std::to_string(ldata.size() / 4) + " labels for " + std::to_string(f.points.size()) +
                  " points");
    }
    f.labels.resize(f.points.size());
    std::memcpy(f.labels.data(), ldata.data(), ldata.size());
  }
  return f;
}

}  // namespace dynfly::io
