/* Runs a file of vs_rec_in_t records and writes one vs_rec_out_t each: natively (with the
 * sanitizers) and on the emulated STM32F405, where the files go through semihosting and
 * each phase is timed with SysTick.  Usage: run_vectors IN OUT [FIRST COUNT] */
#include <stdio.h>
#include <stdlib.h>
#include "vs_records.h"

#ifdef VS_MCU
#define SYST_CSR (*(volatile uint32_t *)0xE000E010u)
#define SYST_RVR (*(volatile uint32_t *)0xE000E014u)
#define SYST_CVR (*(volatile uint32_t *)0xE000E018u)
/* SysTick counts down from 2^24 - 1 at the processor clock; report it counting up. */
static uint32_t ticks(void) { return 0xFFFFFFu - SYST_CVR; }
static uint32_t (*const clock_fn)(void) = ticks;
#else
static uint32_t (*const clock_fn)(void) = 0;
#endif

static vs_work_t work;
static vs_plan_t plan;
static vs_rec_in_t rec;
static vs_rec_out_t res;

int main(int argc, char **argv) {
#ifdef VS_MCU
    static char *mcu_argv[] = {"run_vectors", "vectors.bin", "results.bin", 0};
    extern int vs_mcu_args(char ***argv);
    argc = vs_mcu_args(&argv);
    if (argc < 3) { argv = mcu_argv; argc = 3; }
    SYST_RVR = 0xFFFFFFu;
    SYST_CVR = 0;
    SYST_CSR = 5u;  /* processor clock, enabled, no interrupt */
#endif
    if (argc < 3) { fprintf(stderr, "usage: run_vectors IN OUT [FIRST COUNT]\n"); return 2; }
    long first = argc > 3 ? atol(argv[3]) : 0, count = argc > 4 ? atol(argv[4]) : -1;
    FILE *in = fopen(argv[1], "rb"), *out = fopen(argv[2], "wb");
    if (!in || !out) { fprintf(stderr, "run_vectors: cannot open %s or %s\n", argv[1], argv[2]); return 2; }
    if (fseek(in, first * (long)sizeof rec, SEEK_SET) != 0) { fprintf(stderr, "run_vectors: seek\n"); return 2; }
    long n = 0;
    while ((count < 0 || n < count) && fread(&rec, sizeof rec, 1, in) == 1) {
#ifdef VS_MCU
        SYST_CVR = 0;    /* restart from the reload value: 2^24 ticks of room per record */
        (void)SYST_CSR;  /* reading clears COUNTFLAG */
#endif
        vs_run_record(&work, &plan, &rec, &res, clock_fn);
#ifdef VS_MCU
        if (SYST_CSR & (1u << 16)) res.ticks_map = res.ticks_search = 0xFFFFFFFFu;  /* wrapped: no timing */
#endif
        if (fwrite(&res, sizeof res, 1, out) != 1) { fprintf(stderr, "run_vectors: write\n"); return 2; }
        n++;
    }
    fclose(in);
    fclose(out);
    printf("run_vectors: %ld records\n", n);
    return 0;
}
