/* usmc_step on the states of parity_states.h: one line per state with the bits of u, z_out and
 * the status in hex (host and target print the same format), then, on the target, the SysTick
 * ticks of REPEAT passes over all states and of an empty pass (see docs/export.md). */
#include <stdint.h>
#include <string.h>

#include "controller.h"
#include "parity_states.h"

#ifdef USMC_TARGET
void usmc_puts(const char *s);
void usmc_ticks_start(void);
uint32_t usmc_ticks(void);
#define REPEAT 4
#define CALIBRATION 1000000u
#else
#include <stdio.h>
static void usmc_puts(const char *s) { fputs(s, stdout); }
#endif

static char *hex(char *out, uint32_t v)
{
    static const char digits[] = "0123456789abcdef";
    int i;
    for (i = 7; i >= 0; --i) {
        *out++ = digits[(v >> (4 * i)) & 0xFu];
    }
    *out++ = ' ';
    return out;
}

static uint32_t bits(float v)
{
    uint32_t b;
    memcpy(&b, &v, sizeof b);
    return b;
}

static float z_buf[USMC_DIM(USMC_NZ)];
static float u_buf[USMC_DIM(USMC_NU)];

static int one(int k)
{
    int i;
    for (i = 0; i < USMC_NZ; ++i) {
        z_buf[i] = PARITY_Z[k][i];
    }
    return usmc_step(PARITY_T[k], PARITY_X[k], PARITY_QE[k], z_buf, PARITY_P, u_buf, z_buf);
}

int main(void)
{
    static char line[16 * (USMC_NU + USMC_NZ + 2) + 8];
    int k, i;
    for (k = 0; k < PARITY_N; ++k) {
        char *c = line;
        int status = one(k);
        for (i = 0; i < USMC_NU; ++i) c = hex(c, bits(u_buf[i]));
        for (i = 0; i < USMC_NZ; ++i) c = hex(c, bits(z_buf[i]));
        c = hex(c, (uint32_t) status);
        c[-1] = '\n';
        *c = '\0';
        usmc_puts(line);
    }
#ifdef USMC_TARGET
    {
        uint32_t t0, t1, t2, t3, n = CALIBRATION;
        volatile int sink = 0;
        int r;
        char *c = line;
        usmc_ticks_start();
        t3 = usmc_ticks();
        __asm__ volatile("1: subs %0, %0, #1\n bne 1b" : "+r"(n)); /* 2 instructions per pass */
        t0 = usmc_ticks();
        memcpy(c, "calibration ", 12);
        c = hex(c + 12, (t3 - t0) & 0xFFFFFFu); /* SysTick counts down, 24 bits */
        c = hex(c, (uint32_t) (2 * CALIBRATION));
        c[-1] = '\n';
        *c = '\0';
        usmc_puts(line);
        c = line;
        t0 = usmc_ticks();
        t0 = usmc_ticks();
        for (r = 0; r < REPEAT; ++r)
            for (k = 0; k < PARITY_N; ++k) sink += one(k);
        t1 = usmc_ticks();
        for (r = 0; r < REPEAT; ++r)
            for (k = 0; k < PARITY_N; ++k) sink += k;
        t2 = usmc_ticks();
        memcpy(c, "ticks ", 6);
        c = hex(c + 6, (t0 - t1) & 0xFFFFFFu);
        c = hex(c, (t1 - t2) & 0xFFFFFFu);
        c = hex(c, (uint32_t) (REPEAT * PARITY_N));
        c[-1] = '\n';
        *c = '\0';
        usmc_puts(line);
        (void) sink;
    }
#endif
    return 0;
}
