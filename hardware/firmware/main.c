/* Firmware of the seed 000 rig on an Arduino Mega 2560: bare-metal avr-libc, no Arduino core.
 *
 *   UART0    8N1 at RIG_CFG_BAUD, RX and TX through interrupt-driven ring buffers; received
 *            bytes go to the rig_decoder, messages to rig_logic (rig_logic.c, host-tested).
 *   Timer1   free-running at 2 MHz: the microsecond clock (with its overflow count) and, with
 *            compare A, the fixed sample period (the ISR starts the ADC conversion, so the
 *            sampling instant does not depend on the main loop).
 *   ADC0     the gap sensor (A0).
 *   Timer4   20 kHz PWM on OC4A (D6): the coil's MOSFET. Output zero disconnects the pin from
 *            the timer and drives it low (fast PWM with OCR = 0 would still emit a spike).
 *   WDT      the hardware watchdog (120 ms) resets a hung MCU; the coil is off during reset.
 *
 * The protocol's command watchdog, range checks, SAFE and heartbeat are rig_logic's. */
#include <avr/interrupt.h>
#include <avr/io.h>
#include <avr/wdt.h>
#include <stdint.h>

#include "config.h"
#include "rig_logic.h"
#include "rig_protocol.h"

/* ---- the hardware watchdog stays enabled after a watchdog reset: switch it off first ---- */
void wdt_off_at_boot(void) __attribute__((naked, used, section(".init3")));
void wdt_off_at_boot(void) {
  MCUSR = 0;
  wdt_disable();
}

/* ---- UART0 ---- */

#define RX_SIZE 256u /* powers of two: the indices wrap by masking */
#define TX_SIZE 256u

static volatile uint8_t rx_buf[RX_SIZE];
static volatile uint8_t rx_head, rx_tail;
static volatile uint8_t rx_overflows;
static volatile uint8_t tx_buf[TX_SIZE];
static volatile uint8_t tx_head, tx_tail;

ISR(USART0_RX_vect) {
  uint8_t b = UDR0;
  uint8_t next = (uint8_t)(rx_head + 1u);
  if (next == rx_tail) {
    rx_overflows = 1; /* the byte is lost; the decoder resynchronizes at the next 0x00 */
    return;
  }
  rx_buf[rx_head] = b;
  rx_head = next;
}

ISR(USART0_UDRE_vect) {
  if (tx_tail == tx_head) {
    UCSR0B = (uint8_t)(UCSR0B & ~_BV(UDRIE0));
    return;
  }
  UDR0 = tx_buf[tx_tail];
  tx_tail = (uint8_t)(tx_tail + 1u);
}

static void uart_init(void) {
  uint16_t ubrr = (uint16_t)(F_CPU / (8UL * RIG_CFG_BAUD) - 1UL);
  UBRR0H = (uint8_t)(ubrr >> 8);
  UBRR0L = (uint8_t)(ubrr & 0xFFu);
  UCSR0A = _BV(U2X0);
  UCSR0C = _BV(UCSZ01) | _BV(UCSZ00); /* 8N1 */
  UCSR0B = _BV(RXEN0) | _BV(TXEN0) | _BV(RXCIE0);
}

static int uart_read(uint8_t* b) {
  if (rx_tail == rx_head) return 0;
  *b = rx_buf[rx_tail];
  rx_tail = (uint8_t)(rx_tail + 1u);
  return 1;
}

static void uart_write(const uint8_t* p, size_t n) {
  size_t i;
  for (i = 0; i < n; ++i) {
    uint8_t next = (uint8_t)(tx_head + 1u);
    while (next == tx_tail) {
      /* full: the UDRE interrupt drains it */
    }
    tx_buf[tx_head] = p[i];
    tx_head = next;
    UCSR0B = (uint8_t)(UCSR0B | _BV(UDRIE0));
  }
}

