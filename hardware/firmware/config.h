/* Seed 000 rig (cauca-lowcost: attractive electromagnet, steel ball, optical gap sensor, coil
 * driven by a logic-level MOSFET from a PWM pin) on an Arduino Mega 2560 (ATmega2560, 16 MHz).
 * Every number a builder may have to change is here. The calibration is a placeholder for a
 * straight line through two measured points and MUST be measured on the real rig (see
 * hardware/firmware/README.md, "Calibration"). */
#ifndef MAGLEV_FIRMWARE_CONFIG_H
#define MAGLEV_FIRMWARE_CONFIG_H

#ifndef F_CPU
#define F_CPU 16000000UL
#endif

/* Identity (HELLO) */
#define RIG_CFG_ID "seed000-mega"      /* at most 16 characters */
#define RIG_CFG_PRESET "cauca-lowcost" /* the preset of /work/shared/spec/PLANTS.md */
#define RIG_CFG_FW_MAJOR 0
#define RIG_CFG_FW_MINOR 1
#define RIG_CFG_FW_PATCH 0

/* Serial: UART0 (the Mega's USB port), 8N1. One SAMPLE frame is 27 bytes: at 1 kHz that is
 * 27,000 bytes/s, more than 250000 baud carries (25,000 bytes/s), so the default is 500000 baud,
 * which 16 MHz divides exactly (U2X, UBRR = 3). */
#define RIG_CFG_BAUD 500000UL

/* Sampling: Timer1 at F_CPU/8 = 2 MHz (0.5 us ticks) */
#define RIG_CFG_SAMPLE_PERIOD_US 1000UL /* Ts = 1 ms (PLANTS.md) */
#define RIG_CFG_PERIOD_MIN_US 1000UL    /* a shorter period does not fit the serial line */
#define RIG_CFG_PERIOD_MAX_US 20000UL   /* Timer1's 16-bit compare step at 2 MHz: < 32.7 ms */

/* Command: u in [0, 1], the normalized PWM duty (PLANTS.md, cauca-lowcost) */
#define RIG_CFG_COMMAND_MIN 0.0f
#define RIG_CFG_COMMAND_MAX 1.0f
#define RIG_CFG_COMMAND_RATE_MAX 0.0f /* no rate limit */
#define RIG_CFG_WATCHDOG_MS 50u
#define RIG_CFG_HEARTBEAT_MS 200u

/* Gap sensor: analog output on A0 (ADC0), AVcc reference, 10 bits.
 * gap_m = RIG_CFG_CAL_GAIN * raw + RIG_CFG_CAL_OFFSET. Placeholder line: raw 100 -> 8.0 mm
 * (ball on its floor), raw 900 -> 1.0 mm (ball at the magnet). */
#define RIG_CFG_ADC_CHANNEL 0u
#define RIG_CFG_CAL_GAIN (-8.75e-6f)
#define RIG_CFG_CAL_OFFSET (0.008875f)
/* readings this close to the rails mean a disconnected or shorted sensor: FAULT(SENSOR_RANGE) */
#define RIG_CFG_RAW_GAP_MIN 5u
#define RIG_CFG_RAW_GAP_MAX 1018u

/* Coil PWM: Timer4, fast PWM with TOP = ICR4, no prescaler: 16 MHz / 800 = 20 kHz, output OC4A
 * = PH3 = Arduino pin D6 -> MOSFET gate (with a pull-down resistor, so that the coil is off
 * while the MCU is in reset). */
#define RIG_CFG_PWM_TOP 799u

#endif
