/* Bare-metal start for the emulated STM32F405 (QEMU netduinoplus2): vector table, .data
 * copy, .bss zeroing, FPU enable, newlib's semihosting stdio; exit via semihosting. */
#include <stdint.h>

extern uint32_t _sidata, _sdata, _edata, _sbss, _ebss, _estack;
extern int main(int argc, char **argv);
extern void initialise_monitor_handles(void);

static int semihost(int op, void *arg) {
    register int r0 __asm__("r0") = op;
    register void *r1 __asm__("r1") = arg;
    __asm__ volatile("bkpt 0xab" : "+r"(r0) : "r"(r1) : "memory");
    return r0;
}

void _exit(int code) {
    uint32_t block[2] = {0x20026u, (uint32_t)code};
    semihost(0x20, block);             /* SYS_EXIT_EXTENDED: carries the exit code */
    semihost(0x18, (void *)0x20026u);  /* SYS_EXIT, where the extended call is missing */
    for (;;) {}
}

static char cmdline[256];
static char *args[8];

/* argc/argv from the host's command line (QEMU: the kernel name and -append). */
int vs_mcu_args(char ***argv) {
    uint32_t block[2] = {(uint32_t)cmdline, sizeof cmdline - 1};
    int argc = 0;
    if (semihost(0x15, block) != 0) return 0;  /* SYS_GET_CMDLINE */
    cmdline[block[1]] = 0;
    char *p = cmdline;
    while (*p && argc < 7) {
        while (*p == ' ') *p++ = 0;
        if (!*p) break;
        args[argc++] = p;
        while (*p && *p != ' ') p++;
    }
    args[argc] = 0;
    *argv = args;
    return argc;
}

void Reset_Handler(void) {
    uint32_t *src = &_sidata, *dst = &_sdata;
    while (dst < &_edata) *dst++ = *src++;
    for (dst = &_sbss; dst < &_ebss;) *dst++ = 0;
    *(volatile uint32_t *)0xE000ED88u |= 0xFu << 20;  /* CPACR: CP10, CP11 full access */
    __asm__ volatile("dsb\n isb");
    initialise_monitor_handles();
    char *none[] = {0};
    _exit(main(0, none));
}

static void Default_Handler(void) { for (;;) {} }

__attribute__((section(".isr_vector"), used))
void (*const vectors[16])(void) = {
    (void (*)(void))&_estack, Reset_Handler, Default_Handler, Default_Handler, Default_Handler,
    Default_Handler, Default_Handler, 0, 0, 0, 0, Default_Handler, Default_Handler, 0,
    Default_Handler, Default_Handler,
};
