// pil_shim.cc - processor in the loop: the PIC16F877 image in gpsim, driven by the plant.
//
// The only file of maxloop that includes gpsim's headers (gpsim's internal classes, not a
// stable API: built against gpsim 0.31, checked at build time by host/pil/build.sh and at load
// time by binding/pic.py). It exposes a small C API (pil_shim.h) with the shape of the host
// library's ml_step_pins: one call per control period sets the switch pins and the gyro's
// voltage, places one encoder pin byte per fast tick at its time in the period, runs the
// processor for the period's cycles and returns the valve pins.
//
// gpsim's state is global: one processor per process, loaded once, reset to reuse.
//
// Time: gpsim's cycle counter runs on over resets. After a reset the shim runs the start-up to
// the first interrupt, which fixes Timer2's phase, and starts control period 1 lead_tcy cycles
// before the interrupt that makes control tick 1 due. A period is tick_tcy * ticks_per_control
// cycles (1 ms at 5 MHz); the pin byte of fast tick k of a period is on RD0-RD7 from the
// period's start + k * tick_tcy on, so each interrupt samples one byte, as ml_step_pins hands
// them over, and the control tick reads the switches set at the period's start.
//
// Telemetry: gpsim has no hook for transmitted bytes, so a passive stimulus on RC6 records the
// pin's edges with their cycle and an 8N1 decoder samples each bit at its middle. The bit time
// is the USART's own, from SPBRG and BRGH as the firmware set them.
#include <fcntl.h>
#include <time.h>
#include <unistd.h>

#include <cstdint>
#include <cstdio>
#include <cstring>
#include <iostream>
#include <sstream>
#include <string>

#include "breakpoints.h"
#include "gpsim_time.h"
#include "interface.h"
#include "14bit-processors.h"
#include "intcon.h"
#include "modules.h"
#include "pic-processor.h"
#include "eeprom.h"
#include "sim_context.h"
#include "stimuli.h"
#include "trigger.h"
#include "uart.h"

#include "pil_shim.h"

namespace {

// DIP-40 pins (docs/pinout.md).
const unsigned PIN_AN0 = 2;
const unsigned PIN_RB[3] = {33, 34, 35};                    // OUTER, INNER, START (active low)
const unsigned PIN_RD[8] = {19, 20, 21, 22, 27, 28, 29, 30};  // encoder pin byte bits 0-7
const unsigned PIN_RC[4] = {15, 16, 17, 18};                // valves FRONT..LATCH_INNER
const unsigned PIN_TX = 25;                                 // RC6/TX

// SFR addresses (data sheet) for the USART's bit time.
const unsigned SFR_SPBRG = 0x99, SFR_TXSTA = 0x98, TXSTA_BRGH = 0x04, TXSTA_TRMT = 0x02;
const unsigned SFR_PIR1 = 0x0C, PIR1_TXIF = 0x10, SFR_RCSTA = 0x18, RCSTA_SPEN = 0x80;

const double VDD = 5.0;
const double Z_DRIVE = 100.0;    // ohm: a push-pull output (switch, encoder, gyro amplifier)
const double Z_MONITOR = 1e7;    // ohm: the telemetry receiver's input, idle-high bias

// A voltage source of the shim's own on a node: what gpsim's `attach` builds for a stimulus.
class Source : public stimulus {
 public:
  explicit Source(const char *name) : stimulus(name, VDD, Z_DRIVE) {
    bDriving = true;
    bDrivingState = true;
    Cth = 0.0;
  }
  void drive(double volts) {
    if (volts == Vth) return;
    Vth = volts;
    bDrivingState = volts > VDD / 2;
    if (snode) snode->update();
  }
};

// 8N1 receiver on the TX pin: edges in, bytes out.
class UartMonitor : public stimulus {
 public:
  explicit UartMonitor(const char *name) : stimulus(name, VDD, Z_MONITOR) {
    bDriving = false;
    Cth = 0.0;
  }
  void clear() {
    level = true;
    in_frame = false;
    n_out = 0;
    framing_errors = 0;
    dropped = 0;
    edges = 0;
  }
  // Sample every pending bit whose instant is before `now` at the line's level then.
  void catch_up(guint64 now) {
    while (in_frame && next_sample < now) {
      if (bit_index < 8) {
        if (level) shift |= (uint8_t)(1u << bit_index);
        bit_index++;
        next_sample = start + (guint64)((bit_index + 1.5) * bit_tcy);
      } else {  // stop bit
        if (level) {
          if (n_out < sizeof out)
            out[n_out++] = shift;
          else
            dropped++;   // nobody read for 64 KiB (35 s of telemetry)
        } else {
          framing_errors++;
        }
        in_frame = false;
      }
    }
  }
  void set_nodeVoltage(double v) override {
    nodeVoltage = v;
    bool now_level = v > VDD / 2;
    if (now_level == level) return;
    guint64 t = get_cycles().get();
    catch_up(t);
    level = now_level;
    edges++;
    if (!in_frame && !level) {  // a start bit
      in_frame = true;
      start = t;
      bit_index = 0;
      shift = 0;
      bit_tcy = usart_bit_tcy();
      next_sample = start + (guint64)(1.5 * bit_tcy);
    }
  }
  unsigned read(uint8_t *dst, unsigned cap) {
    unsigned n = n_out < cap ? n_out : cap;
    std::memcpy(dst, out, n);
    std::memmove(out, out + n, n_out - n);
    n_out -= n;
    return n;
  }
  Processor *cpu = nullptr;
  uint32_t framing_errors = 0;
  uint32_t dropped = 0;
  uint32_t edges = 0;

