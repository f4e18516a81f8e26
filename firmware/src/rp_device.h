/*
 * Device side of wire protocol v1: the safety rules of the protocol document, no hardware.
 *
 * - Output off at power-up; Feedback is streamed unasked from power-up, one per sample
 *   (rp_device_feedback), seq starting at 0 and +1 per sample.
 * - The watchdog is reset by every valid Command or Heartbeat (one host seq counter covers
 *   both; the device does not check it). No valid host message for longer than the timeout
 *   (default 100 ms; the host keeps alive every 20 ms): output zero, disarmed, WATCHDOG
 *   reported until the next valid host message. It drives again only on a Command with
 *   ENABLE=1. Before the first host message the output is off and WATCHDOG is not reported.
 * - A Command with ENABLE=0 zeroes the output at once (its set-point is ignored); a Command
 *   with ENABLE=1 drives its set-point at once. A Heartbeat never changes the enable state or
 *   the set-point.
 * - Refused, output unchanged, watchdog not reset: frames the decoder refuses (reserved bits,
 *   duty -32768, bad CRC, ...) and an ENABLE=1 Command whose set-point magnitude exceeds
 *   setpoint_max (current mode: the analogue output's full scale in mA).
 * - A Command in the other set-point mode than the amplifier's disarms (output zero) and is
 *   counted in mode_errors, as the Python device twin (core/emulator.py) does.
 * - The amplifier fault input: AMP_FAULT reported while it is active, output zero and
 *   disarmed; an ENABLE=1 Command does not arm while it is active.
 */
#ifndef RP_DEVICE_H
#define RP_DEVICE_H

#include "rp_proto.h"

#define RP_MODE_CURRENT 0u
#define RP_MODE_DUTY 1u

typedef struct {
    rp_wire wire;
    uint8_t mode;            /* RP_MODE_*: what the amplifier input takes */
    int16_t setpoint_max;    /* largest accepted |set-point|: mA (current) or Q15 (duty) */
    uint32_t watchdog_us;    /* device watchdog timeout, us */
} rp_device_config;

typedef struct {
    uint32_t commands, heartbeats, refused_commands, mode_errors, watchdog_trips, samples;
    uint32_t feedback_received;  /* Feedback frames arriving at the device (ignored) */
} rp_device_counters;

typedef struct {
    rp_device_config cfg;
    rp_decoder dec;
    rp_device_counters counters;
    uint16_t seq;            /* next Feedback seq */
    uint8_t enabled;         /* armed and driving setpoint */
    int16_t setpoint;
    uint8_t host_seen;       /* a valid host message arrived since power-up */
    uint8_t watchdog;        /* tripped */
    uint8_t amp_fault;       /* fault input active */
    uint32_t last_host_us;
    uint32_t rx_now_us;      /* arrival time of the byte being decoded */
    uint32_t mask;           /* 2**W - 1 */
} rp_device;

void rp_device_init(rp_device *dev, const rp_device_config *cfg);

/* A byte received at now_us (device clock, wrapping u32 microseconds). */
void rp_device_rx(rp_device *dev, uint8_t byte, uint32_t now_us);

/* Watchdog check at now_us; call it often (main loop) and at every sample. */
void rp_device_poll(rp_device *dev, uint32_t now_us);

/* State of the amplifier fault input (1 active). */
void rp_device_set_amp_fault(rp_device *dev, uint8_t active);

/* Set-point to drive now (0 when the output is off) and whether the output stage is armed. */
int16_t rp_device_output(const rp_device *dev);
uint8_t rp_device_driving(const rp_device *dev);

/* Feedback status bits now. */
uint8_t rp_device_status(const rp_device *dev);

/* One sample: watchdog check at timestamp_us, then the Feedback frame of counts into out (at
 * least RP_MAX_FRAME bytes); returns its length. Counts are masked to the counter width. */
size_t rp_device_feedback(rp_device *dev, uint8_t *out, const uint32_t *counts,
                          uint32_t timestamp_us);

#endif
