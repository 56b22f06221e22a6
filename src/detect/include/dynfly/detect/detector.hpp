// Moving-point detection after M-detector (spec 20 section 1; Wu et al., Nat. Commun. 2024).
//
// Problem: label every point of a frame static or dynamic from the past alone (no future
// frames, no prior map). Input per frame: points in the sensor frame S at the frame stamp
// (de-skewed), the sensor pose T_WS at the stamp, the stamp.
//
// State: a ring of `max_depth_images` spherical depth images. An image covers
// `depth_image_dur_s` of frames and has ONE viewpoint, the pose of the frame that opened it;
// every point stored in it and every query against it is projected into that viewpoint:
//   r = |p|, azimuth = atan2(y, x), elevation = atan2(z, sqrt(x^2 + y^2)),
//   column = floor((azimuth - az_min) / hor_res), row = floor((elevation - el_min) / ver_res),
// the image sized from the configured field of view and resolutions. With a full 360 degree
// azimuth range the columns wrap (the +-pi seam is an ordinary neighbour boundary). Per pixel:
// a linked list of at most `max_pixel_points` points (a frame's in order of range, so that no
// label depends on the order of a frame's points, but for points at the very same place) and
// the min and max range over all its points and over its static points. A frame enters the
// images only `buffer_delay_s` after its stamp, carrying its final (frame-out) labels, so a
// point is never tested against its own frame and the static map holds only what the detector
// finally kept static.
//
// Tests, per point p at range d (in each image's viewpoint):
//  1. Occlusion of static background (motion across the beam). For each image, newest
//     first: p occludes the image if d + margin < static min of its pixel (margin =
//     enter_max_m + k_depth_per_m * d), or the pixel has static points nearer than
//     d - enter_min_m and farther than d + margin; an empty pixel uses its 3x3 neighbourhood.
//     An image to whose viewpoint p is nearer than min_range_m (in depth with
//     free_space_pinhole) does not vote: it could not have seen p there (nearly: its frames
//     were taken over depth_image_dur_s). The image votes if p occludes it and is not
//     consistent with its static map (a static point within the angular window
//     max(map_cons_dis1_m / d, map_cons_rad1) and within map_cons_depth1_m +
//     map_cons_depth1_per_m * d in range; with interp_half_px1 > 0, or the static surface
//     interpolated at p's direction from three static neighbours around it within
//     interp_depth1_m + interp_depth1_per_m * d of d). Dynamic with at least
//     occluded_map_thr1 votes, or free_votes1 votes of images whose background there is free
//     space only. With static_persist_s > 0, a static point beyond the 3x3 pixels around p
//     supports only if its surface had been seen that long at its place when captured
//     (first-seen times are inherited from the newest image's static points at the same pixel
//     and range), so an object stored static when first seen does not hide its own next
//     points.
//  2. Moving away (recursive "occluded by"), newest image only: d is beyond the max range of
//     its pixel by more than m = min(occ_depth2_m, v_min2 * dt); p is inconsistent with the
//     static map; an occluder q within occ_hor2/occ_ver2 has range < d - m and is not an edge
//     of its own frame (no same-frame neighbour differs in range by more than
//     depth_cons_max2_m). Its range rate v = (d - r_q) / dt must agree with q's own rate
//     within acc2 * dt when q is itself a link; p's chain length is q's plus one (the chain is
//     stored on the points, so the recursion over older images costs O(1) per link). Dynamic
//     after occluded_times2 links.
//  3. Moving towards: the mirror image of 2 (p in front of the min range of its pixel and of
//     an occluded q), acc3.
//  4. Continuation (ours, carry_generations > 0): none of 1-3 fired, a pixel of the 3x3 around p in
//     the newest image holds a dynamic point within carry_depth_m + carry_speed_mps * dt in
//     range and none a static point within carry_depth_m, nor an older image a persistent
//     static point there (any static point when static_persist_s = 0); at most carry_generations
//     generations from a point (or a frame-out object) that tests 1-3 fired on; a generation
//     lasts about one depth image (max of buffer_delay_s and depth_image_dur_s).
// Test 1 compares with static points only; tests 2 and 3 chain through any points.
//
// Frame-out (what the paper uses): the frame's event points (point-out dynamic) are put into
// a hashed voxel set (voxel_m); connected components within cluster_extend voxels; components
// with fewer than cluster_min_voxels voxels, or line-like (one voxel thick in two axes and at
// least three long in the third), are dropped. Each component takes every frame point inside
// its bounding box; a ground plane is fitted (RANSAC, deterministic) to the points of the
// box's non-event voxels (normal within ground_max_tilt_deg of up, inliers within
// ground_dist_m; with ground_under_events, the RANSAC hypotheses pass at most ground_dist_m
// above the lowest event point under the center of the event points' box); the component
// grows (if grow) into neighbouring voxels of the box grown by one voxel that hold more than 2
// points, are not ground-like and do not have most of their points seen static; points
// within ground_dist_m of the plane, and non-event points seen static (their pixel in the
// newest depth image holds a static point within seen_static_tol_m of their range), return to
// static; only the largest connected part is kept; it is dropped unless event points / its
// points >= trust_ratio.
//
// Cost per frame of n points: O(n * max_depth_images) projections and O(1) pixel reads for
// the tests (windowed searches only for the few candidates that pass the cheap checks),
// O(n + pixels) insertion (a pixel's few points of a frame sorted by range), O(points +
// pixels) per image when it closes (its packing), O(n * clusters) frame-out. Memory:
// max_depth_images * (pixels * 25 bytes + max_points_per_image * 32 bytes, 34 with the depth
// interpolation) fixed at
// construction, plus each image's packed arrays (allocated at its first closing) and the
// buffered frames (docs/detect.md, "Memory").
#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "dynfly/core/field_of_view.hpp"
#include "dynfly/core/geometry.hpp"
#include "dynfly/core/options.hpp"
#include "dynfly/core/point_cloud.hpp"

