// Stopping a run cleanly. SIGINT / SIGTERM: the handlers only set a flag; the run loop writes a checkpoint at
// its next check and returns with Simulation::stopped() true. install_stop_handlers() is called by `claydem
// run`. (A header of its own so that the stage loops, host/stages/*_stage.cpp, need not see Simulation.)
#pragma once

namespace claydem {

void install_stop_handlers();
void request_stop(int signal_number);  // what the handlers call; tests may call it directly
void clear_stop_request();
int stop_request();                    // 0: none, else the signal number

}  // namespace claydem
