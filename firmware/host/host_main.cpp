/*
 * Host build of the Due sketch: g++ -std=c++17 -Wall -Wextra -Werror -I firmware/host
 * firmware/host/host_main.cpp -o due_host. It reads a script on stdin, one
 * command per line, and the sketch's serial output goes to stdout:
 *
 *   tick <a0> <a1>   the timer fires: micros() advances by one period of the
 *                    rate the sketch set (from its timer's RC), the ADC reads
 *                    a0 and a1, then loop() runs once
 *   send <text>      <text> and a newline arrive on the serial port; loop() runs
 *
 * tests/test_firmware_host.py compiles this, drives it and parses the frames
 * with driftlib.frame.
 */
#include "Arduino.h"

#include <iostream>
#include <sstream>

namespace host {
uint32_t micros_now = 1000;
uint16_t adc[2] = {0, 0};
std::string serial_input;
unsigned long timer_rc = 1;
}
HostSerial Serial;
Tc host_tc1 = {};

#include "../driftlib_due/driftlib_due.ino"

int main() {
  setup();
  std::string line;
  while (std::getline(std::cin, line)) {
    std::istringstream words(line);
    std::string command;
    words >> command;
    if (command == "tick") {
      unsigned a0 = 0, a1 = 0;
      words >> a0 >> a1;
      host::adc[0] = (uint16_t)a0;
      host::adc[1] = (uint16_t)a1;
      host::micros_now += (uint32_t)(host::timer_rc * 1000000ULL / TIMER_CLOCK_HZ);
      TC3_Handler();
      loop();
    } else if (command == "send") {
      std::string text;
      std::getline(words >> std::ws, text);
      host::serial_input += text + "\n";
      loop();
    } else if (!command.empty()) {
      std::fprintf(stderr, "host_main: unknown command %s\n", command.c_str());
      return 2;
    }
  }
  std::fflush(stdout);
  return 0;
}
