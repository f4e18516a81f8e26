/*
 * Wire protocol v1, serial framing: CRC, encoders and the resynchronising stream decoder.
 *
 * Portable C99, no hardware access. The byte layouts and the decoder's rules are those of
 * rotpend_ros/core/wire (the package docstring is the protocol document); the decoder is a
 * byte-at-a-time port of SerialFrameDecoder and keeps the same counters, so a host test can
 * compare the two on the same bytes (test/test_firmware.py).
 */
#ifndef RP_PROTO_H
#define RP_PROTO_H

#include <stddef.h>
#include <stdint.h>

#define RP_VERSION 1u
#define RP_SYNC0 0xA5u
#define RP_SYNC1 0x5Au
#define RP_TYPE_FEEDBACK 0x01u
#define RP_TYPE_COMMAND 0x02u
#define RP_TYPE_HEARTBEAT 0x03u
#define RP_HEADER_LEN 7u       /* sync 2, version, type, length, seq 2 */
#define RP_OVERHEAD 9u         /* header and CRC */
#define RP_MAX_PAYLOAD 48u
#define RP_MAX_FRAME (RP_OVERHEAD + RP_MAX_PAYLOAD)
#define RP_MAX_CHANNELS 3u

/* Feedback status bits */
#define RP_ST_ENABLED 0x01u
#define RP_ST_AMP_FAULT 0x02u
#define RP_ST_OVER_CURRENT 0x04u
#define RP_ST_WATCHDOG 0x08u
#define RP_ST_CURRENT_VALID 0x10u
#define RP_ST_RESERVED 0xE0u

/* Command flags */
#define RP_CMD_ENABLE 0x01u
#define RP_CMD_DUTY 0x02u
#define RP_CMD_RESERVED 0xFCu
#define RP_DUTY_FULL_SCALE 32767

/* CRC-16/CCITT-FALSE: poly 0x1021, init 0xFFFF, not reflected, no final XOR. */
uint16_t rp_crc16_update(uint16_t crc, uint8_t byte);
uint16_t rp_crc16(const uint8_t *data, size_t len);

typedef struct {
    uint16_t seq;
    uint8_t status;          /* bits 0-3 as RP_ST_*; CURRENT_VALID is derived from has_current */
    uint8_t has_current;     /* 1: current_ma is a measurement */
    int16_t current_ma;
    uint32_t timestamp_us;
    uint32_t counts[RP_MAX_CHANNELS];
} rp_feedback;

typedef struct {
    uint8_t type;            /* RP_TYPE_* */
    uint16_t seq;
    uint8_t flags;           /* Command */
    int16_t setpoint;        /* Command */
    rp_feedback fb;          /* Feedback */
} rp_message;

/* Wire configuration: channel count N (2, 3) and counter width W (8..32 bits). */
typedef struct {
    uint8_t n_channels;
    uint8_t counter_bits;
} rp_wire;

uint8_t rp_count_bytes(const rp_wire *wire);
uint8_t rp_feedback_payload_len(const rp_wire *wire);

/* Encoders write a whole frame into out (at least RP_MAX_FRAME bytes) and return its length.
 * rp_encode_feedback returns 0 if a count exceeds the counter width or the status is bad. */
size_t rp_encode_feedback(uint8_t *out, const rp_feedback *fb, const rp_wire *wire);
size_t rp_encode_command(uint8_t *out, uint16_t seq, uint8_t flags, int16_t setpoint);
size_t rp_encode_heartbeat(uint8_t *out, uint16_t seq);

typedef struct {
    uint32_t bytes_in, bytes_accepted, bytes_discarded;
    uint32_t frames_in, frames_ok, messages;
    uint32_t sync_errors, crc_errors, length_errors, version_errors, unknown_type;
    uint32_t payload_errors, truncated;
} rp_decode_stats;

typedef struct {
    rp_wire wire;
    rp_decode_stats stats;
    uint8_t buf[RP_MAX_FRAME];
    uint8_t len;             /* bytes buffered: a frame start not yet complete */
    uint8_t in_sync;
    uint8_t inner_syncs;     /* sync patterns in buf after its first byte (fast paths) */
} rp_decoder;

void rp_decoder_init(rp_decoder *dec, const rp_wire *wire);

/* Feed one received byte; a message it completes is passed to on_msg (may be NULL). Never
 * fails on any input: garbage is skipped and counted, as in SerialFrameDecoder fed one byte
 * per call. */
typedef void (*rp_on_message)(void *ctx, const rp_message *msg);
void rp_decoder_feed(rp_decoder *dec, uint8_t byte, rp_on_message on_msg, void *ctx);

/* Drop a buffered partial frame (counted as truncated), as SerialFrameDecoder.flush. */
void rp_decoder_flush(rp_decoder *dec);

#endif
