// RAP batch harness (driven by microasm/engines.py; defines prepended there): runs programs read
// from stdin through the host bus.  Entry point rap_batch_main, called by rap_main.cpp.  Built with
// --trace; a waveform is written only when asked for (--vcd PATH), so one model serves traced and
// untraced runs.
#include <chrono>
#include <ctime>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <string>
#include <vector>
#include "rap_bus.h"

static char* p;
static std::string token() {
    while (*p == ' ' || *p == '\n' || *p == '\r' || *p == '\t') p++;
    char* s = p;
    while (*p && *p != ' ' && *p != '\n' && *p != '\r' && *p != '\t') p++;
    return std::string(s, p - s);
}

// hex string -> 32-bit lanes, least significant first
static void hex_lanes(const std::string& h, uint32_t* out, int n) {
    for (int k = 0; k < n; k++) out[k] = 0;
    int len = (int)h.size();
    for (int i = 0; i < len; i++) {
        char c = h[len - 1 - i];
        uint32_t v = (c >= '0' && c <= '9') ? c - '0' : (c >= 'a' && c <= 'f') ? c - 'a' + 10 : c - 'A' + 10;
        if (i / 8 < n) out[i / 8] |= v << (4 * (i % 8));
    }
}

int rap_batch_main(int argc, char** argv) {
    VerilatedContext* ctx = new VerilatedContext;
    const char* vcd = nullptr;
    unsigned long long max_cycles = 10000000ULL;
    for (int i = 1; i < argc; i++) {
        if (!strcmp(argv[i], "--vcd") && i + 1 < argc) vcd = argv[++i];
        else if (!strcmp(argv[i], "--max-cycles") && i + 1 < argc) max_cycles = strtoull(argv[++i], nullptr, 10);
    }
    if (!open_trace(ctx, vcd, "rap_harness")) return 2;
    std::vector<char> buf;
    {
        char chunk[1 << 16];
        size_t n;
        while ((n = fread(chunk, 1, sizeof chunk, stdin)) > 0) buf.insert(buf.end(), chunk, chunk + n);
        buf.push_back(0);
    }
    p = buf.data();
    const int ULANES = UCODE_LANES, DLANES = DMEM_LANES;
    const uint32_t UDEPTH = UCODE_DEPTH, DDEPTH = DMEM_DEPTH;
    std::vector<uint32_t> ushadow(UDEPTH * ULANES, 0), dshadow(DDEPTH * DLANES, 0);
    top->raw_clk = 0; top->rst_req = 1; top->eval(); tick(); tick(); top->rst_req = 0;
    auto t0 = std::chrono::steady_clock::now();
    std::clock_t c0 = std::clock(), run_cpu = 0;
    unsigned long long run_cycles = 0, run_start = 0, run_end = 0;
    for (;;) {
        std::string tag = token();
        if (tag != "J") break;
        uint32_t mode = strtoul(token().c_str(), nullptr, 16);
        uint32_t pc = strtoul(token().c_str(), nullptr, 16);
        uint32_t limit = strtoul(token().c_str(), nullptr, 16);
        uint32_t nu = strtoul(token().c_str(), nullptr, 16);
        uint32_t nd = strtoul(token().c_str(), nullptr, 16);
        std::vector<uint32_t> uimg(UDEPTH * ULANES, 0), dimg(DDEPTH * DLANES, 0);
        for (uint32_t a = 0; a < nu; a++) hex_lanes(token(), &uimg[a * ULANES], ULANES);
        for (uint32_t a = 0; a < nd; a++) hex_lanes(token(), &dimg[a * DLANES], DLANES);
        // reset the core (registers, stacks, flags); the memories keep their contents, so write
        // only the lanes that differ from what they hold
        top->rst_req = 1; tick(); tick(); top->rst_req = 0;
        for (uint32_t i = 0; i < UDEPTH * ULANES; i++)
            if (uimg[i] != ushadow[i]) {
                bus_write(UCODE_BASE | ((i / ULANES) << 3) | (i % ULANES), uimg[i]);
                ushadow[i] = uimg[i];
            }
        for (uint32_t i = 0; i < DDEPTH * DLANES; i++)
            if (dimg[i] != dshadow[i]) bus_write(DMEM_BASE | ((i / DLANES) << 1) | (i % DLANES), dimg[i]);
        bus_write(CSR_BASE | CSR_MODE, mode);
        bus_write(CSR_BASE | CSR_START_PC, pc);
        bus_write(CSR_BASE | CSR_CYCLE_LIMIT, limit);
        bus_write(CSR_BASE | CSR_CTRL, 1);
        run_start = sim_time * 10;  // waveform time of the START write at the RAP (the view's left edge)
        bus_settle();
        unsigned long long n = 0;
        bool timeout = false;
        std::clock_t r0 = std::clock();
        while (!top->done) {
            tick();
            if (++n > max_cycles) { timeout = true; break; }
        }
        run_cpu += std::clock() - r0;
        run_end = sim_time * 10;
        run_cycles += n;
        if (timeout) { printf("T\n"); fflush(stdout); continue; }
        uint32_t cycles = bus_read(CSR_BASE | CSR_CYCLES);
        uint32_t status = bus_read(CSR_BASE | CSR_STATUS);
        uint32_t halt_pc = bus_read(CSR_BASE | CSR_HALT_PC);
        uint32_t flags = bus_read(CSR_BASE | CSR_FLAGS);
        printf("R %x %x %x %x\nF", cycles, status, halt_pc, flags);
        for (int r = 0; r < NUM_FREGS; r++) {
            unsigned long long v = 0;
            for (int l = 0; l < DLANES; l++) v |= (unsigned long long)bus_read(DEBUG_BASE | (r << 1) | l) << (32 * l);
            printf(" %llx", v);
        }
        printf("\nA");
        for (int k = 0; k < 17; k++) printf(" %x", bus_read(DEBUG_BASE | (0x80 + k)));
        printf("\nM");
        for (uint32_t i = 0; i < DDEPTH * DLANES; i++) {
            uint32_t v = bus_read(DMEM_BASE | ((i / DLANES) << 1) | (i % DLANES));
            dshadow[i] = v;
            if (v) printf(" %x:%x", i, v);
        }
        printf("\n");
    }
    double secs = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    double cpu = double(std::clock() - c0) / CLOCKS_PER_SEC, rcpu = double(run_cpu) / CLOCKS_PER_SEC;
    fprintf(stderr, "run_cycles=%llu total_cycles=%llu seconds=%.6f cpu_seconds=%.6f run_cpu_seconds=%.6f "
            "wave_start=%llu wave_end=%llu\n", run_cycles, (unsigned long long)sim_time, secs, cpu, rcpu,
            run_start, run_end);
    fflush(stdout);
    close_trace();
    top->final();
    delete top;
    delete ctx;
    return 0;
}
