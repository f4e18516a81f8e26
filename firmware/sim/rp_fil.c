/*
 * Firmware in the loop: runs the very .elf that would be flashed under simavr (ATmega2560,
 * 16 MHz) and connects it to a parent process over stdin/stdout, in simulated time.
 *
 * The parent (rotpend_ros/tools/firmware_sim.py) sends text commands, one per line:
 *   isr LO HI             a flash byte range [LO, HI) of interrupt code (ISR load accounting;
 *                         up to 16 ranges)
 *   tx HEX                bytes into the MCU's UART0 RX, delivered at the line rate
 *   enc C0 C1 [C2]        target encoder counts (signed, 0 at power-up): the quadrature steps
 *                         to reach them are spread evenly over the next `run`
 *   fault 0|1             amplifier fault input D4 (1 = active, pin low)
 *   peek ADDR LEN         answer "m HEX": LEN bytes of data memory from ADDR (a RAM variable's
 *                         address is its symbol value minus 0x800000)
 *   run US                simulate US microseconds, then report
 *   quit
 * and after each `run` reads the events of that interval, times in simulated ns:
 *   u T0 T1 HEX           bytes the MCU wrote to UART0 in one burst, T0 / T1 = when the first
 *                         / last of them entered the shift register (one byte = 10 us)
 *   p T NAME V            pin change: dir (D7), en (D8), probe (D13)
 *   o T OCR               a new Timer4 compare value (set-point PWM level on D6)
 *   . T CYCLES ISR_CYCLES  end of the report: simulated time, total cycles, cycles spent in
 *                         the isr ranges
 * A crashed or stopped MCU is reported as "crash T STATE" and the harness exits 3.
 */
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <simavr/avr_ioport.h>
#include <simavr/avr_uart.h>
#include <simavr/sim_avr.h>
#include <simavr/sim_elf.h>
#include <simavr/sim_irq.h>
#include <simavr/sim_time.h>

#define MAX_CH 3
#define TXQ 65536
#define OCR4AL 0xA8  /* data-space address of OCR4A (ATmega2560) */

static avr_t *g_avr;
static avr_irq_t *g_uart_in;
static avr_irq_t *g_enc_irq[2 * MAX_CH];
static avr_irq_t *g_fault_irq;
static uint8_t g_txq[TXQ];
static size_t g_txq_head, g_txq_tail;
static int g_xon = 1;
static int64_t g_count[MAX_CH], g_target[MAX_CH];
static avr_cycle_count_t g_next_edge[MAX_CH], g_edge_step[MAX_CH];
#define MAX_RANGES 16
static uint32_t g_isr_lo[MAX_RANGES], g_isr_hi[MAX_RANGES];
static int g_ranges;
static uint64_t g_isr_cycles;
static uint8_t g_out[4096];
static size_t g_out_len;
static uint64_t g_out_t, g_out_t0;
static uint16_t g_ocr;

static uint64_t now_ns(void)
{
    return (uint64_t)((double)g_avr->cycle * 1e9 / g_avr->frequency + 0.5);
}

static void flush_out(void)
{
    size_t i;
    if (g_out_len == 0) {
        return;
    }
    printf("u %llu %llu ", (unsigned long long)g_out_t0, (unsigned long long)g_out_t);
    for (i = 0; i < g_out_len; ++i) {
        printf("%02x", g_out[i]);
    }
    printf("\n");
    g_out_len = 0;
}

static void uart_out_hook(struct avr_irq_t *irq, uint32_t value, void *param)
{
    uint64_t t = now_ns();
    (void)irq;
    (void)param;
    /* One group per burst: a gap of more than two byte times starts a new one. */
    if (g_out_len > 0 && (t - g_out_t > 25000 || g_out_len == sizeof(g_out))) {
        flush_out();
    }
    if (g_out_len == 0) {
        g_out_t0 = t;
    }
    g_out[g_out_len++] = (uint8_t)value;
    g_out_t = t;
}

static void push_input(void)
{
    while (g_xon && g_txq_tail != g_txq_head) {
        uint8_t byte = g_txq[g_txq_tail];
        g_txq_tail = (g_txq_tail + 1) % TXQ;
        avr_raise_irq(g_uart_in, byte);
    }
}

static void xon_hook(struct avr_irq_t *irq, uint32_t value, void *param)
{
    (void)irq;
    (void)value;
    (void)param;
    g_xon = 1;
    push_input();
}

