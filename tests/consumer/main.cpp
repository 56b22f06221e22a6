// Loads a built-in scene and casts one frame through the installed library.
#include <cstdio>

#include "dynfly/sim/scene.hpp"
#include "dynfly/sim/sensors.hpp"

int main() {
  const dynfly::sim::Scene scene = dynfly::sim::LoadScene("paper_scene1");
  dynfly::sim::World world(scene.Instantiate(0));
  dynfly::sim::Sensor sensor(scene.sensor, 0);
  sensor.CastNextBatch(dynfly::Pose::FromXyzRpy(scene.start_W, 0, 0, 0), world);
  const auto frame = sensor.TakeFrame();
  std::printf("consumer: %s, %zu points\n", scene.name.c_str(), frame.cloud.size());
  return frame.cloud.size() > 0 ? 0 : 1;
}
