// Tests of the scenario-file loader (src/sim/scene.cpp, docs/scenes.md).
//
// Every validation error the loader can produce has its own case in kErrorCases: a small YAML
// text, parsed as "test.yaml", must throw dynfly::Error whose message contains the file, the
// line (where one is printed), the key path and the offending value (where it is printed),
// in the format "test.yaml:LINE: path: message". The positive tests load every built-in scene
// and check the seed policy, `phase: random` and the values the loader stores.
//
// The SceneRegression tests keep loader faults found in review fixed (each says what it was).
#include <gtest/gtest.h>

#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <map>
#include <numbers>
#include <ostream>
#include <string>
#include <variant>
#include <vector>

#include "dynfly/core/status.hpp"
#include "dynfly/sim/scene.hpp"
#include "dynfly/sim/world.hpp"

namespace dynfly::sim {
namespace {

constexpr double kDegToRad = std::numbers::pi / 180.0;

// Runs ParseScene and returns the dynfly::Error message, or a failure if it did not throw.
::testing::AssertionResult ParseError(const std::string& yaml, std::string& message) {
  try {
    const Scene scene = ParseScene(yaml, "test.yaml");
    return ::testing::AssertionFailure() << "ParseScene did not throw; scene '" << scene.name << "'";
  } catch (const Error& e) {
    message = e.what();
    return ::testing::AssertionSuccess();
  } catch (const std::exception& e) {
    return ::testing::AssertionFailure() << "threw a non-dynfly exception: " << e.what();
  }
}

::testing::AssertionResult Contains(const std::string& message, const std::string& part) {
  if (message.find(part) != std::string::npos) return ::testing::AssertionSuccess();
  return ::testing::AssertionFailure() << "message\n  " << message << "\ndoes not contain\n  " << part;
}

// ---------------------------------------------------------------------------------------------
// Every error message of the loader.

struct ErrorCase {
  const char* name;
  std::string yaml;
  // Substrings of the message. The first one is usually "test.yaml:LINE: key.path: ".
  std::vector<std::string> expected;
};

void PrintTo(const ErrorCase& c, std::ostream* os) { *os << c.name; }

// Line 1 name, line 2 "moving:", line 3 the shape: the motion mapping is on line 4.
const std::string kMoving = "name: t\nmoving:\n  - shape: {type: sphere, radius: 0.3}\n";
// Line 1 the name: the keys that follow start on line 2.
const std::string kName = "name: t\n";

const std::vector<ErrorCase> kErrorCases = {
    // --- Not YAML, not a mapping, missing name, top-level keys.
    {"NotYamlUnclosedList",
     "name: [1, 2\nstart: {\n",
     {"test.yaml:2: not valid YAML: ", "end of sequence flow not found"}},
    {"NotYamlBadIndent", "name: t\n start: [0, 0, 2]\n", {"test.yaml:2: not valid YAML: ", "illegal map value"}},
    {"EmptyText", "", {"test.yaml: a scene file holds exactly one YAML document, this one holds 0"}},
    {"NotAMappingScalar", "just some words\n", {"test.yaml:1: (top level): must be a mapping of key: value"}},
    {"NotAMappingList", "- a\n- b\n", {"test.yaml:1: (top level): must be a mapping of key: value"}},
    {"MissingName", "start: [0, 0, 2]\n", {"test.yaml:1: (top level): missing required key 'name'"}},
    {"NameNotAString", "name: [a, b]\n", {"test.yaml:1: name: must be a string, got a list of 2"}},
    {"UnknownTopLevelKey", kName + "strat: [0, 0, 2]\n", {"test.yaml:2: strat: unknown key"}},
    {"StaticNotAList", kName + "static: {type: box}\n", {"test.yaml:2: static: must be a list, got a mapping"}},
    {"ClutterNotAList", kName + "clutter: 5\n", {"test.yaml:2: clutter: must be a list, got '5'"}},
    {"MovingNotAList", kName + "moving: sphere\n", {"test.yaml:2: moving: must be a list, got 'sphere'"}},
    {"SensorNotAMapping", kName + "sensor: mid360\n", {"test.yaml:2: sensor: must be a mapping of key: value"}},
    // The line of an empty value is checked in SceneBug.EmptyValueIsReportedAtItsKeyLine.
    {"SensorEmpty", kName + "sensor:\n", {"test.yaml:", ": sensor: must be a mapping of key: value"}},
    {"VehicleNotAMapping", kName + "vehicle: [1, 2]\n", {"test.yaml:2: vehicle: must be a mapping of key: value"}},
    {"OdometryNotAMapping", kName + "odometry: on\n", {"test.yaml:2: odometry: must be a mapping of key: value"}},
    {"StaticEntryNotAMapping", kName + "static: [box]\n", {"test.yaml:2: static[0]: must be a mapping of key: value"}},
    {"ClutterEntryNotAMapping", kName + "clutter: [5]\n", {"test.yaml:2: clutter[0]: must be a mapping of key: value"}},
    {"MovingEntryNotAMapping", kName + "moving: [ball]\n", {"test.yaml:2: moving[0]: must be a mapping of key: value"}},

    // --- Unknown nested keys.
    {"UnknownSensorKey",
     kName + "sensor:\n  type: depth_camera\n  fov_deg: 90\n",
     {"test.yaml:4: sensor.fov_deg: unknown key"}},
    {"UnknownVehicleKey", kName + "vehicle: {mass: 2}\n", {"test.yaml:2: vehicle.mass: unknown key"}},
    {"UnknownOdometryKey",
     kName + "odometry:\n  rate_hz: 100\n  noise_m: 0.1\n",
     {"test.yaml:4: odometry.noise_m: unknown key"}},
    {"UnknownStaticKey",
     kName + "static:\n  - {type: sphere, radius: 1, center: [10, 5, 2], color: red}\n",
     {"test.yaml:3: static[0].color: unknown key"}},
    {"StaticSphereWithYaw",
     kName + "static:\n  - {type: sphere, radius: 1, center: [10, 5, 2], yaw_deg: 30}\n",
     {"test.yaml:3: static[0].yaw_deg: unknown key"}},
    {"UnknownClutterKey",
     kName + "clutter:\n  - {count: 1, radius_m: 0.2}\n",
     {"test.yaml:3: clutter[0].radius_m: unknown key"}},
    {"UnknownMovingKey",
     kMoving + "    motion: {model: linear, start: [5, 0, 2], velocity: [0, 1, 0]}\n    colour: red\n",
     {"test.yaml:5: moving[0].colour: unknown key"}},
    {"UnknownShapeKey",
     "name: t\nmoving:\n  - shape: {type: sphere, radius: 0.3, size: [1, 1, 1]}\n"
     "    motion: {model: linear, start: [5, 0, 2], velocity: [0, 1, 0]}\n",
     {"test.yaml:3: moving[0].shape.size: unknown key"}},
    {"UnknownMotionKey",
     kMoving + "    motion: {model: linear, start: [5, 0, 2], velocity: [0, 1, 0], speed_mps: 2}\n",
     {"test.yaml:4: moving[0].motion.speed_mps: unknown key"}},
    {"PhaseOnLinearMotion",
     kMoving + "    motion: {model: linear, start: [5, 0, 2], velocity: [0, 1, 0], phase: 0.5}\n",
     {"test.yaml:4: moving[0].motion.phase: unknown key"}},

    // --- Wrong types.
    {"StringWhereNumber",
     kName + "goal_tolerance_m: half\n",
     {"test.yaml:2: goal_tolerance_m: must be a number, got 'half'"}},
    {"NumberWithUnit", kName + "time_limit_s: 30 s\n", {"test.yaml:2: time_limit_s: must be a number, got '30 s'"}},
    {"NothingWhereNumber", kName + "time_limit_s:\n", {"test.yaml:", ": time_limit_s: must be a number, got nothing"}},
    {"MappingWhereNumber",
     kName + "vehicle: {mass_kg: {value: 2}}\n",
     {"test.yaml:2: vehicle.mass_kg: must be a number, got a mapping"}},
    {"NumberWhereList", kName + "start: 2\n", {"test.yaml:2: start: must be a list of 3 numbers, got '2'"}},
    {"ListOf2WhereListOf3",
     kName + "goal: [30, 0]\n",
     {"test.yaml:2: goal: must be a list of 3 numbers, got a list of 2"}},
    {"ListOf4WhereListOf3",
     kName + "bounds_max: [40, 20, 10, 1]\n",
     {"test.yaml:2: bounds_max: must be a list of 3 numbers, got a list of 4"}},
    {"WordInsideVector", kName + "goal: [30, zero, 2]\n", {"test.yaml:2: goal: must be a number, got 'zero'"}},
    {"BoolGivenWord", kName + "ground: maybe\n", {"test.yaml:2: ground: must be true or false, got 'maybe'"}},
    {"BoolGivenNumber", kName + "ground: 1\n", {"test.yaml:2: ground: must be true or false, got '1'"}},
    {"ClutterBoolGivenWord",
     kName + "clutter:\n  - {count: 1, random_yaw: sometimes}\n",
     {"test.yaml:3: clutter[0].random_yaw: must be true or false, got 'sometimes'"}},
    {"WaypointsLoopGivenWord",
     kMoving + "    motion: {model: waypoints, points: [[5, -2, 2], [5, 2, 2]], speed_mps: 1, loop: forever}\n",
     {"test.yaml:4: moving[0].motion.loop: must be true or false, got 'forever'"}},
    {"IntegerGivenFraction", kName + "fixed_seed: 1.5\n", {"test.yaml:2: fixed_seed: must be an integer, got '1.5'"}},
    {"ClutterCountGivenFraction",
     kName + "clutter:\n  - {count: 2.5}\n",
     {"test.yaml:3: clutter[0].count: must be an integer, got '2.5'"}},
    {"SensorWidthGivenFraction",
     kName + "sensor: {width_px: 160.5}\n",
     {"test.yaml:2: sensor.width_px: must be an integer, got '160.5'"}},
    {"IntegerOverflow",
     kName + "sensor: {lines: 99999999999}\n",
     {"test.yaml:2: sensor.lines: must be an integer, got '99999999999'"}},
    {"StringGivenList",
     kName + "seed_policy: [fixed]\n",
     {"test.yaml:2: seed_policy: must be a string, got a list of 1"}},
    {"DescriptionGivenMapping",
     kName + "description: {text: hi}\n",
     {"test.yaml:2: description: must be a string, got a mapping"}},
    {"SensorExtrinsicListOf2",
     kName + "sensor: {extrinsic_xyz_m: [0.1, 0]}\n",
     {"test.yaml:2: sensor.extrinsic_xyz_m: must be a list of 3 numbers, got a list of 2"}},
    {"MovingNameGivenList",
     kMoving + "    motion: {model: linear, start: [5, 0, 2], velocity: [0, 1, 0]}\n    name: [a]\n",
     {"test.yaml:5: moving[0].name: must be a string, got a list of 1"}},
    {"AppearTimeGivenWord",
     kMoving + "    motion: {model: linear, start: [5, 0, 2], velocity: [0, 1, 0]}\n    appear_time_s: soon\n",
     {"test.yaml:5: moving[0].appear_time_s: must be a number, got 'soon'"}},
    {"BoxYawGivenWord",
     kName + "static:\n  - {type: box, size: [1, 1, 1], center: [10, 5, 2], yaw_deg: north}\n",
     {"test.yaml:3: static[0].yaw_deg: must be a number, got 'north'"}},

    // --- Non-finite numbers.
    {"NanScalar", kName + "time_limit_s: .nan\n", {"test.yaml:2: time_limit_s: must be finite, got '.nan'"}},
    {"InfScalar",
     kName + "reference_speed_mps: .inf\n",
     {"test.yaml:2: reference_speed_mps: must be finite, got '.inf'"}},
    {"NegativeInfInVector", kName + "start: [0, -.inf, 2]\n", {"test.yaml:2: start: must be finite, got '-.inf'"}},
    {"NanInBlockVector",
     kName + "start:\n  - 0\n  - 0\n  - .NaN\n",
     {"test.yaml:5: start: must be finite, got '.NaN'"}},  // the element's own line
    {"NanInSensor", kName + "sensor: {rate_hz: .nan}\n", {"test.yaml:2: sensor.rate_hz: must be finite, got '.nan'"}},
    {"InfInVehicle",
     kName + "vehicle: {mass_kg: .inf}\n",
     {"test.yaml:2: vehicle.mass_kg: must be finite, got '.inf'"}},
    {"NanInMotion",
     kMoving + "    motion: {model: reciprocating, a: [5, -2, 2], b: [5, 2, 2], speed_mps: .NaN}\n",
     {"test.yaml:4: moving[0].motion.speed_mps: must be finite, got '.NaN'"}},
    {"InfInStaticCenter",
     kName + "static:\n  - {type: sphere, radius: 1, center: [.inf, 5, 2]}\n",
     {"test.yaml:3: static[0].center: must be finite, got '.inf'"}},
    {"NumberTooLarge",
     kName + "goal_tolerance_m: 1e999\n",
     {"test.yaml:2: goal_tolerance_m: must be a number, got '1e999'"}},

    // --- Shapes (static objects and moving shapes).
    {"StaticMissingType",
     kName + "static:\n  - {radius: 1, center: [10, 5, 2]}\n",
     {"test.yaml:3: static[0]: missing required key 'type'"}},
    {"StaticUnknownShapeType",
     kName + "static:\n  - {type: cone, radius: 1, center: [10, 5, 2]}\n",
     {"test.yaml:3: static[0].type: must be box, sphere or cylinder, got 'cone'"}},
    {"StaticBoxMissingSize",
     kName + "static:\n  - {type: box, center: [10, 5, 2]}\n",
     {"test.yaml:3: static[0]: missing required key 'size'"}},
    {"StaticBoxNegativeSize",
     kName + "static:\n  - {type: box, size: [1, -1, 1], center: [10, 5, 2]}\n",
     {"test.yaml:3: static[0].size: every extent must be > 0, got [1, -1, 1]"}},
    {"StaticBoxZeroSize",
     kName + "static:\n  - {type: box, size: [1, 1, 0], center: [10, 5, 2]}\n",
     {"test.yaml:3: static[0].size: every extent must be > 0, got [1, 1, 0]"}},
    {"StaticBoxMissingCenter",
     kName + "static:\n  - {type: box, size: [1, 1, 1]}\n",
     {"test.yaml:3: static[0]: missing required key 'center'"}},
    {"StaticSphereMissingRadius",
     kName + "static:\n  - {type: sphere, center: [10, 5, 2]}\n",
     {"test.yaml:3: static[0]: missing required key 'radius'"}},
    {"StaticSphereNegativeRadius",
     kName + "static:\n  - {type: sphere, radius: -1, center: [10, 5, 2]}\n",
     {"test.yaml:3: static[0].radius: must be > 0, got -1"}},
    {"StaticCylinderZeroRadius",
     kName + "static:\n  - {type: cylinder, radius: 0, height: 4, base: [10, 5, 0]}\n",
     {"test.yaml:3: static[0].radius: must be > 0, got 0"}},
    {"StaticCylinderNegativeHeight",
     kName + "static:\n  - {type: cylinder, radius: 0.2, height: -2, base: [10, 5, 0]}\n",
     {"test.yaml:3: static[0].height: must be > 0, got -2"}},
    {"StaticCylinderMissingHeight",
     kName + "static:\n  - {type: cylinder, radius: 0.2, base: [10, 5, 0]}\n",
     {"test.yaml:3: static[0]: missing required key 'height'"}},
    {"StaticCylinderGivenCenter",
     kName + "static:\n  - {type: cylinder, radius: 0.2, height: 4, center: [10, 5, 2]}\n",
     {"test.yaml:3: static[0]: missing required key 'base'"}},
    {"SecondStaticNamed",
     kName + "static:\n  - {type: sphere, radius: 1, center: [10, 5, 2]}\n  - {type: sphere, radius: 0, center: [12, "
             "5, 2]}\n",
     {"test.yaml:4: static[1].radius: must be > 0, got 0"}},
    {"MovingMissingShape",
     "name: t\nmoving:\n  - motion: {model: linear, start: [5, 0, 2], velocity: [0, 1, 0]}\n",
     {"test.yaml:3: moving[0]: missing required key 'shape'"}},
    {"MovingShapeNotAMapping",
     "name: t\nmoving:\n  - shape: sphere\n    motion: {model: linear, start: [5, 0, 2], velocity: [0, 1, 0]}\n",
     {"test.yaml:3: moving[0].shape: must be a mapping of key: value"}},
    {"MovingUnknownShapeType",
     "name: t\nmoving:\n  - shape: {type: torus, radius: 0.3}\n    motion: {model: linear, start: [5, 0, 2], velocity: "
     "[0, 1, 0]}\n",
     {"test.yaml:3: moving[0].shape.type: must be box, sphere or cylinder, got 'torus'"}},
    {"MovingShapeNegativeRadius",
     "name: t\nmoving:\n  - shape: {type: sphere, radius: -0.3}\n    motion: {model: linear, start: [5, 0, 2], "
     "velocity: [0, 1, 0]}\n",
     {"test.yaml:3: moving[0].shape.radius: must be > 0, got -0.3"}},
    {"MovingBoxNegativeSize",
     "name: t\nmoving:\n  - shape: {type: box, size: [-1, 2, 3]}\n    motion: {model: linear, start: [5, 0, 2], "
     "velocity: [0, 1, 0]}\n",
     {"test.yaml:3: moving[0].shape.size: every extent must be > 0, got [-1, 2, 3]"}},
    {"MovingCylinderZeroHeight",
     "name: t\nmoving:\n  - shape: {type: cylinder, radius: 0.3, height: 0}\n    motion: {model: linear, start: [5, 0, "
     "2], velocity: [0, 1, 0]}\n",
     {"test.yaml:3: moving[0].shape.height: must be > 0, got 0"}},

    // --- Moving objects and motion models.
    {"MovingMissingMotion", kMoving, {"test.yaml:3: moving[0]: missing required key 'motion'"}},
    {"MotionNotAMapping",
     kMoving + "    motion: linear\n",
     {"test.yaml:4: moving[0].motion: must be a mapping of key: value"}},
    {"MotionMissingModel",
     kMoving + "    motion: {start: [5, 0, 2], velocity: [0, 1, 0]}\n",
     {"test.yaml:4: moving[0].motion: missing required key 'model'"}},
    {"UnknownMotionModel",
     kMoving + "    motion: {model: orbit, center: [5, 0, 2]}\n",
     {"test.yaml:4: moving[0].motion.model: must be reciprocating, pendulum, ballistic, waypoints or linear, got "
      "'orbit'"}},
    {"ReciprocatingMissingB",
     kMoving + "    motion: {model: reciprocating, a: [5, -2, 2], speed_mps: 2}\n",
     {"test.yaml:4: moving[0].motion: missing required key 'b'"}},
    {"ReciprocatingMissingSpeed",
     kMoving + "    motion: {model: reciprocating, a: [5, -2, 2], b: [5, 2, 2]}\n",
     {"test.yaml:4: moving[0].motion: missing required key 'speed_mps'"}},
    {"ReciprocatingZeroSpeed",
     kMoving + "    motion: {model: reciprocating, a: [5, -2, 2], b: [5, 2, 2], speed_mps: 0}\n",
     {"test.yaml:4: moving[0].motion.speed_mps: must be > 0, got 0"}},
    {"ReciprocatingNegativeSpeed",
     kMoving + "    motion: {model: reciprocating, a: [5, -2, 2], b: [5, 2, 2], speed_mps: -6}\n",
     {"test.yaml:4: moving[0].motion.speed_mps: must be > 0, got -6"}},
    {"ReciprocatingAEqualsB",
     kMoving + "    motion: {model: reciprocating, a: [5, 2, 2], b: [5, 2, 2], speed_mps: 2}\n",
     {"test.yaml:4: moving[0].motion.b: must differ from a, both are "}},
    {"ReciprocatingPhaseOne",
     kMoving + "    motion: {model: reciprocating, a: [5, -2, 2], b: [5, 2, 2], speed_mps: 2, phase: 1}\n",
     {"test.yaml:4: moving[0].motion.phase: must be in [0, 1) or 'random', got 1"}},
    {"ReciprocatingPhaseNegative",
     kMoving + "    motion: {model: reciprocating, a: [5, -2, 2], b: [5, 2, 2], speed_mps: 2, phase: -0.25}\n",
     {"test.yaml:4: moving[0].motion.phase: must be in [0, 1) or 'random', got -0.25"}},
    {"ReciprocatingPhaseWord",
     kMoving + "    motion: {model: reciprocating, a: [5, -2, 2], b: [5, 2, 2], speed_mps: 2, phase: sometimes}\n",
     {"test.yaml:4: moving[0].motion.phase: must be a number, got 'sometimes'"}},
    {"SecondMovingNamed",
     kMoving + "    motion: {model: reciprocating, a: [5, -2, 2], b: [5, 2, 2], speed_mps: 2}\n"
               "  - shape: {type: sphere, radius: 0.3}\n"
               "    motion: {model: reciprocating, a: [9, -2, 2], b: [9, 2, 2], speed_mps: 0}\n",
     {"test.yaml:6: moving[1].motion.speed_mps: must be > 0, got 0"}},
    {"PendulumMissingPivot",
     kMoving + "    motion: {model: pendulum, length_m: 2, amplitude_deg: 30}\n",
     {"test.yaml:4: moving[0].motion: missing required key 'pivot'"}},
    {"PendulumMissingAmplitude",
     kMoving + "    motion: {model: pendulum, pivot: [10, 0, 4], length_m: 2}\n",
     {"test.yaml:4: moving[0].motion: missing required key 'amplitude_deg'"}},
    {"PendulumZeroLength",
     kMoving + "    motion: {model: pendulum, pivot: [10, 0, 4], length_m: 0, amplitude_deg: 30}\n",
     {"test.yaml:4: moving[0].motion.length_m: must be > 0, got 0"}},
    {"PendulumZeroAmplitude",
     kMoving + "    motion: {model: pendulum, pivot: [10, 0, 4], length_m: 2, amplitude_deg: 0}\n",
     {"test.yaml:4: moving[0].motion.amplitude_deg: must be in (0, 179), got 0"}},
    {"PendulumAmplitude180",
     kMoving + "    motion: {model: pendulum, pivot: [10, 0, 4], length_m: 2, amplitude_deg: 180}\n",
     {"test.yaml:4: moving[0].motion.amplitude_deg: must be in (0, 179), got 180"}},
    {"PendulumPhaseOutOfRange",
     kMoving + "    motion: {model: pendulum, pivot: [10, 0, 4], length_m: 2, amplitude_deg: 30, phase: 1.5}\n",
     {"test.yaml:4: moving[0].motion.phase: must be in [0, 1) or 'random', got 1.5"}},
    {"BallisticMissingV0",
     kMoving + "    motion: {model: ballistic, p0: [10, -3, 1.2]}\n",
     {"test.yaml:4: moving[0].motion: missing required key 'v0'"}},
    {"BallisticBadOnGround",
     kMoving + "    motion: {model: ballistic, p0: [10, -3, 1.2], v0: [0, 5, 6], on_ground: bounce}\n",
     {"test.yaml:4: moving[0].motion.on_ground: must be stop or remove, got 'bounce'"}},
    {"BallisticBelowGround",
     kMoving + "    motion: {model: ballistic, p0: [10, -3, 0.1], v0: [0, 5, 6]}\n",
     {"test.yaml:4: moving[0].motion.p0: puts the ball's center below its radius above the ground, got [10, -3, 0.1]"}},
    {"BallisticReleaseTimeGivenWord",
     kMoving + "    motion: {model: ballistic, p0: [10, -3, 1], v0: [0, 5, 6], release_time_s: later}\n",
     {"test.yaml:4: moving[0].motion.release_time_s: must be a number, got 'later'"}},
    {"WaypointsMissingPoints",
     kMoving + "    motion: {model: waypoints, speed_mps: 1}\n",
     {"test.yaml:4: moving[0].motion: missing required key 'points'"}},
    {"WaypointsOnePoint",
     kMoving + "    motion: {model: waypoints, points: [[5, -2, 2]], speed_mps: 1}\n",
     {"test.yaml:4: moving[0].motion.points: must be a list of at least 2 points, got a list of 1"}},
    {"WaypointsNotAList",
     kMoving + "    motion: {model: waypoints, points: 3, speed_mps: 1}\n",
     {"test.yaml:4: moving[0].motion.points: must be a list of at least 2 points, got '3'"}},
    {"WaypointsPointOf2",
     kMoving + "    motion: {model: waypoints, points: [[5, -2], [5, 2, 2]], speed_mps: 1}\n",
     {"test.yaml:4: moving[0].motion.points: must be a list of 3 numbers, got a list of 2"}},
    {"WaypointsMissingSpeed",
     kMoving + "    motion: {model: waypoints, points: [[5, -2, 2], [5, 2, 2]]}\n",
     {"test.yaml:4: moving[0].motion: missing required key 'speed_mps'"}},
    {"WaypointsZeroSpeed",
     kMoving + "    motion: {model: waypoints, points: [[5, -2, 2], [5, 2, 2]], speed_mps: 0}\n",
     {"test.yaml:4: moving[0].motion.speed_mps: must be > 0, got 0"}},
    {"WaypointsPhaseOutOfRange",
     kMoving + "    motion: {model: waypoints, points: [[5, -2, 2], [5, 2, 2]], speed_mps: 1, phase: 2}\n",
     {"test.yaml:4: moving[0].motion.phase: must be in [0, 1) or 'random', got 2"}},
    {"LinearMissingStart",
     kMoving + "    motion: {model: linear, velocity: [0, 1, 0]}\n",
     {"test.yaml:4: moving[0].motion: missing required key 'start'"}},
    {"LinearMissingVelocity",
     kMoving + "    motion: {model: linear, start: [5, 0, 2]}\n",
     {"test.yaml:4: moving[0].motion: missing required key 'velocity'"}},
    {"LinearStartTimeGivenWord",
     kMoving + "    motion: {model: linear, start: [5, 0, 2], velocity: [0, 1, 0], start_time_s: now}\n",
     {"test.yaml:4: moving[0].motion.start_time_s: must be a number, got 'now'"}},
    {"NegativeTriggerDistance",
     kMoving + "    motion: {model: linear, start: [5, 0, 2], velocity: [0, 0, 0]}\n    trigger_distance_m: -1\n",
     {"test.yaml:5: moving[0].trigger_distance_m: must be >= 0, got -1"}},

    // --- Sensor (SensorOptions::Validate).
    {"BadSensorType",
     kName + "sensor:\n  type: lidar\n",
     {"test.yaml:3: sensor.type: must be depth_camera, mid360 or spinning_lidar, got 'lidar'"}},
    {"SensorMinRangeEqualsMax",
     kName + "sensor: {min_range_m: 5, max_range_m: 5}\n",
     {"test.yaml:2: sensor.min_range_m: must be below max_range_m, got 5 and 5"}},
    {"SensorMinRangeAboveDefaultMax",
     kName + "sensor: {min_range_m: 12}\n",
     {"test.yaml:2: sensor.min_range_m: must be below max_range_m, got 12 and 10"}},
    // Only max_range_m is written: the message starts with min_range_m, which is not in the
    // file, so it is reported at the sensor mapping, still naming both keys and values.
    {"SensorMaxRangeBelowDefaultMin",
     kName + "sensor: {max_range_m: 0.2}\n",
     {"test.yaml:2: sensor: min_range_m must be below max_range_m, got 0.3 and 0.2"}},
    {"SensorNegativeMaxRange",
     kName + "sensor: {max_range_m: -1}\n",
     {"test.yaml:2: sensor.max_range_m: must be > 0, got -1"}},
    {"SensorZeroMinRange",
     kName + "sensor: {min_range_m: 0}\n",
     {"test.yaml:2: sensor.min_range_m: must be > 0, got 0"}},
    {"SensorRateOutOfRange",
     kName + "sensor: {rate_hz: 0}\n",
     {"test.yaml:2: sensor.rate_hz: must be in [0.1, 1000], got 0"}},
    {"SensorNegativeRangeNoise",
     kName + "sensor: {type: mid360, range_noise_m: -0.01}\n",
     {"test.yaml:2: sensor.range_noise_m: must be >= 0, got -0.01"}},
    {"SensorNegativeDepthNoise",
     kName + "sensor: {depth_noise_per_m: -1}\n",
     {"test.yaml:2: sensor.depth_noise_per_m: must be >= 0, got -1"}},
    {"SensorHfovOutOfRange",
     kName + "sensor: {hfov_deg: 180}\n",
     {"test.yaml:2: sensor.hfov_deg: must be in [1, 170], got 180"}},
    {"SensorVfovOutOfRange",
     kName + "sensor: {vfov_deg: 0.5}\n",
     {"test.yaml:2: sensor.vfov_deg: must be in [1, 170], got 0.5"}},
    {"SensorElevationMinOutOfRange",
     kName + "sensor: {type: mid360, elevation_min_deg: -100}\n",
     {"test.yaml:2: sensor.elevation_min_deg: must be in [-90, 90], got -100"}},
    {"SensorElevationMaxOutOfRange",
     kName + "sensor: {type: mid360, elevation_max_deg: 95}\n",
     {"test.yaml:2: sensor.elevation_max_deg: must be in [-90, 90], got 95"}},
    {"SensorElevationOrder",
     kName + "sensor: {type: mid360, elevation_min_deg: 30, elevation_max_deg: 10}\n",
     {"test.yaml:2: sensor.elevation_min_deg: must be below elevation_max_deg, got 30 and 10"}},
    {"SensorAzimuthResOutOfRange",
     kName + "sensor: {type: spinning_lidar, azimuth_res_deg: 0}\n",
     {"test.yaml:2: sensor.azimuth_res_deg: must be in [0.01, 45], got 0"}},
    {"SensorZeroPointRate",
     kName + "sensor: {type: mid360, points_per_s: 0}\n",
     {"test.yaml:2: sensor.points_per_s: must be > 0, got 0"}},
    {"SensorZeroBatchDt",
     kName + "sensor: {type: mid360, batch_dt_s: 0}\n",
     {"test.yaml:2: sensor.batch_dt_s: must be > 0, got 0"}},
    {"SensorBatchDtAboveFramePeriod",
     kName + "sensor: {type: spinning_lidar, batch_dt_s: 0.5}\n",
     {"test.yaml:2: sensor.batch_dt_s: must not exceed the frame period 1/rate_hz = 0.1, got 0.5"}},
    {"SensorZeroWidth",
     kName + "sensor: {width_px: 0}\n",
     {"test.yaml:2: sensor.width_px: ", "must be between 1 and 4e6 pixels, got 0 x 120"}},
    {"SensorTooManyPixels",
     kName + "sensor: {width_px: 4000, height_px: 2000}\n",
     {"test.yaml:2: sensor.width_px: ", "must be between 1 and 4e6 pixels, got 4000 x 2000"}},
    {"SensorZeroHeightOnly",
     kName + "sensor: {height_px: 0}\n",
     {"test.yaml:2: sensor: width_px x height_px must be between 1 and 4e6 pixels, got 160 x 0"}},
    {"SensorLinesOutOfRange",
     kName + "sensor: {type: spinning_lidar, lines: 0}\n",
     {"test.yaml:2: sensor.lines: must be in [1, 256], got 0"}},
    {"SensorTooManyRaysMid360",
     kName + "sensor: {type: mid360, points_per_s: 5e7}\n",
     {"test.yaml:2: sensor: more than 4e6 rays per frame"}},
    {"SensorTooManyRaysSpinning",
     kName + "sensor: {type: spinning_lidar, lines: 256, azimuth_res_deg: 0.01}\n",
     {"test.yaml:2: sensor: more than 4e6 rays per frame"}},

    // --- Vehicle (VehicleOptions::Validate).
    {"VehicleNegativeMass",
     kName + "vehicle: {mass_kg: -1.5}\n",
     {"test.yaml:2: vehicle.mass_kg: must be > 0, got -1.5"}},
    {"VehicleThrustToWeightBelowOne",
     kName + "vehicle: {thrust_to_weight: 0.5}\n",
     {"test.yaml:2: vehicle.thrust_to_weight: must be in [1, 100], got 0.5"}},
    {"VehicleNegativeDrag",
     kName + "vehicle: {drag_per_s: -0.1}\n",
     {"test.yaml:2: vehicle.drag_per_s: must be >= 0, got -0.1"}},
    {"VehicleZeroCollisionRadius",
     kName + "vehicle: {collision_radius_m: 0}\n",
     {"test.yaml:2: vehicle.collision_radius_m: must be > 0, got 0"}},
    {"VehicleZeroRateTau",
     kName + "vehicle: {rate_tau_s: 0}\n",
     {"test.yaml:2: vehicle.rate_tau_s: must be > 0, got 0"}},
    {"VehicleNegativeThrustTau",
     kName + "vehicle: {thrust_tau_s: -0.02}\n",
     {"test.yaml:2: vehicle.thrust_tau_s: must be > 0, got -0.02"}},
    {"VehicleZeroBodyRate",
     kName + "vehicle: {max_body_rate_radps: 0}\n",
     {"test.yaml:2: vehicle.max_body_rate_radps: must be > 0, got 0"}},
    {"VehiclePhysicsStepTooLarge",
     kName + "vehicle: {physics_dt_s: 0.1}\n",
     {"test.yaml:2: vehicle.physics_dt_s: must be in [1e-05, 0.01], got 0.1"}},

    // --- Odometry (OdometryOptions::Validate).
    {"OdometryDropoutAboveOne",
     kName + "odometry: {dropout_probability: 1.5}\n",
     {"test.yaml:2: odometry.dropout_probability: must be in [0, 1], got 1.5"}},
    {"OdometryRateOutOfRange",
     kName + "odometry: {rate_hz: 0.5}\n",
     {"test.yaml:2: odometry.rate_hz: must be in [1, 10000], got 0.5"}},
    {"OdometryNegativePositionNoise",
     kName + "odometry: {position_noise_m: -0.1}\n",
     {"test.yaml:2: odometry.position_noise_m: must be >= 0, got -0.1"}},
    {"OdometryNegativeVelocityNoise",
     kName + "odometry: {velocity_noise_mps: -0.1}\n",
     {"test.yaml:2: odometry.velocity_noise_mps: must be >= 0, got -0.1"}},
    {"OdometryNegativeAttitudeNoise",
     kName + "odometry: {attitude_noise_rad: -0.1}\n",
     {"test.yaml:2: odometry.attitude_noise_rad: must be >= 0, got -0.1"}},
    {"OdometryNegativeDelay",
     kName + "odometry: {delay_s: -1}\n",
     {"test.yaml:2: odometry.delay_s: must be >= 0, got -1"}},

    // --- Scene (Scene::Validate).
    {"ZeroGoalTolerance", kName + "goal_tolerance_m: 0\n", {"test.yaml:2: goal_tolerance_m: must be > 0, got 0"}},
    {"NegativeTimeLimit", kName + "time_limit_s: -5\n", {"test.yaml:2: time_limit_s: must be > 0, got -5"}},
    {"ZeroReferenceSpeed",
     kName + "reference_speed_mps: 0\n",
     {"test.yaml:2: reference_speed_mps: must be > 0, got 0"}},
    {"BoundsMinNotBelowMax",
     kName + "bounds_min: [0, -5, 0]\nbounds_max: [40, 5, 0]\n",
     {"test.yaml:2: bounds_min: must be below bounds_max on every axis, got [0, -5, 0] and [40, 5, 0]"}},
    {"BadSeedPolicy",
     kName + "seed_policy: sometimes\n",
     {"test.yaml:2: seed_policy: must be per_trial or fixed, got 'sometimes'"}},
    {"StartOutsideBounds",
     kName + "start: [-20, 0, 2]\n",
     {"test.yaml:2: start: [-20, 0, 2] is outside the flying bounds"}},
    {"GoalOutsideBounds", kName + "goal: [50, 0, 2]\n", {"test.yaml:2: goal: [50, 0, 2] is outside the flying bounds"}},
    // The default start [0, 0, 2] falls outside bounds written in the file: the start key is
    // not in the file, so the error is reported at the top level, naming start and its value.
    {"DefaultStartOutsideBounds",
     kName + "bounds_min: [5, -5, 0]\n",
     {"test.yaml:1: (top level): start [0, 0, 2] is outside the flying bounds"}},
    {"StartInsideStaticBox",
     kName + "start: [0, 0, 2]\nstatic:\n  - {type: box, size: [2, 2, 2], center: [0, 0, 2]}\n",
     {"test.yaml:2: start: [0, 0, 2] is inside static object 0 (a box), or within the collision radius of it"}},
    {"GoalInsideStaticSphere",
     kName + "goal: [30, 0, 2]\nstatic:\n  - {type: box, size: [1, 1, 1], center: [15, 8, 1]}\n  - {type: sphere, "
             "radius: 1, center: [30, 0.5, 2]}\n",
     {"test.yaml:2: goal: [30, 0, 2] is inside static object 1 (a sphere), or within the collision radius of it"}},
    {"StartWithinCollisionRadiusOfCylinder",
     kName + "start: [0, 0, 2]\nstatic:\n  - {type: cylinder, radius: 0.2, height: 4, base: [0.4, 0, 0]}\n",
     {"test.yaml:2: start: [0, 0, 2] is inside static object 0 (a cylinder), or within the collision radius of it"}},
    {"StartWithinCollisionRadiusOfGround",
     kName + "start: [0, 0, 0.2]\n",
     {"test.yaml:2: start: [0, 0, 0.2] is within the collision radius of the ground"}},
    {"GoalWithinCollisionRadiusOfGround",
     kName + "goal: [30, 0, 0.1]\n",
     {"test.yaml:2: goal: [30, 0, 0.1] is within the collision radius of the ground"}},
    {"LargeCollisionRadiusPutsDefaultStartInGround",
     kName + "vehicle: {collision_radius_m: 2.5}\n",
     {"test.yaml:1: (top level): start [0, 0, 2] is within the collision radius of the ground"}},

    // --- Clutter (ClutterSpec::Validate).
    {"ClutterBadType",
     kName + "clutter:\n  - {type: rock, count: 3}\n",
     {"test.yaml:3: clutter[0].type: must be box or tree, got 'rock'"}},
    {"ClutterNegativeCount",
     kName + "clutter:\n  - {count: -3}\n",
     {"test.yaml:3: clutter[0].count: must be in [0, 1000000], got -3"}},
    {"ClutterCountTooLarge",
     kName + "clutter:\n  - {count: 2000000}\n",
     {"test.yaml:3: clutter[0].count: must be in [0, 1000000], got 2000000"}},
    {"ClutterRegionMinNotBelowMax",
     kName + "clutter:\n  - {count: 3, region_min: [10, -5, 0], region_max: [10, 5, 0]}\n",
     {"test.yaml:3: clutter[0].region_min: must be below region_max in x and y, got [10, -5, 0] and [10, 5, 0]"}},
    {"ClutterRegionMaxBelowDefaultMin",
     kName + "clutter:\n  - {count: 3, region_max: [-1, 5, 0]}\n",
     {"test.yaml:3: clutter[0]: region_min must be below region_max in x and y, got [0, -5, 0] and [-1, 5, 0]"}},
    {"ClutterSizeMinAboveMax",
     kName + "clutter:\n  - {count: 3, size_min: [2, 2, 2], size_max: [1, 1, 1]}\n",
     {"test.yaml:3: clutter[0].size_min: must be > 0 and <= size_max, got [2, 2, 2] and [1, 1, 1]"}},
    {"ClutterZeroSizeMin",
     kName + "clutter:\n  - {count: 3, size_min: [0, 1, 1]}\n",
     {"test.yaml:3: clutter[0].size_min: must be > 0 and <= size_max, got [0, 1, 1] and [1.5, 1.5, 4]"}},
    {"ClutterZeroRadiusMin",
     kName + "clutter:\n  - {type: tree, count: 3, radius_min_m: 0}\n",
     {"test.yaml:3: clutter[0].radius_min_m: must be > 0, got 0"}},
    {"ClutterRadiusMaxBelowMin",
     kName + "clutter:\n  - {type: tree, count: 3, radius_min_m: 0.3, radius_max_m: 0.2}\n",
     {"test.yaml:3: clutter[0].radius_max_m: must be in [0.3, 1000], got 0.2"}},
    {"ClutterNegativeHeightMin",
     kName + "clutter:\n  - {type: tree, count: 3, height_min_m: -1}\n",
     {"test.yaml:3: clutter[0].height_min_m: must be > 0, got -1"}},
    {"ClutterHeightMaxBelowMin",
     kName + "clutter:\n  - {type: tree, count: 3, height_min_m: 6, height_max_m: 5}\n",
     {"test.yaml:3: clutter[0].height_max_m: must be in [6, 1000], got 5"}},
    {"ClutterNegativeMargin",
     kName + "clutter:\n  - {count: 3, clear_margin_m: -0.5}\n",
     {"test.yaml:3: clutter[0].clear_margin_m: must be >= 0, got -0.5"}},
    {"SecondClutterNamed",
     kName + "clutter:\n  - {count: 3}\n  - {count: -3}\n",
     {"test.yaml:4: clutter[1].count: must be in [0, 1000000], got -3"}},
};

class SceneError : public ::testing::TestWithParam<ErrorCase> {};

TEST_P(SceneError, ThrowsNamingFileLineKeyAndValue) {
  const ErrorCase& c = GetParam();
  std::string message;
  ASSERT_TRUE(ParseError(c.yaml, message)) << "YAML:\n" << c.yaml;
  EXPECT_TRUE(Contains(message, "test.yaml")) << "the file name";
  for (const std::string& part : c.expected) EXPECT_TRUE(Contains(message, part));
}

INSTANTIATE_TEST_SUITE_P(Loader, SceneError, ::testing::ValuesIn(kErrorCases),
                         [](const ::testing::TestParamInfo<ErrorCase>& info) { return std::string(info.param.name); });

// Clutter that cannot be placed passes ParseScene and fails in Instantiate, naming the entry.
TEST(SceneInstantiate, ClutterThatCannotBePlacedThrowsNamingTheEntry) {
  const Scene scene =
      ParseScene(kName + "clutter:\n  - {count: 5, region_min: [-1, -1, 0], region_max: [1, 1, 0]}\n", "test.yaml");
  try {
    scene.Instantiate(1);
    FAIL() << "Instantiate did not throw";
  } catch (const Error& e) {
    EXPECT_TRUE(
        Contains(e.what(), "test.yaml: clutter[0]: only 0 of 5 objects fit in the region clear of start and goal"));
  }
}

TEST(SceneInstantiate, SecondClutterThatCannotBePlacedIsNamed) {
  const Scene scene = ParseScene(kName +
                                     "clutter:\n  - {count: 3, region_min: [10, -5, 0], region_max: [20, 5, 0]}\n"
                                     "  - {type: tree, count: 4, region_min: [29, -1, 0], region_max: [31, 1, 0]}\n",
                                 "test.yaml");
  try {
    scene.Instantiate(1);
    FAIL() << "Instantiate did not throw";
  } catch (const Error& e) {
    EXPECT_TRUE(Contains(e.what(), "test.yaml: clutter[1]: only 0 of 4 objects fit"));
  }
}

TEST(LoadScene, UnknownNameThrowsListingTheBuiltinScenes) {
  try {
    LoadScene("no_such_scene");
    FAIL() << "LoadScene did not throw";
  } catch (const Error& e) {
    const std::string m = e.what();
    EXPECT_TRUE(Contains(m, "scene 'no_such_scene': no such file and no built-in scene of that name (built-in: "));
    for (const std::string& name : BuiltinSceneNames()) EXPECT_TRUE(Contains(m, name));
  }
}

// ---------------------------------------------------------------------------------------------
// Built-in scenes, seeds and phases.

double PhaseOf(const MotionModel& model) {
  return std::visit(
      [](const auto& m) -> double {
        if constexpr (requires { m.phase; }) {
          return m.phase;
        } else {
          return -1.0;
        }
      },
      model);
}

bool SamePrimitive(const Primitive& a, const Primitive& b) {
  return a.shape.type == b.shape.type && a.shape.size == b.shape.size && a.shape.radius_m == b.shape.radius_m &&
         a.shape.height_m == b.shape.height_m && a.shape.yaw_rad == b.shape.yaw_rad && a.center_W == b.center_W;
}

bool SameWorld(const WorldDescription& a, const WorldDescription& b) {
  if (a.ground != b.ground || a.statics.size() != b.statics.size() || a.moving.size() != b.moving.size()) return false;
  for (std::size_t i = 0; i < a.statics.size(); ++i) {
    if (!SamePrimitive(a.statics[i], b.statics[i])) return false;
  }
  for (std::size_t i = 0; i < a.moving.size(); ++i) {
    if (a.moving[i].name != b.moving[i].name || PhaseOf(a.moving[i].motion) != PhaseOf(b.moving[i].motion))
      return false;
  }
  return true;
}

struct ExpectedCounts {
  std::size_t statics;
  std::size_t moving;
};

// From scenes/*.yaml: clutter counts plus static objects, and moving objects.
const std::map<std::string, ExpectedCounts> kBuiltinCounts = {
    {"paper_scene1", {0, 3}},
    {"paper_scene2", {45, 3}},
    {"forest_dynamic", {110 + 40, 4}},
    {"sudden_appearance", {0, 1}},
};

TEST(BuiltinScenes, NamesIncludeTheSpecScenes) {
  const std::vector<std::string> names = BuiltinSceneNames();
  for (const auto& [name, counts] : kBuiltinCounts) {
    EXPECT_NE(std::find(names.begin(), names.end(), name), names.end()) << name;
    EXPECT_FALSE(BuiltinSceneText(name).empty()) << name;
  }
  EXPECT_TRUE(BuiltinSceneText("no_such_scene").empty());
}

TEST(BuiltinScenes, EveryBuiltinLoadsAndInstantiates) {
  for (const std::string& name : BuiltinSceneNames()) {
    SCOPED_TRACE(name);
    Scene scene;
    ASSERT_NO_THROW(scene = LoadScene(name));
    EXPECT_EQ(scene.name, name);
    EXPECT_EQ(scene.source, "builtin:" + name);
    EXPECT_TRUE(scene.Validate().ok()) << scene.Validate().message();
    for (std::uint64_t seed : {0ull, 1ull, 42ull}) {
      WorldDescription w;
      ASSERT_NO_THROW(w = scene.Instantiate(seed));
      const auto it = kBuiltinCounts.find(name);
      if (it == kBuiltinCounts.end()) continue;  // a scene added later: loading is all we check
      EXPECT_EQ(w.statics.size(), it->second.statics);
      EXPECT_EQ(w.moving.size(), it->second.moving);
      EXPECT_EQ(w.ground, scene.ground);
    }
  }
}

TEST(BuiltinScenes, SensorsAndParametersMatchTheSpec) {
  const Scene s1 = LoadScene("paper_scene1");
  EXPECT_EQ(s1.sensor.type, "depth_camera");
  EXPECT_EQ(s1.sensor.rate_hz, 30.0);
  EXPECT_EQ(s1.start_W, Eigen::Vector3d(0, 0, 2));
  EXPECT_EQ(s1.goal_W, Eigen::Vector3d(30, 0, 2));
  for (const MovingSpec& m : s1.moving) {
    EXPECT_TRUE(m.random_phase);
    EXPECT_EQ(std::get<Reciprocating>(m.object.motion).speed_mps, 6.0);
  }
  const Scene s2 = LoadScene("paper_scene2");
  for (const MovingSpec& m : s2.moving) EXPECT_EQ(std::get<Reciprocating>(m.object.motion).speed_mps, 2.0);
  const Scene forest = LoadScene("forest_dynamic");
  EXPECT_EQ(forest.sensor.type, "mid360");
  ASSERT_EQ(forest.moving.size(), 4u);
  EXPECT_TRUE(std::holds_alternative<Ballistic>(forest.moving[0].object.motion));
  EXPECT_TRUE(std::holds_alternative<Pendulum>(forest.moving[1].object.motion));
  EXPECT_TRUE(std::holds_alternative<Waypoints>(forest.moving[2].object.motion));
  EXPECT_TRUE(std::holds_alternative<Linear>(forest.moving[3].object.motion));
  const Scene sudden = LoadScene("sudden_appearance");
  ASSERT_EQ(sudden.moving.size(), 1u);
  EXPECT_EQ(sudden.moving[0].object.trigger_distance_m, 5.0);
  EXPECT_EQ(sudden.reference_speed_mps, 4.0);
}

TEST(BuiltinScenes, SameSeedGivesIdenticalWorlds) {
  for (const std::string& name : BuiltinSceneNames()) {
    SCOPED_TRACE(name);
    const Scene scene = LoadScene(name);
    EXPECT_TRUE(SameWorld(scene.Instantiate(7), scene.Instantiate(7)));
    // A scene parsed twice gives the same world too (no hidden state).
    EXPECT_TRUE(SameWorld(scene.Instantiate(7), LoadScene(name).Instantiate(7)));
  }
}

TEST(BuiltinScenes, DifferentSeedsGiveDifferentClutterAndPhases) {
  const Scene s2 = LoadScene("paper_scene2");
  const WorldDescription a = s2.Instantiate(7);
  const WorldDescription b = s2.Instantiate(8);
  ASSERT_EQ(a.statics.size(), b.statics.size());
  std::size_t same_boxes = 0;
  for (std::size_t i = 0; i < a.statics.size(); ++i) same_boxes += SamePrimitive(a.statics[i], b.statics[i]) ? 1 : 0;
  EXPECT_EQ(same_boxes, 0u);
  for (std::size_t i = 0; i < a.moving.size(); ++i) EXPECT_NE(PhaseOf(a.moving[i].motion), PhaseOf(b.moving[i].motion));

  const Scene s1 = LoadScene("paper_scene1");
  const WorldDescription c = s1.Instantiate(7);
  const WorldDescription d = s1.Instantiate(8);
  for (std::size_t i = 0; i < c.moving.size(); ++i) EXPECT_NE(PhaseOf(c.moving[i].motion), PhaseOf(d.moving[i].motion));

  const Scene forest = LoadScene("forest_dynamic");
  const WorldDescription e = forest.Instantiate(7);
  const WorldDescription f = forest.Instantiate(8);
  EXPECT_FALSE(SamePrimitive(e.statics[0], f.statics[0]));
  // No `phase: random` in forest_dynamic: the moving objects start alike every trial.
  for (std::size_t i = 0; i < e.moving.size(); ++i) EXPECT_EQ(PhaseOf(e.moving[i].motion), PhaseOf(f.moving[i].motion));
}

TEST(BuiltinScenes, ClutterKeepsStartAndGoalClear) {
  for (const char* name : {"paper_scene2", "forest_dynamic"}) {
    SCOPED_TRACE(name);
    const Scene scene = LoadScene(name);
    const double margin = scene.clutter[0].clear_margin_m + scene.vehicle.collision_radius_m;
    for (std::uint64_t seed = 0; seed < 5; ++seed) {
      const WorldDescription w = scene.Instantiate(seed);
      for (const Primitive& p : w.statics) {
        for (const Eigen::Vector3d& q : {scene.start_W, scene.goal_W}) {
          EXPECT_GT(p.SignedDistance(Eigen::Vector3d(q.x(), q.y(), p.center_W.z())), margin);
        }
        EXPECT_NEAR(p.AabbMin().z(), 0.0, 1e-9) << "clutter stands on the ground";
      }
    }
  }
}

std::string FixedSeedText(const std::string& name, int fixed_seed) {
  std::string text = BuiltinSceneText(name);
  const std::string from = "seed_policy: per_trial";
  const std::size_t at = text.find(from);
  EXPECT_NE(at, std::string::npos);
  text.replace(at, from.size(), "seed_policy: fixed\nfixed_seed: " + std::to_string(fixed_seed));
  return text;
}

TEST(SeedPolicy, FixedGivesTheSameWorldForEveryTrialSeed) {
  const Scene fixed = ParseScene(FixedSeedText("paper_scene2", 3), "fixed.yaml");
  EXPECT_EQ(fixed.seed_policy, "fixed");
  EXPECT_EQ(fixed.fixed_seed, 3);
  const WorldDescription a = fixed.Instantiate(1);
  EXPECT_TRUE(SameWorld(a, fixed.Instantiate(2)));
  EXPECT_TRUE(SameWorld(a, fixed.Instantiate(12345)));
  EXPECT_EQ(fixed.WorldSeed(1), fixed.WorldSeed(99));
  // The fixed world is the per_trial world of trial seed fixed_seed.
  EXPECT_TRUE(SameWorld(a, LoadScene("paper_scene2").Instantiate(3)));
  // Another fixed seed gives another world.
  EXPECT_FALSE(SameWorld(a, ParseScene(FixedSeedText("paper_scene2", 4), "fixed.yaml").Instantiate(1)));
}

TEST(SeedPolicy, PerTrialWorldSeedDependsOnTheTrialSeedOnly) {
  const Scene scene = LoadScene("paper_scene2");
  EXPECT_EQ(scene.WorldSeed(5), scene.WorldSeed(5));
  EXPECT_NE(scene.WorldSeed(5), scene.WorldSeed(6));
  // The world, sensor and odometry streams of one trial are distinct.
  EXPECT_NE(Scene::StreamSeed(5, 0), Scene::StreamSeed(5, 1));
  EXPECT_NE(Scene::StreamSeed(5, 1), Scene::StreamSeed(5, 2));
}

TEST(Phase, RandomIsDrawnFromTheSeedAndANumberIsKept) {
  const Scene scene = ParseScene(
      kMoving +
          "    motion: {model: reciprocating, a: [5, -2, 2], b: [5, 2, 2], speed_mps: 2, phase: random}\n"
          "  - shape: {type: sphere, radius: 0.3}\n"
          "    motion: {model: reciprocating, a: [9, -2, 2], b: [9, 2, 2], speed_mps: 2, phase: 0.25}\n"
          "  - shape: {type: sphere, radius: 0.3}\n"
          "    motion: {model: pendulum, pivot: [12, 0, 4], length_m: 2, amplitude_deg: 30, phase: random}\n"
          "  - shape: {type: cylinder, radius: 0.3, height: 1.7}\n"
          "    motion: {model: waypoints, points: [[15, -5, 0.85], [15, 5, 0.85]], speed_mps: 1, phase: random}\n",
      "test.yaml");
  ASSERT_EQ(scene.moving.size(), 4u);
  EXPECT_TRUE(scene.moving[0].random_phase);
  EXPECT_FALSE(scene.moving[1].random_phase);
  EXPECT_TRUE(scene.moving[2].random_phase);
  EXPECT_TRUE(scene.moving[3].random_phase);
  std::vector<double> first_phases;
  for (std::uint64_t seed = 1; seed <= 5; ++seed) {
    const WorldDescription w = scene.Instantiate(seed);
    for (std::size_t i : {0u, 2u, 3u}) {
      const double phase = PhaseOf(w.moving[i].motion);
      EXPECT_GE(phase, 0.0);
      EXPECT_LT(phase, 1.0);
    }
    EXPECT_EQ(PhaseOf(w.moving[1].motion), 0.25);
    first_phases.push_back(PhaseOf(w.moving[0].motion));
    EXPECT_EQ(PhaseOf(w.moving[0].motion), PhaseOf(scene.Instantiate(seed).moving[0].motion));
  }
  for (std::size_t i = 1; i < first_phases.size(); ++i) EXPECT_NE(first_phases[i], first_phases[0]);
}

// ---------------------------------------------------------------------------------------------
// What the loader stores (the values docs/scenes.md describes).

TEST(ParseScene, DefaultsWhenOnlyTheNameIsGiven) {
  const Scene s = ParseScene(kName, "test.yaml");
  const Scene defaults;
  EXPECT_EQ(s.name, "t");
  EXPECT_EQ(s.source, "test.yaml");
  EXPECT_EQ(s.start_W, Eigen::Vector3d(0, 0, 2));
  EXPECT_EQ(s.goal_W, Eigen::Vector3d(30, 0, 2));
  EXPECT_EQ(s.goal_tolerance_m, 0.5);
  EXPECT_EQ(s.time_limit_s, 60.0);
  EXPECT_EQ(s.bounds_min_W, Eigen::Vector3d(-10, -20, -1));
  EXPECT_EQ(s.bounds_max_W, Eigen::Vector3d(40, 20, 10));
  EXPECT_TRUE(s.ground);
  EXPECT_EQ(s.reference_speed_mps, 3.0);
  EXPECT_EQ(s.seed_policy, "per_trial");
  EXPECT_EQ(s.sensor.type, "depth_camera");
  EXPECT_EQ(s.sensor.rate_hz, defaults.sensor.rate_hz);
  EXPECT_EQ(s.vehicle.mass_kg, 1.5);
  EXPECT_EQ(s.odometry.rate_hz, 100.0);
  EXPECT_TRUE(s.statics.empty());
  EXPECT_TRUE(s.clutter.empty());
  EXPECT_TRUE(s.moving.empty());
}

TEST(ParseScene, SensorTypeSelectsThePresetAndKeysOverrideIt) {
  // `type` is read first wherever it stands in the mapping.
  const Scene mid = ParseScene(kName + "sensor: {max_range_m: 20, type: mid360}\n", "test.yaml");
  EXPECT_EQ(mid.sensor.type, "mid360");
  EXPECT_EQ(mid.sensor.rate_hz, 10.0);
  EXPECT_EQ(mid.sensor.min_range_m, 0.1);
  EXPECT_EQ(mid.sensor.max_range_m, 20.0);
  EXPECT_EQ(mid.sensor.elevation_min_deg, -7.0);
  EXPECT_EQ(mid.sensor.elevation_max_deg, 52.0);
  const Scene spin = ParseScene(kName + "sensor: {type: spinning_lidar}\n", "test.yaml");
  EXPECT_EQ(spin.sensor.rate_hz, 10.0);
  EXPECT_EQ(spin.sensor.max_range_m, 60.0);
  EXPECT_EQ(spin.sensor.elevation_min_deg, -16.0);
  EXPECT_EQ(spin.sensor.elevation_max_deg, 15.0);
  EXPECT_EQ(spin.sensor.lines, 32);
  const Scene cam = ParseScene(kName + "sensor: {width_px: 320}\n", "test.yaml");
  EXPECT_EQ(cam.sensor.type, "depth_camera");
  EXPECT_EQ(cam.sensor.rate_hz, 30.0);
  EXPECT_EQ(cam.sensor.width_px, 320);
  EXPECT_EQ(cam.sensor.height_px, 120);
}

TEST(ParseScene, StoresStaticsMovingAndClutterAsWritten) {
  const Scene s = ParseScene(
      "name: full\n"
      "description: every kind of object\n"
      "vehicle: {mass_kg: 2.0, collision_radius_m: 0.3}\n"
      "odometry: {delay_s: 0.02, dropout_probability: 0.1}\n"
      "static:\n"
      "  - {type: box, size: [1, 2, 3], center: [10, 5, 1.5], yaw_deg: 90}\n"
      "  - {type: cylinder, radius: 0.2, height: 4, base: [12, -5, 0]}\n"
      "  - {type: sphere, radius: 0.5, center: [14, 6, 3]}\n"
      "clutter:\n"
      "  - {type: tree, count: 2, region_min: [5, 8, 0], region_max: [25, 15, 0], random_yaw: false}\n"
      "moving:\n"
      "  - shape: {type: sphere, radius: 0.2}\n"
      "    motion: {model: ballistic, p0: [10, -3, 1], v0: [0, 5, 6], release_time_s: 2, on_ground: remove}\n"
      "  - name: swing\n"
      "    shape: {type: sphere, radius: 0.3}\n"
      "    motion: {model: pendulum, pivot: [17, 0, 4.5], length_m: 2.5, amplitude_deg: 50, plane_yaw_deg: 90, phase: "
      "0.5}\n"
      "  - shape: {type: cylinder, radius: 0.3, height: 1.7}\n"
      "    motion: {model: waypoints, points: [[23, -8, 0.85], [23, 8, 0.85], [20, 0, 0.85]], speed_mps: 1.4, loop: "
      "true}\n"
      "  - shape: {type: box, size: [1.8, 4.2, 1.5], yaw_deg: 45}\n"
      "    motion: {model: linear, start: [26, -30, 0.75], velocity: [0, 6, 0], start_time_s: 1.5}\n"
      "    appear_time_s: 3\n"
      "    trigger_distance_m: 4\n",
      "test.yaml");
  EXPECT_EQ(s.description, "every kind of object");
  EXPECT_EQ(s.vehicle.mass_kg, 2.0);
  EXPECT_EQ(s.vehicle.collision_radius_m, 0.3);
  EXPECT_EQ(s.odometry.delay_s, 0.02);
  EXPECT_EQ(s.odometry.dropout_probability, 0.1);

  ASSERT_EQ(s.statics.size(), 3u);
  EXPECT_EQ(s.statics[0].shape.type, ShapeType::kBox);
  EXPECT_EQ(s.statics[0].shape.size, Eigen::Vector3d(1, 2, 3));
  EXPECT_NEAR(s.statics[0].shape.yaw_rad, 90 * kDegToRad, 1e-12);
  EXPECT_EQ(s.statics[1].shape.type, ShapeType::kCylinder);
  EXPECT_EQ(s.statics[1].center_W, Eigen::Vector3d(12, -5, 2)) << "a cylinder is placed by its base";
  EXPECT_EQ(s.statics[2].shape.type, ShapeType::kSphere);
  EXPECT_EQ(s.statics[2].shape.radius_m, 0.5);

  ASSERT_EQ(s.clutter.size(), 1u);
  EXPECT_EQ(s.clutter[0].type, "tree");
  EXPECT_FALSE(s.clutter[0].random_yaw);

  ASSERT_EQ(s.moving.size(), 4u);
  EXPECT_EQ(s.moving[0].object.name, "object1") << "unnamed objects are numbered from 1";
  EXPECT_EQ(s.moving[1].object.name, "swing");
  EXPECT_EQ(s.moving[2].object.name, "object3");
  const auto& ball = std::get<Ballistic>(s.moving[0].object.motion);
  EXPECT_EQ(ball.release_time_s, 2.0);
  EXPECT_TRUE(ball.remove_on_ground);
  EXPECT_EQ(ball.ground_contact_z_m, 0.2) << "the ball rests on the ground with its center one radius up";
  const auto& swing = std::get<Pendulum>(s.moving[1].object.motion);
  EXPECT_NEAR(swing.amplitude_rad, 50 * kDegToRad, 1e-12);
  EXPECT_NEAR(swing.plane_yaw_rad, 90 * kDegToRad, 1e-12);
  EXPECT_EQ(swing.phase, 0.5);
  const auto& walk = std::get<Waypoints>(s.moving[2].object.motion);
  EXPECT_EQ(walk.points_W.size(), 3u);
  EXPECT_TRUE(walk.loop);
  EXPECT_EQ(walk.speed_mps, 1.4);
  const auto& car = std::get<Linear>(s.moving[3].object.motion);
  EXPECT_EQ(car.start_time_s, 1.5);
  EXPECT_NEAR(s.moving[3].object.shape.yaw_rad, 45 * kDegToRad, 1e-12);
  EXPECT_EQ(s.moving[3].object.appear_time_s, 3.0);
  EXPECT_EQ(s.moving[3].object.trigger_distance_m, 4.0);

  // Ground-truth ids: 0 ground, 1..M moving in file order, then the statics, then clutter.
  const WorldDescription w = s.Instantiate(1);
  ASSERT_EQ(w.statics.size(), 3u + 2u);
  EXPECT_TRUE(SamePrimitive(w.statics[0], s.statics[0])) << "file statics come before clutter";
  const World world(w);
  EXPECT_EQ(kGroundId, 0u);
  EXPECT_EQ(world.MovingId(0), 1u);
  EXPECT_EQ(world.MovingId(3), 4u);
  EXPECT_EQ(world.StaticId(0), 5u);
}

TEST(ParseScene, BallisticWithoutGroundMayStartLow) {
  const Scene s = ParseScene(
      "name: t\nground: false\nstart: [0, 0, 0.1]\nmoving:\n  - shape: {type: sphere, radius: 0.3}\n"
      "    motion: {model: ballistic, p0: [10, -3, -2], v0: [0, 5, 6]}\n",
      "test.yaml");
  EXPECT_FALSE(s.ground);
  EXPECT_LT(std::get<Ballistic>(s.moving[0].object.motion).ground_contact_z_m, -1e5);
}

// ---------------------------------------------------------------------------------------------
// LoadScene of a file.

class TempFile {
 public:
  TempFile(const std::string& stem, const std::string& text)
      : path_(std::filesystem::temp_directory_path() / (stem + "_" + std::to_string(::getpid()) + ".yaml")) {
    std::ofstream(path_) << text;
  }
  ~TempFile() { std::filesystem::remove(path_); }
  TempFile(const TempFile&) = delete;
  TempFile& operator=(const TempFile&) = delete;
  std::string path() const { return path_.string(); }

