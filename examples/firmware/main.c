/*
 * Firmware skeleton for a Cortex-M4F board (STM32F4-class) around the exported controller.
 *
 * A timer interrupt at the design's rate (USMC_RATE_HZ) reads the sensors, calls usmc_step
 * (and, for a design with [estimation], usmc_update instead), writes the actuator command
 * (USMC_U_UNIT: N m, a duty in [-1, 1] or PWM counts), and maps every status other than
 * USMC_STATUS_OK to the safe output (0).  An overrun (the previous sample not finished when
 * the next interrupt arrives) counts against a watchdog: WATCHDOG_OVERRUNS in a row stop the
 * loop with the safe output.  The board functions below are stubs to fill in (docs/export.md).
 *
 *   make -C examples/firmware CONTROLLER=build/m4f    (a single-precision export)
 */
#include <stdint.h>

#include "controller.h"

#define CPU_HZ 168000000u
#define WATCHDOG_OVERRUNS 3

/* ---------------------------------------------------------------- board (fill in) */
static void board_read_state(float x[USMC_DIM(USMC_NX)], float qe[USMC_DIM(USMC_NQE)])
{
    int i;
    for (i = 0; i < USMC_NX; ++i) x[i] = 0.0f; /* encoders, IMU: SI units, USMC_X_* order */
    for (i = 0; i < USMC_NQE; ++i) qe[i] = 0.0f;
}

static void board_write_actuator(const float u[USMC_NU])
{
    (void) u; /* torque command, duty cycle, or timer compare counts (USMC_U_UNIT) */
}

static void board_fault(int status) { (void) status; /* LED, log, brake */ }

/* ---------------------------------------------------------------- SysTick at the rate */
#define SYST_CSR (*(volatile uint32_t *) 0xE000E010u)
#define SYST_RVR (*(volatile uint32_t *) 0xE000E014u)
#define SYST_CVR (*(volatile uint32_t *) 0xE000E018u)

static volatile int busy;       /* a sample is being computed */
static volatile int overruns;   /* consecutive overruns */
static volatile int stopped;    /* the watchdog stopped the loop */
static volatile uint32_t ticks; /* samples since start */

static float z[USMC_DIM(USMC_NZ)] = USMC_Z0;
static const float p[USMC_DIM(USMC_NP)] = USMC_P_DEFAULT;

static void safe_output(void)
{
    static const float zero[USMC_NU] = { 0.0f };
    board_write_actuator(zero);
}

void SysTick_Handler(void)
{
    float x[USMC_DIM(USMC_NX)] = { 0.0f }, qe[USMC_DIM(USMC_NQE)] = { 0.0f }, u[USMC_NU];
    int status;
    (void) SYST_CSR; /* clears COUNTFLAG: set again only if the counter wraps during this sample */
    if (stopped) {
        safe_output();
        return;
    }
    if (busy) { /* nested entry cannot happen at one priority; kept for a lower-priority variant */
        if (++overruns >= WATCHDOG_OVERRUNS) stopped = 1;
        return;
    }
    busy = 1;
    board_read_state(x, qe);
    /* t = samples x USMC_DT: a float t resolves 1 ms up to about 8,000 s; for longer runs restart
       ticks at a period of the reference */
    status = usmc_step((float) ticks * USMC_DT, x, qe, z, p, u, z);
    if (status == USMC_STATUS_OK) {
        board_write_actuator(u);
    } else {
        safe_output();
        board_fault(status);
    }
    ++ticks;
    /* an overrun: the counter wrapped (COUNTFLAG) while this sample ran */
    if (SYST_CSR & (1u << 16)) {
        if (++overruns >= WATCHDOG_OVERRUNS) {
            stopped = 1;
            safe_output();
        }
    } else {
        overruns = 0;
    }
    busy = 0;
}

int main(void)
{
    (*(volatile uint32_t *) 0xE000ED88u) |= (0xFu << 20); /* enable the FPU */
    __asm__ volatile("dsb\n isb" ::: "memory");
    safe_output();
    SYST_RVR = (uint32_t) ((float) CPU_HZ / USMC_RATE_HZ) - 1u;
    SYST_CVR = 0u;
    (void) SYST_CSR; /* clear COUNTFLAG */
    SYST_CSR = 7u;   /* processor clock, interrupt, enabled */
    for (;;) {
        __asm__ volatile("wfi");
    }
}
