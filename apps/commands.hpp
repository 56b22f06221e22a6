// Subcommands of the dynfly program; each registers itself on the CLI11 app.
#pragma once

#include <CLI/CLI.hpp>

namespace dynfly::apps {

// `dynfly record`, `dynfly scenes`, `dynfly check-scene`.
void AddSceneCommands(CLI::App& app);
// `dynfly eval-track`, `dynfly eval-detect`.
void AddEvalCommands(CLI::App& app);

// `dynfly run`, `dynfly bench`.
void AddFlightCommands(CLI::App& app);
// `dynfly qp`.
void AddControlCommands(CLI::App& app);
// `dynfly view`.
void AddViewCommand(CLI::App& app);

}  // namespace dynfly::apps
