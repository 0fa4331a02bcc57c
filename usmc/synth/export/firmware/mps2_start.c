/* Start-up and semihosting I/O for QEMU's mps2-an386 (Cortex-M4F), no C library start files.
 *
 * usmc_reset: enable the FPU (CPACR CP10, CP11), zero .bss, call main, exit through semihosting.
 * usmc_puts writes a string to the host (SYS_WRITE0), usmc_ticks reads SysTick, counting down
 * at the CPU clock (24 bits), started by usmc_ticks_start. */
#include <stdint.h>

int main(void);
extern uint32_t __bss_start, __bss_end, __stack_top;

static int semihost(int op, const void *arg)
{
    register int r0 __asm__("r0") = op;
    register const void *r1 __asm__("r1") = arg;
    __asm__ volatile("bkpt 0xab" : "+r"(r0) : "r"(r1) : "memory");
    return r0;
}

void usmc_puts(const char *s) { (void) semihost(0x04, s); }

void usmc_exit(int code)
{
    static uint32_t block[2];
    block[0] = 0x20026u; /* ADP_Stopped_ApplicationExit */
    block[1] = (uint32_t) code;
    (void) semihost(0x20, block); /* SYS_EXIT_EXTENDED */
    for (;;) {
    }
}

#define SYST_CSR (*(volatile uint32_t *) 0xE000E010u)
#define SYST_RVR (*(volatile uint32_t *) 0xE000E014u)
#define SYST_CVR (*(volatile uint32_t *) 0xE000E018u)

void usmc_ticks_start(void)
{
    SYST_RVR = 0x00FFFFFFu;
    SYST_CVR = 0u;
    SYST_CSR = 5u; /* enabled, processor clock, no interrupt */
}

uint32_t usmc_ticks(void) { return SYST_CVR; }

void usmc_reset(void)
{
    uint32_t *p;
    (*(volatile uint32_t *) 0xE000ED88u) |= (0xFu << 20); /* CPACR: CP10, CP11 full access */
    __asm__ volatile("dsb\n isb" ::: "memory");
    for (p = &__bss_start; p < &__bss_end; ++p) {
        *p = 0u;
    }
    usmc_exit(main());
}

__attribute__((section(".vectors"), used)) static const void *const vectors[2] = {
    &__stack_top,
    (const void *) usmc_reset,
};
