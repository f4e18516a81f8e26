/*
 * Board layer of the reference firmware for an ATmega2560 (Arduino Mega 2560) at 16 MHz.
 *
 * Everything protocol-related is in src/ (portable, host-tested); this file only moves bits:
 *   Timer1  CTC, 2 MHz ticks: the sample interrupt at RP_SAMPLE_HZ, and the us clock
 *   INT0-5  4x quadrature decoding, every encoder line on its own any-edge interrupt
 *   USART0  1 Mbaud 8N1 (D0/D1, the USB port), interrupt-driven RX and TX rings
 *   Timer4  fast PWM on OC4A (D6); direction D7, amplifier enable D8; fault input D4
 * Pin map and set-point scaling: README.md, section "Reference firmware".
 */
#include <avr/interrupt.h>
#include <avr/io.h>
#include <stddef.h>
#include <stdint.h>

#include "rp_config.h"
#include "rp_device.h"

#define TICKS_PER_SAMPLE (2000000ul / RP_SAMPLE_HZ)
#define US_PER_SAMPLE (1000000ul / RP_SAMPLE_HZ)
#define PWM_TOP ((uint16_t)(F_CPU / RP_PWM_HZ - 1u))
#define PWM_STEPS ((int32_t)PWM_TOP + 1)

#if RP_COUNTER_BITS <= 16
typedef uint16_t count_t;        /* 16-bit adds keep the encoder interrupt short */
#else
typedef uint32_t count_t;
#endif

/* Encoder lines on the external interrupts, any edge (the Mega's six interrupt pins):
 * channel 0 (arm) A = D2 (PE4, INT4), B = D3 (PE5, INT5); channel 1 A = D21 (PD0, INT0),
 * B = D20 (PD1, INT1); channel 2 A = D19 (PD2, INT2), B = D18 (PD3, INT3). */
#define ENC0_PINS ((uint8_t)((PINE >> PE4) & 3u))   /* B << 1 | A */
#define ENC1_PINS ((uint8_t)(PIND & 3u))
#define ENC2_PINS ((uint8_t)((PIND >> PD2) & 3u))

/* Output pins on port H: PH3 = OC4A (D6) PWM, PH4 (D7) direction, PH5 (D8) enable. The
 * amplifier fault input is PG5 (D4), active low with pull-up, alone on a port the firmware
 * never writes after set-up. PB7 (D13, LED): high from the sample interrupt until its
 * Feedback is queued (timing probe). */
#define PIN_PWM PH3
#define PIN_DIR PH4
#define PIN_EN PH5
#define PIN_FAULT PG5
#define PIN_PROBE PB7

static volatile count_t g_counts[RP_CHANNELS];
static uint8_t g_enc_prev[RP_CHANNELS];   /* B << 1 | A, touched by the ISRs only */
static volatile uint32_t g_quad_errors;
static volatile uint32_t g_sample_us;       /* device clock at the last sampling instant */
static volatile count_t g_latched[RP_CHANNELS];
static volatile uint32_t g_latched_us;
static volatile uint8_t g_sample_pending;
static volatile uint32_t g_overruns;        /* samples not sent: the previous was still pending */

#define RING 256u                            /* power of two, at most 256 (u8 indices) */
static volatile uint8_t g_rx[RING];
static volatile uint8_t g_rx_head, g_rx_tail;
static volatile uint32_t g_rx_overflows;     /* 32 bits: a garbage flood overflows often */
static volatile uint8_t g_tx[RING];
static volatile uint8_t g_tx_head, g_tx_tail;
static volatile uint32_t g_tx_overflows;

static rp_device g_dev;

/* Where the firmware-in-the-loop harness finds the counters inside g_dev
 * (rotpend_ros/tools/firmware_sim.py reads this instead of assuming the struct layout);
 * board_init reads it once so the linker keeps it. */
