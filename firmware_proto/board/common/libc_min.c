/* memcpy/memset/memcmp for the freestanding build: the compiler emits calls to them, and the
 * protocol library uses them. Byte loops: the frames are at most 15 bytes, so speed is moot.
 * Built with -fno-tree-loop-distribute-patterns so gcc does not turn the loops into calls to
 * themselves. */
#include <string.h>

void* memcpy(void* dst, const void* src, size_t n) {
  unsigned char* d = dst;
  const unsigned char* s = src;
  while (n--) *d++ = *s++;
  return dst;
}

void* memset(void* dst, int c, size_t n) {
  unsigned char* d = dst;
  while (n--) *d++ = (unsigned char)c;
  return dst;
}

int memcmp(const void* a, const void* b, size_t n) {
  const unsigned char* x = a;
  const unsigned char* y = b;
  for (; n; --n, ++x, ++y) {
    if (*x != *y) return *x < *y ? -1 : 1;
  }
  return 0;
}
