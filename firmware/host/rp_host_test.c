/*
 * Host test driver of the portable protocol core (src/rp_proto.c, src/rp_device.c).
 *
 * It reads whitespace-separated commands on stdin and answers each with zero or more lines
 * and then a line ".", so test/test_firmware.py can run a whole script in one process and
 * compare the answers with the Python codec byte for byte. Numbers are decimal, byte strings
 * hex without spaces ("-" is the empty string). Commands:
 *
 *   selftest                    built-in golden frames and CRC check value: "ok" or "FAIL ..."
 *   wire N W                    wire configuration of the decoder and the device (default 2 16)
 *   crc HEX                     CRC-16/CCITT-FALSE of the bytes
 *   encfb SEQ STATUS HASCUR CUR TS C0 .. C{N-1}     Feedback frame, or "refused"
 *   enccmd SEQ FLAGS SETPOINT   Command frame
 *   enchb SEQ                   Heartbeat frame
 *   reset                       new decoder
 *   feed HEX                    bytes one at a time into the decoder: one line per message,
 *                               "F seq status cur|None ts c0 .." / "C seq flags setpoint" /
 *                               "H seq"
 *   stats                       decoder counters, "name=value" ...
 *   dev MODE SPMAX WD_US        new device (MODE 0 current, 1 duty)
 *   rx T HEX                    bytes arriving at the device at time T (us)
 *   poll T                      device watchdog check at T
 *   fault 0|1                   amplifier fault input
 *   sample T C0 .. C{N-1}       device Feedback frame of a sample at T
 *   state                       "enabled output status" and the device counters
 */
#include <ctype.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "rp_device.h"
#include "rp_proto.h"

static rp_wire g_wire = {2u, 16u};
static rp_decoder g_dec;
static rp_device g_dev;

static int next_token(char *tok, size_t size)
{
    int c = getchar();
    size_t n = 0;
    while (c != EOF && isspace(c)) {
        c = getchar();
    }
    if (c == EOF) {
        return 0;
    }
    while (c != EOF && !isspace(c)) {
        if (n + 1u < size) {
            tok[n++] = (char)c;
        }
        c = getchar();
    }
    tok[n] = '\0';
    return 1;
}

static long next_long(void)
{
    char tok[32];
    if (!next_token(tok, sizeof(tok))) {
        fprintf(stderr, "missing number\n");
        exit(2);
    }
    return strtol(tok, NULL, 0);
}

static unsigned long next_ulong(void)
{
    char tok[32];
    if (!next_token(tok, sizeof(tok))) {
        fprintf(stderr, "missing number\n");
        exit(2);
    }
    return strtoul(tok, NULL, 0);
}

static int hex_value(int c)
{
    if (c >= '0' && c <= '9') {
        return c - '0';
    }
    c = tolower(c);
    if (c >= 'a' && c <= 'f') {
        return c - 'a' + 10;
    }
    return -1;
}

/* Stream the next hex token byte by byte into sink (a long token needs no buffer). */
static void stream_hex(void (*sink)(uint8_t byte, void *ctx), void *ctx)
{
    int c = getchar();
    while (c != EOF && isspace(c)) {
        c = getchar();
    }
    while (c != EOF && !isspace(c)) {
        int hi = hex_value(c), lo;
        if (c == '-') {
            c = getchar();
            continue;
        }
        lo = hex_value(getchar());
        if (hi < 0 || lo < 0) {
            fprintf(stderr, "bad hex\n");
            exit(2);
        }
        sink((uint8_t)(hi << 4 | lo), ctx);
        c = getchar();
    }
}

static void print_hex(const uint8_t *data, size_t len)
{
    size_t i;
    for (i = 0; i < len; ++i) {
        printf("%02x", data[i]);
    }
    printf("\n");
}

static void print_message(void *ctx, const rp_message *msg)
{
    (void)ctx;
    if (msg->type == RP_TYPE_HEARTBEAT) {
        printf("H %u\n", (unsigned)msg->seq);
    } else if (msg->type == RP_TYPE_COMMAND) {
        printf("C %u %u %d\n", (unsigned)msg->seq, (unsigned)msg->flags, (int)msg->setpoint);
    } else {
        uint8_t ch;
        printf("F %u %u ", (unsigned)msg->seq, (unsigned)msg->fb.status);
        if (msg->fb.has_current) {
            printf("%d", (int)msg->fb.current_ma);
        } else {
            printf("None");
        }
        printf(" %lu", (unsigned long)msg->fb.timestamp_us);
        for (ch = 0; ch < g_dec.wire.n_channels; ++ch) {
            printf(" %lu", (unsigned long)msg->fb.counts[ch]);
        }
        printf("\n");
    }
}

