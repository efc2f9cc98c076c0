// dtofsim: our own main() so the SystemC banner can be switched off before the
// kernel prints it; SystemC then calls sc_main as usual.
#include <cstdlib>
#include <systemc>

#include "cli.hpp"

int sc_main(int argc, char** argv) {
  // The kernel resolution is fixed before any sc_time exists.
  sc_core::sc_set_time_resolution(1, sc_core::SC_FS);
  sc_core::sc_report_handler::set_actions(sc_core::SC_INFO, sc_core::SC_DO_NOTHING);
  return dtof::tb::run_cli(argc, argv);
}

int main(int argc, char** argv) {
  dtof::tb::install_signal_handlers();
  setenv("SYSTEMC_DISABLE_COPYRIGHT_MESSAGE", "1", 1);
  return sc_core::sc_elab_and_sim(argc, argv);
}