 private:
  double usart_bit_tcy() {
    unsigned spbrg = cpu->rma[SFR_SPBRG].get_value() & 0xFF;
    bool brgh = (cpu->rma[SFR_TXSTA].get_value() & TXSTA_BRGH) != 0;
    // baud = Fosc / ((BRGH ? 16 : 64) * (SPBRG + 1)); one cycle is 4 Fosc periods.
    return (brgh ? 4.0 : 16.0) * (spbrg + 1);
  }
  bool level = true;
  bool in_frame = false;
  guint64 start = 0, next_sample = 0;
  unsigned bit_index = 0;
  uint8_t shift = 0;
  double bit_tcy = 88.0;
  uint8_t out[1 << 16];
  unsigned n_out = 0;
};

// Halts the processor's run at a cycle.
class Halt : public TriggerObject {
 public:
  void callback() override;
};

// Puts the next encoder pin byte on RD0-RD7 at its fast tick, from inside the run.
class PinFeeder : public TriggerObject {
 public:
  void callback() override;
};

// Timing under the real load: notify breaks (gpsim runs on, no halt) on the ISR's first
// instruction and its RETFIE, on the control tick's first act (the ADC's GO) and its last
// (the PORTC write). The brackets of tools/pic/resources.py (its counts can differ by a
// cycle): an interrupt from the end of the interrupted instruction (the 2-cycle jump to the
// vector included) to the end of RETFIE; a control tick from its GO to the end of its PORTC
// write, its interrupts included; a control period's busy cycles: its tick plus every
// interrupt after the tick and within one control period of the tick's start.
struct Histogram {
  uint32_t bins[PIL_HIST_BINS] = {};
  uint32_t count = 0, worst = 0;
  uint64_t sum = 0;
  void add(uint32_t v) {
    bins[v < PIL_HIST_BINS ? v : PIL_HIST_BINS - 1]++;
    count++;
    sum += v;
    if (v > worst) worst = v;
  }
};

class Mark : public TriggerObject {
 public:
  explicit Mark(int kind) : kind_(kind) {}
  void callback() override;
 private:
  int kind_;
};

struct Pil {
  Processor *cpu = nullptr;
  Source *rb[3] = {};
  Source *rd[8] = {};
  Source *an0 = nullptr;
  IOPIN *rc[4] = {};
  UartMonitor *tx = nullptr;
  Halt halt;
  PinFeeder feeder;
  uint8_t pins[PIL_MAX_PINS] = {};       // this period's encoder pin bytes
  uint32_t n_pins = 0, next_pin = 0;
  uint32_t tick_tcy = 500;
  uint32_t period_tcy = 5000;
  guint64 period_start = 0;
  guint64 feed_start = 0;   // the start of the period whose pin bytes the feeder puts on
  uint8_t pin_byte = 0;
  // profiling
  bool profiling = false;
  Mark *marks[4] = {};
  Histogram hist[4];                      // PIL_HIST_ISR, _TICK, _BUSY, _RESPONSE
  guint64 release = 0, release_period = ~(guint64)0, tick_release = 0;
  // overruns: the firmware's own count (app.overruns) read after every period; a watchdog
  // reset restarts it, so what it held before is kept here
  unsigned overrun_addr = 0;
  uint32_t overruns = 0, overrun_last = 0;
  guint64 isr_entry = 0, tick_start = 0, tick_end = 0;
  bool in_tick = false, tick_open = false;
  uint64_t busy = 0;
  uint32_t period_tcy_for_busy = 5000;
  bool reset_ok = false;
  unsigned status_addr[3] = {0, 0, 0};   // RAM addresses of state, fault, flags (0 = none)
  std::string error;
  std::ostringstream messages;            // what gpsim writes to std::cout while it runs
  // coupling cost (make bench): time inside pil_step_pins, and inside gpsim's run, by the
  // wall clock or by the thread's CPU clock
  bool clocking = false;
  clockid_t clock = CLOCK_MONOTONIC;
  uint64_t call_ns = 0, run_ns = 0, calls = 0;
} pil;

uint64_t now_ns() {
  timespec t;
  clock_gettime(pil.clock, &t);
  return (uint64_t)t.tv_sec * 1000000000u + (uint64_t)t.tv_nsec;
}

void set_pin_byte(uint8_t b) {
  uint8_t changed = (uint8_t)(b ^ pil.pin_byte);
  pil.pin_byte = b;
  for (unsigned i = 0; i < 8; i++)
    if (changed & (1u << i)) pil.rd[i]->drive((b >> i) & 1u ? VDD : 0.0);
}

void close_busy_window() {
  if (pil.tick_open) pil.hist[PIL_HIST_BUSY].add((uint32_t)pil.busy);
  pil.tick_open = false;
}

void Mark::callback() {
  guint64 now = get_cycles().get();
  switch (kind_) {
    case 0: { // ISR vector: the interrupt's 2-cycle jump ended now
      pil.isr_entry = now - 2;
      // the period's first interrupt makes its control tick due (docs/pic.md): its release
      guint64 begin = pil.period_start - pil.period_tcy;
      if (pil.isr_entry >= begin && pil.release_period != begin) {
        pil.release = pil.isr_entry;
        pil.release_period = begin;
      }
      break;
    }
    case 1: { // RETFIE starts now and takes 2 cycles
      uint32_t n = (uint32_t)(now + 2 - pil.isr_entry);
      pil.hist[PIL_HIST_ISR].add(n);
      if (pil.tick_open && !pil.in_tick && pil.isr_entry > pil.tick_end &&
          pil.isr_entry < pil.tick_start + pil.period_tcy_for_busy)
        pil.busy += n;
      break;
    }
    case 2:   // the control tick's GO
      close_busy_window();
      pil.tick_start = now;
      pil.tick_release = pil.release <= now ? pil.release : now;
      pil.in_tick = true;
      break;
    case 3:   // the control tick's PORTC write, one cycle
      if (pil.in_tick) {
        pil.tick_end = now + 1;
        uint32_t n = (uint32_t)(pil.tick_end - pil.tick_start);
        pil.hist[PIL_HIST_TICK].add(n);
        pil.hist[PIL_HIST_RESPONSE].add((uint32_t)(pil.tick_end - pil.tick_release));
        pil.busy = n;
        pil.tick_open = true;
        pil.in_tick = false;
      }
      break;
  }
}

void Halt::callback() {
  if (get_cycles().get() >= pil.period_start) get_bp().halt();   // not a stale break
}

void PinFeeder::callback() {
  if (pil.next_pin >= pil.n_pins) return;   // a stale break (gpsim may keep one over a reset)
  set_pin_byte(pil.pins[pil.next_pin]);
  pil.next_pin++;
  // From the period's start, not from pil.period_start (by now the period's end): timed from
  // the end, byte k > 1 fell into a later period, so for the first 8 periods after a reset
  // the interrupts sampled stale bytes (docs/pic.md "Processor in the loop").
  if (pil.next_pin < pil.n_pins)
    get_cycles().set_break(pil.feed_start + (guint64)pil.next_pin * pil.tick_tcy, this);
}

// The USART is off, or its transmit shift register and TXREG are both empty.
bool usart_idle() {
  if (!(pil.cpu->rma[SFR_RCSTA].get_value() & RCSTA_SPEN)) return true;
  return (pil.cpu->rma[SFR_TXSTA].get_value() & TXSTA_TRMT) &&
         (pil.cpu->rma[SFR_PIR1].get_value() & PIR1_TXIF);
}

Source *attach_source(unsigned pin_number, const char *name) {
  IOPIN *pin = pil.cpu->get_pin(pin_number);
  if (!pin) return nullptr;
  std::string node_name = std::string("ml_pil_net_") + name;
  Stimulus_Node *node = new Stimulus_Node(node_name.c_str());
  Source *s = new Source((std::string("ml_pil_") + name).c_str());
  node->attach_stimulus(pin);
  node->attach_stimulus(s);
  node->update();
  return s;
}

// gpsim prints to stdout (LoadProgram's messages): keep the caller's stdout clean and keep
// the text for an error message.
class Quiet {
 public:
  Quiet() {
    std::fflush(stdout);
    std::cout.flush();
    saved_ = dup(1);
    char path[] = "/tmp/maxloop-pil-XXXXXX";
    fd_ = mkstemp(path);
    if (fd_ >= 0) {
      unlink(path);
      dup2(fd_, 1);
    }
  }
  std::string done() {
    std::fflush(stdout);
    std::cout.flush();
    std::string text;
    if (fd_ >= 0) {
      char buf[4096];
      lseek(fd_, 0, SEEK_SET);
      ssize_t n;
      while ((n = ::read(fd_, buf, sizeof buf)) > 0) text.append(buf, (size_t)n);
      close(fd_);
      fd_ = -1;
    }
    if (saved_ >= 0) {
      dup2(saved_, 1);
      close(saved_);
      saved_ = -1;
    }
    return text;
  }
  ~Quiet() { done(); }

