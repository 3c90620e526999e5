// RAP interactive host harness (driven by microasm/host.py): the host bus of one RAP model, kept
// alive across calls, driven by bus operations read from stdin.  The harness knows nothing of the
// address map (CSRs, windows): the Python side composes every address from rtl/isa.py.
//
// Protocol: one command per line, numbers in hex; a command that answers prints one line.
//   w A V             bus write of V at word address A                       (no answer)
//   W A S N V1 .. VN  burst write: V1 at A, V2 at A+S, ... (one bus cycle each)  (no answer)
//   r A               bus read                                              -> "V"
//   R A S N           burst read of N words at A, A+S, ...                  -> "V1 V2 .. VN"
//   g N               clock until `done` is high or N cycles have passed     -> "d K" / "t K"
//                     (K: the cycles clocked; "d" done, "t" not done within N)
//   s                 statistics -> "s TOTAL RUN CPU" (all cycles clocked, cycles clocked by g,
//                     CPU time of the harness in microseconds)
//   p                 ping -> "p"
//   q                 quit (closes the waveform)
// A malformed or unknown command answers "e MESSAGE" and is otherwise ignored.  The answers are
// flushed whenever the harness is about to wait for input, so a batch of commands sent in one
// write is one pipe round trip.
//
// Options: --vcd PATH writes a waveform (the model is always built with --trace; tracing is
// switched on only here, so traced and untraced sessions share one executable).  Entry point
// rap_host_main, called by rap_main.cpp for `--host`: the batch harness and this one are one
// executable, so each RAP configuration is compiled by Verilator once.
#include <cstdint>
#include <ctime>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <string>
#include <vector>
#include <unistd.h>
#include "rap_bus.h"

static uint64_t run_cycles = 0;

// ---- input: lines from fd 0 through our own buffer, so we know when it is empty (then flush)
static std::vector<char> inbuf;
static size_t inpos = 0;

static bool read_line(std::string& line) {
    line.clear();
    for (;;) {
        while (inpos < inbuf.size()) {
            char c = inbuf[inpos++];
            if (c == '\n') return true;
            line.push_back(c);
        }
        inbuf.clear();
        inpos = 0;
        fflush(stdout);
        inbuf.resize(1 << 16);
        ssize_t n = read(0, inbuf.data(), inbuf.size());
        if (n <= 0) { inbuf.clear(); return !line.empty(); }
        inbuf.resize((size_t)n);
    }
}

namespace {
struct Args {
    const char* p;
    bool ok = true;
    explicit Args(const char* s) : p(s) {}
    uint64_t next() {
        while (*p == ' ' || *p == '\t' || *p == '\r') p++;
        char* end;
        uint64_t v = strtoull(p, &end, 16);
        if (end == p) ok = false;
        p = end;
        return v;
    }
};
}  // namespace

static void command(const std::string& line) {
    if (line.empty()) return;
    char op = line[0];
    Args a(line.c_str() + 1);
    switch (op) {
    case 'w': {
        uint32_t addr = (uint32_t)a.next(), v = (uint32_t)a.next();
        if (!a.ok) break;
        bus_write(addr, v);
        return;
    }
    case 'W': {
        uint32_t addr = (uint32_t)a.next(), stride = (uint32_t)a.next();
        uint64_t n = a.next();
        if (!a.ok) break;
        std::vector<uint32_t> vals;
        vals.reserve(n);
        for (uint64_t i = 0; i < n && a.ok; i++) vals.push_back((uint32_t)a.next());
        if (!a.ok) break;      // a short burst writes nothing
        for (uint64_t i = 0; i < n; i++) bus_write(addr + (uint32_t)(i * stride), vals[i]);
        return;
    }
    case 'r': {
        uint32_t addr = (uint32_t)a.next();
        if (!a.ok) break;
        printf("%x\n", bus_read(addr));
        return;
    }
    case 'R': {
        uint32_t addr = (uint32_t)a.next(), stride = (uint32_t)a.next();
        uint64_t n = a.next();
        if (!a.ok) break;
        std::string out;
        char tmp[16];
        for (uint64_t i = 0; i < n; i++) {
            snprintf(tmp, sizeof tmp, i ? " %x" : "%x", bus_read(addr + (uint32_t)(i * stride)));
            out += tmp;
        }
        printf("%s\n", out.c_str());
        return;
    }
    case 'g': {
        uint64_t n = a.next();
        if (!a.ok) break;
        uint64_t k = 0;
        bus_settle();  // the START write of the batch: done by the RAP in this cycle
        while (!top->done && k < n) { tick(); k++; }
        run_cycles += k;
        printf("%c %llx\n", top->done ? 'd' : 't', (unsigned long long)k);
        return;
    }
    case 's':
        printf("s %llx %llx %llx\n", (unsigned long long)sim_time, (unsigned long long)run_cycles,
               (unsigned long long)((double)std::clock() * 1e6 / CLOCKS_PER_SEC));
        return;
    case 'p':
        printf("p\n");
        return;
    default:
        printf("e unknown command '%c'\n", op);
        return;
    }
    printf("e malformed command: %.60s\n", line.c_str());
}

int rap_host_main(int argc, char** argv) {
    const char* vcd = nullptr;
    for (int i = 1; i < argc; i++) {
        if (!strcmp(argv[i], "--vcd") && i + 1 < argc) vcd = argv[++i];
        else { fprintf(stderr, "rap_host: unknown option %s\n", argv[i]); return 2; }
    }
    VerilatedContext* ctx = new VerilatedContext;
    if (!open_trace(ctx, vcd, "rap_host")) return 2;
    // reset through the wrapper's flip-flop (two edges in reset, one to leave it), then only the bus
    top->raw_clk = 0; top->rst_req = 1; top->bus_we = 0; top->bus_re = 0; top->eval();
    tick(); tick();
    top->rst_req = 0;
    tick();
    std::string line;
    while (read_line(line)) {
        if (line == "q") break;
        command(line);
    }
    fflush(stdout);
    close_trace();
    top->final();
    delete top;
    delete ctx;
    return 0;
}
