/*
 * driftlib_due: sensor acquisition for the sensorised soft finger (Arduino Due).
 *
 * Samples two analog inputs at a fixed rate set by a hardware timer and
 * streams one text frame per sample in the format of firmware/FRAME_FORMAT.md
 * (version 2):   $<seq>,<t_us>,<a0>,<a1>*<CRC>\n
 * with CRC the CRC-16/CCITT-FALSE of the payload (poly 0x1021, init 0xFFFF).
 *
 * Wiring
 * ------
 *   Piezo wire (Piezola) -> voltage follower (rail-to-rail op-amp, e.g. MCP6001,
 *   powered from the Due's 3.3 V):
 *     - the wire's signal electrode goes to the op-amp's non-inverting input;
 *     - a bias resistor (10-100 MOhm) from that input to a 1.65 V mid-rail
 *       reference (two 100 kOhm resistors from 3.3 V to GND, 10 uF to GND)
 *       sets the zero at mid-scale, so the undershoot below zero is readable;
 *       R_bias times the wire's capacitance is the leakage time constant;
 *     - the wire's outer electrode goes to the mid-rail reference;
 *     - a GUARD TRACE driven by the follower's output surrounds the
 *       non-inverting input pad and the bias resistor on both PCB layers, so
 *       surface leakage currents see (almost) no voltage difference;
 *     - the follower output goes to A0 through 1 kOhm, with 10 nF to GND.
 *   Pressure sensor (0-3.3 V ratiometric output, e.g. a 0-1 bar MPX-type with
 *   a divider to 3.3 V) -> A1.
 *   Never apply more than 3.3 V to a Due pin.
 *
 * Serial
 * ------
 *   Programming port ("Serial") at 250000 baud by default; use the native USB
 *   port ("SerialUSB") for rates above about 1 kHz by changing PORT below.
 *   Send "R<hz>\n" (1..2000) to change the sample rate.
 *
 * Timing
 * ------
 *   Timer counter TC1 channel 0 (interrupt TC3) runs from MCK/128 = 656.25 kHz
 *   and fires at the sample rate. The interrupt stamps micros() and increments
 *   the sequence number; the main loop converts and prints. If the loop falls
 *   behind by a whole period the skipped sample still consumes a sequence
 *   number, so the host counts it as dropped.
 */

#define FIRMWARE_VERSION "2.0.0"
#define FRAME_VERSION 2
#define PORT Serial
#define BAUD 250000
#define DEFAULT_RATE_HZ 30
#define MAX_RATE_HZ 2000
#define PIEZO_PIN A0
#define PRESSURE_PIN A1
#define TIMER_CLOCK_HZ 656250UL   /* MCK 84 MHz / 128 */

/* These three formats ARE the frame specification; tests/test_frame.py reads
 * them from this file and checks them against driftlib/frame.py. */
static const char PAYLOAD_FORMAT[] = "%lu,%lu,%u,%u";
static const char CHECKSUM_FORMAT[] = "*%04X\n";
static const char BANNER_FORMAT[] = "# driftlib-due %s rate_hz=%lu bits=12 channels=A0,A1 frame=%d\n";

static volatile uint32_t tick_seq = 0;     /* sequence number of the latest tick */
static volatile uint32_t tick_us = 0;      /* micros() at the latest tick */
static volatile bool tick_pending = false;
static uint32_t rate_hz = DEFAULT_RATE_HZ;
static char command[16];
static uint8_t command_len = 0;

void TC3_Handler() {
  TC_GetStatus(TC1, 0);  /* reading the status clears the interrupt */
  tick_us = micros();
  tick_seq++;
  tick_pending = true;
}

static void start_timer(uint32_t hz) {
  pmc_set_writeprotect(false);
  pmc_enable_periph_clk(ID_TC3);
  TC_Stop(TC1, 0);
  TC_Configure(TC1, 0, TC_CMR_WAVE | TC_CMR_WAVSEL_UP_RC | TC_CMR_TCCLKS_TIMER_CLOCK4);
  TC_SetRC(TC1, 0, TIMER_CLOCK_HZ / hz);
  TC1->TC_CHANNEL[0].TC_IER = TC_IER_CPCS;
  TC1->TC_CHANNEL[0].TC_IDR = ~TC_IER_CPCS;
  NVIC_EnableIRQ(TC3_IRQn);
  TC_Start(TC1, 0);
}

static void print_banner() {
  char line[96];
  snprintf(line, sizeof line, BANNER_FORMAT, FIRMWARE_VERSION, (unsigned long)rate_hz, FRAME_VERSION);
  PORT.print(line);
}

/* CRC-16/CCITT-FALSE, bit by bit: a 31-byte payload costs ~250 shifts, a few
 * microseconds at 84 MHz, far below the 500 us period at the highest rate. */
static uint16_t crc16_ccitt(const char *data, int n) {
  uint16_t crc = 0xFFFF;
  for (int i = 0; i < n; i++) {
    crc ^= (uint16_t)((uint8_t)data[i]) << 8;
    for (int bit = 0; bit < 8; bit++) {
      crc = (crc & 0x8000) ? (uint16_t)((crc << 1) ^ 0x1021) : (uint16_t)(crc << 1);
    }
  }
  return crc;
}

static void send_frame(uint32_t seq, uint32_t t_us, uint16_t a0, uint16_t a1) {
  char frame[56];
  int n = snprintf(frame + 1, sizeof frame - 1, PAYLOAD_FORMAT,
                   (unsigned long)seq, (unsigned long)t_us, (unsigned)a0, (unsigned)a1);
  frame[0] = '$';
  snprintf(frame + 1 + n, sizeof frame - 1 - n, CHECKSUM_FORMAT,
           (unsigned)crc16_ccitt(frame + 1, n));
  PORT.print(frame);
}

static void handle_command() {
  if (command_len > 1 && command[0] == 'R') {
    command[command_len] = '\0';
    long hz = atol(command + 1);
    if (hz >= 1 && hz <= MAX_RATE_HZ) {
      rate_hz = (uint32_t)hz;
      start_timer(rate_hz);
      print_banner();
    } else {
      PORT.println("# error: rate must be 1..2000 Hz");
    }
  }
  command_len = 0;
}

void setup() {
  PORT.begin(BAUD);
  analogReadResolution(12);
  print_banner();
  start_timer(rate_hz);
}

void loop() {
  while (PORT.available()) {
    char c = (char)PORT.read();
    if (c == '\n' || c == '\r') {
      handle_command();
    } else if (command_len < sizeof command - 1) {
      command[command_len++] = c;
    }
  }
  if (tick_pending) {
    noInterrupts();
    uint32_t seq = tick_seq, t_us = tick_us;
    tick_pending = false;
    interrupts();
    uint16_t a0 = analogRead(PIEZO_PIN);
    uint16_t a1 = analogRead(PRESSURE_PIN);
    send_frame(seq, t_us, a0, a1);
  }
}
