// The one executable of a RAP configuration's Verilator model: `V<top> --host [--vcd PATH]` runs
// the interactive harness (rap_host.cpp, microasm/host.py), anything else the batch harness
// (rap_harness.cpp, microasm/engines.py).  One executable means one Verilator build per
// configuration for both.
#include <cstring>

int rap_batch_main(int argc, char** argv);
int rap_host_main(int argc, char** argv);

int main(int argc, char** argv) {
    if (argc > 1 && !std::strcmp(argv[1], "--host")) {
        argv[1] = argv[0];              // the host harness sees its options from argv[1] on
        return rap_host_main(argc - 1, argv + 1);
    }
    return rap_batch_main(argc, argv);
}