 private:
  std::filesystem::path path_;
};

TEST(LoadScene, LoadsAFileByPath) {
  const TempFile file("dynfly_scene_test_ok", BuiltinSceneText("paper_scene2"));
  const Scene scene = LoadScene(file.path());
  EXPECT_EQ(scene.name, "paper_scene2");
  EXPECT_EQ(scene.source, file.path());
  EXPECT_TRUE(SameWorld(scene.Instantiate(9), LoadScene("paper_scene2").Instantiate(9)));
}

TEST(LoadScene, ErrorsInAFileNameThePath) {
  const TempFile file("dynfly_scene_test_bad", "name: t\nsensor: {max_range_m: -1}\n");
  try {
    LoadScene(file.path());
    FAIL() << "LoadScene did not throw";
  } catch (const Error& e) {
    EXPECT_TRUE(Contains(e.what(), file.path() + ":2: sensor.max_range_m: must be > 0, got -1"));
  }
}

// ---------------------------------------------------------------------------------------------
// Regressions: loader faults found in review, each fixed; the tests keep them fixed.

// Was: duplicate keys are silently accepted and the first value wins (yaml-cpp does not reject
// them and MapReader does not check), so a later override in the file is ignored. YAML
// requires unique keys; the loader should throw naming the key and the line of the duplicate.
TEST(SceneRegression, DuplicateKeyIsRejected) {
  std::string message;
  ASSERT_TRUE(ParseError("name: t\nstart: [0, 0, 2]\nstart: [1, 1, 3]\n", message));
  EXPECT_TRUE(Contains(message, "test.yaml:3: start: "));
}

// Was: an empty value (`time_limit_s:` with nothing after it) is reported at the line of the
// next token, not at its key: yaml-cpp marks a null node where the next token starts, and
// FailKey()/Fail() print the value's mark. With comments or blank lines in between the line
// is far off ("test.yaml:6:" for a key on line 2). Expected: the key's own line.
TEST(SceneRegression, EmptyValueIsReportedAtItsKeyLine) {
  std::string message;
  ASSERT_TRUE(ParseError("name: t\ntime_limit_s:\n\n\n# a comment\nground: true\n", message));
  EXPECT_TRUE(Contains(message, "test.yaml:2: time_limit_s: must be a number, got nothing"));
  ASSERT_TRUE(ParseError("name: t\nsensor:\nground: true\n", message));
  EXPECT_TRUE(Contains(message, "test.yaml:2: sensor: must be a mapping of key: value"));
}

// Was: SensorOptions::RaysPerFrame() casts lround(points_per_s / rate_hz) to int; 2^32 rays
// per frame wrap to 0 and pass the "more than 4e6 rays per frame" check (1e30 too: lround
// overflows). The scene loads, and the sensor then casts no rays (or a garbage count).
TEST(SceneRegression, HugePointRateIsRejected) {
  for (const char* rate : {"42949672960", "1e30"}) {
    SCOPED_TRACE(rate);
    std::string message;
    EXPECT_TRUE(ParseError(kName + "sensor: {type: mid360, points_per_s: " + rate + "}\n", message));
    if (message.empty()) continue;
    EXPECT_TRUE(Contains(message, "test.yaml:2: sensor"));
    EXPECT_TRUE(Contains(message, "rays per frame"));
  }
}

// Was: a key that is not a scalar is reported with an empty key path ("test.yaml:2: : unknown
// key"): the message does not name the key.
TEST(SceneRegression, NonScalarKeyIsNamed) {
  std::string message;
  ASSERT_TRUE(ParseError("name: t\n[1, 2]: 3\n", message));
  EXPECT_TRUE(Contains(message, "test.yaml:2: "));
  EXPECT_EQ(message.find(": : "), std::string::npos) << message;
}

// Was: integers go through yaml-cpp's stream decoding with the base auto-detected, so a
// leading zero reads as octal: `fixed_seed: 010` silently becomes 8 (YAML 1.2, which yaml-cpp
// implements, reads 010 as decimal 10 and writes octal as 0o10). Expected: 10, or an error.
TEST(SceneRegression, LeadingZeroIntegerIsNotOctal) {
  try {
    const Scene s = ParseScene(kName + "fixed_seed: 010\n", "test.yaml");
    EXPECT_EQ(s.fixed_seed, 10);
  } catch (const Error& e) {
    EXPECT_TRUE(Contains(e.what(), "test.yaml:2: fixed_seed: "));
  }
}

// Was: LoadScene opens a directory as if it were a file (std::ifstream succeeds on Linux) and
// reports "(top level): must be a mapping of key: value". A directory named like a built-in
// scene (say, a recordings folder "paper_scene1" in the working directory) then shadows the
// built-in scene. Expected: a directory is not a scene file: fall back to the built-in names.
TEST(SceneRegression, DirectoryIsNotTakenForASceneFile) {
  const std::string dir = std::filesystem::temp_directory_path().string();
  try {
    LoadScene(dir);
    FAIL() << "LoadScene did not throw";
  } catch (const Error& e) {
    const std::string m = e.what();
    EXPECT_EQ(m.find("must be a mapping"), std::string::npos) << m;
    EXPECT_TRUE(Contains(m, "built-in"));
  }
}

}  // namespace
}  // namespace dynfly::sim

namespace dynfly::sim {
namespace {

TEST(SceneRegression, MoreThanOneDocumentIsRefused) {
  std::string message;
  ASSERT_TRUE(ParseError("name: a\n---\nname: b\n", message));
  EXPECT_TRUE(Contains(message, "exactly one YAML document, this one holds 2"));
}

TEST(SceneRegression, EmptyNameIsRefused) {
  std::string message;
  ASSERT_TRUE(ParseError("name: \"\"\n", message));
  EXPECT_TRUE(Contains(message, "test.yaml:1: name: must not be empty"));
}

TEST(SceneRegression, WaypointsThatAreOnePointAreRefused) {
  std::string message;
  ASSERT_TRUE(ParseError(kName + "moving:\n  - shape: {type: sphere, radius: 0.3}\n"
                                 "    motion: {model: waypoints, points: [[1, 2, 1], [1, 2, 1]], speed_mps: 1}\n",
                         message));
  EXPECT_TRUE(Contains(message, "test.yaml:4: moving[0].motion.points: must not all be the same point"));
}

}  // namespace
}  // namespace dynfly::sim
