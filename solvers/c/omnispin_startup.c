/*
 * Minimal bare-metal start-up for a Cortex-M7 (vector table, FPU enable, .data/.bss set-up,
 * stack painting) and ARM semihosting output/exit, for running generated flight code (the GP
 * compensator, the Monospinner MPC) under `qemu-system-arm -M mps2-an500 -semihosting`. After
 * main returns it prints the stack high-water mark ("stack_used_bytes" followed by the number
 * in hexadecimal) and exits with main's status. Memory map: the package's MPS2 AN500 linker
 * script (omnispin.solvers.codegen.mps2_an500_linker_script).
 */
#include <stdint.h>

extern uint32_t __data_load, __data_start, __data_end, __bss_start, __bss_end;
extern uint32_t __stack_limit, __stack_top;

int main(void);
void omnispin_semihost_write0(const char* text);
void omnispin_semihost_exit(int status);
void omnispin_reset_handler(void);
void omnispin_fault_handler(void);

#define STACK_PATTERN 0xA5A5A5A5u

static int semihost(int operation, const void* argument)
{
    register int r0 __asm__("r0") = operation;
    register const void* r1 __asm__("r1") = argument;
    __asm__ volatile("bkpt 0xAB" : "+r"(r0) : "r"(r1) : "memory");
    return r0;
}

void omnispin_semihost_write0(const char* text)
{
    (void)semihost(0x04, text); /* SYS_WRITE0 */
}

void omnispin_semihost_exit(int status)
{
    /* SYS_EXIT with ADP_Stopped_ApplicationExit (qemu exits 0) or RunTimeErrorUnknown (1). */
    (void)semihost(0x18, (const void*)(uintptr_t)(status == 0 ? 0x20026u : 0x20023u));
    for (;;) {
    }
}

void omnispin_fault_handler(void)
{
    omnispin_semihost_write0("fault\n");
    omnispin_semihost_exit(1);
}

__attribute__((section(".vectors"), used)) const uintptr_t omnispin_vectors[16] = {
    (uintptr_t)&__stack_top,
    (uintptr_t)omnispin_reset_handler,
    (uintptr_t)omnispin_fault_handler, /* NMI */
    (uintptr_t)omnispin_fault_handler, /* HardFault */
    (uintptr_t)omnispin_fault_handler, /* MemManage */
    (uintptr_t)omnispin_fault_handler, /* BusFault */
    (uintptr_t)omnispin_fault_handler, /* UsageFault */
};

void omnispin_reset_handler(void)
{
    volatile uint32_t* const cpacr = (volatile uint32_t*)0xE000ED88u;
    uint32_t *src, *dst, *sp, *mark;
    char text[40] = "stack_used_bytes ";
    static const char hex[] = "0123456789abcdef";
    uint32_t used;
    int status, i;

    *cpacr |= 0xFu << 20; /* CP10, CP11 full access: enable the FPU before any FP code */
    __asm__ volatile("dsb\n\tisb" ::: "memory");
    for (src = &__data_load, dst = &__data_start; dst < &__data_end;) {
        *dst++ = *src++;
    }
    for (dst = &__bss_start; dst < &__bss_end;) {
        *dst++ = 0u;
    }
    __asm__ volatile("mov %0, sp" : "=r"(sp));
    for (dst = &__stack_limit; dst < sp - 16;) {
        *dst++ = STACK_PATTERN;
    }
    status = main();
    for (mark = &__stack_limit; mark < &__stack_top && *mark == STACK_PATTERN;) {
        ++mark;
    }
    used = (uint32_t)((uintptr_t)&__stack_top - (uintptr_t)mark);
    for (i = 0; i < 8; ++i) {
        text[17 + i] = hex[(used >> (28 - 4 * i)) & 0xFu];
    }
    text[25] = '\n';
    text[26] = '\0';
    omnispin_semihost_write0(text);
    omnispin_semihost_exit(status);
}