static void send(const rig_message* m) {
  uint8_t frame[RIG_MAX_FRAME];
  size_t n = rig_encode(m, frame, sizeof frame);
  if (n > 0u) uart_write(frame, n);
}

/* ---- Timer1: clock and sample period ---- */

static volatile uint16_t t1_overflows;
static volatile uint16_t period_ticks = (uint16_t)(RIG_CFG_SAMPLE_PERIOD_US * 2UL);
static volatile uint8_t samples_due;
static volatile uint32_t sample_time_us;

/* 2 MHz ticks since boot (wraps after 35.8 minutes), interrupts already off */
static uint32_t ticks_locked(void) {
  uint16_t low = TCNT1;
  uint16_t high = t1_overflows;
  if ((TIFR1 & _BV(TOV1)) && low < 0x8000u) ++high; /* an overflow not yet counted */
  return ((uint32_t)high << 16) | low;
}

/* microseconds since boot; 32-bit and wrapping, as rig_logic expects: ticks/2 with the
 * overflow count's top bit carried in */
static uint32_t micros_locked(void) {
  static uint32_t last_ticks;
  static uint32_t wraps; /* counts 2^32-tick wraps: 2^31 us each */
  uint32_t t = ticks_locked();
  if (t < last_ticks) ++wraps;
  last_ticks = t;
  return (t >> 1) | (wraps << 31);
}

static uint32_t micros(void) {
  uint32_t t;
  uint8_t sreg = SREG;
  cli();
  t = micros_locked();
  SREG = sreg;
  return t;
}

ISR(TIMER1_OVF_vect) { ++t1_overflows; }

ISR(TIMER1_COMPA_vect) {
  OCR1A = (uint16_t)(OCR1A + period_ticks);
  ADCSRA = (uint8_t)(ADCSRA | _BV(ADSC)); /* sample the gap now */
  sample_time_us = micros_locked();
  if (samples_due < 255u) ++samples_due;
}

static void timer1_init(void) {
  TCCR1A = 0;
  TCCR1B = _BV(CS11); /* normal mode, F_CPU/8 */
  TIMSK1 = _BV(TOIE1);
}

static void sampling_start(uint32_t period_us) {
  uint8_t sreg = SREG;
  cli();
  period_ticks = (uint16_t)(period_us * 2UL);
  OCR1A = (uint16_t)(TCNT1 + period_ticks);
  TIFR1 = _BV(OCF1A);
  samples_due = 0;
  TIMSK1 = (uint8_t)(TIMSK1 | _BV(OCIE1A));
  SREG = sreg;
}

static void sampling_stop(void) {
  uint8_t sreg = SREG;
  cli();
  TIMSK1 = (uint8_t)(TIMSK1 & ~_BV(OCIE1A));
  samples_due = 0;
  SREG = sreg;
}

/* ---- ADC ---- */

static void adc_init(void) {
  ADMUX = _BV(REFS0) | (RIG_CFG_ADC_CHANNEL & 0x07u); /* AVcc reference */
  ADCSRB = 0;
  DIDR0 = (uint8_t)_BV(RIG_CFG_ADC_CHANNEL & 0x07u);
  ADCSRA = _BV(ADEN) | _BV(ADPS2) | _BV(ADPS1) | _BV(ADPS0); /* 125 kHz: 104 us a conversion */
}

static uint16_t adc_wait(void) {
  while (ADCSRA & _BV(ADSC)) {
  }
  return ADC;
}

/* ---- PWM output ---- */

static void pwm_init(void) {
  PORTH = (uint8_t)(PORTH & ~_BV(PH3));
  DDRH = (uint8_t)(DDRH | _BV(PH3));
  ICR4 = RIG_CFG_PWM_TOP;
  OCR4A = 0;
  TCCR4A = _BV(WGM41);                       /* fast PWM, TOP = ICR4 (mode 14), pin disconnected */
  TCCR4B = _BV(WGM43) | _BV(WGM42) | _BV(CS40); /* no prescaler */
}

