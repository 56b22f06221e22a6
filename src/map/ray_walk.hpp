// Internal to the map: the packet ray walker of OccupancyMap::InsertStaticPoints, in its own
// translation unit built with AVX-512 flags (ray_walk_avx512.cpp) and called only when the
// CPU has AVX-512F and CD. It walks 16 rays per vector, two packets interleaved, through the
// same cells as the scalar walk of occupancy_map.cpp (the same float operations, lane by
// lane; tests/map compare the two), and lists every touched cell once.
//
// Kept free of Eigen and of standard-library headers with inline functions (<cstdint> and
// <cstddef> only declare types) on purpose: an inline function compiled in the AVX-512 file
// could otherwise be picked by the linker for the whole program.
#pragma once

#include <cstddef>
#include <cstdint>

namespace dynfly::map::detail {

// Rays from one origin, in window-relative cell units, sorted by `total` ascending and padded
// with rays ending at the origin to a multiple of 16 entries.
struct RayPackets {
  const float* end[3];          // end point per axis
  const std::int32_t* total;    // |end cell - origin cell|_1: the ray's steps
  const std::uint8_t* hit;      // 1: the end cell is a hit (else the ray was cut at the range)
  std::size_t count;            // real rays (the padding follows them)
  float origin[3];              // the sensor, inside the window
  std::int32_t origin_cell[3];  // floor(origin)
  std::int32_t size[3];         // cells per axis of the window
  std::int32_t wrap[3];         // window-relative coordinate at which the local index wraps to 0
  std::int32_t stride[3];       // local index stride per axis
  std::uint32_t origin_local;   // local index of the origin's cell
};

// Bit sets over the window's cells (bit li & 31 of word li >> 5) and the list of touched cells.
struct WalkOutput {
  std::uint32_t* touched;  // set for every cell listed this batch
  std::uint32_t* hit;      // set for the end cells of hit rays
  std::uint32_t* listed;   // cells touched for the first time are appended here; the walker
                           // writes up to 16 entries past the last one it keeps
  std::size_t listed_count;
  std::size_t visited;  // cells visited, repeats included (what the scalar walk counts)
};

// Whether ray_walk_avx512.cpp was built with AVX-512 (a constant, so that asking runs none of
// its code), and whether this CPU and OS can run it (occupancy_map.cpp, built for the baseline).
extern const bool kAvx512RayWalkBuilt;
bool HaveAvx512RayWalk();
void WalkRayPacketsAvx512(const RayPackets& rays, WalkOutput& out);

}  // namespace dynfly::map::detail
