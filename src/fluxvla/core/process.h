// Child processes: start a command (PATH searched, this process's environment plus extras) and
// wait for its exit code. Used by the CLI (eval-after-train, --nproc ranks) and the environment
// bridge (a server per evaluation worker).
#pragma once

#include <sys/types.h>

#include <string>
#include <vector>

namespace fluxvla {

// Starts argv[0] (looked up in PATH unless it contains '/') with `extra_env` ("KEY=value")
// appended to this process's environment; returns its pid. Throws IoError naming the command.
pid_t spawn_process(const std::vector<std::string>& argv, const std::vector<std::string>& extra_env = {});

// Waits for `pid` (retrying on EINTR): its exit status, 128 + the signal when killed, 1 when
// waiting failed.
int wait_exit_code(pid_t pid);

}  // namespace fluxvla
