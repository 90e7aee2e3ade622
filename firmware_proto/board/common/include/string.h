/* The three <string.h> functions the firmware uses, for a build without a C library
 * (-ffreestanding -nostdlib); implemented in libc_min.c. */
#ifndef ARDS_FW_MIN_STRING_H
#define ARDS_FW_MIN_STRING_H

#include <stddef.h>

void* memcpy(void* dst, const void* src, size_t n);
void* memset(void* dst, int c, size_t n);
int memcmp(const void* a, const void* b, size_t n);

#endif /* ARDS_FW_MIN_STRING_H */
