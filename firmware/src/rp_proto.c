/* Wire protocol v1 serial framing (see rp_proto.h and rotpend_ros/core/wire). */
#include "rp_proto.h"

#include <string.h>

#ifdef __AVR__
#include <util/crc16.h>
#endif

uint16_t rp_crc16_update(uint16_t crc, uint8_t byte)
{
#ifdef __AVR__
    /* avr-libc's hand-written assembly of the same CRC (XMODEM = CCITT, not reflected). */
    return _crc_xmodem_update(crc, byte);
#else
    /* Byte-wise CRC-16/CCITT without a table (256 words of flash saved on a small MCU): the
     * well-known shift form of polynomial 0x1021, equal to the bit-by-bit definition. */
    uint8_t x = (uint8_t)((crc >> 8) ^ byte);
    x ^= (uint8_t)(x >> 4);
    return (uint16_t)((crc << 8) ^ ((uint16_t)x << 12) ^ ((uint16_t)x << 5) ^ x);
#endif
}

uint16_t rp_crc16(const uint8_t *data, size_t len)
{
    uint16_t crc = 0xFFFFu;
    size_t i;
    for (i = 0; i < len; ++i) {
        crc = rp_crc16_update(crc, data[i]);
    }
    return crc;
}

uint8_t rp_count_bytes(const rp_wire *wire)
{
    return (uint8_t)((wire->counter_bits + 7u) / 8u);
}

uint8_t rp_feedback_payload_len(const rp_wire *wire)
{
    return (uint8_t)(7u + wire->n_channels * rp_count_bytes(wire));
}

/* Largest counter value, 2**W - 1 (one variable shift: an AVR shifts bit by bit). */
static uint32_t count_max(const rp_wire *wire)
{
    return wire->counter_bits >= 32u ? 0xFFFFFFFFul : (1ul << wire->counter_bits) - 1u;
}

static void put_u16(uint8_t *out, uint16_t value)
{
    out[0] = (uint8_t)(value & 0xFFu);
    out[1] = (uint8_t)(value >> 8);
}

static uint16_t get_u16(const uint8_t *in)
{
    return (uint16_t)(in[0] | ((uint16_t)in[1] << 8));
}

/* Two's complement i16 from its u16 pattern without implementation-defined conversion. */
static int16_t to_i16(uint16_t value)
{
    return value >= 0x8000u ? (int16_t)(-(int32_t)(0x10000ul - value)) : (int16_t)value;
}

static size_t finish_frame(uint8_t *out, uint8_t type, uint16_t seq, uint8_t len)
{
    uint16_t crc;
    out[0] = RP_SYNC0;
    out[1] = RP_SYNC1;
    out[2] = RP_VERSION;
    out[3] = type;
    out[4] = len;
    put_u16(out + 5, seq);
    crc = rp_crc16(out + 2, (size_t)RP_HEADER_LEN - 2u + len);
    put_u16(out + RP_HEADER_LEN + len, crc);
    return (size_t)RP_OVERHEAD + len;
}

size_t rp_encode_feedback(uint8_t *out, const rp_feedback *fb, const rp_wire *wire)
{
    uint8_t *p = out + RP_HEADER_LEN;
    uint8_t nbytes = rp_count_bytes(wire);
    uint32_t max = count_max(wire), value;
    uint8_t ch, k;
    if (fb->status & 0xF0u) {
        return 0;
    }
    for (ch = 0; ch < wire->n_channels; ++ch) {
        if (fb->counts[ch] > max) {
            return 0;
        }
    }
    *p++ = (uint8_t)(fb->status | (fb->has_current ? RP_ST_CURRENT_VALID : 0u));
    put_u16(p, fb->has_current ? (uint16_t)fb->current_ma : 0u);
    p += 2;
    for (value = fb->timestamp_us, k = 0; k < 4u; ++k, value >>= 8) {
        *p++ = (uint8_t)value;
    }
    for (ch = 0; ch < wire->n_channels; ++ch) {
        for (value = fb->counts[ch], k = 0; k < nbytes; ++k, value >>= 8) {
            *p++ = (uint8_t)value;
        }
    }
    return finish_frame(out, RP_TYPE_FEEDBACK, fb->seq, rp_feedback_payload_len(wire));
}

size_t rp_encode_command(uint8_t *out, uint16_t seq, uint8_t flags, int16_t setpoint)
{
    out[RP_HEADER_LEN] = flags;
    put_u16(out + RP_HEADER_LEN + 1, (uint16_t)setpoint);
    return finish_frame(out, RP_TYPE_COMMAND, seq, 3u);
}

size_t rp_encode_heartbeat(uint8_t *out, uint16_t seq)
{
    return finish_frame(out, RP_TYPE_HEARTBEAT, seq, 0u);
}