static void feed_sink(uint8_t byte, void *ctx)
{
    (void)ctx;
    rp_decoder_feed(&g_dec, byte, print_message, NULL);
}

typedef struct {
    uint8_t data[256];
    size_t len;
} byte_buf;

static void buf_sink(uint8_t byte, void *ctx)
{
    byte_buf *buf = (byte_buf *)ctx;
    if (buf->len < sizeof(buf->data)) {
        buf->data[buf->len++] = byte;
    }
}

static void print_stats(const rp_decode_stats *s)
{
    printf("bytes_in=%lu bytes_accepted=%lu bytes_discarded=%lu frames_in=%lu frames_ok=%lu "
           "messages=%lu sync_errors=%lu crc_errors=%lu length_errors=%lu version_errors=%lu "
           "unknown_type=%lu payload_errors=%lu truncated=%lu\n",
           (unsigned long)s->bytes_in, (unsigned long)s->bytes_accepted,
           (unsigned long)s->bytes_discarded, (unsigned long)s->frames_in,
           (unsigned long)s->frames_ok, (unsigned long)s->messages,
           (unsigned long)s->sync_errors, (unsigned long)s->crc_errors,
           (unsigned long)s->length_errors, (unsigned long)s->version_errors,
           (unsigned long)s->unknown_type, (unsigned long)s->payload_errors,
           (unsigned long)s->truncated);
}

static int check_frame(const char *name, const uint8_t *got, size_t len, const char *want)
{
    char hex[2 * RP_MAX_FRAME + 1];
    size_t i;
    for (i = 0; i < len; ++i) {
        sprintf(hex + 2 * i, "%02x", got[i]);
    }
    hex[2 * len] = '\0';
    if (strcmp(hex, want) != 0) {
        printf("FAIL %s: %s != %s\n", name, hex, want);
        return 1;
    }
    return 0;
}

/* The golden frames of test/test_wire.py::test_golden_serial_frames, compiled in. */
static void selftest(void)
{
    static const uint8_t check[] = "123456789";
    uint8_t out[RP_MAX_FRAME];
    rp_feedback fb;
    rp_wire wire = {2u, 16u};
    int fails = 0;
    if (rp_crc16(check, 9u) != 0x29B1u) {
        printf("FAIL crc check value %04x\n", (unsigned)rp_crc16(check, 9u));
        ++fails;
    }
    memset(&fb, 0, sizeof(fb));
    fb.seq = 0x1234u;
    fb.counts[0] = 0x0102u;
    fb.counts[1] = 0xFFFFu;
    fb.has_current = 1u;
    fb.current_ma = -2;
    fb.status = RP_ST_ENABLED | RP_ST_OVER_CURRENT;
    fb.timestamp_us = 0x0A0B0C0Dul;
    fails += check_frame("feedback", out, rp_encode_feedback(out, &fb, &wire),
                         "a55a01010b341215feff0d0c0b0a0201ffffca11");
    fails += check_frame("command", out, rp_encode_command(out, 0x0102u, RP_CMD_ENABLE, -1000),
                         "a55a01020302010118fca079");
    fails += check_frame("duty", out, rp_encode_command(out, 5u, RP_CMD_DUTY, 32767),
                         "a55a010203050002ff7f5e19");
    fails += check_frame("heartbeat", out, rp_encode_heartbeat(out, 0xBEEFu),
                         "a55a010300efbe1866");
    if (!fails) {
        printf("ok\n");
    }
}

static void print_state(void)
{
    const rp_device_counters *c = &g_dev.counters;
    printf("enabled=%u output=%d status=%u commands=%lu heartbeats=%lu refused=%lu "
           "mode_errors=%lu watchdog_trips=%lu samples=%lu feedback_received=%lu\n",
           (unsigned)rp_device_driving(&g_dev), (int)rp_device_output(&g_dev),
           (unsigned)rp_device_status(&g_dev), (unsigned long)c->commands,
           (unsigned long)c->heartbeats, (unsigned long)c->refused_commands,
           (unsigned long)c->mode_errors, (unsigned long)c->watchdog_trips,
           (unsigned long)c->samples, (unsigned long)c->feedback_received);
}