static volatile const uint8_t g_layout[2] = {
    (uint8_t)offsetof(rp_device, dec.stats), (uint8_t)offsetof(rp_device, counters)};

/* Quadrature step from (previous, current) state s = B << 1 | A of one channel: +1 when A
 * leads B (A rises first), -1 the other way, 2 for an impossible jump (both lines changed). */
static const int8_t QUAD[16] = {
    0, +1, -1, 2,   /* prev 0 -> 0 1 2 3 */
    -1, 0, 2, +1,   /* prev 1 */
    +1, 2, 0, -1,   /* prev 2 */
    2, -1, +1, 0,   /* prev 3 */
};

/* One channel's 4x update from its current lines (both its interrupts share it). */
#define QUAD_ISR(vect_a, vect_b, ch, pins)                                                \
    ISR(vect_a)                                                                           \
    {                                                                                     \
        uint8_t now = (pins);                                                             \
        int8_t step = QUAD[(uint8_t)(g_enc_prev[ch] << 2) | now];                         \
        g_enc_prev[ch] = now;                                                             \
        if (step == 2) {                                                                  \
            ++g_quad_errors;                                                              \
        } else if (step != 0) {                                                           \
            g_counts[ch] = (count_t)(g_counts[ch] + (count_t)step);                       \
        }                                                                                 \
    }                                                                                     \
    ISR(vect_b, ISR_ALIASOF(vect_a));

QUAD_ISR(INT4_vect, INT5_vect, 0, ENC0_PINS)
QUAD_ISR(INT0_vect, INT1_vect, 1, ENC1_PINS)
#if RP_CHANNELS == 3
QUAD_ISR(INT2_vect, INT3_vect, 2, ENC2_PINS)
#endif

ISR(TIMER1_COMPA_vect)
{
    uint8_t ch;
    PORTB |= (uint8_t)(1u << PIN_PROBE);
    g_sample_us += US_PER_SAMPLE;
    if (g_sample_pending) {
        ++g_overruns;
    }
    for (ch = 0; ch < RP_CHANNELS; ++ch) {
        g_latched[ch] = g_counts[ch];
    }
    g_latched_us = g_sample_us;
    g_sample_pending = 1u;
}

ISR(USART0_RX_vect)
{
    uint8_t byte = UDR0, next = (uint8_t)((g_rx_head + 1u) & (RING - 1u));
    if (next == g_rx_tail) {
        ++g_rx_overflows;            /* dropped: the decoder sees it as garbage */
    } else {
        g_rx[g_rx_head] = byte;
        g_rx_head = next;
    }
}

ISR(USART0_UDRE_vect)
{
    if (g_tx_tail == g_tx_head) {
        UCSR0B &= (uint8_t)~(1u << UDRIE0);
    } else {
        UDR0 = g_tx[g_tx_tail];
        g_tx_tail = (uint8_t)((g_tx_tail + 1u) & (RING - 1u));
    }
}

static void uart_send(const uint8_t *data, uint8_t len)
{
    uint8_t i;
    for (i = 0; i < len; ++i) {
        uint8_t next = (uint8_t)((g_tx_head + 1u) & (RING - 1u));
        if (next == g_tx_tail) {
            ++g_tx_overflows;        /* the line is slower than the sample rate: drop */
            break;
        }
        g_tx[g_tx_head] = data[i];
        g_tx_head = next;
    }
    UCSR0B |= (uint8_t)(1u << UDRIE0);
}

/* Device clock now, us: the last sample instant plus Timer1's count since (2 ticks per us). */
static uint32_t now_us(void)
{
    uint32_t base;
    uint16_t ticks;
    uint8_t sreg = SREG;
    cli();
    base = g_sample_us;
    ticks = TCNT1;
    if ((TIFR1 & (1u << OCF1A)) && ticks < TICKS_PER_SAMPLE / 2u) {
        base += US_PER_SAMPLE;       /* the compare interrupt is pending, not yet counted */
    }
    SREG = sreg;
    return base + ticks / 2u;
}