void rp_decoder_init(rp_decoder *dec, const rp_wire *wire)
{
    memset(dec, 0, sizeof(*dec));
    dec->wire = *wire;
    dec->in_sync = 1u;
}

static uint8_t crc_ok(const uint8_t *frame, uint8_t len)
{
    return rp_crc16(frame + 2, (size_t)len - 4u) == get_u16(frame + len - 2u);
}

static uint8_t is_sync(const rp_decoder *dec, uint8_t at)
{
    return at + 1u < dec->len && dec->buf[at] == RP_SYNC0 && dec->buf[at + 1u] == RP_SYNC1;
}

static void discard(rp_decoder *dec, uint8_t count)
{
    if (count > 0u) {
        dec->stats.bytes_discarded += count;
        if (dec->in_sync) {
            dec->stats.sync_errors += 1u;
            dec->in_sync = 0u;
        }
    }
}

/* Start of a complete good frame inside the span of the incomplete frame at pos, or 0 (pos is
 * never 0 after it, so 0 means none). Only a candidate that ends at the byte just received
 * can be new: every earlier one was complete at an earlier byte and then found bad, because
 * this search ran for every byte with the same or an earlier frame start. So each candidate
 * costs one CRC in its life instead of one per byte (a full rescan, as SerialFrameDecoder
 * does, is too slow for an 8-bit MCU at 1 Mbaud). */
static uint8_t complete_frame_after(const rp_decoder *dec, uint8_t pos)
{
    uint8_t s;
    if (dec->inner_syncs == 0u) {
        return 0u;  /* no frame can start inside the buffer */
    }
    for (s = (uint8_t)(pos + 1u); s + RP_OVERHEAD <= dec->len; ++s) {
        if (is_sync(dec, s)) {
            uint8_t plen = dec->buf[s + 4u];
            if (plen <= RP_MAX_PAYLOAD && s + RP_OVERHEAD + plen == dec->len
                    && crc_ok(dec->buf + s, (uint8_t)(RP_OVERHEAD + plen))) {
                return s;
            }
        }
    }
    return 0u;
}

/* A frame with a good CRC: check version, type, length and payload; 1 if it is a message. */
static uint8_t parse(rp_decoder *dec, const uint8_t *f, rp_message *msg)
{
    uint8_t plen = f[4];
    const uint8_t *p = f + RP_HEADER_LEN;
    rp_decode_stats *st = &dec->stats;
    st->frames_in += 1u;
    if (f[2] != RP_VERSION) {
        st->version_errors += 1u;
        return 0u;
    }
    msg->type = f[3];
    msg->seq = get_u16(f + 5);
    if (msg->type == RP_TYPE_HEARTBEAT) {
        if (plen != 0u) {
            st->length_errors += 1u;
            return 0u;
        }
    } else if (msg->type == RP_TYPE_COMMAND) {
        if (plen != 3u) {
            st->length_errors += 1u;
            return 0u;
        }
        msg->flags = p[0];
        msg->setpoint = to_i16(get_u16(p + 1));
        if ((msg->flags & RP_CMD_RESERVED)
                || ((msg->flags & RP_CMD_DUTY) && msg->setpoint < -RP_DUTY_FULL_SCALE)) {
            st->payload_errors += 1u;
            return 0u;
        }
    } else if (msg->type == RP_TYPE_FEEDBACK) {
        uint8_t nbytes = rp_count_bytes(&dec->wire);
        uint32_t max = count_max(&dec->wire);
        uint8_t ch, k;
        rp_feedback *fb = &msg->fb;
        if (plen != rp_feedback_payload_len(&dec->wire)) {
            st->length_errors += 1u;
            return 0u;
        }
        fb->seq = msg->seq;
        fb->status = (uint8_t)(p[0] & 0x0Fu);
        fb->has_current = (uint8_t)((p[0] & RP_ST_CURRENT_VALID) != 0u);
        fb->current_ma = to_i16(get_u16(p + 1));
        fb->timestamp_us = (uint32_t)get_u16(p + 3) | ((uint32_t)get_u16(p + 5) << 16);
        if ((p[0] & RP_ST_RESERVED) || (!fb->has_current && fb->current_ma != 0)) {
            st->payload_errors += 1u;
            return 0u;
        }
        p += 7;
        for (ch = 0; ch < dec->wire.n_channels; ++ch) {
            uint32_t value = 0u;
            for (k = nbytes; k > 0u; --k) {
                value = value << 8 | p[k - 1u];
            }
            p += nbytes;
            if (value > max) {
                st->payload_errors += 1u;
                return 0u;
            }
            fb->counts[ch] = value;
        }
    } else {
        st->unknown_type += 1u;
        return 0u;
    }
    st->frames_ok += 1u;
    st->messages += 1u;
    return 1u;
}

