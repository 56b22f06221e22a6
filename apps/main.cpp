// The dynfly command-line program.
#include <cstdio>
#include <exception>

#include "commands.hpp"
#include "dynfly/core/status.hpp"

int main(int argc, char** argv) {
  CLI::App app{"dynfly: navigation for drones in cluttered, dynamic places (simulator, recordings)"};
  app.require_subcommand(1);
  app.set_version_flag("--version", "dynfly 0.1.0");
  dynfly::apps::AddSceneCommands(app);
  dynfly::apps::AddEvalCommands(app);
  dynfly::apps::AddFlightCommands(app);
  dynfly::apps::AddControlCommands(app);
  dynfly::apps::AddViewCommand(app);
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return app.exit(e);
  } catch (const dynfly::Error& e) {
    std::fprintf(stderr, "dynfly: error: %s\n", e.what());
    return 2;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "dynfly: internal error: %s\n", e.what());
    return 3;
  }
  return 0;
}
