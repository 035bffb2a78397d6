/*
 * Output of the example programs of the generated flight code: one text line per step with
 * the doubles as the hexadecimal bit patterns of their IEEE-754 representation (exact, and
 * the same text on every target). EMIT writes to stdout on the host; built with
 * -DOMNISPIN_SEMIHOSTING (Cortex-M7 under qemu, omnispin_startup.c) through semihosting.
 */
#ifndef OMNISPIN_EXAMPLE_OUTPUT_H
#define OMNISPIN_EXAMPLE_OUTPUT_H

#include <stdint.h>
#include <string.h>

#ifdef OMNISPIN_SEMIHOSTING
void omnispin_semihost_write0(const char* text);
#define EMIT(text) omnispin_semihost_write0(text)
#else
#include <stdio.h>
#define EMIT(text) fputs((text), stdout)
#endif

/* Write the low `digits` hexadecimal digits of `bits`; return the end of the text. */
static char* put_hex(char* out, uint64_t bits, int digits)
{
    static const char hex[] = "0123456789abcdef";
    int i;
    for (i = digits - 1; i >= 0; --i) {
        *out++ = hex[(bits >> (4 * i)) & 0xFu];
    }
    return out;
}

/* Write a space and the 16 hexadecimal digits of the bits of `value`. */
static char* put_double(char* out, double value)
{
    uint64_t bits;
    memcpy(&bits, &value, sizeof bits);
    *out++ = ' ';
    return put_hex(out, bits, 16);
}

#endif /* OMNISPIN_EXAMPLE_OUTPUT_H */