static void pwm_apply(float u) {
  uint16_t duty;
  if (!(u > 0.0f)) { /* zero, negative or NaN: off */
    TCCR4A = (uint8_t)(TCCR4A & ~_BV(COM4A1));
    PORTH = (uint8_t)(PORTH & ~_BV(PH3));
    return;
  }
  if (u >= 1.0f) {
    duty = RIG_CFG_PWM_TOP + 1u; /* OCR > TOP: always on */
  } else {
    duty = (uint16_t)(u * (float)(RIG_CFG_PWM_TOP + 1u) + 0.5f);
  }
  OCR4A = duty;
  TCCR4A = (uint8_t)(TCCR4A | _BV(COM4A1));
}

/* ---- main ---- */

static void send_all(const rig_logic_out* out) {
  uint8_t i;
  for (i = 0; i < out->count; ++i) send(&out->msg[i]);
}

int main(void) {
  static rig_logic logic;
  static rig_decoder decoder;
  static rig_logic_out out;
  rig_logic_config cfg;
  rig_message msg;
  uint8_t was_running = 0;

  pwm_init(); /* the coil off before anything else */
  uart_init();
  adc_init();
  timer1_init();

  cfg.rig_id = RIG_CFG_ID;
  cfg.preset = RIG_CFG_PRESET;
  cfg.fw_major = RIG_CFG_FW_MAJOR;
  cfg.fw_minor = RIG_CFG_FW_MINOR;
  cfg.fw_patch = RIG_CFG_FW_PATCH;
  cfg.sample_period_us = RIG_CFG_SAMPLE_PERIOD_US;
  cfg.period_min_us = RIG_CFG_PERIOD_MIN_US;
  cfg.period_max_us = RIG_CFG_PERIOD_MAX_US;
  cfg.command_min = RIG_CFG_COMMAND_MIN;
  cfg.command_max = RIG_CFG_COMMAND_MAX;
  cfg.command_rate_max = RIG_CFG_COMMAND_RATE_MAX;
  cfg.watchdog_ms = RIG_CFG_WATCHDOG_MS;
  cfg.heartbeat_ms = RIG_CFG_HEARTBEAT_MS;
  cfg.raw_gap_min = RIG_CFG_RAW_GAP_MIN;
  cfg.raw_gap_max = RIG_CFG_RAW_GAP_MAX;
  cfg.cal_gain = RIG_CFG_CAL_GAIN;
  cfg.cal_offset = RIG_CFG_CAL_OFFSET;

  sei();
  rig_logic_init(&logic, &cfg, micros());
  rig_decoder_init(&decoder);
  rig_logic_hello(&logic, &msg); /* HELLO at boot */
  send(&msg);
  wdt_enable(WDTO_120MS);

  for (;;) {
    uint8_t b;
    uint8_t due;
    uint32_t t_sample;
    wdt_reset();

    while (uart_read(&b)) {
      if (rig_decoder_feed(&decoder, b, &msg) == RIG_DECODE_MESSAGE) {
        rig_logic_on_message(&logic, &msg, micros(), &out);
        pwm_apply(logic.output);
        send_all(&out);
        if (msg.type == RIG_MSG_START && logic.running) {
          sampling_start(logic.period_us); /* (re)starts the period: seq 0 comes one period later */
        }
      }
    }

    cli();
    due = samples_due;
    samples_due = 0;
    t_sample = sample_time_us;
    sei();
    if (due > 0u && logic.running) {
      uint16_t raw = adc_wait();
      if (due > 1u) {
        rig_logic_fault(&logic, RIG_FAULT_OVERRUN, "sample period missed", micros(), &out);
      } else {
        rig_logic_on_sample(&logic, raw, t_sample, &out);
      }
      pwm_apply(logic.output);
      send_all(&out);
    }

    rig_logic_poll(&logic, micros(), &out);
    pwm_apply(logic.output);
    send_all(&out);

    if (was_running && !logic.running) sampling_stop();
    was_running = logic.running;
  }
}