static void xoff_hook(struct avr_irq_t *irq, uint32_t value, void *param)
{
    (void)irq;
    (void)value;
    (void)param;
    g_xon = 0;
}

static void pin_hook(struct avr_irq_t *irq, uint32_t value, void *param)
{
    (void)irq;
    flush_out();
    printf("p %llu %s %u\n", (unsigned long long)now_ns(), (const char *)param, value);
}

/* Quadrature lines of a count, A leading B when counting up: (A, B) = 00, 10, 11, 01; count
 * 0 has both lines high, the idle level of the firmware's pull-ups. */
static void set_lines(int ch, int64_t count)
{
    int phase = (int)((count + 2) & 3);
    avr_raise_irq(g_enc_irq[2 * ch], phase == 1 || phase == 2);
    avr_raise_irq(g_enc_irq[2 * ch + 1], phase >= 2);
}

static int hexval(int c)
{
    if (c >= '0' && c <= '9') {
        return c - '0';
    }
    if (c >= 'a' && c <= 'f') {
        return c - 'a' + 10;
    }
    if (c >= 'A' && c <= 'F') {
        return c - 'A' + 10;
    }
    return -1;
}

static void run_for(uint64_t us, int n_channels)
{
    avr_cycle_count_t end = g_avr->cycle + avr_usec_to_cycles(g_avr, (uint32_t)us);
    avr_cycle_count_t span = end - g_avr->cycle;
    int ch;
    for (ch = 0; ch < n_channels; ++ch) {
        int64_t steps = g_target[ch] - g_count[ch];
        if (steps < 0) {
            steps = -steps;
        }
        g_edge_step[ch] = steps ? span / (avr_cycle_count_t)(steps + 1) : 0;
        if (steps && g_edge_step[ch] == 0) {
            g_edge_step[ch] = 1;
        }
        g_next_edge[ch] = g_avr->cycle + g_edge_step[ch];
    }
    while (g_avr->cycle < end) {
        avr_cycle_count_t before = g_avr->cycle;
        uint32_t pc = g_avr->pc;
        int state = avr_run(g_avr);
        uint16_t ocr;
        if (state == cpu_Done || state == cpu_Crashed) {
            flush_out();
            printf("crash %llu %d\n", (unsigned long long)now_ns(), state);
            fflush(stdout);
            exit(3);
        }
        for (ch = 0; ch < g_ranges; ++ch) {
            if (pc >= g_isr_lo[ch] && pc < g_isr_hi[ch]) {
                g_isr_cycles += g_avr->cycle - before;
                break;
            }
        }
        for (ch = 0; ch < n_channels; ++ch) {
            if (g_count[ch] != g_target[ch] && g_avr->cycle >= g_next_edge[ch]) {
                g_count[ch] += g_target[ch] > g_count[ch] ? 1 : -1;
                set_lines(ch, g_count[ch]);
                g_next_edge[ch] += g_edge_step[ch];
            }
        }
        ocr = (uint16_t)(g_avr->data[OCR4AL] | (g_avr->data[OCR4AL + 1] << 8));
        if (ocr != g_ocr) {
            g_ocr = ocr;
            flush_out();
            printf("o %llu %u\n", (unsigned long long)now_ns(), ocr);
        }
    }
}