 private:
  int saved_ = -1;
  int fd_ = -1;
};

}  // namespace

extern "C" {

uint32_t pil_api_version(void) { return PIL_API_VERSION; }

const char *pil_gpsim_version(void) { return PIL_GPSIM_VERSION; }

const char *pil_error(void) { return pil.error.c_str(); }

const char *pil_messages(void) {
  static std::string text;
  text = pil.messages.str();
  pil.messages.str("");
  return text.c_str();
}

int pil_load(const char *cod_path) {
  if (pil.cpu) {
    pil.error = "a PIC image is already loaded in this process (gpsim holds one processor)";
    return -1;
  }
  Quiet quiet;
  initialize_gpsim_core();
  Processor *cpu = nullptr;
  int ok = CSimulationContext::GetContext()->LoadProgram(cod_path, "p16f877", &cpu);
  std::string text = quiet.done();
  if (!ok || !cpu) {
    pil.error = std::string("gpsim could not load ") + cod_path + ": " + text;
    return -1;
  }
  pil.cpu = cpu;
  // gpsim reports events of the run (a watchdog reset...) on std::cout: keep the caller's
  // stdout clean and the text for pil_messages().
  std::cout.flush();
  std::cout.rdbuf(pil.messages.rdbuf());
  static const char *rb_names[3] = {"rb0", "rb1", "rb2"};
  for (unsigned i = 0; i < 3; i++) pil.rb[i] = attach_source(PIN_RB[i], rb_names[i]);
  for (unsigned i = 0; i < 8; i++) {
    std::string n = "rd" + std::to_string(i);
    pil.rd[i] = attach_source(PIN_RD[i], n.c_str());
  }
  pil.an0 = attach_source(PIN_AN0, "an0");
  for (unsigned i = 0; i < 4; i++) pil.rc[i] = cpu->get_pin(PIN_RC[i]);
  IOPIN *tx = cpu->get_pin(PIN_TX);
  bool pins_ok = pil.an0 && tx;
  for (unsigned i = 0; i < 3; i++) pins_ok = pins_ok && pil.rb[i];
  for (unsigned i = 0; i < 8; i++) pins_ok = pins_ok && pil.rd[i];
  for (unsigned i = 0; i < 4; i++) pins_ok = pins_ok && pil.rc[i];
  if (!pins_ok) {
    pil.error = "the processor in the .cod has not the PIC16F877's DIP-40 pins";
    pil.cpu = nullptr;
    return -1;
  }
  Stimulus_Node *node = new Stimulus_Node("ml_pil_net_tx");
  pil.tx = new UartMonitor("ml_pil_tx_monitor");
  pil.tx->cpu = cpu;
  node->attach_stimulus(tx);
  node->attach_stimulus(pil.tx);
  node->update();
  pil.tx->clear();
  return 0;
}

void pil_set_status_addresses(uint32_t state_addr, uint32_t fault_addr, uint32_t flags_addr) {
  pil.status_addr[0] = state_addr;
  pil.status_addr[1] = fault_addr;
  pil.status_addr[2] = flags_addr;
}

void pil_set_overrun_address(uint32_t addr) { pil.overrun_addr = addr; }

uint32_t pil_overruns(void) { return pil.overruns; }

void pil_reset(uint32_t encoder_pins, uint32_t tick_tcy, uint32_t ticks_per_control,
               uint32_t lead_tcy) {
  Quiet quiet;
  pil.overruns = pil.overrun_last = 0;
  pil.release_period = ~(guint64)0;
  pil.period_tcy = tick_tcy * ticks_per_control;
  // Inputs at power-on: switches open (pins high), the encoders' zero position, gyro null.
  for (unsigned i = 0; i < 3; i++) pil.rb[i]->drive(VDD);
  pil.pin_byte = (uint8_t)~encoder_pins;   // force every RD pin to be driven
  set_pin_byte((uint8_t)encoder_pins);
  pil.an0->drive(VDD / 2);
  get_cycles().clear_break(&pil.halt);
  get_cycles().clear_break(&pil.feeder);
  pil.n_pins = pil.next_pin = 0;
  pil.period_start = ~(guint64)0;   // a Halt break left over from the last period halts nothing
  get_bp().clear_halt();
  // gpsim 0.31's USART does not survive a reset: the reset leaves its baud clock's events as
  // they were, the first character after it never ends, TRMT stays clear and the firmware
  // (which waits for TRMT) never sends again. So the old run goes on until the telemetry is
  // quiet (no character for two character times: the frame on the wire is over, it takes
  // 12 ms at the worst, docs/pic.md), then the serial port is switched off as firmware would
  // switch it off (SPEN, TXEN cleared), and the start-up switches it on afresh.
  const guint64 quiet_tcy = 2u * 10u * 4u * 256u, limit = get_cycles().get() + 250000u;
  guint64 quiet_since = get_cycles().get();
  while (get_cycles().get() < limit) {
    if (!usart_idle()) quiet_since = get_cycles().get();
    else if (get_cycles().get() - quiet_since >= quiet_tcy) break;
    pil.cpu->step(1, false);
  }
  pil.cpu->rma[SFR_RCSTA].put(0);
  pil.cpu->rma[SFR_TXSTA].put(0);
  // Nor does its baud clock: a reset leaves SPBRG's edge grid (its last edge, its pending
  // break) as the old run left it, and the start-up's SPBRG write keeps that grid, so the
  // telemetry's characters, and with them the main loop's cycles, fell on a phase set by
  // the runs before (a walk differed from the same walk after another one). On the chip a
  // reset stops the generator and enabling the port starts it: drop the old grid, so the
  // start-up's enabling starts it afresh.
  if (_SPBRG *brg = dynamic_cast<_SPBRG *>(&pil.cpu->rma[SFR_SPBRG])) {
    get_cycles().clear_break(brg);
    brg->start_cycle = brg->last_cycle = brg->future_cycle = 0;
    brg->running = false;
  }
  pil.cpu->reset(POR_RESET);
  pil.in_tick = pil.tick_open = false;   // a profile goes on with the next control tick
  // gpsim marks "in the interrupt routine" from the interrupt to its RETFIE and takes no
  // interrupt meanwhile; a reset does not clear the mark, so a reset made while an
  // interrupt was pending or in progress would leave Timer2 without interrupts for good.
  if (_14bit_processor *p14 = dynamic_cast<_14bit_processor *>(pil.cpu))
    if (p14->intcon) p14->intcon->in_interrupt = false;
  pil.tx->clear();
  // Power-up until just before the first control tick: the start-up code runs, Timer2
  // starts, and the first interrupt's cycle fixes the phase of the fast tick. The control
  // tick follows the ticks_per_control-th interrupt; the first control period starts
  // lead_tcy cycles before it, so a period's inputs are on the pins before its control tick
  // reads them and its valves are written (under 5000 busy cycles) before the period ends.
  const unsigned isr_vector = 0x0004;
  guint64 isr_limit = get_cycles().get() + 100u * (guint64)tick_tcy * ticks_per_control;
  // A step may take the interrupt and execute the vector's first instruction: the ISR is
  // entered when the PC is in its straight-line prologue (the context save), a few words.
  const unsigned prologue_words = 8;
  auto in_isr = [&] {
    unsigned pc = pil.cpu->pc->get_value();
    return pc >= isr_vector && pc < isr_vector + prologue_words;
  };
  while (!in_isr() && get_cycles().get() < isr_limit) pil.cpu->step(1, false);
  pil.reset_ok = in_isr();
  guint64 first_isr = get_cycles().get() - (pil.cpu->pc->get_value() - isr_vector);
  pil.period_start = first_isr + (guint64)(ticks_per_control - 1u) * tick_tcy - lead_tcy;
  get_cycles().set_break(pil.period_start, &pil.halt);
  pil.cpu->run(false);
  get_bp().clear_halt();
  // What RC6 carried during power-up (TRISC makes it an output low for a few cycles before
  // the USART takes it) is no telemetry: the plant's time starts at period 1.
  pil.tx->clear();
}

uint64_t pil_cycles(void) { return get_cycles().get(); }

uint64_t pil_period_start(void) { return pil.period_start; }

int pil_reset_ok(void) { return pil.reset_ok ? 1 : 0; }

void pil_eeprom_write(const uint8_t *data, uint32_t n, uint32_t start) {
  EEPROM *ee = dynamic_cast<pic_processor *>(pil.cpu)->get_eeprom();
  for (uint32_t i = 0; i < n; i++) ee->change_rom(start + i, data[i]);
}

uint32_t pil_program_word(uint32_t addr) {
  return pil.cpu->get_program_memory_at_address(addr) & 0x3FFFu;
}

uint32_t pil_read_ram(uint32_t addr) { return pil.cpu->rma[addr].get_value() & 0xFFu; }

void pil_write_ram(uint32_t addr, uint32_t value) { pil.cpu->rma[addr].put(value & 0xFFu); }

void pil_run(uint32_t cycles) {
  pil.period_start = get_cycles().get() + cycles;   // the Halt break's end
  while (get_cycles().get() < pil.period_start) {
    get_cycles().set_break(pil.period_start, &pil.halt);
    pil.cpu->run(false);
    get_bp().clear_halt();
  }
}

uint32_t pil_status(void) {
  uint32_t v = 0;
  for (unsigned i = 0; i < 4; i++)
    if (pil.rc[i]->getDrivingState()) v |= 1u << i;
  for (unsigned k = 0; k < 3; k++)
    if (pil.status_addr[k]) v |= (pil.cpu->rma[pil.status_addr[k]].get_value() & 0xFFu) << (8 * (k + 1));
  return v;
}

uint32_t pil_step_pins(const uint8_t *pins, uint32_t n, uint32_t inputs, uint32_t adc_code) {
  const uint64_t t0 = pil.clocking ? now_ns() : 0;
  uint64_t in_run = 0;
  const uint32_t period_tcy = pil.period_tcy;
  // Switches are active low (closed pulls the pin to ground).
  for (unsigned i = 0; i < 3; i++) pil.rb[i]->drive((inputs >> i) & 1u ? 0.0 : VDD);
  // The gyro's voltage at the middle of the ADC code's step.
  pil.an0->drive(((adc_code > 1023u ? 1023u : adc_code) + 0.5) * VDD / 1024.0);
  guint64 start = pil.period_start;
  if (n > PIL_MAX_PINS) n = PIL_MAX_PINS;
  std::memcpy(pil.pins, pins, n);
  pil.n_pins = n;
  pil.tick_tcy = n ? period_tcy / n : period_tcy;
  pil.feed_start = start;
  if (n) {
    set_pin_byte(pins[0]);
    pil.next_pin = 1;
    if (n > 1) get_cycles().set_break(start + pil.tick_tcy, &pil.feeder);
  }
  pil.period_start = start + period_tcy;
  while (get_cycles().get() < pil.period_start) {
    get_cycles().set_break(pil.period_start, &pil.halt);
    const uint64_t r0 = pil.clocking ? now_ns() : 0;
    pil.cpu->run(false);
    if (pil.clocking) in_run += now_ns() - r0;
    get_bp().clear_halt();
  }
  pil.tx->catch_up(get_cycles().get());
  if (pil.overrun_addr) {
    uint32_t v = pil.cpu->rma[pil.overrun_addr].get_value() & 0xFFu;
    pil.overruns += v >= pil.overrun_last ? v - pil.overrun_last : v;   // less: a reset
    pil.overrun_last = v;
  }
  uint32_t status = pil_status();
  if (pil.clocking) {
    pil.call_ns += now_ns() - t0;
    pil.run_ns += in_run;
    pil.calls++;
  }
  return status;
}

void pil_clock(int on) {
  pil.clocking = on != 0;
  pil.clock = on == 2 ? CLOCK_THREAD_CPUTIME_ID : CLOCK_MONOTONIC;
  pil.call_ns = pil.run_ns = pil.calls = 0;
}

void pil_clock_read(uint64_t *out) {
  out[0] = pil.calls;
  out[1] = pil.call_ns;
  out[2] = pil.run_ns;
}

uint32_t pil_read_uart(uint8_t *dst, uint32_t cap) { return pil.tx->read(dst, cap); }

int pil_profile(uint32_t isr_vector, uint32_t isr_retfie, uint32_t tick_go, uint32_t tick_portc) {
  if (pil.profiling) return 0;
  Quiet quiet;
  // gpsim opens an (empty) trace log, gpsim.log, in the working directory when the first
  // notify break is made: make them in a directory of our own, then remove it.
  char dir[] = "/tmp/maxloop-pil-XXXXXX";
  int cwd = open(".", O_RDONLY | O_DIRECTORY);
  bool moved = mkdtemp(dir) != nullptr && chdir(dir) == 0;
  const uint32_t addr[4] = {isr_vector, isr_retfie, tick_go, tick_portc};
  bool ok = true;
  for (int k = 0; k < 4 && ok; k++) {
    pil.marks[k] = new Mark(k);
    if (get_bp().set_notify_break(pil.cpu, addr[k], pil.marks[k]) < 0) {
      pil.error = "gpsim refused a notify break at " + std::to_string(addr[k]);
      ok = false;
    }
  }
  if (moved) {
    std::string log = std::string(dir) + "/gpsim.log";
    if (cwd >= 0 && fchdir(cwd) != 0) pil.error = "cannot return to the working directory";
    unlink(log.c_str());
    rmdir(dir);
  }
  if (cwd >= 0) close(cwd);
  if (!ok) return -1;
  pil.period_tcy_for_busy = pil.period_tcy;
  pil.profiling = true;
  return 0;
}

void pil_profile_clear(void) {
  for (auto &h : pil.hist) h = Histogram();
  pil.in_tick = pil.tick_open = false;
}

uint32_t pil_profile_hist(uint32_t which, uint32_t *bins, uint32_t n, uint32_t *stats) {
  if (which > PIL_HIST_RESPONSE) return 0;
  Histogram &h = pil.hist[which];
  uint32_t m = n < PIL_HIST_BINS ? n : PIL_HIST_BINS;
  std::memcpy(bins, h.bins, m * sizeof(uint32_t));
  stats[0] = h.count;
  stats[1] = h.worst;
  stats[2] = h.count ? (uint32_t)(h.sum / h.count) : 0;
  return m;
}

uint32_t pil_uart_framing_errors(void) { return pil.tx->framing_errors; }

uint32_t pil_uart_dropped(void) { return pil.tx->dropped; }

}  // extern "C"