/* The general case of rp_decoder_feed: the byte is already in buf. Kept out of line so the
 * fast paths do not pay for its register saves. */
#if defined(__GNUC__)
__attribute__((noinline))
#endif
static void feed_slow(rp_decoder *dec, rp_on_message on_msg, void *ctx)
{
    rp_decode_stats *st = &dec->stats;
    uint8_t pos = 0u;
    for (;;) {
        uint8_t start = pos, plen, end;
        while (start < dec->len && !is_sync(dec, start)) {
            ++start;
        }
        if (start >= dec->len) {
            /* Keep a final 0xA5: it may be the first half of the next sync. */
            uint8_t keep = (dec->len > pos && dec->buf[dec->len - 1u] == RP_SYNC0) ? 1u : 0u;
            discard(dec, (uint8_t)(dec->len - pos - keep));
            pos = (uint8_t)(dec->len - keep);
            break;
        }
        discard(dec, (uint8_t)(start - pos));
        pos = start;
        if (dec->len - pos < (int)RP_HEADER_LEN) {
            break;
        }
        plen = dec->buf[pos + 4u];
        if (plen > RP_MAX_PAYLOAD) {
            st->length_errors += 1u;
        } else {
            end = (uint8_t)(pos + RP_OVERHEAD + plen);
            if (end > dec->len) {
                uint8_t later = complete_frame_after(dec, pos);
                if (later == 0u) {
                    break;  /* wait for the rest of the frame */
                }
                /* A whole good frame starts inside this one's span: this one was cut short. */
                st->truncated += 1u;
                st->bytes_discarded += (uint32_t)(later - pos);
                pos = later;
                continue;
            }
            if (crc_ok(dec->buf + pos, (uint8_t)(end - pos))) {
                rp_message msg;
                dec->in_sync = 1u;
                st->bytes_accepted += (uint32_t)(end - pos);
                if (parse(dec, dec->buf + pos, &msg) && on_msg != NULL) {
                    on_msg(ctx, &msg);
                }
                pos = end;
                continue;
            }
            st->crc_errors += 1u;
        }
        /* A false sync or a corrupt frame: step one byte and hunt again. */
        st->bytes_discarded += 1u;
        dec->in_sync = 0u;
        pos = (uint8_t)(pos + 1u);
    }
    if (pos > 0u) {
        uint8_t s;
        memmove(dec->buf, dec->buf + pos, (size_t)(dec->len - pos));
        dec->len = (uint8_t)(dec->len - pos);
        dec->inner_syncs = 0u;
        for (s = 1u; s + 1u < dec->len; ++s) {
            dec->inner_syncs = (uint8_t)(dec->inner_syncs + is_sync(dec, s));
        }
    }
}

void rp_decoder_feed(rp_decoder *dec, uint8_t byte, rp_on_message on_msg, void *ctx)
{
    dec->stats.bytes_in += 1u;
    /* Fast paths of the hunt for sync (feed_slow gives the same result), so a small MCU keeps
     * up with garbage at the line rate: a byte that cannot start a frame. */
    if (dec->len == 0u && byte != RP_SYNC0) {
        discard(dec, 1u);
        return;
    }
    if (dec->len == 1u && byte != RP_SYNC1) {
        /* A lone 0xA5 not followed by 0x5A: drop it, and this byte unless it is 0xA5. */
        discard(dec, byte == RP_SYNC0 ? 1u : 2u);
        dec->len = byte == RP_SYNC0 ? 1u : 0u;
        return;
    }
    dec->buf[dec->len++] = byte;  /* room: a pending frame is at most RP_MAX_FRAME - 1 bytes */
    if (dec->len >= 3u && byte == RP_SYNC1 && dec->buf[dec->len - 2u] == RP_SYNC0) {
        dec->inner_syncs = (uint8_t)(dec->inner_syncs + 1u);
    }
    /* A byte inside a frame whose header is checked (length <= 48 since the buffer reached
     * 7 bytes) that neither completes it nor can end a frame starting inside it: wait. */
    if (dec->len > RP_HEADER_LEN && dec->len < RP_OVERHEAD + dec->buf[4]
            && dec->inner_syncs == 0u) {
        return;
    }
    feed_slow(dec, on_msg, ctx);
}

void rp_decoder_flush(rp_decoder *dec)
{
    if (dec->len > 0u) {
        dec->stats.truncated += 1u;
        dec->stats.bytes_discarded += dec->len;
        dec->len = 0u;
        dec->inner_syncs = 0u;
    }
    dec->in_sync = 1u;
}
