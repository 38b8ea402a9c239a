/*
 * A host shim of the few Arduino Due calls driftlib_due.ino uses, so the
 * sketch compiles with g++ on a PC and can be driven by a script
 * (firmware/host/host_main.cpp). It is NOT an emulator of the SAM3X: the
 * timer registers are plain variables, analogRead returns scripted counts,
 * micros() returns a scripted clock, and Serial writes to stdout and reads
 * from a queue the script fills.
 */
#pragma once
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <string>

namespace host {
extern uint32_t micros_now;
extern uint16_t adc[2];
extern std::string serial_input;
extern unsigned long timer_rc;
}

enum { A0 = 0, A1 = 1 };

inline uint32_t micros() { return host::micros_now; }
inline uint16_t analogRead(int pin) { return host::adc[pin]; }
inline void analogReadResolution(int) {}
inline void noInterrupts() {}
inline void interrupts() {}

struct HostSerial {
  void begin(unsigned long) {}
  int available() { return (int)host::serial_input.size(); }
  int read() {
    if (host::serial_input.empty()) return -1;
    int c = (unsigned char)host::serial_input[0];
    host::serial_input.erase(0, 1);
    return c;
  }
  void print(const char *s) { std::fputs(s, stdout); }
  void println(const char *s) { std::fputs(s, stdout); std::fputs("\r\n", stdout); }
};
extern HostSerial Serial;

/* Timer counter TC1 and the NVIC, as far as the sketch touches them. */
struct TcChannel { uint32_t TC_IER; uint32_t TC_IDR; };
struct Tc { TcChannel TC_CHANNEL[3]; };
extern Tc host_tc1;
#define TC1 (&host_tc1)
enum { ID_TC3 = 30, TC3_IRQn = 30 };
enum : uint32_t { TC_CMR_WAVE = 1u << 15, TC_CMR_WAVSEL_UP_RC = 2u << 13,
                  TC_CMR_TCCLKS_TIMER_CLOCK4 = 3u, TC_IER_CPCS = 1u << 4 };
inline void pmc_set_writeprotect(bool) {}
inline void pmc_enable_periph_clk(uint32_t) {}
inline void TC_Stop(Tc *, uint32_t) {}
inline void TC_Start(Tc *, uint32_t) {}
inline void TC_Configure(Tc *, uint32_t, uint32_t) {}
inline void TC_SetRC(Tc *, uint32_t, uint32_t rc) { host::timer_rc = rc; }
inline uint32_t TC_GetStatus(Tc *, uint32_t) { return 0; }
inline void NVIC_EnableIRQ(int) {}
