/*
 * Compile-time configuration of the reference firmware (override with -D or make VAR=...).
 * The wire keys must match the host's driver section: RP_CHANNELS = number of joints,
 * RP_COUNTER_BITS = driver.counter_bits, RP_SETPOINT_MODE = driver.setpoint_mode.
 */
#ifndef RP_CONFIG_H
#define RP_CONFIG_H

#ifndef RP_CHANNELS
#define RP_CHANNELS 2            /* encoder channels N: 2 (arm, pendulum) or 3 */
#endif
#ifndef RP_COUNTER_BITS
#define RP_COUNTER_BITS 16       /* counter width W, 8..32 */
#endif
#ifndef RP_SAMPLE_HZ
#define RP_SAMPLE_HZ 500         /* sample rate: 500 (default) or 1000; 2 MHz / rate whole */
#endif
#ifndef RP_WATCHDOG_MS
#define RP_WATCHDOG_MS 100       /* device watchdog timeout; the host keeps alive every 20 ms */
#endif
#ifndef RP_SETPOINT_MODE
#define RP_SETPOINT_MODE 0       /* 0: current amplifier (mA), 1: PWM duty (Q15) */
#endif
#ifndef RP_CURRENT_FULL_SCALE_MA
#define RP_CURRENT_FULL_SCALE_MA 10000  /* current mode: |set-point| at 0 % / 100 % PWM */
#endif
#ifndef RP_PWM_HZ
#define RP_PWM_HZ 20000          /* output PWM frequency (Timer4, 16 MHz / RP_PWM_HZ steps) */
#endif
#ifndef RP_BAUD
#define RP_BAUD 1000000ul        /* UART0; 16 MHz / (8 * RP_BAUD) must be a whole number */
#endif

#if RP_CHANNELS < 2 || RP_CHANNELS > 3
#error "RP_CHANNELS must be 2 or 3"
#endif
#if RP_COUNTER_BITS < 8 || RP_COUNTER_BITS > 32
#error "RP_COUNTER_BITS must be 8..32"
#endif
#if (2000000ul % RP_SAMPLE_HZ) != 0 || RP_SAMPLE_HZ < 31 || RP_SAMPLE_HZ > 2000
#error "RP_SAMPLE_HZ must divide 2 MHz and lie in 31..2000"
#endif
#if RP_SETPOINT_MODE != 0 && RP_SETPOINT_MODE != 1
#error "RP_SETPOINT_MODE must be 0 (current) or 1 (duty)"
#endif
#if RP_CURRENT_FULL_SCALE_MA < 1 || RP_CURRENT_FULL_SCALE_MA > 32767
#error "RP_CURRENT_FULL_SCALE_MA must be 1..32767"
#endif

#endif