namespace dynfly::detect {

// Every threshold of the detector. The in-class defaults are the reference code's
// Mid-360/Avia configuration where it has the value, our measurement where noted; the mid360
// preset departs from them in the fields Preset() sets (free space, growth, test 1's
// consistency tolerance). Angles in radians unless the name says deg.
struct DetectorOptions {
  // Depth images.
  int max_depth_images = 5;            // ring length; reference Mid-360 config
  double depth_image_dur_s = 0.4;      // frames per image span this; reference Mid-360 config
  double buffer_delay_s = 0.1;         // frames enter the images this late; reference
  double hor_res_rad = 0.015;          // pixel width; 2x the simulated Mid-360's point spacing over 0.4 s (docs/detect.md)
  double ver_res_rad = 0.015;          // pixel height; same derivation
  double az_min_deg = -180.0;          // depth-image field of view (full circle: columns wrap)
  double az_max_deg = 180.0;
  double el_min_deg = -9.0;            // Mid-360 -7..52 plus 2 degrees of margin
  double el_max_deg = 54.0;
  int max_pixel_points = 20;           // reference Mid-360 config
  int max_points_per_image = 120000;   // pool size per image (memory bound); 1.5x a 0.4 s Mid-360 image
  // Closer points (the vehicle) are left static and not stored, and no image votes in test 1
  // on a point this near its viewpoint (in depth with free_space_pinhole: a camera's minimum is
  // a depth); reference blind_dis class.
  double min_range_m = 0.3;
  double max_range_m = 60.0;           // farther points are left static and not stored; our choice
  // Free space (our addition; the reference has none): a sensor that returns nothing within
  // its range along a ray has seen free space there. A pixel of a closed depth image that lies
  // inside the sensor's field of view and holds no point then counts, for test 1, as static
  // background at free_space_range_m, so an object against the sky is still found.
  double free_space_range_m = 0.0;     // 0: off; presets: the simulated sensor's max range
  // The sensor's field of view: a pinhole (hfov x vfov about x) or spherical (el range, all
  // azimuths); for free space, and a pinhole's blind zone is a depth (min_range_m).
  bool free_space_pinhole = false;
  double free_hfov_deg = 0.0;          // pinhole: full horizontal field of view
  double free_vfov_deg = 0.0;          // pinhole: full vertical field of view
  double free_el_min_deg = -7.0;       // spherical: sensor elevation range (Mid-360)
  double free_el_max_deg = 52.0;
  double free_margin_m = -1.0;  // test 1 margin in front of free space only; < 0: a surface's; ours (depth camera 0.3)
  // An empty pixel is free space only if at most this many of its 8 neighbours hold points: an
  // empty pixel among returns is a gap of a scan pattern that did not sample it, not a view of
  // empty space (8: every empty pixel; ours, Mid-360 0, docs/detect.md).
  int free_max_filled_neighbours = 8;
  // Test 1: the votes that suffice when the background of each voting image is free space only
  // (0: occluded_map_thr1 as for surfaces; ours). With 1 an object against the sky near the
  // range limit is found sooner (a static surface entering the range is not: in the older
  // viewpoint it lies beyond the free range); measured and left off in every preset: the depth
  // camera's scores rise but its closed-loop flights in paper_scene2 fail more (docs/detect.md).
  int free_votes1 = 0;
  // Test 1: occlusion of static background.
  double enter_max_m = 0.5;            // p must lie this far in front of the static points; reference enter_max_thr1
  double enter_min_m = 2.0;            // or static points this much nearer (p seen through a gap); reference enter_min_thr1
  double k_depth_per_m = 0.0;          // margin growth with range [m per m]; 0 for LiDARs; depth camera noise (preset)
  // A static-labelled point with one vote of test 1 (it occludes some image's static background
  // and no static point of that image lies near it) stays out of the static map; ours (on for
  // the depth camera).
  bool hold_suspects = false;
  // Persistence of static support (ours; 0: off). A stored static point supports the test-1
  // consistency check of a point beyond its own 3x3 pixels only if its surface had been seen
  // at its place for static_persist_s when it was captured: a point inherits the first-seen
  // time of the newest image's static points within persist_tol_m of its range in its pixel,
  // else it is new. An object stored static when first seen (out from behind a box) then does
  // not hide its own leading edge from test 1 while it moves.
  double static_persist_s = 0.0;
  double persist_tol_m = 0.1;
  int occluded_map_thr1 = 2;           // votes needed; reference
  bool neighbour_fallback = true;      // empty pixel: use its 3x3 neighbourhood; reference
  double map_cons_depth1_m = 0.5;      // static map consistency: range tolerance; reference map_cons_depth_thr1
  // Growth of that tolerance with the point's range [m per m] (ours; 0: the reference's fixed
  // tolerance). A depth camera's noise grows with range, so a tolerance that holds far off
  // swallows a near object passing just in front of a surface (depth camera preset).
  double map_cons_depth1_per_m = 0.0;
  double map_cons_rad1 = 0.01;         // minimum angular half window; reference map_cons_hor_thr1
  double map_cons_dis1_m = 0.2;        // window half width as a metric size at the point's range; reference map_cons_hor_dis1
  // Test 1: the spec's optional barycentric depth interpolation (ours in detail; 0: off). Where
  // the windowed check finds no static point near the point's range, the point is consistent
  // still when the static surface interpolated at its direction lies within interp_depth1_m +
  // interp_depth1_per_m * d of it: the triangle of static points (of the nearest one in each
  // quadrant around the point within interp_half_px1 pixels) that holds its direction, its
  // three ranges spanning at most interp_span1 * d. A grazing surface sampled in sparse rows
  // (a spinning LiDAR's ground, one image row per line) lies between two rows' ranges, farther
  // from either than the tolerance of the windowed check.
  int interp_half_px1 = 0;            // [px]; ours: 1 reaches the rows of the neighbouring lines
  double interp_depth1_m = 0.2;       // [m]; ours: the Mid-360 preset's map_cons_depth1_m
  double interp_depth1_per_m = 0.02;  // [m/m]; ours: the camera preset's growth; 0.4 m at 10 m
  // [-]; ours: a 32-line unit's ground rows 1 degree apart at 8-14 m lie 0.15-0.22 d apart.
  double interp_span1 = 0.3;
  // Test 2: moving away along the beam.
  double v_min2_mps = 0.5;             // reference v_min_thr2
  double acc2_mps2 = 7.0;              // range-rate change allowed per second between links; reference acc_thr2
  double occ_depth2_m = 0.15;          // margin cap; reference occ_depth_thr2
  double occ_rad2 = 0.01;              // occluder search half window; reference occ_hor_thr2
  double map_cons_depth2_m = 0.15;     // reference map_cons_depth_thr2
  double map_cons_rad2 = 0.01;         // reference map_cons_hor_thr2
  double map_cons_dis2_m = 0.2;        // reference map_cons_hor_dis2
  double depth_cons_max2_m = 0.5;      // edge test: same-frame neighbour range difference; reference depth_cons_depth_max_thr2
  double depth_cons_rad2 = 0.01;       // edge test half window; reference depth_cons_hor_thr2
  int occluded_times2 = 3;             // links needed; reference occluded_times_thr2
  // Test 3: moving towards the sensor.
  double v_min3_mps = 0.5;             // reference v_min_thr3
  double acc3_mps2 = 15.0;             // reference acc_thr3
  double occ_depth3_m = 0.15;          // reference occ_depth_thr3
  double occ_rad3 = 0.01;              // reference occ_hor_thr3
  double map_cons_depth3_m = 0.15;     // reference map_cons_depth_thr3
  double map_cons_rad3 = 0.01;         // reference map_cons_hor_thr3
  double map_cons_dis3_m = 0.2;        // reference map_cons_hor_dis3
  double depth_cons_max3_m = 0.5;      // reference depth_cons_depth_max_thr3
  double depth_cons_rad3 = 0.01;       // reference depth_cons_hor_thr3
  int occluded_times3 = 3;             // reference occluded_times_thr3
  // Test 4, continuation (ours; 0: off). A point none of tests 1-3 fired on continues a moving
  // surface when a pixel of the 3x3 around it in the newest depth image holds a dynamic point
  // within carry_depth_m + carry_speed_mps * dt of its range (dt: the time between the two),
  // none of them a static point within carry_depth_m, and those pixels of no older image a
  // persistent one (a box the object's frame-out box took). The chain is bounded: a point's
  // generation is 0 when tests 1-3 fired on it (or on its frame-out object) and the source's
  // plus one when carried; a point continues only sources of generations below
  // carry_generations, so an object seen whole with no background left to occlude (a sphere a
  // metre from the camera) stays found that long, and a false detection or a stopped object
  // ends after as long. The source lies in the newest image, whose least generation rises once
  // a newer image opens: a generation lasts about max(buffer_delay_s, depth_image_dur_s), 0.1 s
  // for the depth camera, 0.4 s for the Mid-360. One generation scored as 2-10 did on every
  // flown recording (docs/detect.md) and ends soonest.
  int carry_generations = 1;     // ours, measured (docs/detect.md)
  double carry_depth_m = 0.3;    // ours, measured
  double carry_speed_mps = 3.0;  // ours: the scenes' objects move at 2-6 m/s
  int max_window_px = 6;               // cap of every windowed search's half width in pixels; our choice (bounds the cost)
  // Closed depth images answer the tests from arrays packed when they close (test 1's background
  // per pixel, the static ranges in pixel order): the same labels, faster. false: from the
  // per-pixel lists, as the newest image always does (kept as the check of the packed path).
  bool packed_images = true;
  // Frame-out.
  bool frame_out = true;               // cluster and grow (the paper's mode); false: point-out labels only
  double voxel_m = 0.3;                // spec 20: 0.3 m
  int cluster_extend = 1;              // voxels between connected voxels; reference cluster_extend_pixel class
  int cluster_min_voxels = 3;          // smaller components are noise; our measurement
  double box_margin_m = 0.05;          // box fill: margin around the event points' box; our choice
  bool grow = true;                    // region growth into neighbouring non-ground voxels; spec 20
  double seen_static_tol_m = 0.1;      // points seen static this close in range are not filled; 0: off; ours
  double ground_dist_m = 0.1;          // spec 20: plane inlier distance
  double ground_max_tilt_deg = 30.0;   // spec 20: ground normal within this of world up
  int ground_ransac_iterations = 40;   // our choice
  // The RANSAC's hypotheses pass at most ground_dist_m above the lowest event point, under the
  // center of the event points' box: the ground an object stands on, not a box top or face
  // beside it at its height, whose points near the plane would return to static (ours,
  // docs/detect.md; the mid360 preset turns it off, measured in flight).
  bool ground_under_events = true;
  double trust_ratio = 0.1;            // spec 20: 0.1 for Mid-360 (0.3 elsewhere)

