/* Device side of wire protocol v1 (rules in rp_device.h). */
#include "rp_device.h"

#include <string.h>

void rp_device_init(rp_device *dev, const rp_device_config *cfg)
{
    memset(dev, 0, sizeof(*dev));
    dev->cfg = *cfg;
    dev->mask = cfg->wire.counter_bits >= 32u
        ? 0xFFFFFFFFul : ((1ul << cfg->wire.counter_bits) - 1u);
    rp_decoder_init(&dev->dec, &cfg->wire);
}

static void disarm(rp_device *dev)
{
    dev->enabled = 0u;
    dev->setpoint = 0;
}

static void host_alive(rp_device *dev)
{
    dev->host_seen = 1u;
    dev->watchdog = 0u;
    dev->last_host_us = dev->rx_now_us;
}

static int32_t magnitude(int16_t value)
{
    return value < 0 ? -(int32_t)value : (int32_t)value;
}

static void on_message(void *ctx, const rp_message *msg)
{
    rp_device *dev = (rp_device *)ctx;
    uint8_t mode;
    if (msg->type == RP_TYPE_HEARTBEAT) {
        dev->counters.heartbeats += 1u;
        host_alive(dev);
        return;
    }
    if (msg->type != RP_TYPE_COMMAND) {
        dev->counters.feedback_received += 1u;
        return;
    }
    mode = (msg->flags & RP_CMD_DUTY) ? RP_MODE_DUTY : RP_MODE_CURRENT;
    if ((msg->flags & RP_CMD_ENABLE) && mode == dev->cfg.mode
            && magnitude(msg->setpoint) > dev->cfg.setpoint_max) {
        dev->counters.refused_commands += 1u;
        return;
    }
    dev->counters.commands += 1u;
    host_alive(dev);
    if (mode != dev->cfg.mode) {
        dev->counters.mode_errors += 1u;
        disarm(dev);
    } else if ((msg->flags & RP_CMD_ENABLE) && !dev->amp_fault) {
        dev->enabled = 1u;
        dev->setpoint = msg->setpoint;
    } else {
        disarm(dev);
    }
}

void rp_device_rx(rp_device *dev, uint8_t byte, uint32_t now_us)
{
    dev->rx_now_us = now_us;
    rp_decoder_feed(&dev->dec, byte, on_message, dev);
}

void rp_device_poll(rp_device *dev, uint32_t now_us)
{
    if (dev->host_seen && !dev->watchdog
            && (uint32_t)(now_us - dev->last_host_us) > dev->cfg.watchdog_us) {
        dev->watchdog = 1u;
        dev->counters.watchdog_trips += 1u;
        disarm(dev);
    }
}

void rp_device_set_amp_fault(rp_device *dev, uint8_t active)
{
    dev->amp_fault = (uint8_t)(active != 0u);
    if (dev->amp_fault) {
        disarm(dev);
    }
}

int16_t rp_device_output(const rp_device *dev)
{
    return dev->enabled ? dev->setpoint : 0;
}

uint8_t rp_device_driving(const rp_device *dev)
{
    return dev->enabled;
}

uint8_t rp_device_status(const rp_device *dev)
{
    uint8_t status = 0u;
    if (dev->enabled) {
        status |= RP_ST_ENABLED;
    }
    if (dev->amp_fault) {
        status |= RP_ST_AMP_FAULT;
    }
    if (dev->watchdog) {
        status |= RP_ST_WATCHDOG;
    }
    return status;
}

size_t rp_device_feedback(rp_device *dev, uint8_t *out, const uint32_t *counts,
                          uint32_t timestamp_us)
{
    rp_feedback fb;
    uint8_t ch;
    uint32_t mask = dev->mask;
    rp_device_poll(dev, timestamp_us);
    memset(&fb, 0, sizeof(fb));
    fb.seq = dev->seq;
    fb.status = rp_device_status(dev);
    fb.timestamp_us = timestamp_us;
    for (ch = 0; ch < dev->cfg.wire.n_channels; ++ch) {
        fb.counts[ch] = counts[ch] & mask;
    }
    dev->seq = (uint16_t)(dev->seq + 1u);
    dev->counters.samples += 1u;
    return rp_encode_feedback(out, &fb, &dev->cfg.wire);
}