int main(int argc, char **argv)
{
    elf_firmware_t fw;
    char line[1 << 17];
    int n_channels = 2, ch;
    uint32_t flags = 0;
    if (argc < 2) {
        fprintf(stderr, "usage: rp_fil FIRMWARE.elf [CHANNELS]\n");
        return 2;
    }
    if (argc > 2) {
        n_channels = atoi(argv[2]);
    }
    memset(&fw, 0, sizeof(fw));
    if (elf_read_firmware(argv[1], &fw) != 0) {
        fprintf(stderr, "cannot read %s\n", argv[1]);
        return 2;
    }
    g_avr = avr_make_mcu_by_name("atmega2560");
    if (!g_avr) {
        fprintf(stderr, "simavr has no atmega2560\n");
        return 2;
    }
    avr_init(g_avr);
    g_avr->frequency = 16000000;
    g_avr->log = 0;
    avr_load_firmware(g_avr, &fw);

    avr_ioctl(g_avr, AVR_IOCTL_UART_GET_FLAGS('0'), &flags);
    flags &= ~(uint32_t)(AVR_UART_FLAG_STDIO | AVR_UART_FLAG_POLL_SLEEP);
    avr_ioctl(g_avr, AVR_IOCTL_UART_SET_FLAGS('0'), &flags);
    g_uart_in = avr_io_getirq(g_avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_INPUT);
    avr_irq_register_notify(avr_io_getirq(g_avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_OUTPUT),
                            uart_out_hook, NULL);
    avr_irq_register_notify(avr_io_getirq(g_avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_OUT_XON),
                            xon_hook, NULL);
    avr_irq_register_notify(avr_io_getirq(g_avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_OUT_XOFF),
                            xoff_hook, NULL);
    /* Encoder lines: channel 0 on PE4/PE5 (INT4/5), 1 on PD0/PD1, 2 on PD2/PD3. */
    g_enc_irq[0] = avr_io_getirq(g_avr, AVR_IOCTL_IOPORT_GETIRQ('E'), 4);
    g_enc_irq[1] = avr_io_getirq(g_avr, AVR_IOCTL_IOPORT_GETIRQ('E'), 5);
    for (ch = 0; ch < 4; ++ch) {
        g_enc_irq[2 + ch] = avr_io_getirq(g_avr, AVR_IOCTL_IOPORT_GETIRQ('D'), ch);
    }
    for (ch = 0; ch < n_channels; ++ch) {
        set_lines(ch, 0);
    }
    g_fault_irq = avr_io_getirq(g_avr, AVR_IOCTL_IOPORT_GETIRQ('G'), 5);
    avr_raise_irq(g_fault_irq, 1);
    avr_irq_register_notify(avr_io_getirq(g_avr, AVR_IOCTL_IOPORT_GETIRQ('H'), 4), pin_hook,
                            (void *)"dir");
    avr_irq_register_notify(avr_io_getirq(g_avr, AVR_IOCTL_IOPORT_GETIRQ('H'), 5), pin_hook,
                            (void *)"en");
    avr_irq_register_notify(avr_io_getirq(g_avr, AVR_IOCTL_IOPORT_GETIRQ('B'), 7), pin_hook,
                            (void *)"probe");

    while (fgets(line, sizeof(line), stdin)) {
        char *arg = strchr(line, ' ');
        if (arg) {
            *arg++ = '\0';
        } else {
            arg = line + strlen(line);
        }
        line[strcspn(line, "\r\n")] = '\0';
        if (strcmp(line, "isr") == 0) {
            if (g_ranges < MAX_RANGES
                    && sscanf(arg, "%u %u", &g_isr_lo[g_ranges], &g_isr_hi[g_ranges]) == 2) {
                ++g_ranges;
            }
        } else if (strcmp(line, "tx") == 0) {
            const char *p = arg;
            while (hexval(p[0]) >= 0 && hexval(p[1]) >= 0) {
                size_t next = (g_txq_head + 1) % TXQ;
                if (next != g_txq_tail) {
                    g_txq[g_txq_head] = (uint8_t)(hexval(p[0]) << 4 | hexval(p[1]));
                    g_txq_head = next;
                }
                p += 2;
            }
            push_input();
        } else if (strcmp(line, "enc") == 0) {
            char *p = arg;
            for (ch = 0; ch < n_channels; ++ch) {
                g_target[ch] = strtoll(p, &p, 10);
            }
        } else if (strcmp(line, "fault") == 0) {
            avr_raise_irq(g_fault_irq, atoi(arg) ? 0 : 1);
        } else if (strcmp(line, "run") == 0) {
            run_for(strtoull(arg, NULL, 10), n_channels);
            flush_out();
            printf(". %llu %llu %llu\n", (unsigned long long)now_ns(),
                   (unsigned long long)g_avr->cycle, (unsigned long long)g_isr_cycles);
            fflush(stdout);
        } else if (strcmp(line, "peek") == 0) {
            unsigned addr = 0, len = 0, i;
            if (sscanf(arg, "%u %u", &addr, &len) == 2 && addr + len <= g_avr->ramend + 1u) {
                printf("m ");
                for (i = 0; i < len; ++i) {
                    printf("%02x", g_avr->data[addr + i]);
                }
            } else {
                printf("m -");
            }
            printf("\n");
            fflush(stdout);
        } else if (strcmp(line, "quit") == 0) {
            break;
        }
    }
    return 0;
}