  // A preset per simulated sensor: "mid360" (the defaults but for the fields it sets),
  // "depth_camera", "spinning_lidar".
  // Throws dynfly::Error naming the preset if unknown.
  static DetectorOptions Preset(const std::string& name);
  static std::vector<std::string> PresetNames();
  Status Validate() const;
  // Image size in pixels from the field of view and resolutions.
  int ImageWidth() const;
  int ImageHeight() const;
  bool FullCircle() const;

  template <class Self, class V>
  static void VisitFields(Self& s, V& v) {
    v("max_depth_images", s.max_depth_images, "-", "depth images kept in the ring");
    v("depth_image_dur_s", s.depth_image_dur_s, "s", "time span of the frames of one depth image");
    v("buffer_delay_s", s.buffer_delay_s, "s", "a frame enters the depth images this long after its stamp");
    v("hor_res_rad", s.hor_res_rad, "rad", "depth-image pixel width (azimuth)");
    v("ver_res_rad", s.ver_res_rad, "rad", "depth-image pixel height (elevation)");
    v("az_min_deg", s.az_min_deg, "deg", "depth-image azimuth range, lower end");
    v("az_max_deg", s.az_max_deg, "deg", "depth-image azimuth range, upper end (a full circle wraps)");
    v("el_min_deg", s.el_min_deg, "deg", "depth-image elevation range, lower end");
    v("el_max_deg", s.el_max_deg, "deg", "depth-image elevation range, upper end");
    v("max_pixel_points", s.max_pixel_points, "-", "points stored per pixel; more are dropped");
    v("max_points_per_image", s.max_points_per_image, "-", "points stored per depth image; more are dropped");
    v("min_range_m", s.min_range_m, "m",
      "closer points stay static and are not stored; no image votes in test 1 on a point this near its viewpoint "
      "(in depth with free_space_pinhole)");
    v("max_range_m", s.max_range_m, "m", "farther points stay static and are not stored");
    v("free_space_range_m", s.free_space_range_m, "m", "empty in-view pixels are background at this range for test 1; 0: off");
    v("free_space_pinhole", s.free_space_pinhole, "-",
      "the sensor's view is a pinhole (else spherical: an elevation band); its blind zone is then a depth");
    v("free_hfov_deg", s.free_hfov_deg, "deg", "pinhole view: full horizontal field of view");
    v("free_vfov_deg", s.free_vfov_deg, "deg", "pinhole view: full vertical field of view");
    v("free_el_min_deg", s.free_el_min_deg, "deg", "spherical view: lowest elevation");
    v("free_el_max_deg", s.free_el_max_deg, "deg", "spherical view: highest elevation");
    v("free_margin_m", s.free_margin_m, "m",
      "test 1 margin in front of free-space background; negative: the same as a surface's");
    v("free_max_filled_neighbours", s.free_max_filled_neighbours, "-",
      "an empty pixel is free space only if at most this many of its 8 neighbours hold points");
    v("free_votes1", s.free_votes1, "-",
      "test 1: votes that suffice where the background is free space only (0: occluded_map_thr1)");
    v("enter_max_m", s.enter_max_m, "m", "test 1: distance in front of the static background to occlude it");
    v("enter_min_m", s.enter_min_m, "m", "test 1: or static points this much nearer and others farther");
    v("k_depth_per_m", s.k_depth_per_m, "m/m", "test 1: growth of the occlusion margin with range");
    v("static_persist_s", s.static_persist_s, "s",
      "test 1: static support beyond 3x3 pixels must have been seen this long at its place; 0: off");
    v("persist_tol_m", s.persist_tol_m, "m", "persistence: range tolerance of the same surface in the newest image");
    v("hold_suspects", s.hold_suspects, "-",
      "test 1: points with one vote (occluding some image's background, inconsistent with its static points) stay out "
      "of the static map");
    v("occluded_map_thr1", s.occluded_map_thr1, "-", "test 1: depth images that must be occluded");
    v("neighbour_fallback", s.neighbour_fallback, "-", "test 1: an empty pixel uses its 3x3 neighbourhood");
    v("map_cons_depth1_m", s.map_cons_depth1_m, "m", "test 1: static-map consistency range tolerance");
    v("map_cons_depth1_per_m", s.map_cons_depth1_per_m, "m/m",
      "test 1: growth of the consistency range tolerance with range");
    v("map_cons_rad1", s.map_cons_rad1, "rad", "test 1: static-map consistency minimum half window");
    v("map_cons_dis1_m", s.map_cons_dis1_m, "m", "test 1: static-map consistency half window as a size at the range");
    v("interp_half_px1", s.interp_half_px1, "px",
      "test 1: depth interpolation between static neighbours within this many pixels; 0: off");
    v("interp_depth1_m", s.interp_depth1_m, "m", "test 1: interpolated depth tolerance");
    v("interp_depth1_per_m", s.interp_depth1_per_m, "m/m",
      "test 1: growth of the interpolated depth tolerance with range");
    v("interp_span1", s.interp_span1, "-",
      "test 1: largest range span of an interpolating triangle, as a fraction of the range");
    v("v_min2_mps", s.v_min2_mps, "m/s", "test 2: slowest receding speed detected");
    v("acc2_mps2", s.acc2_mps2, "m/s^2", "test 2: range-rate change allowed between links");
    v("occ_depth2_m", s.occ_depth2_m, "m", "test 2: cap of the occlusion margin");
    v("occ_rad2", s.occ_rad2, "rad", "test 2: occluder search half window");
    v("map_cons_depth2_m", s.map_cons_depth2_m, "m", "test 2: static-map consistency range tolerance");
    v("map_cons_rad2", s.map_cons_rad2, "rad", "test 2: static-map consistency minimum half window");
    v("map_cons_dis2_m", s.map_cons_dis2_m, "m", "test 2: static-map consistency half window as a size");
    v("depth_cons_max2_m", s.depth_cons_max2_m, "m", "test 2: an occluder with a same-frame neighbour this far off in range is an edge");
    v("depth_cons_rad2", s.depth_cons_rad2, "rad", "test 2: edge test half window");
    v("occluded_times2", s.occluded_times2, "-", "test 2: chain links needed");
    v("v_min3_mps", s.v_min3_mps, "m/s", "test 3: slowest approaching speed detected");
    v("acc3_mps2", s.acc3_mps2, "m/s^2", "test 3: range-rate change allowed between links");
    v("occ_depth3_m", s.occ_depth3_m, "m", "test 3: cap of the occlusion margin");
    v("occ_rad3", s.occ_rad3, "rad", "test 3: occluded-point search half window");
    v("map_cons_depth3_m", s.map_cons_depth3_m, "m", "test 3: static-map consistency range tolerance");
    v("map_cons_rad3", s.map_cons_rad3, "rad", "test 3: static-map consistency minimum half window");
    v("map_cons_dis3_m", s.map_cons_dis3_m, "m", "test 3: static-map consistency half window as a size");
    v("depth_cons_max3_m", s.depth_cons_max3_m, "m", "test 3: edge test range difference");
    v("depth_cons_rad3", s.depth_cons_rad3, "rad", "test 3: edge test half window");
    v("occluded_times3", s.occluded_times3, "-", "test 3: chain links needed");
    v("carry_generations", s.carry_generations, "-",
      "test 4: generations (each about one depth image) a moving surface is continued without tests 1-3 firing on "
      "its object (0: off)");
    v("carry_depth_m", s.carry_depth_m, "m", "test 4: range tolerance to the newest image's dynamic points");
    v("carry_speed_mps", s.carry_speed_mps, "m/s", "test 4: growth of that tolerance with the time between the points");
    v("max_window_px", s.max_window_px, "px", "cap of every windowed search's half width");
    v("packed_images", s.packed_images, "-", "closed images answer from packed arrays (same labels, faster)");
    v("frame_out", s.frame_out, "-", "cluster and grow the event points into objects (the paper's mode)");
    v("voxel_m", s.voxel_m, "m", "frame-out voxel size");
    v("cluster_extend", s.cluster_extend, "voxels", "frame-out: voxels this close are connected");
    v("cluster_min_voxels", s.cluster_min_voxels, "-", "frame-out: smaller components are dropped");
    v("box_margin_m", s.box_margin_m, "m", "frame-out: margin of the box fill around the event points");
    v("grow", s.grow, "-", "frame-out: grow into neighbouring voxels that are not ground-like");
    v("seen_static_tol_m", s.seen_static_tol_m, "m",
      "frame-out: a non-event point seen static this close in range in the newest image is neither filled nor grown "
      "into (0: off)");
    v("ground_dist_m", s.ground_dist_m, "m", "frame-out: ground plane inlier distance");
    v("ground_max_tilt_deg", s.ground_max_tilt_deg, "deg", "frame-out: ground normal within this of up");
    v("ground_ransac_iterations", s.ground_ransac_iterations, "-", "frame-out: plane hypotheses per cluster");
    v("ground_under_events", s.ground_under_events, "-",
      "frame-out: the ground plane passes no higher than ground_dist_m above the lowest event point");
    v("trust_ratio", s.trust_ratio, "-", "frame-out: a cluster needs this fraction of event points");
  }
};

// Labels of one frame, aligned with its points.
struct FrameLabels {
  std::vector<PointLabel> point_out;  // after the four tests
  std::vector<PointLabel> frame_out;  // after clustering (equal to point_out when frame_out is off)
  std::vector<std::uint8_t> test;     // which test fired per point: 0 none, 1, 2, 3 or 4
  // The labels the options select (frame_out or point_out).
  const std::vector<PointLabel>& final_labels(bool frame_out_mode) const {
    return frame_out_mode ? frame_out : point_out;
  }
};

struct DetectorStats {
  std::uint64_t frames = 0;
  std::uint64_t empty_frames = 0;
  std::uint64_t points = 0;
  std::uint64_t skipped_points = 0;   // non-finite coordinates: labelled static, never stored
  std::uint64_t out_of_range = 0;     // outside [min_range_m, max_range_m]
  std::uint64_t dropped_points = 0;   // not stored: full pixel or full image
  std::uint64_t fired1 = 0, fired2 = 0, fired3 = 0, fired4 = 0;
  std::uint64_t clusters_kept = 0;
  std::uint64_t clusters_dropped = 0;
};

// The sensor's field of view as the options describe it for free space: a pinhole of
// free_hfov_deg x free_vfov_deg when free_space_pinhole (unbounded if either is 0), else all
// azimuths over [free_el_min_deg, free_el_max_deg].
FieldOfView SensorFieldOfView(const DetectorOptions& options);

class MovingPointDetector {
 public:
  // Throws dynfly::Error if the options do not validate.
  explicit MovingPointDetector(const DetectorOptions& options = {});
  ~MovingPointDetector();
  MovingPointDetector(MovingPointDetector&&) noexcept;
  MovingPointDetector& operator=(MovingPointDetector&&) noexcept;

  // Labels one frame: points in S at stamp_s, T_WS the sensor pose then. Refused (state left
  // as it was, labels cleared) when the stamp is not after the previous frame's or the pose is
  // not finite. Non-finite points are labelled static and counted (stats().skipped_points);
  // an empty frame is counted and yields empty labels.
  Status Detect(double stamp_s, const Pose& T_WS, const std::vector<Point>& points_S, FrameLabels& labels);

  const DetectorOptions& options() const { return options_; }
  const DetectorStats& stats() const { return stats_; }
  // Bytes held by the depth images, the buffered frames and the scratch buffers.
  std::size_t MemoryBytes() const;
  // Depth images holding points (for tests).
  int ImagesInUse() const;

 private:
  struct Impl;
  DetectorOptions options_;
  DetectorStats stats_;
  std::unique_ptr<Impl> impl_;
};

}  // namespace dynfly::detect