/* Drive the amplifier input. Duty mode: PWM duty |d| / 32767 on D6, sign on D7. Current
 * mode: the analogue set-point as PWM on D6, 50 % = 0 mA, 0 % / 100 % = -/+ full scale
 * (after an RC filter: 2.5 V + 2.5 V * setpoint / RP_CURRENT_FULL_SCALE_MA), sign on D7 too.
 * Off: enable D8 low, duty mode PWM pin low, current mode the 0 mA level. */
static void apply_output(int16_t setpoint, uint8_t driving)
{
    int32_t level;
#if RP_SETPOINT_MODE == 1
    int32_t mag = setpoint < 0 ? -(int32_t)setpoint : (int32_t)setpoint;
    level = (mag * PWM_STEPS + RP_DUTY_FULL_SCALE / 2) / RP_DUTY_FULL_SCALE;
    if (level == 0) {
        TCCR4A &= (uint8_t)~(1u << COM4A1);     /* no 1-cycle spike at OCR = 0 */
    } else {
        TCCR4A |= (uint8_t)(1u << COM4A1);
    }
#else
    level = PWM_STEPS / 2 + ((int32_t)setpoint * PWM_STEPS
                             + (setpoint < 0 ? -RP_CURRENT_FULL_SCALE_MA : RP_CURRENT_FULL_SCALE_MA))
        / (2 * RP_CURRENT_FULL_SCALE_MA);
#endif
    if (level > PWM_STEPS) {
        level = PWM_STEPS;
    }
    OCR4A = (uint16_t)level;
    if (setpoint < 0) {
        PORTH |= (uint8_t)(1u << PIN_DIR);
    } else {
        PORTH &= (uint8_t)~(1u << PIN_DIR);
    }
    if (driving) {
        PORTH |= (uint8_t)(1u << PIN_EN);
    } else {
        PORTH &= (uint8_t)~(1u << PIN_EN);
    }
}

static void board_init(void)
{
    rp_device_config cfg;
    cfg.wire.n_channels = RP_CHANNELS;
    cfg.wire.counter_bits = RP_COUNTER_BITS;
    cfg.mode = RP_SETPOINT_MODE;
    cfg.setpoint_max = RP_SETPOINT_MODE == 1 ? RP_DUTY_FULL_SCALE : RP_CURRENT_FULL_SCALE_MA;
    cfg.watchdog_us = RP_WATCHDOG_MS * 1000ul;
    rp_device_init(&g_dev, &cfg);
    (void)g_layout[0];

    /* Outputs first, off: enable low, direction low, PWM pin low. */
    PORTH &= (uint8_t)~((1u << PIN_EN) | (1u << PIN_DIR) | (1u << PIN_PWM));
    DDRH |= (uint8_t)((1u << PIN_EN) | (1u << PIN_DIR) | (1u << PIN_PWM));
    DDRG &= (uint8_t)~(1u << PIN_FAULT);
    PORTG |= (uint8_t)(1u << PIN_FAULT);        /* pull-up: an open input is no fault */
    DDRB |= (uint8_t)(1u << PIN_PROBE);
    PORTB &= (uint8_t)~(1u << PIN_PROBE);

    /* Timer4: fast PWM, TOP = ICR4 (mode 14), no prescaler. */
    ICR4 = PWM_TOP;
    TCCR4A = (uint8_t)(1u << WGM41);
    TCCR4B = (uint8_t)((1u << WGM43) | (1u << WGM42) | (1u << CS40));
    apply_output(0, 0u);

    /* Encoders: inputs with pull-ups, every line interrupts on any edge (ISCn0 = 1). */
    DDRE &= (uint8_t)~((1u << PE4) | (1u << PE5));
    PORTE |= (uint8_t)((1u << PE4) | (1u << PE5));
    DDRD &= (uint8_t)~0x0Fu;
    PORTD |= (uint8_t)(RP_CHANNELS == 3 ? 0x0Fu : 0x03u);
    g_enc_prev[0] = ENC0_PINS;
    g_enc_prev[1] = ENC1_PINS;
#if RP_CHANNELS == 3
    g_enc_prev[2] = ENC2_PINS;
    EICRA = (uint8_t)((1u << ISC00) | (1u << ISC10) | (1u << ISC20) | (1u << ISC30));
    EIMSK = (uint8_t)((1u << INT0) | (1u << INT1) | (1u << INT2) | (1u << INT3));
#else
    EICRA = (uint8_t)((1u << ISC00) | (1u << ISC10));
    EIMSK = (uint8_t)((1u << INT0) | (1u << INT1));
#endif
    EICRB = (uint8_t)((1u << ISC40) | (1u << ISC50));
    EIFR = 0xFFu;                                 /* forget edges from before the set-up */
    EIMSK |= (uint8_t)((1u << INT4) | (1u << INT5));

    /* USART0: double speed, UBRR = F_CPU / (8 baud) - 1, 8N1, RX interrupt. */
    UCSR0A = (uint8_t)(1u << U2X0);
    UBRR0 = (uint16_t)(F_CPU / (8ul * RP_BAUD) - 1u);
    UCSR0C = (uint8_t)((1u << UCSZ01) | (1u << UCSZ00));
    UCSR0B = (uint8_t)((1u << RXEN0) | (1u << TXEN0) | (1u << RXCIE0));

    /* Timer1: CTC on OCR1A, prescaler 8 (2 MHz). */
    OCR1A = (uint16_t)(TICKS_PER_SAMPLE - 1u);
    TCCR1A = 0u;
    TCCR1B = (uint8_t)((1u << WGM12) | (1u << CS11));
    TIMSK1 = (uint8_t)(1u << OCIE1A);
}