int main(void)
{
    char cmd[32];
    uint8_t out[RP_MAX_FRAME];
    rp_decoder_init(&g_dec, &g_wire);
    while (next_token(cmd, sizeof(cmd))) {
        if (strcmp(cmd, "selftest") == 0) {
            selftest();
        } else if (strcmp(cmd, "wire") == 0) {
            g_wire.n_channels = (uint8_t)next_ulong();
            g_wire.counter_bits = (uint8_t)next_ulong();
            rp_decoder_init(&g_dec, &g_wire);
        } else if (strcmp(cmd, "crc") == 0) {
            byte_buf buf;
            buf.len = 0u;
            stream_hex(buf_sink, &buf);
            printf("%04x\n", (unsigned)rp_crc16(buf.data, buf.len));
        } else if (strcmp(cmd, "encfb") == 0) {
            rp_feedback fb;
            size_t len;
            uint8_t ch;
            memset(&fb, 0, sizeof(fb));
            fb.seq = (uint16_t)next_ulong();
            fb.status = (uint8_t)next_ulong();
            fb.has_current = (uint8_t)next_ulong();
            fb.current_ma = (int16_t)next_long();
            fb.timestamp_us = (uint32_t)next_ulong();
            for (ch = 0; ch < g_wire.n_channels; ++ch) {
                fb.counts[ch] = (uint32_t)next_ulong();
            }
            len = rp_encode_feedback(out, &fb, &g_wire);
            if (len == 0u) {
                printf("refused\n");
            } else {
                print_hex(out, len);
            }
        } else if (strcmp(cmd, "enccmd") == 0) {
            uint16_t seq = (uint16_t)next_ulong();
            uint8_t flags = (uint8_t)next_ulong();
            print_hex(out, rp_encode_command(out, seq, flags, (int16_t)next_long()));
        } else if (strcmp(cmd, "enchb") == 0) {
            print_hex(out, rp_encode_heartbeat(out, (uint16_t)next_ulong()));
        } else if (strcmp(cmd, "reset") == 0) {
            rp_decoder_init(&g_dec, &g_wire);
        } else if (strcmp(cmd, "feed") == 0) {
            stream_hex(feed_sink, NULL);
        } else if (strcmp(cmd, "stats") == 0) {
            print_stats(&g_dec.stats);
        } else if (strcmp(cmd, "dev") == 0) {
            rp_device_config cfg;
            cfg.wire = g_wire;
            cfg.mode = (uint8_t)next_ulong();
            cfg.setpoint_max = (int16_t)next_long();
            cfg.watchdog_us = (uint32_t)next_ulong();
            rp_device_init(&g_dev, &cfg);
        } else if (strcmp(cmd, "rx") == 0) {
            byte_buf buf;
            size_t i;
            uint32_t t = (uint32_t)next_ulong();
            buf.len = 0u;
            stream_hex(buf_sink, &buf);
            for (i = 0; i < buf.len; ++i) {
                rp_device_rx(&g_dev, buf.data[i], t);
            }
        } else if (strcmp(cmd, "poll") == 0) {
            rp_device_poll(&g_dev, (uint32_t)next_ulong());
        } else if (strcmp(cmd, "fault") == 0) {
            rp_device_set_amp_fault(&g_dev, (uint8_t)next_ulong());
        } else if (strcmp(cmd, "sample") == 0) {
            uint32_t counts[RP_MAX_CHANNELS] = {0u, 0u, 0u};
            uint32_t t = (uint32_t)next_ulong();
            uint8_t ch;
            for (ch = 0; ch < g_dev.cfg.wire.n_channels; ++ch) {
                counts[ch] = (uint32_t)next_ulong();
            }
            print_hex(out, rp_device_feedback(&g_dev, out, counts, t));
        } else if (strcmp(cmd, "state") == 0) {
            print_state();
        } else {
            printf("unknown command %s\n", cmd);
        }
        printf(".\n");
        fflush(stdout);
    }
    return 0;
}
