// The host bus of one RAP model (the sim wrapper's ports raw_clk, rst_req, bus_*), shared by the
// batch harness (rap_harness.cpp) and the interactive harness (rap_host.cpp), which rap_main.cpp
// links into one executable.  Everything here is static: each harness has its own copy.
#pragma once
#include <cstdint>
#include <cstdio>
#include "verilated.h"
#include "Vrap.h"
#if VM_TRACE  // set by Verilator: 1 in the project's --trace build (0 only in bench_core.py --untraced)
#include "verilated_vcd_c.h"
#endif

static Vrap* top;
static uint64_t sim_time = 0;
#if VM_TRACE
static VerilatedVcdC* tfp = nullptr;  // open only with --vcd
#define DUMP(t) do { if (tfp) tfp->dump(t); } while (0)
#else
#define DUMP(t) do { } while (0)
#endif

// one clock cycle: the rising edge, then the falling edge (waveform times 10 n + 5 and 10 n + 10)
static void tick() {
    top->raw_clk = 1; top->eval();
    DUMP(sim_time * 10 + 5);
    top->raw_clk = 0; top->eval();
    DUMP(sim_time * 10 + 10);
    sim_time++;
}

// The sim wrapper registers the bus inputs (so no logic of the RAP depends combinationally on a
// primary input, which Verilator would evaluate again at every eval()): the RAP sees what the
// harness drives one cycle later.  A write is taken by the wrapper at its tick and done by the
// RAP at the next one; bus_settle() clocks that next cycle where the harness looks at the RAP
// right after a write (before it waits for `done`).
static bool write_in_flight = false;

static void bus_write(uint32_t addr, uint32_t value) {
    top->bus_addr = addr; top->bus_wdata = value; top->bus_we = 1; top->bus_re = 0;
    tick();
    top->bus_we = 0;
    write_in_flight = true;
}

static void bus_settle() {
    if (write_in_flight) tick();
    write_in_flight = false;
}

// reads are registered: bus_rdata holds the word in the cycle after the RAP sees bus_re (a write
// still in flight is done in the first of the two cycles, so it is read back)
static uint32_t bus_read(uint32_t addr) {
    top->bus_addr = addr; top->bus_re = 1; top->bus_we = 0;
    tick();
    top->bus_re = 0;
    tick();
    write_in_flight = false;
    return top->bus_rdata;
}

// open the waveform PATH (or none); false (with a message) if it cannot be written
static bool open_trace(VerilatedContext* ctx, const char* vcd, const char* who) {
#if VM_TRACE
    if (vcd) ctx->traceEverOn(true);
    top = new Vrap{ctx};
    if (vcd) {
        tfp = new VerilatedVcdC;
        top->trace(tfp, 99);
        tfp->open(vcd);
        if (!tfp->isOpen()) { fprintf(stderr, "%s: cannot write %s\n", who, vcd); return false; }
    }
    return true;
#else
    top = new Vrap{ctx};
    if (vcd) { fprintf(stderr, "%s: this model was built without --trace\n", who); return false; }
    return true;
#endif
}

static void close_trace() {
#if VM_TRACE
    if (tfp) { tfp->close(); delete tfp; tfp = nullptr; }
#endif
}