static uint8_t fault_input(void)
{
    return (uint8_t)((PING & (1u << PIN_FAULT)) == 0u);
}

int main(void)
{
    int16_t applied = 0;
    uint8_t applied_on = 0u;
    board_init();
    sei();
    for (;;) {
        int16_t out;
        uint8_t on;
        uint8_t sampled = 0u;
        if (g_sample_pending) {
            uint32_t counts[RP_MAX_CHANNELS] = {0u, 0u, 0u};
            uint8_t frame[RP_MAX_FRAME], len, ch;
            uint32_t stamp;
            sampled = 1u;
            cli();
            for (ch = 0; ch < RP_CHANNELS; ++ch) {
                counts[ch] = g_latched[ch];
            }
            stamp = g_latched_us;
            g_sample_pending = 0u;
            sei();
            rp_device_set_amp_fault(&g_dev, fault_input());
            len = (uint8_t)rp_device_feedback(&g_dev, frame, counts, stamp);
            uart_send(frame, len);
            PORTB &= (uint8_t)~(1u << PIN_PROBE);
        } else {
            /* Every byte waiting, but a sample first; one clock reading per batch (the
             * watchdog needs no better than a byte's time). */
            uint32_t now = now_us();
            while (g_rx_tail != g_rx_head && !g_sample_pending) {
                uint8_t byte = g_rx[g_rx_tail];
                g_rx_tail = (uint8_t)((g_rx_tail + 1u) & (RING - 1u));
                rp_device_rx(&g_dev, byte, now);
            }
            rp_device_set_amp_fault(&g_dev, fault_input());
            rp_device_poll(&g_dev, now);
        }
        out = rp_device_output(&g_dev);
        on = rp_device_driving(&g_dev);
        /* The timing model: a set-point computed from sample k acts from sample k + 1, so a
         * new set-point (or arming) waits for the next sample instant; turning the output off
         * (disable, watchdog, fault, mode error) acts at once. */
        if ((out != applied || on != applied_on) && (sampled || !on)) {
            apply_output(out, on);
            applied = out;
            applied_on = on;
        }
    }
}
