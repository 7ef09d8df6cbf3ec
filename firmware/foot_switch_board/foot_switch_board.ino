// Foot-switch board, reference firmware (Arduino Uno / Nano / Pro Micro class boards).
//
// Streams one 5-byte frame every 1 ms over the USB serial port at 115200 bit/s:
//   0xA5 0x5A | SEQ | SWITCHES | CRC8
// SEQ counts 1 ms frame slots (wraps at 256) and is never sent twice: the driver takes a
// repeated SEQ for a frozen board (freeze_timeout) and a gap for lost frames, so build
// every frame afresh and increment SEQ once per slot, also for a skipped frame.
// SWITCHES bit 0 LF, 1 RF, 2 LH, 3 RH; 1 = pressed;
// bits 4..7 zero. CRC8 = CRC-8/SMBUS (poly 0x07, init 0x00, no reflection, no xor-out)
// over SEQ and SWITCHES; check value CRC8("123456789") = 0xF4.
// The board does NOT debounce: the driver debounces on the board's clock (SEQ / 1 kHz).
//
// Wiring: each foot switch between its pin and GND (normally open), internal pull-ups on,
// so a closed switch reads LOW. Twisted pair per leg; keep runs under ~1 m.
//
// A hung sketch is reset by the AVR watchdog (60 ms): the driver sees the stream stop
// (stale_timeout), then frames again with a SEQ jump (counted as lost frames). Boards
// with the old (pre-Optiboot) Nano bootloader loop in the bootloader after a watchdog
// reset: burn Optiboot ("Arduino Uno" bootloader) or build with -DNO_WATCHDOG.

#if defined(__AVR__) && !defined(NO_WATCHDOG)
#include <avr/wdt.h>
#define USE_WATCHDOG 1
#endif

const uint8_t SWITCH_PINS[4] = {2, 3, 4, 5};  // LF, RF, LH, RH
const unsigned long PERIOD_US = 1000;          // 1 kHz frame rate (board_rate in the driver)

static uint8_t crc8(const uint8_t *data, uint8_t len) {
  uint8_t crc = 0x00;
  for (uint8_t i = 0; i < len; ++i) {
    crc ^= data[i];
    for (uint8_t b = 0; b < 8; ++b) {
      crc = (crc & 0x80) ? (uint8_t)((crc << 1) ^ 0x07) : (uint8_t)(crc << 1);
    }
  }
  return crc;
}

static uint8_t seq = 0;
static unsigned long next_us = 0;

void setup() {
  for (uint8_t i = 0; i < 4; ++i) {
    pinMode(SWITCH_PINS[i], INPUT_PULLUP);
  }
  Serial.begin(115200);
  next_us = micros();
#ifdef USE_WATCHDOG
  wdt_enable(WDTO_60MS);
#endif
}

void loop() {
  // Busy-wait to the next 1 ms slot; unsigned arithmetic handles the micros() wrap.
  if ((long)(micros() - next_us) < 0) {
    return;
  }
#ifdef USE_WATCHDOG
  wdt_reset();  // fed once per frame slot: a sketch stuck anywhere else resets the board
#endif
  next_us += PERIOD_US;
  uint8_t bits = 0;
  for (uint8_t i = 0; i < 4; ++i) {
    if (digitalRead(SWITCH_PINS[i]) == LOW) {
      bits |= (uint8_t)(1u << i);
    }
  }
  uint8_t frame[5] = {0xA5, 0x5A, seq, bits, 0};
  frame[4] = crc8(&frame[2], 2);
  // 5 bytes at 115200 = 0.43 ms < 1 ms; skip the frame rather than block if the host stalls.
  if (Serial.availableForWrite() >= 5) {
    Serial.write(frame, 5);
  }
  ++seq;  // counts slots, so a skipped frame shows up as a sequence gap (lost_frames)
}
